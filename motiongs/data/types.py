"""Sequence and frame types shared by the readers, the simulator and the SLAM system."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from motiongs.data.tum import Trajectory
from motiongs.events.stream import EventStream


@dataclass
class Calibration:
    """OpenCV pinhole intrinsics (+ optional radial-tangential distortion k1 k2 p1 p2 k3)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))  # [5]

    @property
    def K(self) -> np.ndarray:  # [3, 3]
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distorted(self) -> bool:
        return bool(np.any(self.dist != 0))


@dataclass
class Frame:
    """One (possibly blurred) frame and its exposure window [t_start, t_end] in seconds."""

    index: int
    t: float  # timestamp as listed in images.txt
    t_start: float
    t_end: float
    image_path: Path
    sharp_path: Path | None = None  # ground-truth sharp image at mid-exposure, if any
    depth_path: Path | None = None  # ground-truth depth (metres) at mid-exposure, if any

    @property
    def exposure(self) -> float:
        return self.t_end - self.t_start

    @property
    def t_mid(self) -> float:
        return 0.5 * (self.t_start + self.t_end)


@dataclass
class Sequence:
    """A recording: frames with exposures, events, optional ground truth, and free-form metadata."""

    root: Path
    calib: Calibration
    frames: list[Frame]
    events: EventStream | None = None
    groundtruth: Trajectory | None = None  # camera-to-world
    meta: dict = field(default_factory=dict)
    events_path: Path | None = None  # the events file (set even when read with load_events=False)

    def __len__(self) -> int:
        return len(self.frames)
