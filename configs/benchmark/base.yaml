# Common settings of the synthetic benchmark (motiongs simulate --suite): 320x240 at 20 fps,
# long exposures, ESIM events with the paper's balanced threshold 0.2. Every key is a field of
# motiongs.sim.params.SimParams; defaults not named here are those of the dataclasses.
frames: 200
camera:
  width: 320
  height: 240
  hfov_deg: 70.0
  fps: 20.0
  exposure_s: 0.04
  min_subframes: 32
  max_subframe_motion_px: 1.0
  supersample: 2  # 2x2 rays per pixel: edges cover pixels smoothly, like a real pixel's area
  bit_depth: 16
events:
  threshold_pos: 0.2
  threshold_neg: 0.2
  threshold_sigma: 0.02
  refractory_s: 1.0e-4
  format: h5
scene:
  shadows: true
  texture_size: 256
