# Hard knobs: fast motion with aggressive bursts, a long exposure (severe blur), low light
# (analogue gain 8: Poisson-Gaussian noise on the frames) and some shot-noise events.
inherit_from: base.yaml
camera:
  exposure_s: 0.045
  noise: true
  gain: 8.0
trajectory:
  speed: 0.6
  yaw_step_deg: 40.0
  shake_deg: 0.5
  shake_m: 0.004
  aggressive_segments: 2
  aggressive_gain: 2.5
  aggressive_duration_s: 1.2
events:
  noise_rate_hz: 1.0
