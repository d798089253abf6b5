# library (dense high-frequency texture) under severe blur, low light (as library_hard)
inherit_from: severe.yaml
seed: 4
scene:
  name: library
camera:
  noise: true
  gain: 8.0
events:
  noise_rate_hz: 1.0
