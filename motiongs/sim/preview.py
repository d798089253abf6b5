"""The preview image written with each sequence: blurred | sharp | event frame, side by side."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from motiongs.events.stream import EventStream


def event_frame(events: EventStream) -> np.ndarray:  # [H, W, 3] float32 display colours
    """Polarity sum per pixel: grey where none, red for net positive, blue for net negative."""
    acc = np.zeros(events.height * events.width)
    np.add.at(acc, events.y.astype(np.int64) * events.width + events.x, events.p.astype(np.float64))
    acc = acc.reshape(events.height, events.width)
    s = np.clip(np.abs(acc) / 3.0, 0.0, 1.0)
    img = np.full((events.height, events.width, 3), 0.5, dtype=np.float32)
    pos, neg = acc > 0, acc < 0
    img[pos] = (0.5 + 0.5 * s[pos, None]) * np.array([1.0, 0.2, 0.2]) + (1 - s[pos, None]) * 0.0
    img[neg] = (0.5 + 0.5 * s[neg, None]) * np.array([0.2, 0.3, 1.0])
    return img


def write_preview(path: str | Path, blurred: np.ndarray, sharp: np.ndarray, events: EventStream) -> Path:
    """blurred, sharp [H, W, 3] linear in [0, 1]; written as an 8-bit sRGB-like PNG for viewing."""
    shown = [np.clip(blurred, 0, 1) ** (1 / 2.2), np.clip(sharp, 0, 1) ** (1 / 2.2), event_frame(events)]
    gap = np.ones((blurred.shape[0], 4, 3), dtype=np.float32)
    row = np.concatenate([shown[0], gap, shown[1], gap, shown[2]], axis=1)
    path = Path(path)
    cv2.imwrite(str(path), (row[..., ::-1] * 255 + 0.5).astype(np.uint8))
    return path
