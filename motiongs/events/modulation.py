"""Spatial kernel modulation (paper eqs. 5-7): the motion-aligned prior covariance, L_shape, and the
2D blur covariance addend the rasterizer takes (``covars2d_add``). Choices are argued in docs/method.md:

- the stretch kappa^2 sigma_perp^2 lies ALONG the motion direction u = (cos phi, sin phi) (eq. 5 as
  printed, diag(sigma^2, kappa^2 sigma^2) with R(phi), would put it across the motion);
- sigma_perp^2 is the Gaussian's own minor-axis variance (``sigma_perp_mode="minor_axis"``), or the
  fixed ``cfg.sigma_perp`` pixels (``"fixed"``);
- the addend is recomputed every frame from that exposure's events (not a persistent parameter).

The prior and the addend are measurements (no gradient); L_shape is differentiable in its first argument.
"""

from __future__ import annotations

import torch

from motiongs.errors import ConfigError
from motiongs.events.associate import MotionStats
from motiongs.slam.config import EventConfig


def minor_variance(covars2d: torch.Tensor) -> torch.Tensor:
    """Smallest eigenvalue of each symmetric 2x2 covariance, clamped at 0."""
    # covars2d [..., 2, 2] -> [...]
    a, c = covars2d[..., 0, 0], covars2d[..., 1, 1]
    b = 0.5 * (covars2d[..., 0, 1] + covars2d[..., 1, 0])
    major = 0.5 * (a + c) + torch.sqrt((0.25 * (a - c) ** 2 + b * b).clamp_min(0))
    # det / major avoids the cancellation of half-trace - root for elongated ellipses
    return torch.where(major > 0, (a * c - b * b) / major.clamp_min(1e-30), torch.zeros_like(major)).clamp_min(0)


def _sigma_perp2(covars2d: torch.Tensor, cfg: EventConfig) -> torch.Tensor:
    # covars2d [N, 2, 2] -> [N]
    if cfg.sigma_perp_mode == "minor_axis":
        return minor_variance(covars2d)
    if cfg.sigma_perp_mode == "fixed":
        return torch.full(covars2d.shape[:-2], cfg.sigma_perp**2, dtype=covars2d.dtype, device=covars2d.device)
    raise ConfigError(f"events.sigma_perp_mode must be 'minor_axis' or 'fixed', got {cfg.sigma_perp_mode!r}")


def _motion_axis(stats: MotionStats, like: torch.Tensor) -> torch.Tensor:
    """u u^T of the unit motion direction (cos phi, sin phi)."""
    # -> [N, 2, 2]
    phi = stats.phi.to(like)
    u = torch.stack([torch.cos(phi), torch.sin(phi)], -1)
    return u[..., :, None] * u[..., None, :]


@torch.no_grad()
def spatial_prior(stats: MotionStats, covars2d: torch.Tensor, cfg: EventConfig) -> torch.Tensor:
    """Eq. 5 with the stretch along phi: R(phi) diag(kappa^2 sigma_perp^2, sigma_perp^2) R(phi)^T,
    kappa = 1 + beta nu. Gaussians without events (nu = 0) get the isotropic sigma_perp^2 I."""
    # covars2d [N, 2, 2] -> [N, 2, 2]
    s2 = _sigma_perp2(covars2d.detach(), cfg)[..., None, None]
    kappa = 1.0 + cfg.beta * stats.nu.to(covars2d)
    uu = _motion_axis(stats, covars2d)
    eye = torch.eye(2, dtype=covars2d.dtype, device=covars2d.device)
    return s2 * (kappa[..., None, None] ** 2 * uu + (eye - uu))


def shape_loss(covars2d_hat: torch.Tensor, prior: torch.Tensor, visible: torch.Tensor | None = None) -> torch.Tensor:
    """Eq. 6: mean over visible Gaussians of ||Sigma_hat - Sigma_prior||_F^2 (pixels^4).
    Zero (with a zero gradient) when nothing is visible."""
    # covars2d_hat [..., N, 2, 2], prior [..., N, 2, 2], visible [..., N] bool
    sq = ((covars2d_hat - prior.detach()) ** 2).sum((-1, -2))  # [..., N]
    if visible is None:
        return sq.mean() if sq.numel() else sq.sum()
    w = visible.to(sq)
    return (sq * w).sum() / w.sum().clamp_min(1.0)


@torch.no_grad()
def blur_streak(stats: MotionStats, covars2d: torch.Tensor, cfg: EventConfig, n_subframes: int = 1) -> torch.Tensor:
    """The measured streak variance (px^2, unbounded) along the motion of each Gaussian: the part of the
    prior that is motion, (kappa^2 - 1) sigma_perp^2, divided by (n_subframes - 1)^2 when the exposure
    integral already renders ``n_subframes`` poses (each sub-frame then only needs the streak between
    neighbouring samples)."""
    # covars2d [N, 2, 2] -> [N]
    if n_subframes < 1:
        raise ValueError(f"n_subframes must be >= 1, got {n_subframes}")
    s2 = _sigma_perp2(covars2d.detach(), cfg)
    kappa = 1.0 + cfg.beta * stats.nu.to(covars2d)
    return (kappa**2 - 1.0) * s2 / max(n_subframes - 1, 1) ** 2


def motion_axis(stats: MotionStats, like: torch.Tensor) -> torch.Tensor:
    """u u^T [N, 2, 2] of each Gaussian's motion direction u = (cos phi, sin phi)."""
    return _motion_axis(stats, like)


def bounded_addend(streak: torch.Tensor, axis: torch.Tensor, cfg: EventConfig) -> torch.Tensor:
    """Delta-Sigma (eq. 7) in the image plane from a streak variance [N] along ``axis`` [N, 2, 2]:
    b_max tanh(b / b_max) u u^T, bounded by ``cfg.max_blur_var`` (the paper's "bounded via activation
    functions"). Differentiable in ``streak``; positive semi-definite, rank 1."""
    if not cfg.max_blur_var > 0:
        raise ConfigError(f"events.max_blur_var must be > 0, got {cfg.max_blur_var}")
    bound = cfg.max_blur_var * torch.tanh(streak.clamp_min(0) / cfg.max_blur_var)
    return bound[..., None, None] * axis


@torch.no_grad()
def blur_covariance_addend(stats: MotionStats, covars2d: torch.Tensor, cfg: EventConfig,
                           n_subframes: int = 1) -> torch.Tensor:
    """The measured Delta-Sigma: ``bounded_addend`` of ``blur_streak`` along the motion axis. The same
    addend serves every sub-frame: expand it to [C, N, 2, 2] for ``covars2d_add``."""
    # covars2d [N, 2, 2] -> [N, 2, 2]
    return bounded_addend(blur_streak(stats, covars2d, cfg, n_subframes), _motion_axis(stats, covars2d), cfg)
