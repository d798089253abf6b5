# MotionGS defaults: the paper's values (Implementation Details) and MonoGS-like SLAM settings.
# Every key is optional; the dataclasses in motiongs/slam/config/schema.py hold the same defaults.
method:            # A5, the full system
  blur_model: true
  event_loss: true
  spatial_modulation: true
  temporal_modulation: true
blur:
  n0: 9            # paper
  alpha: 0.05
  n_min: 3
  n_max: 33
  max_subframe_px: 0.0   # 0 = off (paper); > 0: image-motion floor on the sub-frame count
  motion_quantile: 0.95
  weights: equal         # paper; trapezoid: half weight at the sampled ends
  motion_model: geodesic # paper (eq. 2); quadratic: the path bent through a third, mid-exposure pose
events:
  tau: 9.0         # paper
  beta: 0.05       # paper
  contrast_threshold: 0.2
loss:
  lambda_photo: 1.0   # paper
  lambda_evt: 2.0     # paper
  lambda_shape: 0.2   # paper
  lambda_iso: 10.0
tracking:
  iters: 100
  lr_rot: 0.003
  lr_trans: 0.001
  lr_exposure: 0.01
  converge_eps: 1.0e-4
  event_start_iter: 0     # > 0: lambda_evt L_LI joins eq. 10 from this iteration (L_photo first)
  bend_start_iter: 0      # blur.motion_model quadratic: the bend joins from this iteration (not in the paper)
  bend_prior: 0.0         # and this x |bend|^2 pulls it towards eq. 2's geodesic (not in the paper)
  motion_prior: 0.0       # this x |d_end - d_start|^2: the exposure's motion near the prediction's (idem)
  final_retrack: false    # true: every non-keyframe tracked again against the final map (idem)
  retrack_event_loss: false  # true: that retrack with lambda_evt L_LI even where event_in_tracking is off
  final_retrack_keyframes: false  # true: that retrack takes the keyframes too, from their BA poses (idem)
keyframes:          # MonoGS' Replica settings (indoor, like EventReplica and our suite)
  overlap: 0.95
  translation: 0.04
  min_translation: 0.02
  min_rotation_deg: 0.0   # > 0: this rotation also gives the overlap clause its baseline (panning)
  max_frame_gap: 0        # > 0: a keyframe at the latest this many frames after the last one
  min_coverage: 0.0       # > 0: a frame the map covers less than this share of is a keyframe
  last_frame: false       # true: the run's last frame is a keyframe (an offline run maps its end)
  window: 10
mapping:
  init_iters: 1050
  iters: 10
  bootstrap_keyframes: 0  # > 0: that many keyframes after frame 0 get bootstrap_iters BA iterations (not in the paper)
  final_ba_iters: 0     # > 0: BA over every keyframe's poses and the map before the refinement (not in the paper)
  final_refine_iters: 100
  final_refine_lr_ratio: 0.01   # the means' lr at the refinement's end, a fraction of lr_means (3DGS decay)
  final_refine_event_loss: true # false: the refinement (poses fixed) on the photometric term alone
start:               # the monocular start's structure (not in the paper; its start is MonoGS' flat plane)
  sweep_frame: 0      # > 0: once this frame is tracked, frame 0's depth by a plane sweep against frames 1..N
system:
  sequential: false   # the back-end in a thread; true: one thread, bit-reproducible (tests, comparisons)
render:
  eps2d: 0.3          # 3DGS's screen-space low-pass, px^2 of the working resolution
  scale_eps2d: true   # a render at k x the working size adds k^2 eps2d (false: 0.3 px^2 at every size, 3DGS)
