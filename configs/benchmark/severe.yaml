# Severe knobs: the persistent blur of the paper's EventReplica. The exposure fills the whole frame
# interval (1/fps) and the handheld camera moves fast from the first frame on (no calm start, no
# bursts).
inherit_from: base.yaml
frames: 100
camera:
  exposure_s: 0.05  # = 1 / fps
trajectory:
  speed: 0.8
  yaw_step_deg: 50.0
  shake_deg: 0.8
  shake_m: 0.004
  aggressive_segments: 0
