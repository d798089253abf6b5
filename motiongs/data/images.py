"""Image and depth files: PNG (8/16-bit) of linear intensity in, float32 [H, W, 3] in [0, 1] out.

Sequences store *linear* intensity (blur averages in linear space, DESIGN §2), so no sRGB curve is
applied on write. Files of other origins may be read with ``encoding="srgb"`` to undo the sRGB curve.
Grayscale files (ECD's DAVIS frames) are replicated to 3 channels.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from motiongs.errors import DataError

ENCODINGS = ("linear", "srgb")
BIT_DEPTHS = (8, 16)


def srgb_to_linear(v: np.ndarray) -> np.ndarray:
    """Inverse sRGB transfer curve (IEC 61966-2-1), elementwise on values in [0, 1]."""
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(np.float32)


def load_image(path: str | Path, *, encoding: str = "linear") -> np.ndarray:  # [H, W, 3] float32
    """Read an image file as float32 [H, W, 3] in [0, 1]; integer files are divided by their maximum
    code (255 or 65535), float files (EXR/TIFF) are taken as they are."""
    path = Path(path)
    if encoding not in ENCODINGS:
        raise DataError(path, f"unknown image encoding {encoding!r} (expected one of {ENCODINGS})")
    if not path.is_file():
        raise DataError(path, "image file not found")
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise DataError(path, "not a readable image file")
    if raw.dtype == np.uint8:
        img = raw.astype(np.float32) / 255.0
    elif raw.dtype == np.uint16:
        img = raw.astype(np.float32) / 65535.0
    elif raw.dtype in (np.float32, np.float64):
        img = raw.astype(np.float32)
    else:
        raise DataError(path, f"unsupported pixel type {raw.dtype}")
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    elif img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    elif img.shape[2] in (3, 4):
        img = np.ascontiguousarray(img[:, :, 2::-1])  # BGR(A) -> RGB, alpha dropped
    else:
        raise DataError(path, f"unsupported channel count {img.shape[2]}")
    if encoding == "srgb":
        img = srgb_to_linear(np.clip(img, 0.0, 1.0))
    return img


def _as_hw3(image: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(image, dtype=np.float32)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"{what} must be [H, W, 3] (or [H, W]), got shape {tuple(a.shape)}")
    if not np.isfinite(a).all():
        raise ValueError(f"{what} contains NaN or infinity")
    return a


def save_image(path: str | Path, image: np.ndarray, *, bit_depth: int = 16) -> None:
    """Write float [H, W, 3] (or [H, W]) linear intensity as an 8- or 16-bit PNG, no transfer curve.
    Values outside [0, 1] saturate, as on a sensor."""
    if bit_depth not in BIT_DEPTHS:
        raise ValueError(f"bit_depth must be one of {BIT_DEPTHS}, got {bit_depth}")
    a = _as_hw3(image, "image")
    code = 255 if bit_depth == 8 else 65535
    q = np.rint(np.clip(a, 0.0, 1.0) * code).astype(np.uint8 if bit_depth == 8 else np.uint16)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.ascontiguousarray(q[:, :, ::-1])):
        raise DataError(path, "could not write image")


def save_depth(path: str | Path, depth: np.ndarray) -> None:
    """Write float32 [H, W] depth in metres as .npy (exact; 0 = no depth)."""
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[:, :, 0]
    if d.ndim != 2:
        raise ValueError(f"depth must be [H, W], got shape {tuple(d.shape)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, d)


def load_depth(path: str | Path, *, depth_scale: float = 1000.0) -> np.ndarray:  # [H, W] float32 metres
    """Read a depth map: .npy float metres, or a 16-bit PNG of ``depth_scale`` units per metre
    (1000 = millimetres; TUM RGB-D uses 5000)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "depth file not found")
    if path.suffix == ".npy":
        try:
            d = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as e:
            raise DataError(path, f"not a readable .npy array ({e})") from None
        d = np.asarray(d, dtype=np.float32)
    else:
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise DataError(path, "not a readable depth image")
        if raw.dtype != np.uint16:
            raise DataError(path, f"depth PNG must be 16-bit, got {raw.dtype}")
        d = raw.astype(np.float32) / float(depth_scale)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[:, :, 0]
    if d.ndim != 2:
        raise DataError(path, f"depth must be a 2-D array, got shape {tuple(d.shape)}")
    if not np.isfinite(d).all() or (d < 0).any():
        raise DataError(path, "depth contains NaN, infinity or negative values")
    return d
