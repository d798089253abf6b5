# studio (large room, crates, bricks), medium speed, long exposure, mild noise
inherit_from: base.yaml
seed: 5
frames: 250
scene:
  name: studio
camera:
  exposure_s: 0.04
  noise: true
  gain: 4.0
trajectory:
  speed: 0.45
  yaw_step_deg: 30.0
  aggressive_segments: 1
