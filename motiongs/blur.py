"""Exposure integral (paper eqs. 1, 2, 7-9): a blurred frame is the mean of N sharp renders at poses
sampled uniformly in time along the SE(3) geodesic from the exposure-start to the exposure-end pose
(equal weights, or the trapezoid rule's: `sample_weights`). How many: eq. 8 (`num_samples`), or
the image-motion floor (`image_motion_px`, `motion_samples`).

All N sub-frames render in ONE `motiongs.render.rasterization` call (C = N cameras share the Gaussians),
and the sub-frame renders are returned as well, because the event loss reuses them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from motiongs import lie, render
from motiongs.errors import ConfigError
from motiongs.slam.config import BLUR_WEIGHT_RULES, BlurConfig


def num_samples(mean_speed: float | torch.Tensor, exposure: float, cfg: BlurConfig) -> int:
    """Adaptive sub-frame count, eq. 8: N = clamp(round(n0 (1 + alpha nu dt)), N_min, N_max).

    mean_speed: the scene's mean image-plane speed nu_bar (eq. 7) in PIXELS PER SECOND; exposure: dt in
    seconds. Their product is the blur extent in pixels, so cfg.alpha is "per pixel of blur". The motion
    statistic of eq. 4, measured over the exposure window, is already a displacement in pixels: pass it
    divided by the exposure (see docs/method.md, "Exposure integral").
    """
    if not (1 <= cfg.n_min <= cfg.n_max):
        raise ConfigError(f"blur: need 1 <= n_min <= n_max, got n_min={cfg.n_min}, n_max={cfg.n_max}")
    speed = float(mean_speed)
    if not (math.isfinite(speed) and speed >= 0.0):
        raise ValueError(f"num_samples: mean_speed must be finite and >= 0, got {speed}")
    if not (math.isfinite(exposure) and exposure >= 0.0):
        raise ValueError(f"num_samples: exposure must be finite and >= 0 seconds, got {exposure}")
    n = round(cfg.n0 * (1.0 + cfg.alpha * speed * exposure))  # Python round: half to even
    return int(min(max(n, cfg.n_min), cfg.n_max))


def image_motion_px(means: torch.Tensor, viewmat_start: torch.Tensor, viewmat_end: torch.Tensor, K: torch.Tensor,
                    width: int, height: int, *, quantile: float, near_plane: float,
                    viewmat_mid: torch.Tensor | None = None) -> float:
    """How far the scene moves in the image during the exposure: the ``quantile`` over the Gaussians
    in front of the camera at both ends and inside the image at the start of the length of their
    projected path T_start -> T(1/2) -> T_end (two chords of eq. 2's geodesic, or of the curve through
    ``viewmat_mid``: `subframe_viewmats`), in pixels; 0 for none.

    means [N, 3] world; viewmat_start, viewmat_end (, viewmat_mid) [4, 4] world-to-camera (any device); K [3, 3].
    """
    if len(means) == 0:
        return 0.0
    with torch.no_grad():
        t = torch.tensor([0.0, 0.5, 1.0], dtype=viewmat_start.dtype)
        mid = None if viewmat_mid is None else viewmat_mid.detach()
        poses = subframe_viewmats(viewmat_start.detach(), viewmat_end.detach(), t, mid)
        poses = poses.to(device=means.device, dtype=torch.float32)  # [3, 4, 4]
        Kd = K.to(device=means.device, dtype=torch.float32)
        cam = torch.einsum("tij,nj->tni", poses[:, :3, :3], means.detach().float()) + poses[:, None, :3, 3]
        z = cam[..., 2]  # [3, N]
        uv = cam[..., :2] / z.clamp_min(near_plane)[..., None] * Kd[[0, 1], [0, 1]] + Kd[[0, 1], [2, 2]]
        inside = (uv[0, :, 0] >= 0) & (uv[0, :, 0] < width) & (uv[0, :, 1] >= 0) & (uv[0, :, 1] < height)
        keep = (z > near_plane).all(0) & inside
        if not bool(keep.any()):
            return 0.0
        path = (uv[1:, keep] - uv[:-1, keep]).norm(dim=-1).sum(0)  # [M]
        return float(torch.quantile(path, quantile))


def samples_for(motion_px: float, max_step_px: float, minimum: int, maximum: int) -> int:
    """Number of equally spaced samples (both ends included) so that a motion of ``motion_px`` moves
    at most ``max_step_px`` between two, clamped to [minimum, maximum] (the simulator's render
    schedule and `motion_samples`)."""
    return int(min(max(minimum, math.ceil(motion_px / max_step_px - 1e-9) + 1), maximum))


def motion_samples(motion_px: float, cfg: BlurConfig) -> int:
    """The sub-frame count at which an image motion of ``motion_px`` moves at most
    cfg.max_subframe_px between two sub-frames, clamped to [n_min, n_max]; n_min when that is off."""
    if cfg.max_subframe_px <= 0 or not math.isfinite(motion_px):
        return cfg.n_min
    return samples_for(motion_px, cfg.max_subframe_px, cfg.n_min, cfg.n_max)


def sample_times(n: int, *, dtype=torch.float64, device=None) -> torch.Tensor:
    """Normalised sub-frame times of eq. 9, t_k = k / (n - 1), k = 0..n-1 (both ends of the exposure).

    Returns [n] in [0, 1]; n = 1 gives the mid-exposure time 0.5. Absolute time: t_start + t_k dt.
    """
    if n < 1:
        raise ValueError(f"sample_times: need n >= 1, got {n}")
    if n == 1:
        return torch.full((1,), 0.5, dtype=dtype, device=device)
    return torch.arange(n, dtype=dtype, device=device) / (n - 1)


def sample_weights(n: int, rule: str = "equal", *, dtype=torch.float32, device=None) -> torch.Tensor:
    """Weights [n] (summing to 1) of the sub-frames at eq. 9's times in eq. 1's sum.

    "equal": 1/N, eq. 1 as written. With both ends of the exposure sampled this models a blur wider
    than the exposure: the sub-frame times' variance is (N+1)/(N-1) times the continuous exposure's
    (1.25 at N = 9). "trapezoid" (not in the paper): half weight at both ends, the trapezoid rule of
    the exposure integral, whose variance is (1 + 2 / (N-1)^2) times it (1.03 at N = 9)."""
    if n < 1:
        raise ValueError(f"sample_weights: need n >= 1, got {n}")
    if rule not in BLUR_WEIGHT_RULES:
        raise ValueError(f"sample_weights: rule must be one of {', '.join(BLUR_WEIGHT_RULES)}, got {rule!r}")
    w = torch.ones(n, dtype=dtype, device=device)
    if rule == "trapezoid" and n > 1:
        w[0] = w[-1] = 0.5
    return w / w.sum()


@dataclass
class BlurredRender:
    image: torch.Tensor  # [H, W, X] blurred frame: mean of the sub-frames (eq. 1), weighted as `weights`
    subframes: torch.Tensor  # [n, H, W, X] sharp renders at the sampled poses
    alphas: torch.Tensor  # [n, H, W, 1] accumulated opacity of each sub-frame
    meta: dict  # the rasterizer's meta for the n cameras (means2d [n, N, 2], radii [n, N, 2], ...)
    times: torch.Tensor  # [n] normalised sample times in [0, 1]
    viewmats: torch.Tensor  # [n, 4, 4] world-to-camera poses of the sub-frames (on the Gaussians' device)
    # the sub-frames again as a downscaled event stream's pixels see them (principal point moved by its
    # pixel_offset; slam.exposure, events.pixel_alignment = "render"), or None
    # (or, events.li_resolution = "sensor", at event_scale x the size: [n, s H, s W, X])
    event_subframes: torch.Tensor | None = None  # [n, H, W, X]
    event_alphas: torch.Tensor | None = None  # [n, H, W, 1]
    weights: torch.Tensor | None = None  # [n] the sub-frames' weights in the image (None: equal)

    @property
    def alpha(self) -> torch.Tensor:  # [H, W, 1] exposure-averaged opacity, weighted as the image
        if self.weights is None:
            return self.alphas.mean(0)
        return torch.einsum("n,nhwc->hwc", self.weights, self.alphas)

    @property
    def event_scale(self) -> int:
        """How many times the sub-frames' size the event view is (1 without one, or at the same size)."""
        if self.event_subframes is None:
            return 1
        return self.event_subframes.shape[-3] // self.subframes.shape[-3]


def subframe_viewmats(viewmat_start: torch.Tensor, viewmat_end: torch.Tensor, times: torch.Tensor,
                      viewmat_mid: torch.Tensor | None = None) -> torch.Tensor:
    """Poses along the geodesic (eq. 2). viewmat_start, viewmat_end [4, 4]; times [n] -> [n, 4, 4].
    With ``viewmat_mid`` [4, 4] (not in the paper: blur.motion_model "quadratic") the curve through the
    three poses at t = 0, 1/2, 1 instead (`lie.quadratic_path`; the geodesic when it is its midpoint).

    `lie.geodesic`: the values of `lie.interpolate`, computed on the host (see its docstring for the
    gradients, exact for rigid pose parameterisations such as `lie.apply_delta`)."""
    times = times.to(viewmat_start.dtype)
    if viewmat_mid is None:
        return lie.geodesic(viewmat_start, viewmat_end, times)
    return lie.quadratic_path(viewmat_start, viewmat_mid, viewmat_end, times)


def _per_subframe(x: torch.Tensor | None, n: int, name: str, shapes: tuple) -> torch.Tensor | None:
    """Broadcast a shared [*shape] argument to [n, *shape]; accept [n, *shape] as is."""
    if x is None:
        return None
    if tuple(x.shape) == shapes:
        return x[None].expand(n, *shapes)
    if tuple(x.shape) == (n, *shapes):
        return x
    raise ValueError(f"render_blurred: {name} must be {list(shapes)} or {[n, *shapes]}, got {list(x.shape)}")


def render_blurred(
    means: torch.Tensor,  # [N, 3]
    quats: torch.Tensor | None,  # [N, 4] wxyz (None when covars= is given)
    scales: torch.Tensor | None,  # [N, 3]
    opacities: torch.Tensor,  # [N]
    colors: torch.Tensor,  # [N, X] or SH coefficients [N, K, 3] (with sh_degree=)
    viewmat_start: torch.Tensor,  # [4, 4] world-to-camera at the exposure start (any device)
    viewmat_end: torch.Tensor,  # [4, 4] world-to-camera at the exposure end (same device as the start)
    K: torch.Tensor,  # [3, 3]
    width: int,
    height: int,
    n_samples: int,
    *,
    covars2d_add: torch.Tensor | None = None,  # [N, 2, 2] shared, or [n_samples, N, 2, 2] per sub-frame
    backgrounds: torch.Tensor | None = None,  # [X] shared, or [n_samples, X]
    weights: str = "equal",  # the sub-frames' weights (`sample_weights`)
    rasterizer=None,
    **raster_kwargs,
) -> BlurredRender:
    """Blurred render of one exposure (eq. 1), differentiable w.r.t. both exposure poses and the Gaussians.

    The n_samples sub-frame poses are T(t_k) of eq. 2 at the times of eq. 9 (`sample_times`). Extra
    keyword arguments (render_mode, sh_degree, covars, eps2d, near_plane, ...) go to the rasterizer,
    `motiongs.render.rasterization` unless `rasterizer` names another function with its signature
    (tests pass the float64 oracle `motiongs.reference.rasterization`).
    """
    if viewmat_start.shape != (4, 4) or viewmat_end.shape != (4, 4):
        raise ValueError(f"render_blurred: viewmats must be [4, 4], got {list(viewmat_start.shape)}, "
                         f"{list(viewmat_end.shape)}")
    n = int(n_samples)
    times = sample_times(n, dtype=viewmat_start.dtype, device=viewmat_start.device)
    if backgrounds is not None:
        backgrounds = _per_subframe(backgrounds, n, "backgrounds", (backgrounds.shape[-1],))
    exposure = (subframe_viewmats(viewmat_start, viewmat_end, times), times, covars2d_add)
    renders, _ = render_exposures(means, quats, scales, opacities, colors, [exposure], K, width, height,
                                  backgrounds=backgrounds, weights=weights, rasterizer=rasterizer, **raster_kwargs)
    return renders[0]


_PER_CAMERA = ("means2d", "covars2d", "conics", "depths", "radii", "n_touched")  # meta entries [C, ...]


def render_exposures(
    means: torch.Tensor,  # [N, 3]
    quats: torch.Tensor | None,  # [N, 4] wxyz (None when covars= is given)
    scales: torch.Tensor | None,  # [N, 3]
    opacities: torch.Tensor,  # [N]
    colors: torch.Tensor,  # [N, X] or SH coefficients [N, K, 3] (with sh_degree=)
    exposures: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]],
    K: torch.Tensor,  # [3, 3] shared by all exposures, or [E, 3, 3] one per exposure
    width: int,
    height: int,
    *,
    backgrounds: torch.Tensor | None = None,  # [C, X] for all C sub-frames together, or None
    weights: str = "equal",  # the sub-frames' weights in each exposure's image (`sample_weights`)
    rasterizer=None,
    **raster_kwargs,
) -> tuple[list[BlurredRender], dict]:
    """The sub-frames of several exposures in ONE rasterizer call (the window BA renders all its
    keyframes at once: one launch sequence and one host sync instead of one per keyframe).

    ``exposures``: per exposure (viewmats [n_k, 4, 4], times [n_k], covars2d_add [N, 2, 2] shared by
    its sub-frames, [n_k, N, 2, 2], or None). The poses may live on the host while the Gaussians are
    on a GPU: they are concatenated there and copied over once, and autograd brings their gradients
    back the same way. Returns one BlurredRender per exposure (its meta sliced to its sub-frames)
    and the rasterizer's meta for all C = sum n_k cameras (the mapper reads the means2d gradients
    from it)."""
    counts = [int(v.shape[0]) for v, _, _ in exposures]
    n_cams, n_gauss = sum(counts), means.shape[0]
    if K.shape == (3, 3):
        Ks = K.to(means.device)[None].expand(n_cams, 3, 3)
    elif K.shape == (len(exposures), 3, 3):  # (expand + cat: no counts tensor to copy over each call)
        Ks = torch.cat([k.expand(n, 3, 3) for k, n in zip(K.to(means.device), counts)])
    else:
        raise ValueError(f"render_exposures: K must be [3, 3] or [{len(exposures)}, 3, 3], got {list(K.shape)}")
    # non_blocking: a host-to-device copy from pageable memory is staged at once and waits for nothing
    viewmats = torch.cat([v for v, _, _ in exposures]).to(means.device, non_blocking=True)  # [C, 4, 4]
    adds = [_per_subframe(a, n, "covars2d_add", (n_gauss, 2, 2)) for (_, _, a), n in zip(exposures, counts)]
    covars2d_add = None
    if any(a is not None for a in adds):
        covars2d_add = torch.cat([a if a is not None else means.new_zeros(n, n_gauss, 2, 2)
                                  for a, n in zip(adds, counts)])  # [C, N, 2, 2]
    rasterize = render.rasterization if rasterizer is None else rasterizer
    subframes, alphas, meta = rasterize(
        means, quats, scales, opacities, colors, viewmats, Ks, width, height, covars2d_add=covars2d_add,
        backgrounds=backgrounds, **raster_kwargs,
    )
    renders, a = [], 0
    for (_, times, _), n in zip(exposures, counts):
        part = {**meta, "n_cameras": n, **{k: meta[k][a:a + n] for k in _PER_CAMERA}}
        sub = subframes[a:a + n]
        if weights == "equal":  # eq. 1 as written (and the exact mean the tests hold it to)
            w, image = None, sub.mean(0)
        else:
            w = sample_weights(n, weights, dtype=sub.dtype, device=sub.device)
            image = torch.einsum("n,nhwc->hwc", w, sub)
        renders.append(BlurredRender(image, sub, alphas[a:a + n], part, times, viewmats[a:a + n], weights=w))
        a += n
    return renders, meta
