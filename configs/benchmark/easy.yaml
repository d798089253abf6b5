# Easy knobs: slow, smooth handheld motion, moderate exposure, clean images.
inherit_from: base.yaml
camera:
  exposure_s: 0.02
  noise: false
trajectory:
  speed: 0.25
  yaw_step_deg: 15.0
  shake_deg: 0.15
  aggressive_segments: 0
