# The built-in demo (`motiongs map` with no sequence): the full system (A5) cut down to finish the
# 128x96 demo in a few minutes on a 2-core CPU: tracking and mapping at half resolution
# (evaluation renders stay full size), 5 sub-frames instead of 9, fewer iterations, a window of 5.
# On a GPU, or for numbers to compare with the paper, use motiongs.yaml (the default for a SEQ).
inherit_from: motiongs.yaml
blur:
  n0: 5
  n_min: 3
tracking:
  iters: 10       # 12 took 5 min 11 s with L_LI's event pairs (README); 10: 4 min 29 s
keyframes:        # MonoGS' TUM thresholds: fewer keyframes (8 vs 16 here, 96 s vs 209 s on the CPU)
  overlap: 0.9
  translation: 0.08
  min_translation: 0.05
  window: 5
mapping:
  init_iters: 60
  iters: 5
  densify_every: 30
  final_refine_iters: 20
system:
  sequential: true
  max_frames: 30  # of the 40 generated: under 5 min on a 2-core CPU (40: 5.5-6.3 min)
  downscale: 2
