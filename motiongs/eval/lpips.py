"""LPIPS (Zhang et al. 2018, v0.1, AlexNet backbone) in plain torch, with weights that load offline.

The weights (torchvision's ImageNet AlexNet features and the LPIPS v0.1 linear layers) ship as
`weights/lpips_alex.npz`, made once by `tools/convert_lpips.py` and read without pickle. Distance:
scale the [-1, 1] inputs, take the five ReLU outputs of AlexNet, normalise each feature vector over
channels, square the differences, weight channels by the linear layer, average over space, sum over
layers. 0 means identical.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from motiongs.errors import MotionGSError

WEIGHTS = Path(__file__).with_name("weights") / "lpips_alex.npz"
# LPIPS's input scaling layer: (x - shift) / scale on [-1, 1] images
SHIFT = (-0.030, -0.088, -0.188)
SCALE = (0.458, 0.448, 0.450)
# torchvision AlexNet features: (index, stride, padding, max-pool before it) of the five convolutions
CONVS = ((0, 4, 2, False), (3, 1, 2, True), (6, 1, 1, True), (8, 1, 1, False), (10, 1, 1, False))
NORM_EPS = 1e-10
MIN_SIZE = 31  # px: smaller images leave AlexNet's deepest feature maps empty

_cache: dict = {}


class LPIPSUnavailable(MotionGSError):
    """The LPIPS weight file is missing or unreadable."""


def load_weights(path: Path | None = None, device: torch.device | str = "cpu",
                 dtype: torch.dtype = torch.float32) -> dict[str, torch.Tensor]:
    """The LPIPS arrays (default: WEIGHTS) as tensors on device, cached per path, device and dtype."""
    path = WEIGHTS if path is None else path
    key = (str(path), str(device), dtype)
    if key not in _cache:
        if not Path(path).is_file():
            raise LPIPSUnavailable(
                f"{path}: LPIPS weights not found; create them with tools/convert_lpips.py (see its docstring)"
            )
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: torch.from_numpy(z[k].astype(np.float32)) for k in z.files}
        except (OSError, ValueError) as e:
            raise LPIPSUnavailable(f"{path}: not a readable LPIPS weight file ({e})") from None
        needed = [f"features.{i}.{p}" for i, *_ in CONVS for p in ("weight", "bias")]
        missing = [k for k in needed + [f"lin{j}.weight" for j in range(5)] if k not in arrays]
        if missing:
            raise LPIPSUnavailable(f"{path}: LPIPS weight file lacks {', '.join(missing)}")
        _cache[key] = {k: v.to(device=device, dtype=dtype) for k, v in arrays.items()}
    return _cache[key]


def available(path: Path | None = None) -> bool:
    return Path(WEIGHTS if path is None else path).is_file()


def alexnet_features(x: torch.Tensor, w: dict[str, torch.Tensor]) -> list[torch.Tensor]:
    """x: [B, 3, H, W] scaled input. Returns the five ReLU outputs [B, C_l, H_l, W_l]."""
    feats = []
    for idx, stride, pad, pool in CONVS:
        if pool:
            x = F.max_pool2d(x, kernel_size=3, stride=2)
        x = F.relu(F.conv2d(x, w[f"features.{idx}.weight"], w[f"features.{idx}.bias"], stride=stride, padding=pad))
        feats.append(x)
    return feats


def lpips_per_image(img: torch.Tensor, gt: torch.Tensor, weights: Path | None = None) -> torch.Tensor:
    """LPIPS-Alex distance of each image pair. img, gt: [B, H, W, 3] or [H, W, 3] in [0, 1]. Returns [B].

    Runs in float64 for float64 input, else in float32 with TF32 convolutions off (cuDNN's default
    TF32 would make the score depend on the card by ~1e-2).
    Images smaller than 31 x 31 pixels leave AlexNet's deepest layers empty and are refused.
    """
    if img.shape != gt.shape:
        raise ValueError(f"image and ground truth differ in shape: {tuple(img.shape)} vs {tuple(gt.shape)}")
    if img.dim() == 3:
        img, gt = img[None], gt[None]
    if img.dim() != 4 or img.shape[-1] != 3:
        raise ValueError(f"expected [B, H, W, 3] images, got {tuple(img.shape)}")
    if min(img.shape[1:3]) < MIN_SIZE:
        raise ValueError(f"LPIPS needs images of at least {MIN_SIZE} x {MIN_SIZE} pixels, got {tuple(img.shape[1:3])}")
    dtype = torch.float64 if img.dtype == torch.float64 else torch.float32
    w = load_weights(weights, img.device, dtype)
    shift = torch.tensor(SHIFT, device=img.device, dtype=dtype).view(1, 3, 1, 1)
    scale = torch.tensor(SCALE, device=img.device, dtype=dtype).view(1, 3, 1, 1)
    prep = lambda z: ((2.0 * z.to(dtype).permute(0, 3, 1, 2) - 1.0) - shift) / scale  # [B, 3, H, W]
    tf32 = torch.backends.cudnn.allow_tf32
    torch.backends.cudnn.allow_tf32 = False
    try:
        fa, fb = alexnet_features(prep(img), w), alexnet_features(prep(gt), w)
        total = torch.zeros(img.shape[0], device=img.device, dtype=dtype)
        for j, (a, b) in enumerate(zip(fa, fb)):
            a = a / (a.pow(2).sum(1, keepdim=True).sqrt() + NORM_EPS)
            b = b / (b.pow(2).sum(1, keepdim=True).sqrt() + NORM_EPS)
            total = total + F.conv2d((a - b) ** 2, w[f"lin{j}.weight"]).mean(dim=(1, 2, 3))
    finally:
        torch.backends.cudnn.allow_tf32 = tf32
    return total


def lpips(img: torch.Tensor, gt: torch.Tensor, weights: Path | None = None) -> float:
    """Mean over the batch of per-image LPIPS-Alex."""
    return float(lpips_per_image(img, gt, weights).mean())
