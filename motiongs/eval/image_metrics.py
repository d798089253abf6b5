"""PSNR and SSIM of rendered images against ground truth, as the 3DGS / MonoGS evaluations compute them.

Images are float `[H, W, 3]` (or batches `[B, H, W, 3]`) in [0, 1], compared as stored (our images are
linear intensity). Batches are scored per image, then averaged: a pooled batch MSE gives other numbers.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

SSIM_WINDOW = 11  # 3DGS: 11 x 11 Gaussian window
SSIM_SIGMA = 1.5
SSIM_C1 = 0.01 ** 2  # (K1 L)^2 with L = 1
SSIM_C2 = 0.03 ** 2


def _batched(img: torch.Tensor, gt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    if img.shape != gt.shape:
        raise ValueError(f"image and ground truth differ in shape: {tuple(img.shape)} vs {tuple(gt.shape)}")
    if img.dim() == 3:
        img, gt = img[None], gt[None]
    if img.dim() != 4:
        raise ValueError(f"expected [H, W, C] or [B, H, W, C] images, got {tuple(img.shape)}")
    return img, gt


def psnr_per_image(img: torch.Tensor, gt: torch.Tensor, gt_positive_only: bool = False) -> torch.Tensor:
    """PSNR in dB of each image (peak 1). img, gt: [B, H, W, C] or [H, W, C]. Returns [B].

    gt_positive_only: the MSE runs over the values where gt > 0 (MonoGS's choice, which ignores the
    black parts of its ground truth), instead of over all pixels.
    """
    img, gt = _batched(img, gt)
    sq = (img.double() - gt.double()) ** 2  # [B, H, W, C]
    if gt_positive_only:
        mask = (gt > 0).double()
        mse = (sq * mask).flatten(1).sum(1) / mask.flatten(1).sum(1).clamp_min(1.0)
    else:
        mse = sq.flatten(1).mean(1)
    return -10.0 * torch.log10(mse.clamp_min(1e-20))  # identical images: 200 dB, not inf


def psnr(img: torch.Tensor, gt: torch.Tensor, gt_positive_only: bool = False) -> float:
    """Mean over the batch of per-image PSNR (dB)."""
    return float(psnr_per_image(img, gt, gt_positive_only).mean())


def gaussian_1d(size: int = SSIM_WINDOW, sigma: float = SSIM_SIGMA, dtype=torch.float32, device=None) -> torch.Tensor:
    """[size] normalised Gaussian taps, centred on size // 2."""
    x = torch.arange(size, dtype=torch.float64) - size // 2
    g = torch.exp(-(x ** 2) / (2.0 * sigma ** 2))
    return (g / g.sum()).to(dtype=dtype, device=device)


def gaussian_window(size: int = SSIM_WINDOW, sigma: float = SSIM_SIGMA, dtype=torch.float32,
                    device=None) -> torch.Tensor:
    """[size, size] window of 3DGS, the outer product of the 1D taps."""
    g = gaussian_1d(size, sigma, dtype, device)
    return torch.outer(g, g)


def ssim_map(img: torch.Tensor, gt: torch.Tensor, window: int = SSIM_WINDOW, sigma: float = SSIM_SIGMA) -> torch.Tensor:
    """The SSIM map of 3DGS: Gaussian-weighted local statistics, zero padding. Returns [B, C, H, W].

    The 2D window is separable, so it runs as a row then a column pass: the same sums as the 11 x 11
    convolution of 3DGS up to rounding, 5x fewer taps (float64 on a CPU: seconds instead of a minute).
    """
    img, gt = _batched(img, gt)
    x = img.permute(0, 3, 1, 2)  # [B, C, H, W]
    y = gt.permute(0, 3, 1, 2).to(x.dtype)
    C, r = x.shape[1], window // 2
    g = gaussian_1d(window, sigma, x.dtype, x.device)
    g_row = g.view(1, 1, 1, window).expand(C, 1, 1, window)
    g_col = g.view(1, 1, window, 1).expand(C, 1, window, 1)
    blur = lambda z: F.conv2d(F.conv2d(z, g_row, padding=(0, r), groups=C), g_col, padding=(r, 0), groups=C)
    mu_x, mu_y = blur(x), blur(y)
    var_x = blur(x * x) - mu_x ** 2
    var_y = blur(y * y) - mu_y ** 2
    cov = blur(x * y) - mu_x * mu_y
    num = (2 * mu_x * mu_y + SSIM_C1) * (2 * cov + SSIM_C2)
    den = (mu_x ** 2 + mu_y ** 2 + SSIM_C1) * (var_x + var_y + SSIM_C2)
    return num / den


def ssim_per_image(img: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """SSIM of each image: the mean of its map over channels and pixels. Returns [B]."""
    return ssim_map(img, gt).flatten(1).mean(1)


def ssim(img: torch.Tensor, gt: torch.Tensor) -> float:
    """Mean over the batch of per-image SSIM."""
    return float(ssim_per_image(img, gt).mean())
