# kitchen_severe under office_harsh's harsher motion (1.0 m/s, 60 degree heading steps, 1 degree shake)
inherit_from: kitchen_severe.yaml
trajectory:
  speed: 1.0
  yaw_step_deg: 60.0
  shake_deg: 1.0
