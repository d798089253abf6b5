# office_severe under a harsher motion (1.0 m/s, 60 degree heading steps, 1 degree shake: 19 px mean blur
# at 320x240 over the first 30 frames, against office_severe's 14). The regime where the blur is the
# larger error: on the CPU's reduced schedule the same system fed the sharp frames has 40 % less ATE
# and 5.6 dB more PSNR than on the blurred ones (docs/results.md section 1, twenty-first session).
inherit_from: office_severe.yaml
trajectory:
  speed: 1.0
  yaw_step_deg: 60.0
  shake_deg: 1.0
