# office_severe under a harsher motion (1.0 m/s, 60 degree heading steps, 1 degree shake: 19 px mean blur
# at 320x240 over the first 30 frames, against office_severe's 14). On the CPU's reduced schedule the
# events (A2) halve the ATE against A0 over seeds; what the sharp frames buy is within the runs' spread
# (docs/results.md section 1, twenty-second session).
inherit_from: office_severe.yaml
trajectory:
  speed: 1.0
  yaw_step_deg: 60.0
  shake_deg: 1.0
