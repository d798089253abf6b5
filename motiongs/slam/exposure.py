"""One exposure, rendered the way the ablation switches say, plus the event terms that go with it.

``prepare_exposure`` runs once per (frame, pose estimate): it associates the exposure's events with
the projected Gaussians (eqs. 3-4), builds the spatial prior and the renderer's covariance addend
(eq. 5) when spatial modulation is on, and picks the sub-frame count (eqs. 7-8) when temporal
modulation is on (never below blur.max_subframe_px's image-motion floor, when that is set).
``render_exposure`` is then called at every optimisation step (eq. 1 / 2), and ``event_terms``
evaluates L_LI (eq. 12) and L_shape (eq. 6) on that render.

A downscaled event stream's pixels sit ``EventStream.pixel_offset`` px up-left of the image pixels;
events.pixel_alignment says how the comparisons meet that ("render": ``event_camera``). With
events.li_resolution = "sensor" L_LI reads its sub-frames from a render at the sensor's resolution
instead (``sensor_scale``), against the stream the downscaled one was made from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch

from motiongs import blur, lie, render
from motiongs.events.stream import EventStream
from motiongs.gaussians import GaussianMap
from motiongs.slam.config import BlurConfig, Config

if TYPE_CHECKING:  # (events.loss is imported where L_LI is computed)
    from motiongs.events.loss import EventPairs

# Where the SLAM system keeps camera poses: on the host. The pose maths (Exp, the geodesic, Adam on
# twelve numbers) is a few 4x4 products that `lie` computes on the host anyway; poses kept on a GPU
# would cost a device round trip (a synchronisation) per operation. Renders copy them over.
POSE_DEVICE = torch.device("cpu")


@dataclass
class ExposureContext:
    """What stays fixed while one exposure's poses (or the map) are optimised."""

    n_samples: int  # sub-frames of the exposure integral (1 without the blur model)
    events: EventStream | None  # the events inside [t_start, t_end] (None when events are off)
    t_start: float
    t_end: float
    stats: object | None = None  # events.MotionStats of the Gaussians (None when events are off)
    prior: torch.Tensor | None = None  # [N, 2, 2] event-aligned prior covariance (spatial modulation)
    # the renderer's blur addend (spatial modulation): streak variance [N] (px^2) along axis [N, 2, 2],
    # measured from the events; the window BA learns the streak further (`learn_streak`)
    streak: torch.Tensor | None = None
    axis: torch.Tensor | None = None
    event_cfg: object | None = None  # the EventConfig that bounds the addend
    visible: torch.Tensor | None = None  # [N] bool, the Gaussians the statistics are valid for
    frames: tuple | None = None  # event frames between the sub-frame times, built once (event_terms)
    pairs: EventPairs | None = None  # the exposure's event pairs (li_window: events), built once (event_terms)
    # [n_samples, 4, 4] world-to-camera of the sub-frames when given (tools/map_at_truth.py --motion true:
    # the ground truth's curved motion); None: eq. 2's geodesic through the exposure's start and end
    subframe_viewmats: torch.Tensor | None = None
    _streak_opt: object | None = None
    _sensor_image: tuple | None = None  # (observation, it at the sensor's resolution), li_resolution: sensor

    @property
    def covars2d_add(self) -> torch.Tensor | None:
        """[N, 2, 2] Delta-Sigma of eq. 7 for the renderer, or None without spatial modulation."""
        if self.streak is None:
            return None
        from motiongs.events import modulation

        return modulation.bounded_addend(self.streak, self.axis, self.event_cfg)

    def learn_streak(self, lr: float) -> None:
        """Make the streak a parameter of its own Adam (the window BA): eq. 7's Delta-Sigma is learnt
        through L_shape and the photometric loss, starting from the measurement."""
        if self.streak is not None and lr > 0:
            self.streak = self.streak.detach().clone().requires_grad_(True)
            self._streak_opt = torch.optim.Adam([self.streak], lr=lr)

    def step_streak(self) -> None:
        if self._streak_opt is not None:
            self._streak_opt.step()
            self._streak_opt.zero_grad(set_to_none=True)


class CachedArgs:
    """A map's render arguments (the activations of its parameters) computed once and reused by every
    render while the parameters do not change (the tracker's frozen map, once per frame).
    Stands in for the GaussianMap in `render_sharp`, `prepare_exposure` and `render_exposure`."""

    def __init__(self, gmap: GaussianMap):
        self._args, self._n = gmap.render_args(), len(gmap)

    def render_args(self) -> tuple[torch.Tensor, ...]:
        return self._args

    @property
    def means(self) -> torch.Tensor:  # [N, 3], as GaussianMap.means
        return self._args[0]

    def __len__(self) -> int:
        return self._n


def eps2d_at(cfg: Config, scale: float = 1.0) -> float:
    """The rasterizer's eps2d for a render at ``scale`` x the working resolution (render.scale_eps2d)."""
    return cfg.render.eps2d * (scale * scale if cfg.render.scale_eps2d else 1.0)


def full_size_scale(cfg: Config, full_width: int, width: int | None = None) -> float:
    """How many times the working resolution (1/system.downscale of the sequence's ``full_width``, as
    `SLAM` sets it) a render ``width`` px wide (default: the full width) is: the ``scale`` of `eps2d_at`
    for the eval renders."""
    return (full_width if width is None else width) / max(1, full_width // max(1, cfg.system.downscale))


def raster_kwargs(cfg: Config, scale: float = 1.0) -> dict:
    """The rasterizer's settings from the config, for a render at ``scale`` x the working resolution."""
    r = cfg.render
    return {"near_plane": r.near_plane, "far_plane": r.far_plane, "eps2d": eps2d_at(cfg, scale),
            "tile_size": r.tile_size, "conserve_add_energy": cfg.events.add_energy == "conserve"}


def render_sharp(gmap: GaussianMap, viewmat: torch.Tensor, K: torch.Tensor, width: int, height: int, cfg: Config,
                 render_mode: str = "RGB", scale: float = 1.0) -> tuple[torch.Tensor, torch.Tensor, dict]:
    """One pinhole render, at ``scale`` x the working resolution (K, width and height already at it).
    viewmat [4, 4], K [3, 3] -> (render [H, W, X], alpha [H, W, 1], meta for C = 1)."""
    args = gmap.render_args()
    out, alpha, meta = render.rasterization(*args, viewmat[None].to(args[0].device, non_blocking=True), K[None],
                                            width, height, render_mode=render_mode, **raster_kwargs(cfg, scale))
    return out[0], alpha[0], meta


def covered(alpha: torch.Tensor, cfg: Config) -> torch.Tensor:
    """The pixels the map covers: rendered opacity above tracking.visible_alpha. The one definition
    behind the tracker's coverage and mean depth and a run's share of empty render pixels."""
    # alpha [..., H, W, 1] -> [..., H, W] bool
    return alpha[..., 0] > cfg.tracking.visible_alpha


def event_camera(K: torch.Tensor, offset: float) -> torch.Tensor:
    """K [3, 3] of the view the event pixels have: a point at (u, v) of K's image lies at (u + o, v + o)
    in this one, so its pixel (x, y) shows what K's image has at (x + 1/2 - o, y + 1/2 - o), where the
    events of a stream with pixel_offset o = ``offset`` were seen."""
    moved = K.clone()
    moved[0, 2] += offset
    moved[1, 2] += offset
    return moved


def event_pixel_offset(ctx: ExposureContext, cfg: Config) -> float:
    """How far the exposure's event pixels sit from the image pixels, if the configured alignment
    corrects for it (0 otherwise, or without events)."""
    if ctx.events is None or cfg.events.pixel_alignment == "none":
        return 0.0
    return float(ctx.events.pixel_offset)


def sensor_scale(ctx: ExposureContext, cfg: Config) -> int:
    """s > 1 when L_LI compares this exposure at the sensor's resolution (events.li_resolution =
    "sensor" and a stream downscaled by s from the sensor's), else 1."""
    ev = ctx.events
    if ev is None or cfg.events.li_resolution != "sensor" or ev.source is None:
        return 1
    return int(ev.source_scale)


def sensor_camera(K: torch.Tensor, scale: int, source_offset: float) -> torch.Tensor:
    """K [3, 3] of the working image -> K [3, 3] of the sensor's pixels (``scale`` x the size; pixel
    centres stay at +1/2: u_sensor = scale u_working), the sensor stream's own offset applied."""
    full = K.clone()
    full[:2] *= scale
    return event_camera(full, source_offset)


def wants_event_view(ctx: ExposureContext, cfg: Config, n_subframes: int) -> bool:
    """Whether L_LI reads this exposure's sub-frames from a second render: in the event pixels' view
    (events.pixel_alignment = "render", events off the image pixels) or at the sensor's resolution
    (``sensor_scale``), and only with sub-frames to compare."""
    if n_subframes < 2:
        return False
    if sensor_scale(ctx, cfg) > 1:
        return True
    return cfg.events.pixel_alignment == "render" and event_pixel_offset(ctx, cfg) > 0


def bends(cfg: Config) -> bool:
    """Whether an exposure's path has a third pose, its bend (blur.motion_model "quadratic", blur model on)."""
    return cfg.method.blur_model and cfg.blur.motion_model == "quadratic"


def pose_rows(cfg: Config) -> int:
    """Rows of an exposure's pose parameters (``exposure_deltas``): 1 without the blur model, 2 for
    (T_start, T_end), 3 with the bend."""
    return 1 if not cfg.method.blur_model else 3 if bends(cfg) else 2


def mid_pose(viewmat_start: torch.Tensor, viewmat_end: torch.Tensor, bend: torch.Tensor | None = None) -> torch.Tensor:
    """The mid-exposure pose: on the geodesic (eq. 2 at t = 1/2), or with ``bend`` [6] (blur.motion_model
    "quadratic") that point moved by the left delta Exp(bend). [4, 4] -> [4, 4]."""
    half = torch.full((1,), 0.5, dtype=viewmat_start.dtype)
    mid = lie.geodesic(viewmat_start, viewmat_end, half)[0]  # (the host fast path: this runs every step)
    return mid if bend is None else lie.apply_delta(mid, bend.to(mid))


def subframe_poses(viewmat_start: torch.Tensor, viewmat_end: torch.Tensor, times: torch.Tensor,
                   bend: torch.Tensor | None = None) -> torch.Tensor:
    """[n, 4, 4] world-to-camera of an exposure at the normalised ``times`` [n]: eq. 2's geodesic, or with
    ``bend`` [6] the curve through the start, the bent mid pose (`mid_pose`) and the end."""
    mid = None if bend is None else mid_pose(viewmat_start, viewmat_end, bend)
    return blur.subframe_viewmats(viewmat_start, viewmat_end, times, mid)


def exposure_deltas(params: torch.Tensor, cfg: Config) -> torch.Tensor:
    """Left deltas of (T_start, T_end) from the optimised parameters [R, 6] (rho, omega; R = ``pose_rows``
    with the blur model), as [R, 6]: "start_end": the first two rows are the deltas. "mid_span": rows
    (m, u), deltas (m - s u, m + s u) with s = tracking.span_lr_scale, or (m, m) without the blur model
    (one pose). A third row, the bend's delta (blur.motion_model "quadratic"), is passed through."""
    if cfg.tracking.exposure_params == "start_end":
        return params
    s = cfg.tracking.span_lr_scale if cfg.method.blur_model else 0.0
    mid, span = params[0], s * params[1]
    return torch.cat([torch.stack([mid - span, mid + span]), params[2:]])


def without_common_motion(grad: torch.Tensor, cfg: Config) -> torch.Tensor:
    """A gradient w.r.t. the exposure parameters [R, 3] (rows as in ``exposure_deltas``) with the part
    that moves both exposure poses together removed, so that it changes only the motion between them.
    "start_end": minus the two rows' mean (a common delta c moves both rows, d/dc = row sum); "mid_span":
    the mid row zeroed. The bend's row (motion inside the exposure) is kept."""
    ends, rest = grad[:2], grad[2:]
    if cfg.tracking.exposure_params == "start_end":
        return torch.cat([ends - ends.mean(0, keepdim=True), rest])
    return torch.cat([torch.zeros_like(ends[:1]), ends[1:], rest])


def motion_floor_px(gmap: GaussianMap, viewmat_start: torch.Tensor, viewmat_end: torch.Tensor, K: torch.Tensor,
                    width: int, height: int, cfg: Config, bend: torch.Tensor | None = None) -> float | None:
    """The exposure's image motion [px] that the sub-frame floor reads (BlurConfig.max_subframe_px), None
    when that floor is off."""
    if cfg.blur.max_subframe_px <= 0:
        return None
    mid = None if bend is None else mid_pose(viewmat_start, viewmat_end, bend.detach())
    return blur.image_motion_px(gmap.means, viewmat_start, viewmat_end, K, width, height,
                                quantile=cfg.blur.motion_quantile, near_plane=cfg.render.near_plane,
                                viewmat_mid=mid)


def subframe_count(blur_cfg: BlurConfig, exposure: float, motion_px: float | None = None,
                   nu: float | None = None) -> int:
    """An exposure's sub-frame count: n0, raised to the image-motion floor (``motion_px``, `motion_floor_px`)
    and to eq. 8's N from ``nu``, the visible Gaussians' mean eq. 4 displacement over the exposure [px]
    (temporal modulation; eq. 7's speed is nu / exposure, ``exposure`` in seconds)."""
    n = blur_cfg.n0
    if motion_px is not None:
        n = max(n, blur.motion_samples(motion_px, blur_cfg))
    if nu is not None:
        exposure = max(exposure, 1e-9)
        n = max(blur.num_samples(nu / exposure, exposure, blur_cfg), n)
    return n


def prepare_exposure(gmap: GaussianMap, viewmat_start: torch.Tensor, viewmat_end: torch.Tensor, K: torch.Tensor,
                     width: int, height: int, events: EventStream | None, t_start: float, t_end: float,
                     cfg: Config, bend: torch.Tensor | None = None) -> ExposureContext:
    """The context of one exposure at the poses viewmat_start, viewmat_end [4, 4] (and ``bend`` [6],
    blur.motion_model "quadratic"), for ``render_exposure`` and ``event_terms``."""
    m = cfg.method
    if not m.blur_model:
        return ExposureContext(1, None, t_start, t_end)
    use_events = m.uses_events and events is not None and len(events) > 0
    exposure = t_end - t_start
    motion = motion_floor_px(gmap, viewmat_start, viewmat_end, K, width, height, cfg, bend)
    ctx = ExposureContext(subframe_count(cfg.blur, exposure, motion), events if use_events else None, t_start, t_end)
    if not (use_events and (m.spatial_modulation or m.temporal_modulation)) or len(gmap) == 0:
        return ctx
    from motiongs.events import associate, modulation

    with torch.no_grad():
        # Project at the exposure START: the events of an edge lie along its path from there, so eq. 4's
        # displacement measures the motion (about half the travel). At mid-exposure they spread evenly
        # around the Gaussian and v ~ 0 (docs/method.md, "Events"; tests/test_event_modulation.py).
        _, _, meta = render_sharp(gmap, viewmat_start, K, width, height, cfg)
        means2d = meta["means2d"][0] + event_pixel_offset(ctx, cfg)  # [N, 2], in the event pixels' view
        eye = torch.eye(2, dtype=meta["covars2d"].dtype, device=meta["covars2d"].device)
        covars2d = meta["covars2d"][0] + eps2d_at(cfg) * eye  # [N, 2, 2], the footprint as rendered
        visible = meta["n_touched"][0] > 0
        stats = associate(events, means2d, covars2d, t_start, t_end, cfg.events.tau, cfg=cfg.events, valid=visible)
    ctx.stats, ctx.visible = stats, visible
    if m.temporal_modulation and bool(visible.any()):
        ctx.n_samples = subframe_count(cfg.blur, exposure, motion, float(stats.nu[visible].mean()))
    if m.spatial_modulation:
        ctx.prior = modulation.spatial_prior(stats, covars2d, cfg.events)
        ctx.streak = modulation.blur_streak(stats, covars2d, cfg.events, n_subframes=ctx.n_samples)
        ctx.axis, ctx.event_cfg = modulation.motion_axis(stats, covars2d), cfg.events
    return ctx


def render_exposure(gmap: GaussianMap, viewmat_start: torch.Tensor, viewmat_end: torch.Tensor, K: torch.Tensor,
                    width: int, height: int, ctx: ExposureContext, cfg: Config,
                    bend: torch.Tensor | None = None) -> blur.BlurredRender:
    """The modelled observation: the exposure integral (blur model; its path bent by ``bend`` [6] when
    given, `subframe_poses`) or one sharp render at T_start (A0)."""
    return render_exposures(gmap, [(viewmat_start, viewmat_end, ctx, bend)], K, width, height, cfg)[0][0]


def render_exposures(gmap: GaussianMap, exposures: list[tuple], K: torch.Tensor, width: int, height: int,
                     cfg: Config) -> tuple[list[blur.BlurredRender], dict]:
    """`render_exposure` for several (viewmat_start [4, 4], viewmat_end [4, 4], ctx[, bend [6] or None])
    at once, in one rasterizer call (`blur.render_exposures`). Returns the renders and the meta of all sub-frames
    (the exposures' in order; after them the event views of events.pixel_alignment = "render", whose
    sub-frames each render also holds as ``event_subframes``). Event views at the sensor's resolution
    (events.li_resolution = "sensor") take a second call, at that size: its meta is the first's
    ``meta["sensor_view"]`` (see ``screen_means``)."""
    parts, Ks = [], []
    for vs, ve, ctx, *bend in exposures:
        if cfg.method.blur_model:
            times = blur.sample_times(ctx.n_samples, dtype=vs.dtype, device=vs.device)
            parts.append((_subframe_viewmats(vs, ve, times, ctx, *bend), times, ctx.covars2d_add))
        else:
            parts.append((vs[None], torch.full((1,), 0.5, dtype=vs.dtype, device=vs.device), None))
        Ks.append(K)
    n = len(exposures)
    viewed, at_sensor = [], []  # exposures whose L_LI sub-frames are rendered again: same size / sensor's
    for i, (_, _, ctx, *_) in enumerate(exposures):
        if not wants_event_view(ctx, cfg, parts[i][0].shape[0]):
            continue
        if sensor_scale(ctx, cfg) > 1:
            at_sensor.append(i)
        else:
            viewed.append(i)
            parts.append(parts[i])
            Ks.append(event_camera(K, event_pixel_offset(ctx, cfg)))
    renders, meta = blur.render_exposures(*gmap.render_args(), parts, torch.stack(Ks) if viewed else K, width,
                                          height, weights=cfg.blur.weights, **raster_kwargs(cfg))
    for j, i in enumerate(viewed):
        renders[i].event_subframes, renders[i].event_alphas = renders[n + j].subframes, renders[n + j].alphas
    if at_sensor:
        scales = {sensor_scale(exposures[i][2], cfg) for i in at_sensor}
        if len(scales) != 1:
            raise ValueError(f"render_exposures: event streams downscaled by different factors {sorted(scales)}")
        s = scales.pop()
        Ks_sensor = torch.stack([sensor_camera(K, s, exposures[i][2].events.source.pixel_offset) for i in at_sensor])
        # the blur addend (spatial modulation) is a covariance in working px^2: s^2 of them at the sensor's
        at_s = [(v, t, None if add is None else add * (s * s)) for v, t, add in (parts[i] for i in at_sensor)]
        views, meta_s = blur.render_exposures(*gmap.render_args(), at_s, Ks_sensor, s * width, s * height,
                                              **raster_kwargs(cfg, s))
        for i, view in zip(at_sensor, views):
            renders[i].event_subframes, renders[i].event_alphas = view.subframes, view.alphas
        meta = {**meta, "sensor_view": (meta_s, s)}
    return renders[:n], meta


def _subframe_viewmats(vs: torch.Tensor, ve: torch.Tensor, times: torch.Tensor, ctx: ExposureContext,
                       bend: torch.Tensor | None = None) -> torch.Tensor:
    """[n, 4, 4] the sub-frames' world-to-camera: the context's own, else `subframe_poses` at ``times`` [n]."""
    if ctx.subframe_viewmats is None:
        return subframe_poses(vs, ve, times, bend)
    if tuple(ctx.subframe_viewmats.shape) != (len(times), 4, 4):
        raise ValueError(f"render_exposures: the context's sub-frame poses are {list(ctx.subframe_viewmats.shape)}, "
                         f"its exposure has {len(times)} sub-frames")
    return ctx.subframe_viewmats.to(vs)


def screen_means(meta: dict) -> list[torch.Tensor]:
    """The projected means of every rasterizer call behind ``render_exposures``' meta: [C, N, 2] of the
    first, then [C', N, 2] of the sensor-resolution views if any (their gradients feed the densification)."""
    means = [meta["means2d"]]
    if "sensor_view" in meta:
        means.append(meta["sensor_view"][0]["means2d"])
    return means


def screen_grads(meta: dict, grads: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """The gradients w.r.t. ``screen_means(meta)`` as one [C_all, N, 2] in working pixels (the sensor
    views' scaled by s: u_sensor = s u_working) with the radii [C_all, N, 2] of the same cameras, in
    the order ``camera_blocks`` indexes."""
    if "sensor_view" not in meta:
        return grads[0], meta["radii"]
    meta_s, s = meta["sensor_view"]
    return torch.cat([grads[0], s * grads[1]]), torch.cat([meta["radii"], meta_s["radii"]])


def camera_blocks(renders: list[blur.BlurredRender]) -> list[list[slice]]:
    """Where each render of ``render_exposures`` lies among its cameras (``screen_grads``' order): per
    exposure, the slice of its sub-frames and, when it has an event view, the slice of that view
    (the same-size views follow all exposures, then the sensor-resolution ones, each in exposure
    order). The densification reads both: L_LI's screen-space gradient reaches the view's cameras."""
    counts = [len(r.times) for r in renders]
    same = [r.event_subframes is not None and r.event_scale == 1 for r in renders]
    a, b = 0, sum(counts)
    c = b + sum(n for n, v in zip(counts, same) if v)  # the sensor views' first camera
    blocks = []
    for r, n, v in zip(renders, counts, same):
        block = [slice(a, a + n)]
        if v:
            block.append(slice(b, b + n))
            b += n
        elif r.event_subframes is not None:
            block.append(slice(c, c + n))
            c += n
        blocks.append(block)
        a += n
    return blocks


def event_terms(result: blur.BlurredRender, ctx: ExposureContext, cfg: Config,
                image: torch.Tensor, shape: bool = True, event: bool = True) -> dict[str, torch.Tensor]:
    """L_LI on the sub-frames (eq. 12) and L_shape on the projected covariances (eq. 6), where enabled
    (``event`` / ``shape`` False leave that term out).

    image [H, W, 3]: the observation. Where the map does not cover a pixel the render is background
    (black), whose log intensity is -log(eps): an edge of the map sliding over it would predict dozens
    of events. So the sub-frames are completed with the (constant, detached) observation where their
    opacity is missing; uncovered pixels then predict no change and pass no gradient. Whether the
    completion's weight passes gradient to the opacities: events.li_coverage."""
    terms: dict[str, torch.Tensor] = {}
    if ctx.events is None:
        return terms
    if event:
        from motiongs.events import loss as event_loss_mod

        subframes, alphas, events = result.subframes, result.alphas, ctx.events
        if wants_event_view(ctx, cfg, subframes.shape[0]):
            if result.event_subframes is None:
                raise ValueError("events.pixel_alignment=render / li_resolution=sensor: this render has no "
                                 "event view (render it with slam.exposure.render_exposures)")
            subframes, alphas = result.event_subframes, result.event_alphas
            if result.event_scale > 1:  # at the sensor's resolution, against the sensor's events
                image, events = _at_sensor(ctx, image, result.event_scale), ctx.events.source
        if cfg.events.li_coverage == "detached":  # the hinge cannot be met by emptying pixels (config)
            alphas = alphas.detach()
        completed = subframes[..., :3] + (1.0 - alphas) * image.detach()  # [n, H, W, 3]
        if cfg.events.pixel_alignment == "sample":  # where the compared stream's pixels were seen
            completed = event_loss_mod.at_event_pixels(completed, events.pixel_offset)
        n, h, w = completed.shape[:3]
        if ctx.frames is None or ctx.frames[0].shape[0] != n - 1:  # the events do not change between steps
            ctx.frames = event_loss_mod.exposure_frames(events, result.times, ctx.t_start, ctx.t_end, h, w,
                                                        completed.device)
        if cfg.events.li_window == "events" and ctx.pairs is None:
            ctx.pairs = event_loss_mod.exposure_pairs(events, ctx.t_start, ctx.t_end, h, w, completed.device)
        terms["event"] = event_loss_mod.event_loss(completed, result.times, events, ctx.t_start, ctx.t_end,
                                                   cfg.events.contrast_threshold, cfg.events, frames=ctx.frames,
                                                   pairs=ctx.pairs)
    if shape and ctx.prior is not None:  # (the tracker has no L_shape: eq. 10 is photo + events)
        from motiongs.events import modulation

        # L_shape compares the modulated kernel as rendered (mid-exposure sub-frame: the projected 3D
        # Gaussian plus the addend) with the prior, and trains only the addend: the paper's "without
        # altering its underlying 3D geometry" (Sigma = Sigma_base + Delta-Sigma, eq. after 6). Pulling the
        # Gaussian itself towards a motion streak would blur the map (docs/results.md).
        mid = result.meta["covars2d"].shape[0] // 2
        kernel = result.meta["covars2d"][mid]  # [N, 2, 2]
        add = ctx.covars2d_add
        if add is not None:
            kernel = (kernel - add).detach() + add
        else:
            kernel = kernel.detach()
        terms["shape"] = modulation.shape_loss(kernel, ctx.prior, ctx.visible)
    return terms


def _at_sensor(ctx: ExposureContext, image: torch.Tensor, scale: int) -> torch.Tensor:
    """The observation [H, W, 3] at the sensor's resolution [s H, s W, 3] (each pixel repeated: it only
    completes what the map does not cover, where it predicts no change), kept in the context."""
    if ctx._sensor_image is None or ctx._sensor_image[0] is not image:
        up = image.detach().repeat_interleave(scale, 0).repeat_interleave(scale, 1)
        ctx._sensor_image = (image, up)
    return ctx._sensor_image[1]
