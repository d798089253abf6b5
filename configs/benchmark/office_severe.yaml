# office under severe blur, low light (as office_hard)
inherit_from: severe.yaml
seed: 0
scene:
  name: office
camera:
  noise: true
  gain: 8.0
events:
  noise_rate_hz: 1.0
