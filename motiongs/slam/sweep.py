"""Dense plane-sweep depth of one view from a few others at known poses (the monocular start's structure).

The monocular start seeds frame 0 on a flat random plane, and the window BA does not learn its structure
even at the true poses (depth correlation -0.01 after six keyframes; docs/results-log.md section 1,
fifty-third session): a Gaussian's depth moves only by the parallax its gradient sees, a pixel or two
inside a blurred view, while its colour explains the residual at once. A plane sweep searches every depth
instead of following a gradient: for each of ``planes`` fronto-parallel planes of the reference camera
(uniform in inverse depth), every source image is warped into the reference view through that plane, and
each pixel keeps the depth whose warps agree best with it by zero-mean normalised cross-correlation
(ZNCC: blind to the gain and offset between two exposures) over a ``patch`` x ``patch`` window. Pixels
whose window is flat or whose best agreement is weak are marked unreliable (no depth is known there).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from motiongs.events.loss import luminance
from motiongs.slam.config import StartConfig

TUKEY_C = 4.685  # the biweight's cutoff in robust sigmas (95 % efficiency under Gaussian noise)


@dataclass
class SweepResult:
    depth: torch.Tensor  # [H, W] the best plane's depth (parabola-refined in inverse depth)
    score: torch.Tensor  # [H, W] its mean ZNCC over the sources that see the pixel, in [-1, 1]
    reliable: torch.Tensor  # [H, W] bool: textured window, seen by a source, score >= min_score


# The sweep matches Rec. 601 luma, not the event model's Rec. 709 luminance (events.loss.LUMA): neither is
# the right grey for matching, every sweep result in docs/ was measured with 601, and 709 was no better
# across the board (fifty-fifth session: 0.002-0.012 lower error at the true poses on the suite's three
# harsh sequences; a lower frame-0 depth correlation after a tiny A2 map on 9 of 12 small scenes).
MATCH_LUMA = (0.299, 0.587, 0.114)


def grey(image: torch.Tensor) -> torch.Tensor:
    """image [H, W, 3] -> [H, W] the sweep's grey (``MATCH_LUMA``)."""
    return luminance(image, MATCH_LUMA)


def _rays(K: torch.Tensor, H: int, W: int) -> torch.Tensor:
    """Each pixel centre's ray (x/z, y/z, 1) [H, W, 3] through K [3, 3] (on K's device and dtype)."""
    v, u = torch.meshgrid(torch.arange(H, device=K.device, dtype=K.dtype) + 0.5,
                          torch.arange(W, device=K.device, dtype=K.dtype) + 0.5, indexing="ij")
    return torch.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], torch.ones_like(u)], -1)


def _box(x: torch.Tensor, patch: int) -> torch.Tensor:
    """Windowed mean of x [B, H, W] over patch x patch (edges: the mean of what lies inside)."""
    return F.avg_pool2d(x[:, None], patch, stride=1, padding=patch // 2, count_include_pad=False)[:, 0]


def _zncc(ref: torch.Tensor, warped: torch.Tensor, patch: int, eps: float) -> torch.Tensor:
    """ZNCC of ref [H, W] with each warped [B, H, W] over patch windows -> [B, H, W]."""
    r = ref[None].expand_as(warped)
    mr, mw = _box(r, patch), _box(warped, patch)
    cov = _box(r * warped, patch) - mr * mw
    vr = (_box(r * r, patch) - mr * mr).clamp_min(0)
    vw = (_box(warped * warped, patch) - mw * mw).clamp_min(0)
    return cov / (vr * vw + eps).sqrt()


def plane_sweep(ref: torch.Tensor, sources: list[tuple[torch.Tensor, torch.Tensor]], K: torch.Tensor,
                near: float, far: float, planes: int = 64, patch: int = 7, min_texture: float = 0.02,
                min_score: float = 0.5, eps: float = 1e-6) -> SweepResult:
    """Depth of the reference view from the sources.

    ref [H, W] grey image; sources: (image [H, W] grey, ref_to_src [4, 4]: a reference camera point's
    coordinates in the source camera) pairs; K [3, 3] intrinsics (pixel centres at +0.5); depths searched
    in [near, far] (> 0); min_texture: the least standard deviation of a reliable reference window (image
    units); min_score: the least mean ZNCC of a reliable pixel."""
    if not sources:
        raise ValueError("plane_sweep needs at least one source view")
    if planes < 3:
        raise ValueError(f"plane_sweep needs at least 3 planes (a parabola through the best), got {planes}")
    if not 0 < near < far:
        raise ValueError(f"plane_sweep needs 0 < near < far, got near={near}, far={far}")
    H, W = ref.shape
    dev, dt = ref.device, ref.dtype
    K = K.to(dev, dt)
    rays = _rays(K, H, W)  # [H, W, 3]
    inv = torch.linspace(1.0 / far, 1.0 / near, planes, device=dev, dtype=dt)  # [D]
    points = rays[None] / inv[:, None, None, None]  # [D, H, W, 3] in the reference camera
    total = torch.zeros(planes, H, W, device=dev, dtype=dt)
    seen = torch.zeros(planes, H, W, device=dev, dtype=dt)
    for image, ref_to_src in sources:
        T = ref_to_src.to(dev, dt)
        p = points @ T[:3, :3].T + T[:3, 3]  # [D, H, W, 3]
        z = p[..., 2]
        front = z > eps
        zs = torch.where(front, z, torch.ones_like(z))
        px = K[0, 0] * p[..., 0] / zs + K[0, 2]
        py = K[1, 1] * p[..., 1] / zs + K[1, 2]
        inside = front & (px >= 0) & (px <= W) & (py >= 0) & (py <= H)
        grid = torch.stack([px / W * 2 - 1, py / H * 2 - 1], -1)  # align_corners=False: pixel centres at +0.5
        warped = F.grid_sample(image.to(dev, dt)[None, None].expand(planes, 1, H, W), grid, mode="bilinear",
                               padding_mode="border", align_corners=False)[:, 0]
        score = _zncc(ref, warped, patch, eps)
        total += torch.where(inside, score, torch.zeros_like(score))
        seen += inside.to(dt)
    mean = torch.where(seen > 0, total / seen.clamp_min(1), torch.full_like(total, -1.0))
    best = mean.argmax(0)  # [H, W]
    k = best.clamp(1, planes - 2)
    s0, s1, s2 = (mean.gather(0, (k + o)[None])[0] for o in (-1, 0, 1))
    curv = s0 - 2 * s1 + s2
    offset = torch.where(curv < -eps, 0.5 * (s0 - s2) / curv, torch.zeros_like(curv)).clamp(-0.5, 0.5)
    edge = (best == 0) | (best == planes - 1)  # the best plane at the range's end: no parabola around it
    step = inv[1] - inv[0]
    inv_best = inv[k] + torch.where(edge, torch.zeros_like(offset), offset) * step
    inv_best = torch.where(edge, inv[best], inv_best)
    score = mean.gather(0, best[None])[0]
    texture = (_box((ref * ref)[None], patch) - _box(ref[None], patch) ** 2).clamp_min(0).sqrt()[0]
    reliable = (texture >= min_texture) & (score >= min_score) & ~edge & (seen.amax(0) > 0)
    return SweepResult(1.0 / inv_best, score, reliable)


def filled(depth: torch.Tensor, reliable: torch.Tensor, sigma: float) -> torch.Tensor:
    """depth [H, W] where reliable [H, W], elsewhere the reliable pixels' inverse depth smoothed by a
    Gaussian of ``sigma`` pixels (normalised convolution); where none lies near, their median depth."""
    if not bool(reliable.any()):
        raise ValueError("no reliable pixel to fill from")
    w = reliable.to(depth.dtype)
    inv = torch.where(reliable, 1.0 / depth, torch.zeros_like(depth))
    radius = max(1, int(3 * sigma))
    x = torch.arange(-radius, radius + 1, device=depth.device, dtype=depth.dtype)
    g = torch.exp(-0.5 * (x / sigma) ** 2)
    blur = lambda img: F.conv2d(F.conv2d(img[None, None], g.view(1, 1, 1, -1), padding=(0, radius)),
                                g.view(1, 1, -1, 1), padding=(radius, 0))[0, 0]
    num, den = blur(inv), blur(w)
    median_inv = 1.0 / depth[reliable].median()
    smooth = torch.where(den > 1e-3 * float(g.sum()) ** 2, num / den.clamp_min(1e-12), median_inv)
    return torch.where(reliable, depth, 1.0 / smooth)


def median_filtered(depth: torch.Tensor, window: int) -> torch.Tensor:
    """depth [H, W] through a window x window median (edges replicated); window <= 1 returns it as it is."""
    if window <= 1:
        return depth
    p = window // 2
    x = F.pad(depth[None, None], (p, p, p, p), mode="replicate")
    patches = x.unfold(2, window, 1).unfold(3, window, 1)  # [1, 1, H, W, window, window]
    return patches.reshape(*depth.shape, -1).median(-1).values


def fit_plane(depth: torch.Tensor, reliable: torch.Tensor, K: torch.Tensor, tolerance: float,
              iters: int = 10) -> tuple[torch.Tensor, float]:
    """The 3D plane that best explains the reliable depths of depth [H, W] (K [3, 3]): a plane n . X = d seen
    from the camera has inverse depth linear in the ray (x/z, y/z, 1), so it is fitted there by least squares
    reweighted against outliers (Tukey's biweight: far residuals get no weight at all). Returns (the plane's depth
    [H, W], the share of the reliable depths within ``tolerance`` relative deviation of it: its inliers).
    Fewer than 3 reliable pixels, or a plane behind the camera somewhere in the view (inverse depth <= 0),
    give a share of 0."""
    A = _rays(K.to(depth.device, depth.dtype), *depth.shape)  # [H, W, 3]
    dt = depth.dtype
    X, y = A[reliable], 1.0 / depth[reliable]
    if len(y) < 3:
        return depth, 0.0
    w = torch.ones_like(y)
    for _ in range(iters):
        coef = torch.linalg.lstsq(X * w[:, None], (y * w)[:, None]).solution[:, 0]
        res = (X @ coef - y).abs()
        cutoff = TUKEY_C * 1.4826 * res.median() + 1e-12  # Tukey's biweight at its usual 4.685 robust sigmas
        w = (1 - (res / cutoff) ** 2).clamp_min(0)  # the square root of the biweight: lstsq squares it
    inv = A @ coef
    if not bool((inv > 0).all()):
        return depth, 0.0
    plane = 1.0 / inv
    deviation = (depth[reliable] - plane[reliable]).abs() / plane[reliable]
    return plane, float((deviation < tolerance).to(dt).mean())


def start_depth(st: StartConfig, depth_scale: float, ref: torch.Tensor,
                sources: list[tuple[torch.Tensor, torch.Tensor]], K: torch.Tensor) -> tuple[torch.Tensor | None, dict]:
    """`StartConfig`'s depth for the reference view: the sweep of ref [H, W] (grey) against ``sources``
    (`plane_sweep`'s) over st.sweep_near..sweep_far x ``depth_scale`` (the start's mapping.init_depth_mean),
    then `depth_from_sweep`."""
    return depth_from_sweep(st, start_sweep(st, depth_scale, ref, sources, K), K)


def start_sweep(st: StartConfig, depth_scale: float, ref: torch.Tensor,
                sources: list[tuple[torch.Tensor, torch.Tensor]], K: torch.Tensor) -> SweepResult:
    """`plane_sweep` with `StartConfig`'s settings, depths over st.sweep_near..sweep_far x ``depth_scale``."""
    return plane_sweep(ref, sources, K, st.sweep_near * depth_scale, st.sweep_far * depth_scale, st.sweep_planes,
                       st.sweep_patch, st.sweep_min_texture, st.sweep_min_score)


def depth_from_sweep(st: StartConfig, res: SweepResult, K: torch.Tensor) -> tuple[torch.Tensor | None, dict]:
    """The start's depth [H, W] from a sweep: filled, median-filtered, or one plane where
    st.sweep_plane_inliers says so; None where no pixel was reliable. Also what it found: reliable share,
    plane inliers, whether the plane."""
    info = {"reliable": float(res.reliable.float().mean())}
    if not bool(res.reliable.any()):
        return None, info
    depth = median_filtered(filled(res.depth, res.reliable, st.sweep_fill_sigma * res.depth.shape[1]),
                            st.sweep_median)
    plane, inliers = fit_plane(res.depth, res.reliable, K, st.sweep_plane_tolerance)
    flat = st.sweep_plane_inliers > 0 and inliers >= st.sweep_plane_inliers
    return (plane if flat else depth), {**info, "plane_inliers": inliers, "plane": flat}
