"""Blur-aware tracking (paper eqs. 10-12): per frame, optimise the exposure start and end poses against
the frozen map so that the exposure-integral render matches the blurred image and the events.

Parameters are left perturbations Exp(xi) T0 of the constant-velocity prediction T0, one 6-vector for
T_start and one for T_end (or a common and a span delta: ``tracking.exposure_params``, one home in
``exposure.exposure_deltas``; A0: a single sharp pose, T_start = T_end), with blur.motion_model
"quadratic" a third, the bend of the path inside the exposure (zero: eq. 2's geodesic), plus a per-frame
affine brightness (a, b). Adam with MonoGS' learning rates; stop when the pose update falls below
``converge_eps``. The result carries a quality signal for failure detection: the final loss, the inlier
ratio over the pixels the map covers, and that coverage itself (a pose that drifted off the map sees
few covered pixels, however well they fit).
With the bend, ``tracking.bend_start_iter`` = k holds it at zero for the first k iterations and
``tracking.bend_prior`` pulls it towards zero (both not in the paper; off by default).
``tracking.motion_prior`` pulls the motion inside the exposure towards the prediction's (idem).
``tracking.event_moves: span`` keeps L_LI from moving the exposure as a whole: its gradient then
changes only the motion inside it (a second backward pass; docs/method.md). ``tracking.event_start_iter``
= k lets L_photo alone move the first k iterations (coarse basin first), L_LI joining after.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from motiongs import lie
from motiongs.events.stream import EventStream
from motiongs.gaussians import GaussianMap
from motiongs.slam import exposure, losses
from motiongs.slam.config import Config
from motiongs.slam.finite import NonFiniteGuard


@dataclass
class TrackResult:
    viewmat_start: torch.Tensor  # [4, 4] world-to-camera at the exposure start
    viewmat_end: torch.Tensor  # [4, 4] at the exposure end (equal to start without the blur model)
    brightness: torch.Tensor  # [2] affine (a, b): e^a C + b
    loss: float  # final total loss
    inlier_ratio: float  # covered masked pixels whose photometric residual is below tracking.inlier_residual
    coverage: float  # masked pixels the map covers (rendered opacity above tracking.visible_alpha)
    iters: int
    converged: bool
    failed: bool  # inlier_ratio below tracking.min_inlier_ratio or coverage below tracking.min_coverage
    visible: torch.Tensor  # [N] bool, Gaussians touched in the final exposure render
    mean_depth: float  # mean rendered depth at the mid-exposure pose (keyframe translation test)
    n_samples: int
    bend: torch.Tensor | None = None  # [6] the path's bend (blur.motion_model "quadratic"), else None


def predict(prev: list[tuple[torch.Tensor, torch.Tensor, float, float, torch.Tensor | None]], t_start: float,
            t_end: float, blur_model: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """Constant-velocity prediction of (T_start, T_end) from the last two tracked frames.

    ``prev`` holds (viewmat_start [4, 4], viewmat_end [4, 4], t_start, t_end, bend [6] or None) of
    earlier frames, oldest first. The velocity is the left twist between the last two mid-exposure poses
    per second (`exposure.mid_pose`: on a bent path its bent mid pose, the frame's estimate of where the
    camera was), so V(t) = Exp((t - t_b) xi) V_b; with one frame it is that frame's own intra-exposure
    motion (blur model), or zero."""
    vs, ve, ts, te, bend = prev[-1]
    vb, tb = exposure.mid_pose(vs, ve, bend), 0.5 * (ts + te)
    if len(prev) >= 2:
        ps, pe, pts, pte, pbend = prev[-2]
        va, ta = exposure.mid_pose(ps, pe, pbend), 0.5 * (pts + pte)
    elif blur_model and te > ts:
        va, ta, vb, tb = vs, ts, ve, te
    else:
        return (vb, vb) if not blur_model else (vs, ve)
    rate = lie.se3_log(vb @ lie.se3_inverse(va)) / max(tb - ta, 1e-9)  # [6] per second
    at = lambda t: lie.se3_exp((t - tb) * rate) @ vb
    if not blur_model:
        mid = at(0.5 * (t_start + t_end))
        return mid, mid
    return at(t_start), at(t_end)


class Tracker:
    def __init__(self, cfg: Config, K: torch.Tensor, width: int, height: int, guard: NonFiniteGuard | None = None):
        self.cfg, self.K, self.width, self.height = cfg, K, width, height  # K [3, 3]
        self.guard = guard if guard is not None else NonFiniteGuard()  # shared by a run's trackers

    def track(self, gmap: GaussianMap, image: torch.Tensor, init_start: torch.Tensor, init_end: torch.Tensor,
              events: EventStream | None, t_start: float, t_end: float,
              brightness: torch.Tensor | None = None, init_bend: torch.Tensor | None = None,
              iters: int | None = None) -> TrackResult:
        """image [H, W, 3]; init_start, init_end [4, 4]; brightness [2] initial (a, b) or None; init_bend [6]
        the path's initial bend (blur.motion_model "quadratic"; None: zero, as for a newly tracked frame);
        iters: instead of tracking.iters (0 scores the initial poses)."""
        cfg, tc = self.cfg, self.cfg.tracking
        n_iters = tc.iters if iters is None else iters
        dev = image.device
        blur_model = cfg.method.blur_model
        init_start, init_end = init_start.detach(), (init_end if blur_model else init_start).detach()
        if not any(p.requires_grad for p in gmap.params.values()):  # the usual case: a detached snapshot
            gmap = exposure.CachedArgs(gmap)  # activations once per frame
        ctx, mask = self.frame_inputs(gmap, init_start, init_end, image, events, t_start, t_end)

        n_rows = exposure.pose_rows(cfg)  # 1: one sharp pose; 2: (T_start, T_end); 3: and the bend
        # the pose parameters live with the initial poses (the SLAM system keeps them on the host: the
        # pose maths is a few 4x4 products there, and the update test below then reads no device value)
        pdev = init_start.device
        rho = torch.zeros(n_rows, 3, device=pdev, requires_grad=True)  # translation parts
        omega = torch.zeros(n_rows, 3, device=pdev, requires_grad=True)  # rotation parts
        ab = (brightness.detach().clone() if brightness is not None else torch.zeros(2, device=dev))
        ab.requires_grad_(True)
        opt = torch.optim.Adam([{"params": [rho], "lr": tc.lr_trans}, {"params": [omega], "lr": tc.lr_rot},
                                {"params": [ab], "lr": tc.lr_exposure}])
        init = torch.stack([init_start, init_end])[:min(n_rows, 2)]  # [P, 4, 4]

        def deltas():  # [R, 6] left deltas of (T_start, T_end) (or of the one pose), then the bend
            params = torch.cat([rho, omega], -1)
            return exposure.exposure_deltas(params, cfg) if blur_model else params

        bend0 = init_bend.detach().to(pdev, rho.dtype) if init_bend is not None and n_rows == 3 else None

        def poses(d):  # (T_start, T_end, bend [6] or None) of the deltas d [R, 6]
            T = lie.apply_delta(init, d[:len(init)])  # [P, 4, 4]
            if n_rows != 3:
                return T[0], T[-1], None
            return T[0], T[-1], (d[2] if bend0 is None else bend0 + d[2])

        span_only = blur_model and tc.event_moves == "span"
        prior = tc.bend_prior if n_rows == 3 else 0.0
        motion_prior = tc.motion_prior if blur_model else 0.0
        lam = self._event_weight()
        uses_event = ctx.events is not None and cfg.loss.event_in_tracking
        converged, done = False, 0
        for it in range(n_iters):
            done += 1
            opt.zero_grad(set_to_none=True)
            warmup = it < tc.event_start_iter  # L_photo alone (the event term waits)
            bend_waits = n_rows == 3 and it < tc.bend_start_iter  # the exposure poses alone move
            d = deltas()
            pose = poses(d)
            photo, event, _, _ = self._terms(gmap, pose, ab, image, mask, ctx, with_event=not warmup)
            if prior > 0.0:  # (the bend is its own delta: it starts at zero each frame)
                photo = photo + prior * pose[2].square().sum()
            if motion_prior > 0.0:  # T_end T_start^-1 against the prediction's, to first order in the deltas
                photo = photo + motion_prior * (d[1] - d[0]).square().sum()
            if event is None or not span_only:
                (photo if event is None else photo + lam * event).backward()
            else:  # L_LI moves only the motion inside the exposure; the photometric term places it
                photo.backward(retain_graph=True)
                g_rho, g_omega = torch.autograd.grad(lam * event, [rho, omega])
                for p, g in ((rho, g_rho), (omega, g_omega)):
                    g = exposure.without_common_motion(g, cfg)
                    p.grad = g if p.grad is None else p.grad + g
            if bend_waits:  # a zero gradient leaves Adam's moments, and so the bend, at zero
                for p in (rho, omega):
                    p.grad[2] = 0.0
            guarded = self.guard.zero_("tracking poses", [rho, omega])  # where the poses live, as the test below
            self.guard.zero_("tracking brightness", [ab])
            with torch.no_grad():
                before = deltas()  # a new tensor: opt.step() does not touch it
                opt.step()
                step = deltas() - before  # [R, 6], of the poses (and the bend) whatever the parameters
            # a zero step while a part waits, or from a gradient the guard zeroed, is no convergence
            pending = (warmup and uses_event) or bend_waits or (guarded is not None and bool(guarded > 0))
            if not pending and (step[:2].mean(0) if tc.converge_on == "mid" else step).norm() < tc.converge_eps:
                converged = True
                break

        with torch.no_grad():
            vs, ve, bend = pose = poses(deltas())
            total, result, residual = self._loss(gmap, pose, ab, image, mask, ctx)
            seen = mask * exposure.covered(result.alpha, cfg).float()
            inliers = ((residual < tc.inlier_residual).float() * seen).sum() / seen.sum().clamp_min(1)
            coverage = float(seen.sum() / mask.sum().clamp_min(1))
            visible = (result.meta["n_touched"] > 0).any(0)
            depth, alpha, _ = exposure.render_sharp(gmap, exposure.mid_pose(vs, ve, bend), self.K, self.width,
                                                    self.height, cfg, render_mode="ED")
            solid = exposure.covered(alpha, cfg)
            mean_depth = float(depth[..., 0][solid].mean()) if bool(solid.any()) else 1.0
        ratio = float(inliers)
        failed = ratio < tc.min_inlier_ratio or coverage < tc.min_coverage
        return TrackResult(vs.detach(), ve.detach(), ab.detach(), float(total), ratio, coverage, done, converged,
                           failed, visible, mean_depth, ctx.n_samples, None if bend is None else bend.detach())

    def frame_inputs(self, gmap, vs: torch.Tensor, ve: torch.Tensor, image: torch.Tensor, events,
                     t_start: float, t_end: float) -> tuple[exposure.ExposureContext, torch.Tensor]:
        """What stays fixed while one frame's poses are optimised: the exposure context prepared at the
        poses vs, ve [4, 4] and the mask [H, W] of informative pixels of image [H, W, 3]."""
        tc = self.cfg.tracking
        ctx = exposure.prepare_exposure(gmap, vs, ve, self.K, self.width, self.height, events, t_start, t_end,
                                        self.cfg)
        mask = losses.information_mask(image, tc.rgb_boundary, tc.grad_mask_factor, tc.grad_block,
                                       tc.grad_min).float()
        return ctx, mask

    def _event_weight(self) -> float:  # of L_LI in eq. 10
        return self.cfg.loss.lambda_evt * self.cfg.loss.event_tracking_scale

    def _terms(self, gmap, pose, ab, image, mask, ctx, with_event: bool = True):
        """(lambda_photo L_photo, L_LI or None, the exposure render, its brightness-corrected image
        [H, W, 3]) at ``pose`` = (T_start [4, 4], T_end [4, 4], bend [6] or None); ``with_event`` False
        leaves L_LI out."""
        cfg = self.cfg
        result = exposure.render_exposure(gmap, *pose[:2], self.K, self.width, self.height, ctx, cfg, pose[2])
        pred = losses.apply_brightness(result.image[..., :3], ab)
        # rendered opacity weights the residual (no map, no evidence); detached so that the pose cannot
        # lower the loss by looking away from the map
        weight = mask * result.alpha[..., 0].detach()
        photo = cfg.loss.lambda_photo * losses.photometric_loss(pred, image, weight, cfg.loss.charbonnier_eps)
        terms = exposure.event_terms(result, ctx, cfg, image, shape=False,
                                     event=cfg.loss.event_in_tracking and with_event)
        return photo, terms.get("event"), result, pred

    def _loss(self, gmap, pose, ab, image, mask, ctx):
        """(total loss of eq. 10, the exposure render, |residual| [H, W] of the brightness-corrected render)."""
        photo, event, result, pred = self._terms(gmap, pose, ab, image, mask, ctx)
        total = photo if event is None else photo + self._event_weight() * event
        return total, result, (pred - image).abs().mean(-1)
