"""The config's sections: typed dataclasses whose defaults are the paper's values (or, where the paper
is silent, the value every table was run with and why, in each field's comment)."""

from __future__ import annotations

from dataclasses import dataclass, field

LI_WINDOWS = ("interval", "cumulative", "events")  # EventConfig.li_window
PIXEL_ALIGNMENTS = ("none", "sample", "render")  # EventConfig.pixel_alignment
LI_RESOLUTIONS = ("working", "sensor")  # EventConfig.li_resolution
LI_GAINS = ("fixed", "fitted")  # EventConfig.li_gain
LI_INTERPS = ("linear", "cubic")  # EventConfig.li_interp
LI_COVERAGES = ("complete", "detached")  # EventConfig.li_coverage
ADD_ENERGIES = ("peak", "conserve")  # EventConfig.add_energy


@dataclass
class MethodConfig:
    """Ablation switches (paper, Ablation Study). A0: all off; A5: all on."""

    blur_model: bool = True  # exposure integral over (T_start, T_end) instead of one sharp pose
    event_loss: bool = True  # events enter through L_LI (and the association runs)
    spatial_modulation: bool = True  # event-aligned 2D kernel prior + L_shape
    temporal_modulation: bool = True  # adaptive sample count from event motion (eq. 8)

    @property
    def uses_events(self) -> bool:
        """Events are read and L_LI applies: it needs the exposure's sub-frames (the blur model)."""
        return self.blur_model and self.event_loss


@dataclass
class RenderConfig:
    tile_size: int = 16
    eps2d: float = 0.3  # the screen-space low-pass added to each footprint (3DGS), px^2 of the working resolution
    # true: a render at k x the working resolution (the evaluation's at full size, L_LI's at the sensor's)
    # adds k^2 eps2d, the same low-pass on the scene the map was fitted under; false: eps2d px^2 at every
    # resolution (3DGS, and this code before the forty-sixth session), which at full size shrinks the
    # footprints a downscaled run fitted and cost its maps 0.3-2 dB of PSNR (docs/results-log.md section 1)
    scale_eps2d: bool = True
    near_plane: float = 0.01
    far_plane: float = 1e10
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)


BLUR_WEIGHT_RULES = ("equal", "trapezoid")  # blur.sample_weights
BLUR_MOTION_MODELS = ("geodesic", "quadratic")  # slam.exposure.subframe_poses


@dataclass
class BlurConfig:
    """Exposure integral (eqs. 1, 2, 7-9)."""

    n0: int = 9  # base number of sub-frames (paper)
    alpha: float = 0.05  # motion response of eq. 8; see docs/method.md for the units of nu
    n_min: int = 3
    n_max: int = 33
    # Not in the paper: a floor on the sub-frame count set by the exposure's image motion (the
    # estimated poses' projected path of the map), so that the scene moves at most this many working
    # px between two sub-frames; 0 = off (the paper: n0, or eq. 8 under temporal modulation). At the
    # true poses twice the sub-frames moved A1's and A2's maps by 0.05-0.2 dB (docs/results-log.md
    # section 1, fifteenth session)
    max_subframe_px: float = 0.0
    motion_quantile: float = 0.95  # of the Gaussians' path lengths (not the max: one floater sets none)
    # the sub-frames' weights in eq. 1's sum (blur.sample_weights): "equal" (paper) or "trapezoid"
    # (half weight at both sampled ends: a blur as long as the exposure; equal weights widen it)
    weights: str = "equal"
    # The camera's path inside an exposure: "geodesic" (eq. 2, the paper: two poses per exposure) or
    # "quadratic" (not in the paper: a third, mid-exposure pose as a "bend" of the geodesic's midpoint,
    # optimised by the tracker and the window BA; lie.quadratic_path). Under a shake the true path
    # curves: at the true poses on living_shaky the sub-frames on it beat the geodesic by 5.5 dB
    # (docs/results-log.md section 1, thirty-first session)
    motion_model: str = "geodesic"


@dataclass
class EventConfig:
    """Event-Gaussian association and modulation (eqs. 3-6, 12)."""

    tau: float = 9.0  # Mahalanobis gate, 99 % contour of a 2D Gaussian (paper)
    beta: float = 0.05  # stretch kappa = 1 + beta nu (paper)
    sigma_perp: float = 1.0  # base std of the prior kernel across the motion, pixels
    sigma_perp_mode: str = "minor_axis"  # "minor_axis": sigma_perp^2 = the Gaussian's own minor variance; "fixed"
    max_blur_var: float = 25.0  # bound (px^2) of the blur covariance addend along the motion (eq. 7)
    # Adam lr (px^2 per step) of the addend's streak variance in the window BA, learnt from the
    # measurement on (eq. 7's Delta-Sigma "learnt indirectly through the shape prior"); 0 = keep measured
    streak_lr: float = 0.1
    # What the addend keeps of each Gaussian (the paper is silent): "peak" = its opacity (the sessions
    # before the eighteenth), so a widened footprint holds more light than the sharp one; "conserve" =
    # its integral, the opacity scaled by sqrt(det S / det(S + Delta-Sigma)) as a convolution with the
    # streak scales the peak (reference.add_compensation), so the map is not made dimmer to pay for
    # light blur does not add: A5 at the true poses +0.25 / +0.38 dB on office / living_severe at
    # 320x240, its darkening about halved (docs/results-log.md section 1, eighteenth session)
    add_energy: str = "conserve"
    eps: float = 1e-6  # eq. 4 denominator guard
    contrast_threshold: float = 0.2  # theta, used when the sequence does not state one (paper)
    grid_levels: int = 5  # hash-grid resolutions (cells 4..64 px, so large footprints stay O(few) cells)
    grid_base_cell: int = 4  # finest cell side, whole pixels; each level doubles it
    grid_time_bins: int = 8  # temporal cells per exposure window
    charbonnier_eps: float = 1e-3  # robust rho of L_LI
    log_eps: float = 1e-3  # L = log(log_eps + Y), as ESIM
    no_event_weight: float = 1.0  # L_LI weight of pixels without events (hinge: |dL| <= theta costs nothing)
    # L_LI between consecutive events of a pixel ("events", eq. 12 as written), per sub-frame bin
    # ("interval", the default before the tenth session) or per window from the exposure start
    # ("cumulative"): events/loss.py. "events" ranks the true renders first at full resolution and
    # beat "interval" on every suite sequence (docs/results-log.md sections 1 and 5)
    li_window: str = "events"
    # A downscaled stream keeps one source pixel per block, EventStream.pixel_offset px up-left of the
    # block's centre where the images and renders are. How L_LI and the association meet that:
    # "render": the L_LI sub-frames rendered with the principal point moved by the offset (one more
    # set of cameras in the same rasterizer call); "sample": the ordinary sub-frames sampled there
    # (bilinear: smooths the render). Both move the association's projected means by the offset;
    # "none": compared at the block centre (the sessions before 8: moved L_LI's minimum along the
    # motion, docs/results.md section 5). No effect at full resolution (offset 0).
    pixel_alignment: str = "render"
    # Where L_LI compares a downscaled run's renders with the events: "working" = at the working
    # resolution, against the downscaled stream (one source pixel per block, pixel_alignment above);
    # "sensor" = the L_LI sub-frames rendered at the sensor's resolution (system.downscale x the working
    # size, K scaled) against all the sensor's events. A block-mean render changes less than the one
    # source pixel whose events it meets, so every L_LI form fits more contrast at 160x120 than the
    # scene has (docs/results.md section 5); "sensor" costs s^2 the event view's pixels. The association
    # (eqs. 3-4) stays at the working resolution. No effect at full resolution.
    li_resolution: str = "working"
    # The threshold L_LI divides the rendered change by: "fixed" = contrast_threshold (or the
    # sequence's), as eq. 12; "fitted" = that scaled per exposure by the least-squares gain of the
    # predicted changes to the events, within li_gain_bounds (events/loss.py): L_LI then reads where
    # and when the intensity changes, not how much, and cannot pull the map's contrast. For sensors
    # whose threshold is not known; on office_severe's true-depth probe it built a 0.6 dB worse map than
    # "fixed" with the true threshold (docs/results-log.md section 1, thirteenth session)
    li_gain: str = "fixed"
    li_gain_bounds: tuple[float, float] = (0.25, 4.0)
    # How li_window "events" reads the renders at the event times between two sub-frames: "linear"
    # (the sessions before the fifteenth) or "cubic" (Catmull-Rom through the neighbouring sub-frames;
    # fine texture moving ~1 px per sub-frame changes faster than a line between them follows; at the
    # true poses it moved A2's map by +0.04 dB, docs/results-log.md section 1, fifteenth session)
    li_interp: str = "linear"
    # Where the map leaves a pixel partly uncovered, L_LI's sub-frames are completed with the observation
    # (slam.exposure.event_terms). "complete": the completion's weight (1 - alpha) is differentiable, so
    # lowering opacity where the render changes more than the events say moves the pixel towards the
    # constant observation, which predicts no change: L_LI can buy its event-free hinge by emptying the
    # map. "detached": that weight is a constant in the gradient (the render's own colour still carries
    # the opacities), so the hinge cannot be met by emptying pixels, but the gradient is no longer L_LI's
    # (with the render near the observation the two paths nearly cancel): at the true poses on office_harsh
    # "detached" built a 5.2 dB worse map (docs/results-log.md section 1, forty-fourth session)
    li_coverage: str = "complete"


@dataclass
class LossConfig:
    lambda_photo: float = 1.0  # paper
    lambda_evt: float = 2.0  # paper
    lambda_shape: float = 0.2  # paper
    lambda_iso: float = 10.0  # isotropy regulariser in mapping (MonoGS)
    # where lambda_evt L_LI applies: the paper puts it in both tracking (eq. 10) and the window BA
    # (eq. 13); one of them off separates what the event term does to the poses from what it does to the map
    event_in_tracking: bool = True
    event_in_mapping: bool = True
    # the tracker's weight of L_LI is this x lambda_evt (1: the paper's one weight for eqs. 10 and 13).
    # Our L_LI is a mean over pixels and bins, not the paper's sum over events, so the balance against
    # L_photo that lambda_evt = 2 struck there is not known here (docs/results.md section 5)
    event_tracking_scale: float = 1.0
    charbonnier_eps: float = 1e-3  # robust rho of L_photo


@dataclass
class TrackingConfig:
    iters: int = 100
    lr_rot: float = 0.003
    lr_trans: float = 0.001
    lr_exposure: float = 0.01
    converge_eps: float = 1e-4  # stop when the pose update norm falls below this
    # what the test measures: "all" = the whole update of both exposure poses (MonoGS' test, applied to
    # the 12-vector); "mid" = the mean of the start and end updates, i.e. where the exposure lies, not
    # how long its motion is (the weakly constrained part, which keeps drifting: docs/results.md)
    converge_on: str = "all"
    # how the exposure poses are optimised (tracker and window BA): "start_end" = a left delta on each of
    # T_start and T_end (eq. 10 as written); "mid_span" = a common delta m and a span delta u with
    # T_start = Exp(m - s u) T_start, T_end = Exp(m + s u) T_end, s = span_lr_scale. The same poses,
    # differently conditioned: Adam steps each coordinate by about its lr even where the loss is nearly
    # flat, and the span (the intra-exposure motion) is that flat part (docs/results.md section 5)
    exposure_params: str = "start_end"
    span_lr_scale: float = 1.0  # "mid_span": the span's steps are this fraction of the pose lr
    # what lambda_evt L_LI may move in the tracker: "exposure" = both poses (eq. 10 as written); "span" =
    # only the motion inside the exposure, the photometric term alone placing it (L_LI's common-motion
    # gradient removed): at a good map L_LI has no minimum near the right mid pose (docs/results.md)
    event_moves: str = "exposure"
    # lambda_evt L_LI joins eq. 10 from this iteration on (0: from the first, as the paper). L_photo on a
    # blurred image has the wide basin, L_LI the sharp one (it rises 2-70x more near the truth):
    # the photometric term moves the prediction first (docs/results-log.md section 1, twenty-third session)
    event_start_iter: int = 0
    # blur.motion_model "quadratic" only (not in the paper). The bend joins from this iteration on (0: from
    # the first): the exposure poses settle first, so that the bend, a fine correction to the motion inside
    # the exposure, does not take up what a wrong start and end get wrong (docs/results-log.md section 1,
    # thirty-fourth session)
    bend_start_iter: int = 0
    # and this x |bend|^2 (rotation in rad, translation in m; the bend starts at zero each frame) joins the
    # tracker's loss: a shrinkage towards eq. 2's geodesic where the image says little (0: none)
    bend_prior: float = 0.0
    # blur model only (not in the paper): this x |delta_end - delta_start|^2 (the left deltas of the two
    # exposure poses from the tracker's start, the constant-velocity prediction; rad and m) joins the loss:
    # the motion inside the exposure held near the prediction's, one continuous motion through the blur
    # and the steps between frames, where the image cannot tell a turn from a shift (0: none;
    # docs/results-log.md section 1, thirty-sixth session, office_harsh)
    motion_prior: float = 0.0
    # not in the paper: after the final refinement every non-keyframe is tracked again against the final
    # map, from its own tracked poses, and keeps the new poses where they lower its tracking loss. A
    # frame's poses are fixed once tracked while the window BA and the final refinement go on moving the
    # map: refining the scored poses on the ground truth gains the event rows 1.7-3.1 dB, A0 0.7-1.6
    # (docs/results-log.md section 1, thirty-seventh session). Uses the frames' own images and events only
    final_retrack: bool = False
    # the retrack with lambda_evt L_LI in the tracker (eq. 10) where loss.event_in_tracking keeps it out of
    # the first tracking: L_LI is unbiased on the right path at a sharp map (docs/results-log.md section 1,
    # thirty-fifth session), and the final map is the sharpest the run has; the retrack starts from
    # poses the photometric term already placed. Needs final_retrack (validate)
    retrack_event_loss: bool = False
    # not in the paper: the final retrack also re-localises the keyframes against the final map, from
    # their BA poses, under the same keep-if-lower rule (their reported poses only: the map keeps being
    # fitted to the BA's). The first keyframe's exposure start holds the monocular gauge and never moves;
    # it held 46-55 % of the event rows' squared keyframe error (docs/results-log.md section 1,
    # forty-ninth session). Needs final_retrack (validate)
    final_retrack_keyframes: bool = False
    rgb_boundary: float = 0.01  # pixels darker than this (sum of RGB) carry no information
    grad_mask_factor: float = 1.5  # keep pixels whose image gradient exceeds this x the block median
    grad_block: int = 32  # side of the blocks whose median gradient sets the mask threshold, pixels
    grad_min: float = 1e-3  # and never below this gradient (intensity per pixel): flat stays masked out
    constant_velocity: bool = True
    inlier_residual: float = 0.1  # a masked pixel whose |residual| is below this counts as an inlier
    min_inlier_ratio: float = 0.3  # below this the frame is flagged as a tracking failure
    # and below this share of the masked pixels covered by the map: the inlier ratio counts covered pixels
    # only, so a pose that looks past the map would otherwise pass on the few it still sees
    min_coverage: float = 0.1
    visible_alpha: float = 0.5  # a pixel counts as covered by the map above this opacity (inliers, mean depth)


@dataclass
class KeyframeConfig:
    # MonoGS' Replica values (the paper evaluates on EventReplica; TUM would be 0.9 / 0.08 / 0.05 / 8)
    overlap: float = 0.95  # tau_overlap: IoU of visible Gaussians with the last keyframe
    translation: float = 0.04  # tau_trans, as a fraction of the mean depth
    min_translation: float = 0.02
    # A rotation of this many degrees since the last keyframe also gives the overlap clause its baseline
    # (0: off, as MonoGS). Under panning the map's views run out while the camera barely translates, and
    # a monocular run's translation scale can shrink below min_translation (docs/results-log.md section 1)
    min_rotation_deg: float = 0.0
    # A keyframe at the latest this many frames after the last one (0: off, as the paper and MonoGS; ORB-SLAM
    # has such a bound). Keeps the map growing when a monocular run's translation scale, which both other
    # clauses read, shrinks (the event rows of docs/results-log.md section 1, twenty-second session)
    max_frame_gap: int = 0
    # A frame whose tracked view the map covers less than this share of (TrackResult.coverage: the
    # informative pixels rendered above tracking.visible_alpha) is a keyframe (0: off, as the paper and
    # MonoGS). The tracker's own signal that the map is running out, where a fixed gap guesses
    min_coverage: float = 0.0
    # The run's last frame is a keyframe (off, as the paper and MonoGS, which run online). Offline, the
    # frames after the last keyframe see content no keyframe mapped and score 18-21 dB against 27-30 dB
    # (docs/results-log.md section 1, fortieth session): whether a run happens to end on one moved its PSNR
    # by up to 1.8 dB between seeds
    last_frame: bool = False
    window: int = 10
    cutoff_overlap: float = 0.3  # drop keyframes whose overlap coefficient with the newest is below
    protect_newest: int = 2  # the newest keyframes are never evicted


@dataclass
class MappingConfig:
    init_iters: int = 1050
    iters: int = 10  # per new keyframe
    # not in the paper: the first bootstrap_keyframes keyframes after frame 0 get bootstrap_iters window BA
    # iterations instead of `iters`. Frame 0's map is a flat random plane (monocular: one view holds no
    # depth), and parallax first arrives with them; seeded at frame 0's true depth instead, A0's keyframe
    # ATE halved (docs/results-log.md section 1, fifty-first session), so the start's structure is worth
    # settling before the trajectory rests on it. 0 = off: at 2 x 300 it raised A0's keyframe ATE 3.51 -> 5.08
    # cm on living_shaky, the first steps longer still (the poses, not the structure, took it up; same session)
    bootstrap_keyframes: int = 0
    bootstrap_iters: int = 300
    # false: those iterations hold the window's poses, so only the structure moves; not in the paper. Worse
    # still on living_shaky (A0 3.51 -> 4.60 cm for one keyframe, 6.37 for two; fifty-second session)
    bootstrap_poses: bool = True
    iters_per_frame: int = 0  # BA iterations after every other frame too (MonoGS' back-end never idles)
    lr_means: float = 1.6e-3  # times the scene extent (MonoGS)
    lr_colors: float = 2.5e-3
    lr_opacity: float = 0.05
    lr_scales: float = 1e-3
    lr_quats: float = 1e-3
    pose_window: int = 3  # newest keyframes whose poses the window BA refines (half the tracking lr)
    # True: the first keyframe's affine brightness (a, b) stays (0, 0) in the window BA, as its exposure
    # start fixes the pose gauge. L_photo is unchanged by an affine change of every colour together with
    # every keyframe's (a, b), so without a fixed one the map's level is free: it drifted darker (A1 and
    # A5 alike, -0.02 at the true poses), L_LI (raw render, blind to a gain, not to an offset) pulls on
    # it, and the evaluation, which renders the map without a frame's brightness, scores the drift
    # (docs/results-log.md section 1, seventeenth session). False: every window keyframe's brightness moves
    brightness_gauge: bool = True
    init_depth_mean: float = 2.0
    init_depth_std: float = 0.3
    init_opacity: float = 0.5
    init_scale_spacing: float = 0.5  # a seeded Gaussian's std, as a fraction of the spacing between samples
    opaque_alpha: float = 0.95  # rendered depth is trusted above this opacity (MonoGS)
    covered_seed_fraction: float = 0.25  # share of the seeds kept where the map is already opaque
    fill_depth_noise: float = 0.5  # elsewhere: median opaque depth + this x their std x N(0, 1) (MonoGS)
    min_depth_fraction: float = 0.2  # seeded depths are at least this x the median (or initial) depth
    # 1 / fraction of pixels back-projected per keyframe (MonoGS: 64 at 640x480, with a back-end that
    # never idles). A keyframe gets ~10 BA iterations here, so new content must be seeded densely:
    # fitting one 160x120 view for 100 iterations gave 26.6 dB from stride 4 against 17.4 dB from
    # stride 16 plus densification (docs/benchmarks.md, "Map quality")
    sample_stride: int = 4
    # Seeds are also drawn this share of the image's width / height beyond each edge (at the rendered or
    # fill depth, coloured by the nearest edge pixel). A blurred keyframe's edge pixels mix in what lay
    # outside its mid-exposure view, which the blur model renders only where Gaussians are; and a later
    # view reaching past the keyframes' finds that extension instead of an empty border. Measured at 0.05
    # (docs/results-log.md section 1, forty-fifth session): A0 +0.1 dB, the empty share unchanged; A1 at the
    # true poses -0.06 dB. 0: seeds inside the image only (MonoGS, the paper)
    seed_margin: float = 0.0
    densify_every: int = 100
    # 3DGS' 2e-4 assumes ~1000 px images: the screen-space gradient of a mean-over-pixels loss grows as
    # the image shrinks, and at 64x48 to 160x120 nearly every Gaussian crossed 2e-4 at each densify
    densify_grad: float = 6e-4
    # True: the statistic is the screen-space gradient of L_photo alone (3DGS' criterion is set for a
    # photometric loss; on living_lowlight, A2 at 160x120, L_LI alone put 21 % of the Gaussians over
    # densify_grad against 2 % from L_photo), at a second backward pass in the event variants. Off:
    # on the CPU run measured it cut the map by a fifth and changed PSNR by -0.3 dB (docs/results.md)
    densify_on_photometric: bool = False
    # what lambda_evt L_LI may move in the window BA: "all" = the Gaussians and the keyframes' exposure
    # poses (eq. 13 as written); "poses" = only the poses (and the learnt blur streak), the Gaussians
    # fitting the photometric term alone (and densification reading its gradient alone). At the true
    # poses L_LI costs the map 2.2 dB on office_severe, yet it holds the keyframes' motion inside the
    # exposure, which the photometric term leaves loose (docs/results-log.md section 1, eleventh session);
    # "geometry" = the poses and every Gaussian parameter but the colour: the events say where and when
    # the log intensity changes, the frames what colour it has. The cost sits on bright fine texture,
    # which L_LI blurs, and "geometry" does not remove it (docs/results-log.md section 1, fourteenth session)
    event_moves: str = "all"
    prune_opacity: float = 0.05
    extra_keyframes: int = 2  # random older keyframes rendered with the window each BA iteration
    pose_lr_scale: float = 0.5  # window BA pose lr = this x the tracking lr
    # densify: split above this world scale x scene extent, clone below. 3DGS' 0.01 is for scene radii
    # of metres at ~1000 px; at our resolutions a 1-2 px Gaussian at 2 m is already 0.02-0.06 m, so
    # 0.01 split every hot Gaussian into two smaller ones and opened holes (at 64x48 PSNR fell from
    # 19.5 to 16.2 dB at the first densify)
    split_scale: float = 0.05
    prune_scale: float = 0.3  # prune Gaussians larger than this x scene extent
    max_gaussians: int = 200_000
    # MonoGS' monocular pruning: once the window is full, Gaussians inserted by its newest
    # `unconfirmed_keyframes` keyframes that at most `min_covisible` window keyframes see in their BA
    # renders are removed (the first time it fills: all Gaussians). A seed at a wrong (guessed) depth
    # is seen only from the views near the one that made it. 0 = off
    min_covisible: int = 0
    unconfirmed_keyframes: int = 3
    # BA iterations over every keyframe's poses and the map after the last keyframe, before the final
    # refinement (`Mapper.global_ba`; not in the paper or MonoGS). The keyframe steps of the best form's
    # runs drift from 1.2-1.8x the truth's length early to 0.6-0.9x late on the living sequences (the
    # other way on office_harsh; docs/results-log.md section 1, fiftieth session), which the window BA,
    # moving only the newest poses, never takes back. 0 = off
    final_ba_iters: int = 0
    final_refine_iters: int = 100
    # whether lambda_evt L_LI stays in the final refinement (eq. 13 throughout). Its poses are fixed, so
    # there L_LI can only move the map, where it costs PSNR (docs/results-log.md section 1, eleventh and
    # fourteenth sessions); False refines on the photometric term (and L_shape) alone, as MonoGS' colour
    # refinement does. The paper describes no final refinement
    final_refine_event_loss: bool = True
    # the means' lr over the final refinement: log-linear from lr_means x extent at its first iteration to
    # this fraction of it at its last (3DGS' position-lr decay, 1.6e-4 -> 1.6e-6, which MonoGS restarts
    # for its colour refinement). Single-view steps at a constant lr left the maps' PSNR swinging by
    # +-0.6 dB from one 250-step mark to the next (docs/results-log.md section 1, twenty-ninth session).
    # 1 = constant, as before that session
    final_refine_lr_ratio: float = 0.01


@dataclass
class StartConfig:
    """The monocular start's structure (not in the paper, whose start, MonoGS', is frame 0's Gaussians on a
    flat random plane at mapping.init_depth_mean). The window BA does not learn that plane's structure even
    at the true poses (frame 0's depth correlation -0.01 after six keyframes; docs/results-log.md section
    1, fifty-third session). With ``sweep_frame`` N > 0, once frame N is tracked, frame 0's depth is
    searched by a plane sweep against the frames 1..N at their tracked mid-exposure poses
    (`motiongs.slam.sweep`), and every Gaussian in frame 0's view moves along its ray from frame 0's camera
    to that depth (its size scaled alike), before frame N's keyframe test. 0 = off."""

    sweep_frame: int = 0
    sweep_planes: int = 64  # fronto-parallel planes, uniform in inverse depth
    sweep_near: float = 0.4  # the searched depths: these multiples of mapping.init_depth_mean
    sweep_far: float = 3.0
    sweep_patch: int = 11  # ZNCC window, pixels (odd)
    # a pixel's depth is kept where its window's std is at least min_texture and its sources' mean ZNCC at
    # least min_score; elsewhere it is filled from the kept ones. At the true poses, frames 1-6 against
    # frame 0 at 160x120 (tools/two_view_depth.py --sweep): median relative error 0.07-0.15 on the living
    # sequences against the flat plane's 0.29, on 35-44 % of the pixels
    sweep_min_texture: float = 0.02
    sweep_min_score: float = 0.8
    sweep_fill_sigma: float = 0.1  # the fill's Gaussian, as a share of the image width
    # the filled depth through a median of this window (pixels; odd; 1 = none): at the true poses a 21 px
    # window took frames 1..9's median relative error on living_shaky 0.099 -> 0.084, office_harsh
    # 0.049 -> 0.047 (fifty-fourth session)
    sweep_median: int = 1
    # The plane or the structure, as ORB-SLAM's start chooses a homography or the fundamental matrix by how
    # many matches each explains: where at least this share of the reliable depths lies within
    # sweep_plane_tolerance (relative) of one 3D plane (`sweep.fit_plane`), the plane is the start's depth;
    # 0 = always the dense depth. At the true poses, of frames 1..6 / 1..9: 35-44 % on the living
    # sequences, 73-77 % on office_harsh, whose plane is closer to the truth (median relative error 0.036
    # at 1..9) than its dense depth (0.049) (fifty-fourth session)
    sweep_plane_inliers: float = 0.0
    sweep_plane_tolerance: float = 0.1
    # true: the moved Gaussians keep their median depth (the sweep gives the structure, not the scale). On
    # office_harsh the sweep at the tracked poses put frame 0's median at 1.61-1.66 against the flat start's
    # 2.0, and A5's later keyframe steps shortened with it (fifty-fourth session). A0 on the CPU (seed 0):
    # office_harsh 1.95 cm with and without it, living_shaky 2.90 -> 2.67 (fifty-fifth session)
    sweep_keep_scale: bool = False
    # how many times the sweep runs at sweep_frame: between two, frames 1..N are tracked again against the
    # moved map from their poses (a keyframe's new poses replace its BA poses), so the next sweep sees poses
    # that fit the structure, and structure and motion alternate as in a two-view initialisation. The
    # first sweep's poses were tracked against the flat start: their steps are 0.75-1.6 times the truth's.
    # A0 on the CPU (fifty-fifth session, one seed): living_shaky 2.90 cm with 1, 1.78 with 2, 0.82 with 3
    # (first keyframe step 1.52 -> 1.04 of the truth's); office_harsh 1.95 -> 1.96 with 2 (seed 1: 1.88 ->
    # 1.66). Not yet measured for A5 or on a GPU, so 1 (the single sweep) stays the default
    sweep_rounds: int = 1


@dataclass
class SystemConfig:
    device: str = "auto"
    sequence: str = ""  # the sequence a run was made on (filled in by `motiongs map`)
    seed: int = 0
    sequential: bool = True  # deterministic single-thread front-end/back-end (tests); False = concurrent
    save_renders: bool = True
    # eval frames: 0, k, 2k, ... less the keyframes (MonoGS' protocol, k = 5); 1 scores every non-keyframe
    eval_every: int = 5
    input: str = "blurred"  # "blurred" frames, or "sharp" ground truth (the upper-bound reference row)
    max_frames: int = 0  # 0 = all frames
    # RGB-D mode: seed new Gaussians at the sequence's depth maps (metres) instead of random (frame 0)
    # or rendered depths; monocular (False) is the default and the paper's setting
    depth_input: bool = False
    # the first keyframe alone seeded at its depth map, every later one monocular (not in the paper): the
    # map's scale from one depth frame (a stereo or depth-sensor start), and a probe of how much of a
    # monocular run's scale drift its flat random start causes
    init_depth_input: bool = False
    downscale: int = 1  # track and map at 1/downscale of the resolution (evaluation renders stay full size)
    checkpoint_every: int = 10  # frames between checkpoints for --resume (0 = never)
    progress: bool = True  # live display on a terminal


@dataclass
class Config:
    method: MethodConfig = field(default_factory=MethodConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    blur: BlurConfig = field(default_factory=BlurConfig)
    events: EventConfig = field(default_factory=EventConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    keyframes: KeyframeConfig = field(default_factory=KeyframeConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    start: StartConfig = field(default_factory=StartConfig)
    system: SystemConfig = field(default_factory=SystemConfig)
