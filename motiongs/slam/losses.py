"""Image losses shared by the tracker and the mapper: Charbonnier photometric term (paper eq. 11),
the low-information pixel mask, affine brightness, and the isotropy regulariser (MonoGS)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

# Scharr derivative kernel (x direction); its transpose is the y kernel. Normalised by 32 so a unit step
# gives a unit gradient.
_SCHARR = torch.tensor([[-3.0, 0.0, 3.0], [-10.0, 0.0, 10.0], [-3.0, 0.0, 3.0]]) / 32.0


def charbonnier(x: torch.Tensor, eps: float) -> torch.Tensor:
    """rho(x) = sqrt(x^2 + eps^2), a smooth L1."""
    return torch.sqrt(x * x + eps * eps)


def apply_brightness(render: torch.Tensor, ab: torch.Tensor) -> torch.Tensor:
    """Per-frame affine brightness e^a C + b. render [..., H, W, 3], ab [2] = (a, b)."""
    return torch.exp(ab[0]) * render + ab[1]


def photometric_loss(render: torch.Tensor, image: torch.Tensor, weight: torch.Tensor, eps: float) -> torch.Tensor:
    """Weighted mean Charbonnier residual. render, image [H, W, 3]; weight [H, W] (0 = ignored)."""
    rho = charbonnier(render - image, eps).mean(-1)  # [H, W]
    return (weight * rho).sum() / weight.sum().clamp_min(1e-9)


def image_gradient(image: torch.Tensor) -> torch.Tensor:
    """Scharr gradient magnitude of the luminance. image [H, W, 3] -> [H, W]."""
    gray = image.mean(-1)[None, None]  # [1, 1, H, W]
    k = _SCHARR.to(image)
    gx = F.conv2d(F.pad(gray, (1, 1, 1, 1), mode="replicate"), k[None, None])
    gy = F.conv2d(F.pad(gray, (1, 1, 1, 1), mode="replicate"), k.T[None, None])
    return torch.sqrt(gx * gx + gy * gy)[0, 0]


def information_mask(image: torch.Tensor, rgb_boundary: float, grad_factor: float, block: int,
                     min_grad: float = 1e-3) -> torch.Tensor:
    """Pixels that constrain the pose: not dark (RGB sum above rgb_boundary) and with an image gradient
    above grad_factor x the median gradient of their block x block tile (so every image region keeps
    its strongest edges, MonoGS-style) and above min_grad (a flat block's median is ~0, and rounding
    noise must not pass). image [H, W, 3] -> [H, W] bool."""
    h, w = image.shape[:2]
    grad = image_gradient(image)
    thresh = torch.empty_like(grad)
    for y0 in range(0, h, block):
        for x0 in range(0, w, block):
            tile = grad[y0:y0 + block, x0:x0 + block]
            thresh[y0:y0 + block, x0:x0 + block] = grad_factor * tile.median()
    return (image.sum(-1) > rgb_boundary) & (grad > thresh.clamp_min(min_grad))


def isotropy_loss(scales: torch.Tensor) -> torch.Tensor:
    """Mean |s - mean(s)| over the three axes: discourages needle-like Gaussians (MonoGS). scales [N, 3]."""
    if len(scales) == 0:
        return scales.sum()
    return (scales - scales.mean(-1, keepdim=True)).abs().mean()
