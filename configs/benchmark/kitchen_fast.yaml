# kitchen, fast rotations (large heading changes), long exposure, clean images
inherit_from: base.yaml
seed: 3
scene:
  name: kitchen
camera:
  exposure_s: 0.04
trajectory:
  speed: 0.5
  yaw_step_deg: 55.0
  aggressive_segments: 2
  aggressive_gain: 3.0
