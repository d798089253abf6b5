# studio under severe blur, mild noise (as studio_medium)
inherit_from: severe.yaml
seed: 5
scene:
  name: studio
camera:
  noise: true
  gain: 4.0
