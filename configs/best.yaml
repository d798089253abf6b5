# The best form measured so far (docs/results-log.md section 1, forty-fifth session: 49 % less keyframe ATE
# and +1.3 dB PSNR against A0 with the same keyframe gap over three strongly blurred simulated sequences,
# on a GPU at 15 frames, every run ending on a keyframe; the keyframes re-localised in the final retrack
# since the fiftieth, a global BA since the fifty-first (300 iterations since the fifty-third); not the
# paper's method: ten switches away from it, all at the paper's in motiongs.yaml). `motiongs map SEQ
# --config best`; row `A2-map-bend-late-gap-retrack-evt05-photoref-kfr-gba300` of tools/run_suite.py runs the same
# (tests/test_config.py keeps the two equal).
inherit_from: ablation/a2.yaml   # A5's modulations on top: 0.2 dB less PSNR, 0.1 cm less ATE (two seeds, 48th-49th sessions)
loss:
  event_in_tracking: false   # L_LI in the window BA only: in the tracker it over-rotated the exposures
  lambda_evt: 0.5            # of 0.25, 0.5, 1 and the paper's 2, the best PSNR and ATE here
blur:
  motion_model: quadratic    # each exposure's path bent through a mid pose (eq. 2's geodesic: no bend)
tracking:
  bend_start_iter: 50        # the bend joins the tracker once L_photo has placed the exposure
  final_retrack: true        # every non-keyframe tracked again against the final map ...
  retrack_event_loss: true   # ... with lambda_evt L_LI in that tracker ...
  final_retrack_keyframes: true   # ... and the keyframes too: less keyframe ATE in 12 of 12 runs (50th session)
keyframes:
  max_frame_gap: 3           # a keyframe at least every third frame
mapping:
  final_refine_event_loss: false   # poses are fixed there, so L_LI only moves the map: +0.3 dB without it
  # every keyframe's poses and the map in one BA first: at 100 +0.5 dB, -12-17 % ATE (51st); at 300 A5
  # -26 % ATE, +0.6 dB more in 5 of 5 paired runs (52nd), the best form 1.04 cm / 28.42 dB on an H200 (53rd)
  final_ba_iters: 300
