# living room under severe blur, strong low light (as living_lowlight)
inherit_from: severe.yaml
seed: 1
scene:
  name: living
camera:
  noise: true
  gain: 16.0
events:
  noise_rate_hz: 2.0
