# The built-in demo (`motiongs map` with no sequence): the full system (A5) with iteration counts cut
# so that the ~40-frame 128x96 demo finishes in minutes on a 2-core CPU. On a GPU use motiongs.yaml.
inherit_from: motiongs.yaml
tracking:
  iters: 30
mapping:
  init_iters: 150
  iters: 8
  densify_every: 50
  final_refine_iters: 40
system:
  sequential: true
