# bedroom_severe under office_harsh's harsher motion (1.0 m/s, 60 degree heading steps, 1 degree shake)
inherit_from: bedroom_severe.yaml
trajectory:
  speed: 1.0
  yaw_step_deg: 60.0
  shake_deg: 1.0
  # and its speed changes from the first frame on (0.5-1.5 m/s): a held velocity is not the truth
  speed_change: 0.5
