# living room, moderate motion, very long exposure in strong low light
inherit_from: base.yaml
seed: 1
frames: 200
scene:
  name: living
camera:
  exposure_s: 0.048
  noise: true
  gain: 16.0
trajectory:
  speed: 0.4
  yaw_step_deg: 30.0
  aggressive_segments: 1
events:
  noise_rate_hz: 2.0
