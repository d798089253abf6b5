# office_severe under a harsher motion (1.0 m/s, 60 degree heading steps, 1 degree shake: 19 px mean blur
# at 320x240 over the first 30 frames, against office_severe's 14). On the CPU's reduced schedule the
# events (A2) halved the ATE against A0 over seeds; what the sharp frames buy is within the runs' spread
# (docs/results-log.md section 1, twenty-second session: simulated before the heading fix and the speed change,
# at a constant speed, which the events' first velocity then held).
inherit_from: office_severe.yaml
trajectory:
  speed: 1.0
  yaw_step_deg: 60.0
  shake_deg: 1.0
  # and its speed changes from the first frame on (0.5-1.5 m/s): a held velocity is not the truth
  speed_change: 0.5
