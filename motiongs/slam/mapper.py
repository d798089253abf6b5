"""The mapping back-end (paper, Mapping with Keyframe Management): monocular initialisation, Gaussian
insertion at new keyframes, window bundle adjustment (eq. 13), densify/prune, final refinement.

Every keyframe keeps its blurred image, its events and its exposure poses (T_start, T_end) as base
poses plus optimisable left deltas (with blur.motion_model "quadratic" also the bend of its path, a base
6-vector plus a delta). The window BA renders each selected keyframe with the exposure
integral and minimises lambda_photo L_photo + lambda_evt L_LI + lambda_shape L_shape per keyframe plus
lambda_iso times the isotropy regulariser, over the Gaussians and the poses of the newest keyframes.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import torch

from motiongs import lie
from motiongs.events.stream import EventStream
from motiongs.gaussians import GaussianMap
from motiongs.slam import exposure, losses
from motiongs.slam.config import Config
from motiongs.slam.finite import NonFiniteGuard
from motiongs.slam.keyframes import KeyframeWindow


@dataclass
class Keyframe:
    frame_index: int
    image: torch.Tensor  # [H, W, 3] the observed (blurred) image
    events: EventStream | None
    t_start: float
    t_end: float
    base: torch.Tensor  # [2, 4, 4] world-to-camera exposure start and end (end = start without blur model)
    brightness: torch.Tensor  # [2] affine (a, b), a leaf optimised with the poses
    visible: torch.Tensor  # [N] bool, Gaussians visible when the keyframe was made
    rho: torch.Tensor = field(default=None)  # [R, 3] translation parts of the left deltas (R = 2; 3 with a bend)
    omega: torch.Tensor = field(default=None)  # [R, 3] rotation parts, a leaf
    ctx: exposure.ExposureContext | None = None  # event context for the map version ``ctx_version``
    ctx_version: int = -1
    weight: torch.Tensor | None = None  # [H, W] photometric mask of ``image`` (not dark), built once
    seen: torch.Tensor | None = None  # [N] bool, Gaussians its last BA render blended (None: stale)
    fixed_start: bool = False  # the first keyframe: its exposure start fixes the monocular gauge
    fixed_brightness: bool = False  # the first keyframe under mapping.brightness_gauge: its (a, b) fixes the level
    base_bend: torch.Tensor | None = None  # [6] the path's bend (blur.motion_model "quadratic"), else None

    def __post_init__(self):
        rows = 2 if self.base_bend is None else 3
        self.rho = torch.zeros(rows, 3, device=self.base.device, requires_grad=True)
        self.omega = torch.zeros(rows, 3, device=self.base.device, requires_grad=True)
        self.brightness = self.brightness.detach().clone().requires_grad_(not self.fixed_brightness)
        if self.base_bend is not None:
            self.base_bend = self.base_bend.detach().to(self.base).clone()

    def exposure_pose(self, cfg: Config) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """(start, end) world-to-camera [4, 4] as rendered (without the blur model one pose, the start) and
        the bend [6] of the path between them (`exposure.mid_pose`; None for eq. 2's geodesic)."""
        d = exposure.exposure_deltas(torch.cat([self.rho, self.omega], -1), cfg)  # [R, 6]
        T = lie.apply_delta(self.base, d[:2])
        start = self.base[0] if self.fixed_start else T[0]  # gauge: the first exposure start stays where it is
        bend = None if self.base_bend is None else self.base_bend + d[2]
        return start, (T[1] if cfg.method.blur_model else start), bend

    def set_pose(self, start: torch.Tensor, end: torch.Tensor, bend: torch.Tensor | None) -> None:
        """New exposure poses (world-to-camera [4, 4] each) and bend [6] (None on the geodesic), the deltas
        zeroed. The gauge keyframe keeps its start."""
        with torch.no_grad():
            start = self.base[0] if self.fixed_start else start.detach().to(self.base)
            self.base = torch.stack([start, end.detach().to(self.base)]).clone()
            if self.base_bend is not None and bend is not None:
                self.base_bend = bend.detach().to(self.base).clone()
            self.rho.zero_()
            self.omega.zero_()

    def viewmats(self, cfg: Config) -> tuple[torch.Tensor, torch.Tensor]:
        """(start, end) of `exposure_pose`."""
        return self.exposure_pose(cfg)[:2]

    def bend(self, cfg: Config) -> torch.Tensor | None:
        """The bend of `exposure_pose`."""
        return self.exposure_pose(cfg)[2]

    def fold(self, cfg: Config) -> None:
        """Absorb the deltas into the base poses (keeps deltas small, where the exponential is linear).
        Without the blur model the exposure has one pose: the end follows the start (``viewmats``)."""
        with torch.no_grad():
            self.set_pose(*self.exposure_pose(cfg))


class Mapper:
    def __init__(self, cfg: Config, K: torch.Tensor, width: int, height: int, generator: torch.Generator):
        self.cfg, self.K, self.width, self.height = cfg, K, width, height  # K [3, 3]
        self.device = K.device
        self.gen = generator  # CPU generator: draws are the same on every device
        self.gmap = GaussianMap.empty(self.device)
        self.keyframes: list[Keyframe] = []
        self.window = KeyframeWindow(cfg.keyframes)
        self.extent = cfg.mapping.init_depth_mean  # scene scale: monocular maps are in units of it
        self.opt = None
        self.lock = threading.RLock()  # held while the map changes; the tracker snapshots under it
        self.iteration = 0  # BA iterations so far (densify schedule)
        self.refine_iteration = 0  # final-refinement iterations so far (its lr schedule)
        self.version = 0  # bumped whenever the map changes structure (event contexts go stale)
        self._half = torch.tensor([0.5 * width, 0.5 * height], device=self.device)  # densify normalisation
        self._prune_due = False  # a keyframe was added: check the covisibility once its BA round is done
        self._window_filled = False  # the window has been full once (covisibility pruning then narrows)
        self.guard = NonFiniteGuard()  # non-finite gradient entries zeroed before each step

    # ------------------------------------------------------------------ set-up
    def _lrs(self) -> dict[str, float]:
        m = self.cfg.mapping
        return {"means": m.lr_means * self.extent, "quats": m.lr_quats, "log_scales": m.lr_scales,
                "opacity_logits": m.lr_opacity, "sh_dc": m.lr_colors}

    def snapshot(self) -> GaussianMap:
        with self.lock:
            return self.gmap.detached()

    def initialise(self, frame_index: int, image: torch.Tensor, events: EventStream | None, t_start: float,
                   t_end: float, viewmat: torch.Tensor, iters: int | None = None,
                   depth: torch.Tensor | None = None) -> None:
        """Frame 0: depths drawn from N(init_depth_mean, init_depth_std^2) (MonoGS' monocular choice: no
        depth is known; the map's scale is fixed by this mean), twice the keyframe density, then
        ``init_iters`` BA iterations on this keyframe alone. ``depth`` [H, W] (RGB-D mode): seeds at the
        measured depths instead, where they are valid."""
        m = self.cfg.mapping
        with self.lock:
            canvas = self._seed_canvas()
            n = max(1, canvas.area * 2 // m.sample_stride)
            seeds = m.init_depth_mean + m.init_depth_std * torch.randn(n, generator=self.gen)
            seeds = seeds.clamp_min(m.min_depth_fraction * m.init_depth_mean).to(self.device)
            idx = torch.randint(0, canvas.area, (n,), generator=self.gen).to(self.device)
            if depth is not None:
                seeds = _measured_or(depth, canvas, idx, seeds)
            self._insert(image, viewmat, seeds, n, canvas, idx, origin=0)
            self.opt = self.gmap.optimizer(self._lrs())
            kf = Keyframe(frame_index, image, events, t_start, t_end, torch.stack([viewmat, viewmat]).detach(),
                          torch.zeros(2, device=self.device), torch.ones(len(self.gmap), dtype=torch.bool,
                                                                          device=self.device), fixed_start=True,
                          fixed_brightness=m.brightness_gauge, base_bend=self._bend_or_none(None, viewmat))
            self.keyframes.append(kf)
            self.window.add(0, kf.visible)
        self.optimise(m.init_iters if iters is None else iters)

    def add_keyframe(self, frame_index: int, image: torch.Tensor, events: EventStream | None, t_start: float,
                     t_end: float, viewmat_start: torch.Tensor, viewmat_end: torch.Tensor,
                     brightness: torch.Tensor, visible: torch.Tensor, depth: torch.Tensor | None = None,
                     bend: torch.Tensor | None = None) -> None:
        """A new keyframe: Gaussians from its rendered depth (or its measured ``depth`` [H, W] where valid,
        RGB-D mode), then into the window (may evict). ``bend`` [6]: its path's tracked bend
        (blur.motion_model "quadratic"; None there starts from the geodesic)."""
        m = self.cfg.mapping
        with self.lock:
            bend = self._bend_or_none(bend, viewmat_start)
            mid = exposure.mid_pose(viewmat_start, viewmat_end, bend)
            canvas = self._seed_canvas()
            with torch.no_grad():
                depth_map, alpha, _ = exposure.render_sharp(self.gmap, mid, canvas.canvas_K, canvas.width,
                                                            canvas.height, self.cfg, render_mode="ED")
            # MonoGS samples 1/sample_stride of all pixels; where the map is already opaque we keep only
            # covered_seed_fraction of them (densification refines covered regions; new content needs seeds)
            n = max(1, canvas.area // m.sample_stride)
            idx = torch.randint(0, canvas.area, (n,), generator=self.gen).to(self.device)
            covered = alpha[..., 0].reshape(-1)[idx] > m.opaque_alpha
            keep = ~covered | (torch.rand(n, generator=self.gen).to(self.device) < m.covered_seed_fraction)
            idx = idx[keep]
            seeds = self._depth_at(depth_map[..., 0], alpha[..., 0], idx)
            if depth is not None:
                seeds = _measured_or(depth, canvas, idx, seeds)
            self._insert(image, mid, seeds, n, canvas, idx, origin=len(self.keyframes))
            kf = Keyframe(frame_index, image, events, t_start, t_end,
                          torch.stack([viewmat_start, viewmat_end]).detach(), brightness, visible, base_bend=bend)
            self.keyframes.append(kf)
            self.window.add(len(self.keyframes) - 1, visible)
            self.version += 1
            self._prune_due = True

    def restructure(self, viewmat: torch.Tensor, depth: torch.Tensor, keep_scale: bool = False) -> int:
        """Move every Gaussian in front of the camera ``viewmat`` [4, 4] (world-to-camera) whose centre
        projects inside the image along its ray from that camera to ``depth`` [H, W] at its pixel, its size
        scaled by the same ratio (so it covers the same pixels): the start's structure, `StartConfig`.
        ``keep_scale``: the ratios divided by their median, so the moved Gaussians keep their median depth
        (the structure changes, not the map's scale). Returns how many moved."""
        with self.lock, torch.no_grad():
            V = viewmat.to(self.device, torch.float32)
            means, log_scales = self.gmap.params["means"], self.gmap.params["log_scales"]
            cam = means @ V[:3, :3].T + V[:3, 3]
            z = cam[:, 2]
            zs = torch.where(z > 0, z, torch.ones_like(z))
            u = self.K[0, 0] * cam[:, 0] / zs + self.K[0, 2]
            v = self.K[1, 1] * cam[:, 1] / zs + self.K[1, 2]
            hit = (z > 0) & (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)
            col, row = u[hit].long().clamp(0, self.width - 1), v[hit].long().clamp(0, self.height - 1)
            ratio = depth.to(self.device)[row, col] / z[hit]
            if keep_scale and len(ratio):
                ratio = ratio / ratio.median()
            moved = (cam[hit] * ratio[:, None] - V[:3, 3]) @ V[:3, :3]  # back to the world
            means[hit] = moved
            log_scales[hit] += ratio.log()[:, None]
            self.version += 1
        return int(hit.sum())

    def _bend_or_none(self, bend: torch.Tensor | None, like: torch.Tensor) -> torch.Tensor | None:
        """A new keyframe's bend [6]: ``bend``, or zeros (the geodesic) when the path bends and none was
        tracked; None when it does not bend."""
        if not exposure.bends(self.cfg):
            return None
        return bend if bend is not None else like.new_zeros(6)

    def _depth_at(self, depth: torch.Tensor, alpha: torch.Tensor, pix: torch.Tensor) -> torch.Tensor:
        """Rendered depth where the map is opaque (alpha > opaque_alpha); elsewhere the median opaque depth with
        noise of the opaque depths' spread (MonoGS' monocular rule). depth, alpha [H, W]; pix [n]."""
        d, a = depth.reshape(-1), alpha.reshape(-1)
        m = self.cfg.mapping
        solid = a > m.opaque_alpha
        if int(solid.sum()) > 1:
            med, std = d[solid].median(), d[solid].std()
        else:
            med, std = torch.tensor(m.init_depth_mean), torch.tensor(m.init_depth_std)
        noise = torch.randn(len(pix), generator=self.gen).to(self.device)
        fill = (med + m.fill_depth_noise * std * noise).clamp_min(m.min_depth_fraction * float(med))
        return torch.where(solid[pix], d[pix], fill)

    def _seed_canvas(self) -> SeedCanvas:
        """The pixel grid seeds are drawn on: the image, grown by mapping.seed_margin on every side."""
        m = self.cfg.mapping.seed_margin
        return SeedCanvas(self.K, self.width, self.height, round(m * self.width), round(m * self.height))

    def _insert(self, image: torch.Tensor, viewmat: torch.Tensor, depth: torch.Tensor, n: int,
                canvas: SeedCanvas, idx: torch.Tensor, origin: int) -> None:
        """Back-project the canvas pixels ``idx`` [n'] at ``depth`` [n'] from ``viewmat`` [4, 4]: isotropic
        Gaussians as wide as a share 1/n of the canvas (sqrt(area / n) pixels apart), coloured by their
        image pixel (a margin seed by the nearest edge pixel), made by keyframe ``origin``."""
        u, v = canvas.uv(idx)
        K = self.K
        cam = torch.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], torch.ones_like(u)], -1) * depth[:, None]
        c2w = lie.se3_inverse(viewmat).to(self.device)  # poses may live on the host
        world = cam @ c2w[:3, :3].T + c2w[:3, 3]
        spacing = (canvas.area / n) ** 0.5  # pixels between neighbouring samples
        scales = self.cfg.mapping.init_scale_spacing * spacing * depth / K[0, 0]
        rgb = image.reshape(-1, 3)[canvas.image_index(idx)]
        new = GaussianMap.from_points(world, rgb, scales, self.cfg.mapping.init_opacity)
        new.origin.fill_(origin)
        self.gmap.append(new, self.opt)

    # ------------------------------------------------------------------ bundle adjustment
    def optimise(self, iters: int, refine: bool = False, every_pose: bool = False, poses: bool = True) -> float:
        """``iters`` window BA iterations (``refine``: every keyframe, Gaussians only, no densify;
        ``every_pose``: every keyframe's poses too, `global_ba`; ``poses`` False: the window BA with its
        poses held, mapping.bootstrap_poses). Returns the last loss."""
        cfg, m = self.cfg, self.cfg.mapping
        if iters <= 0:
            return 0.0
        last, window_ba = None, not (refine or every_pose)  # only the window BA densifies and prunes
        with self.lock:
            pose_kfs = ([] if refine or not poses else list(self.keyframes) if every_pose
                        else self._pose_keyframes())
            pose_opt = self._pose_optimizer(pose_kfs)
        for _ in range(iters):
            with self.lock:  # per iteration, so a concurrent tracker can snapshot the map in between
                selection = self._selection(refine, every_pose)
                self.opt.zero_grad(set_to_none=True)
                if refine:
                    self._refine_lr()
                if pose_opt is not None:
                    pose_opt.zero_grad(set_to_none=True)
                photo, event, rest = 0.0, 0.0, cfg.loss.lambda_iso * losses.isotropy_loss(self.gmap.scales)
                # every selected keyframe's sub-frames in one rasterizer call
                renders, meta = exposure.render_exposures(self.gmap, [self._exposure(kf) for kf in selection],
                                                          self.K, self.width, self.height, cfg)
                n = len(selection)
                for kf, result in zip(selection, renders):
                    p, e, r = self._keyframe_loss(kf, result, refine)
                    photo, event, rest = photo + p / n, event + e / n, rest + r / n
                    if m.min_covisible > 0:  # only the covisibility pruning reads it
                        kf.seen = (result.meta["n_touched"] > 0).any(0)
                last = (photo + rest + event).detach()  # read once after the loop: no host sync per iteration
                if m.event_moves == "all":
                    rest = rest + event
                else:
                    self._event_to_leaves(event, self._event_leaves(pose_kfs, selection))
                grad2d = self._backward(photo, rest, exposure.screen_means(meta))
                self.guard.zero_("map", self.gmap.params.values())
                self.guard.zero_("map streaks", [kf.ctx.streak for kf in selection if kf.ctx.streak is not None])
                self.opt.step()
                if pose_opt is not None:
                    self.guard.zero_("keyframe poses", [p for g in pose_opt.param_groups for p in g["params"]])
                    pose_opt.step()
                for kf in selection:
                    kf.ctx.step_streak()
                if grad2d is not None:
                    g, radii = exposure.screen_grads(meta, grad2d)
                    self._accumulate_densify_stats(g, radii, exposure.camera_blocks(renders))
                self.iteration += 1
                if window_ba and m.densify_every > 0 and self.iteration % m.densify_every == 0:
                    self.densify()
        with self.lock:
            for kf in pose_kfs:
                kf.fold(cfg)
            if self._prune_due and window_ba:
                self._prune_due = False
                self._prune_unconfirmed()
        return float(last)

    def _prune_unconfirmed(self) -> None:
        """MonoGS' monocular covisibility pruning (see MappingConfig.min_covisible)."""
        m, ids = self.cfg.mapping, self.window.ids
        if m.min_covisible <= 0 or len(ids) < self.cfg.keyframes.window:
            return
        seen = [self.keyframes[i].seen for i in ids]
        if any(v is None for v in seen):  # stale after a densify: wait for the next keyframe
            return
        n = len(self.gmap)
        views = sum(_padded(v, n).int() for v in seen)  # [N] window keyframes that see each Gaussian
        if self._window_filled:
            candidates = self.gmap.origin >= sorted(ids)[-max(1, min(m.unconfirmed_keyframes, len(ids)))]
        else:  # the first time the window is full every Gaussian must be confirmed
            candidates = torch.ones(n, dtype=torch.bool, device=self.device)
            self._window_filled = True
        drop = candidates & (views <= m.min_covisible)
        if bool(drop.any()):
            self.gmap.keep(~drop, self.opt)
            self._reindex(~drop)

    def _pose_keyframes(self) -> list[Keyframe]:
        """The newest pose_window keyframes of the window; keyframe 0's start pose fixes the gauge."""
        ids = self.window.ids[-self.cfg.mapping.pose_window:] if self.cfg.mapping.pose_window > 0 else []
        return [self.keyframes[i] for i in ids]

    def _pose_optimizer(self, kfs: list[Keyframe]):
        if not kfs:
            return None
        tc, scale = self.cfg.tracking, self.cfg.mapping.pose_lr_scale
        brightness = [kf.brightness for kf in kfs if kf.brightness.requires_grad]  # not a fixed_brightness one
        groups = [{"params": brightness, "lr": tc.lr_exposure}] if brightness else []
        return torch.optim.Adam(groups + [
            {"params": [kf.rho for kf in kfs], "lr": scale * tc.lr_trans},
            {"params": [kf.omega for kf in kfs], "lr": scale * tc.lr_rot},
        ])

    def _selection(self, refine: bool, every_pose: bool = False) -> list[Keyframe]:
        if refine:
            i = int(torch.randint(0, len(self.keyframes), (1,), generator=self.gen))
            return [self.keyframes[i]]
        if every_pose:  # a window's worth of keyframes drawn from all of them
            order = torch.randperm(len(self.keyframes), generator=self.gen)[: self.cfg.keyframes.window]
            return [self.keyframes[int(j)] for j in order]
        chosen = list(self.window.ids)
        others = [i for i in range(len(self.keyframes)) if i not in chosen]
        if others and self.cfg.mapping.extra_keyframes > 0:
            order = torch.randperm(len(others), generator=self.gen)[: self.cfg.mapping.extra_keyframes]
            chosen += [others[int(j)] for j in order]
        return [self.keyframes[i] for i in chosen]

    def _exposure(self, kf: Keyframe) -> tuple[torch.Tensor, torch.Tensor, exposure.ExposureContext,
                                               torch.Tensor | None]:
        """(viewmat_start, viewmat_end, event context, bend or None) of a keyframe as the BA renders it."""
        cfg = self.cfg
        vs, ve, bend = kf.exposure_pose(cfg)
        if kf.ctx_version != self.version:  # association is per Gaussian: redo it after structure changes
            kf.ctx = exposure.prepare_exposure(self.gmap, vs.detach(), ve.detach(), self.K, self.width,
                                               self.height, kf.events, kf.t_start, kf.t_end, cfg,
                                               None if bend is None else bend.detach())
            kf.ctx.learn_streak(cfg.events.streak_lr)
            kf.ctx_version = self.version
        return vs, ve, kf.ctx, bend

    def _event_leaves(self, pose_kfs: list[Keyframe], selection: list[Keyframe]) -> list[torch.Tensor]:
        """What lambda_evt L_LI may move under mapping.event_moves "poses": the exposure poses of
        ``pose_kfs`` and the selected keyframes' learnt streaks; "geometry": those and every Gaussian
        parameter but the colour (sh_dc)."""
        leaves = [t for kf in pose_kfs for t in (kf.rho, kf.omega)]
        leaves += [kf.ctx.streak for kf in selection if kf.ctx.streak is not None and kf.ctx.streak.requires_grad]
        if self.cfg.mapping.event_moves == "geometry":
            leaves += [v for k, v in self.gmap.params.items() if k != "sh_dc" and v.requires_grad]
        return leaves

    @staticmethod
    def _event_to_leaves(event: torch.Tensor | float, leaves: list[torch.Tensor]) -> None:
        """lambda_evt L_LI's gradient into ``leaves`` only (mapping.event_moves other than "all"; the
        densification statistic then reads the photometric gradient alone). Runs before the main backward,
        so it keeps the graph; with nothing to move (the final refinement under "poses") it is skipped."""
        if leaves and isinstance(event, torch.Tensor) and event.requires_grad:
            event.backward(inputs=leaves, retain_graph=True)

    def _backward(self, photo: torch.Tensor, rest: torch.Tensor,
                  means2d: list[torch.Tensor]) -> list[torch.Tensor] | None:
        """Gradients of photo + rest into every parameter; returns the screen-space gradients (one [C, N, 2]
        per tensor of ``means2d``, `exposure.screen_means`) the densification statistic reads: of
        ``photo`` alone (mapping.densify_on_photometric) or of the sum. ``rest`` holds the terms besides
        L_photo (L_LI, L_shape, isotropy)."""
        if not means2d[0].requires_grad:
            (photo + rest).backward()
            return None
        for m in means2d:
            m.retain_grad()
        # a second backward pass only where another term reaches the image (L_LI)
        cfg = self.cfg
        if (cfg.mapping.densify_on_photometric and cfg.method.uses_events and cfg.loss.event_in_mapping
                and cfg.mapping.event_moves == "all"):
            photo.backward(retain_graph=True)
            grads = [_grad_or_zeros(m).clone() for m in means2d]
            rest.backward()
            return grads
        (photo + rest).backward()
        return [_grad_or_zeros(m) for m in means2d]

    def _keyframe_loss(self, kf: Keyframe, result, refine: bool = False) -> tuple[torch.Tensor, torch.Tensor,
                                                                                  torch.Tensor]:
        """Eq. 13's per-keyframe terms on its exposure render ``result`` (a blur.BlurredRender), as
        (lambda_photo L_photo, lambda_evt L_LI, lambda_shape L_shape); absent terms are zeros. In the final
        refinement (``refine``) L_LI only where mapping.final_refine_event_loss."""
        cfg = self.cfg
        pred = losses.apply_brightness(result.image[..., :3], kf.brightness)
        if kf.weight is None:  # the image never changes
            kf.weight = (kf.image.sum(-1) > cfg.tracking.rgb_boundary).float()
        weight = kf.weight
        photo = cfg.loss.lambda_photo * losses.photometric_loss(pred, kf.image, weight, cfg.loss.charbonnier_eps)
        with_events = cfg.loss.event_in_mapping and (not refine or cfg.mapping.final_refine_event_loss)
        terms = exposure.event_terms(result, kf.ctx, cfg, kf.image, event=with_events)
        zero = photo.new_zeros(())
        event = cfg.loss.lambda_evt * terms["event"] if "event" in terms else zero
        shape = cfg.loss.lambda_shape * terms["shape"] if "shape" in terms else zero
        return photo, event, shape

    def _accumulate_densify_stats(self, g: torch.Tensor, radii: torch.Tensor, blocks: list[list[slice]]) -> None:
        """Screen-space mean gradients ``g`` [C, N, 2] (working pixels) in 3DGS' normalisation (pixels
        scaled by half the image size), one observation per keyframe: ``radii`` [C, N, 2] of the same
        cameras, ``blocks`` the cameras of each keyframe in order (its sub-frames and their event view,
        `exposure.camera_blocks`)."""
        for block in blocks:
            norm = (sum(g[c].sum(0) for c in block) * self._half).norm(dim=-1)  # [N] over the exposure
            seen = torch.stack([(radii[c] > 0).any(-1).any(0) for c in block]).any(0)
            self.gmap.accumulate_grad(norm, seen)

    def densify(self) -> None:
        m = self.cfg.mapping
        with self.lock:
            *_, keep = self.gmap.densify_and_prune(m.densify_grad, self.extent, m.split_scale, m.prune_opacity,
                                                   m.prune_scale, m.max_gaussians, self.opt, self.gen)
            self._reindex(keep)
            for kf in self.keyframes:  # clones and children were never rendered
                kf.seen = None

    def _reindex(self, keep: torch.Tensor) -> None:
        """The map kept the Gaussians where ``keep`` [N'] is true (N' counts any appended before): re-index
        everything measured per Gaussian."""
        self.window.remap(keep)
        for kf in self.keyframes:
            kf.visible = _padded(kf.visible, len(keep))[keep]
            if kf.seen is not None:
                kf.seen = _padded(kf.seen, len(keep))[keep]
        self.version += 1

    def global_ba(self, iters: int) -> float:
        """mapping.final_ba_iters (not in the paper or MonoGS): after the last keyframe, BA over every
        keyframe's exposure poses (keyframe 0's start still the gauge) and the Gaussians, keyframes.window
        keyframes drawn at random an iteration, no densification or pruning. The window BA moves only the
        newest pose_window poses, so the monocular scale drift of a run stays in its keyframes for good."""
        return self.optimise(iters, every_pose=True)

    def final_refine(self, iters: int) -> float:
        """Gaussians only, one random keyframe an iteration, poses fixed (MonoGS' final colour refinement),
        the means' lr decaying over ``mapping.final_refine_iters`` (`_refine_lr`): calls of a few iterations
        each follow the schedule of one call of them all."""
        return self.optimise(iters, refine=True)

    def _refine_lr(self) -> None:
        """Set the means' lr for the next refinement iteration: lr_means x extent x ratio^(k / (K - 1)) at the
        k-th (k = 0 .. K - 1) of K = final_refine_iters (held at the last value past K)."""
        m = self.cfg.mapping
        frac = min(self.refine_iteration / max(m.final_refine_iters - 1, 1), 1.0)
        for group in self.opt.param_groups:
            if group["name"] == "means":
                group["lr"] = self._lrs()["means"] * m.final_refine_lr_ratio ** frac
        self.refine_iteration += 1

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict:
        return {
            "gaussians": self.gmap.state_dict(), "iteration": self.iteration, "refine_iteration": self.refine_iteration,
            "window": list(self.window.ids),
            "window_filled": self._window_filled,
            # the Gaussians' Adam moments and the densification statistics: a resumed run continues the
            # optimisation instead of restarting it (a fresh Adam moves every parameter by ~lr at once)
            "optimizer": self.opt.state_dict() if self.opt is not None else None,
            "densify_stats": (self.gmap.grad_accum.detach().cpu(), self.gmap.grad_count.detach().cpu()),
            "keyframes": [_keyframe_state(kf, self.cfg) for kf in self.keyframes],
            "non_finite": self.guard.counts(),
        }

    def load_state_dict(self, state: dict, load_keyframe) -> None:
        """Restore a checkpoint; ``load_keyframe(frame_index) -> (image [H, W, 3], events)`` re-reads the
        observations (they are not stored in checkpoints)."""
        dev = self.device
        with self.lock:
            self.gmap = GaussianMap.from_state_dict(state["gaussians"], dev)
            self.opt = self.gmap.optimizer(self._lrs())
            if state.get("optimizer") is not None:  # checkpoints before the thirteenth session have none
                self.opt.load_state_dict(state["optimizer"])
            if state.get("densify_stats") is not None:
                self.gmap.grad_accum, self.gmap.grad_count = (t.to(dev) for t in state["densify_stats"])
            self.iteration = int(state["iteration"])
            self.refine_iteration = int(state.get("refine_iteration", 0))  # absent before the twenty-ninth session
            self._window_filled = bool(state.get("window_filled", False))
            self.guard = NonFiniteGuard(state.get("non_finite"))  # absent before the fifty-second session
            self.keyframes = []
            for j, k in enumerate(state["keyframes"]):
                image, events = load_keyframe(k["frame_index"])
                self.keyframes.append(Keyframe(k["frame_index"], image, events, k["t_start"], k["t_end"],
                                               k["base"], k["brightness"].to(dev), k["visible"].to(dev),
                                               fixed_start=j == 0,
                                               fixed_brightness=j == 0 and self.cfg.mapping.brightness_gauge,
                                               base_bend=self._bend_or_none(k.get("bend"), k["base"])))
            self.window = KeyframeWindow(self.cfg.keyframes)
            self.window.ids = [int(i) for i in state["window"]]
            self.window.visible = {i: self.keyframes[i].visible for i in self.window.ids}
            self.version += 1


def _keyframe_state(kf: Keyframe, cfg: Config) -> dict:
    """What a checkpoint keeps of a keyframe (its observations are re-read on loading)."""
    start, end, bend = (None if v is None else v.detach().cpu() for v in kf.exposure_pose(cfg))
    return {"frame_index": kf.frame_index, "base": torch.stack([start, end]), "bend": bend,
            "brightness": kf.brightness.detach().cpu(), "visible": kf.visible.cpu(), "t_start": kf.t_start,
            "t_end": kf.t_end}


def _measured_or(depth: torch.Tensor, canvas: SeedCanvas, idx: torch.Tensor, fallback: torch.Tensor) -> torch.Tensor:
    """The measured depth [H, W] at canvas pixels ``idx`` [n] inside the image where it is valid (finite,
    > 0), else ``fallback`` [n] (a margin seed has no measurement)."""
    d = depth.reshape(-1)[canvas.image_index(idx)]
    return torch.where(canvas.inside(idx) & torch.isfinite(d) & (d > 0), d, fallback)


@dataclass(frozen=True)
class SeedCanvas:
    """The image grown by ``mx``, ``my`` pixels on each side (mapping.seed_margin); canvas pixel indices
    run row-major over it. With no margin it is the image and its indices are the image's."""
    K: torch.Tensor  # [3, 3] the image's intrinsics
    image_width: int
    image_height: int
    mx: int
    my: int

    @property
    def width(self) -> int:
        return self.image_width + 2 * self.mx

    @property
    def height(self) -> int:
        return self.image_height + 2 * self.my

    @property
    def area(self) -> int:
        return self.width * self.height

    @property
    def canvas_K(self) -> torch.Tensor:
        """[3, 3] intrinsics of a render onto the canvas: the principal point moved by the margin."""
        K = self.K.clone()
        K[0, 2] += self.mx
        K[1, 2] += self.my
        return K

    def _cols_rows(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Image column and row of canvas pixels ``idx`` [n] (negative or past the edge in the margin)."""
        return idx % self.width - self.mx, torch.div(idx, self.width, rounding_mode="floor") - self.my

    def uv(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Image coordinates [n], [n] of the canvas pixels' centres."""
        c, r = self._cols_rows(idx)
        return c.float() + 0.5, r.float() + 0.5

    def inside(self, idx: torch.Tensor) -> torch.Tensor:
        c, r = self._cols_rows(idx)
        return (c >= 0) & (c < self.image_width) & (r >= 0) & (r < self.image_height)

    def image_index(self, idx: torch.Tensor) -> torch.Tensor:
        """The image pixel [n] nearest each canvas pixel (itself inside the image)."""
        c, r = self._cols_rows(idx)
        return c.clamp(0, self.image_width - 1) + self.image_width * r.clamp(0, self.image_height - 1)


def _padded(mask: torch.Tensor, n: int) -> torch.Tensor:
    """A mask [n0] measured before Gaussians were appended, padded to [n] (the new ones: False)."""
    return torch.cat([mask, mask.new_zeros(n - len(mask))]) if len(mask) < n else mask


def _grad_or_zeros(t: torch.Tensor) -> torch.Tensor:
    """t.grad, or zeros where no loss reached t (a view that only L_LI reads, with L_LI off)."""
    return t.grad if t.grad is not None else torch.zeros_like(t)
