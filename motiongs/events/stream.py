"""The event stream type: columns of (x, y, t, p), sorted by time, sliced by exposure window."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class EventStream:
    """Events of one sensor. Pixel (x, y) sits at (x + 0.5, y + 0.5) on the image plane.

    Invariants (readers guarantee them): t sorted non-decreasing, 0 <= x < width, 0 <= y < height,
    p in {-1, +1}.
    """

    x: np.ndarray  # [M] int32
    y: np.ndarray  # [M] int32
    t: np.ndarray  # [M] float64 seconds, sorted
    p: np.ndarray  # [M] int8 in {-1, +1}
    width: int
    height: int

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self) else 0.0

    def window(self, t0: float, t1: float) -> slice:
        """Index range of events with t0 <= t <= t1 (both ends included), by binary search: O(log M)."""
        i0 = int(np.searchsorted(self.t, t0, side="left"))
        i1 = int(np.searchsorted(self.t, t1, side="right"))
        return slice(i0, max(i0, i1))

    def slice(self, t0: float, t1: float) -> EventStream:
        s = self.window(t0, t1)
        return EventStream(self.x[s], self.y[s], self.t[s], self.p[s], self.width, self.height)

    def to_torch(self, device: torch.device | str, t_ref: float | None = None) -> dict[str, torch.Tensor]:
        """Columns as tensors on ``device``. Times become float32 seconds relative to ``t_ref``
        (default: the first event), so GPU kernels keep microsecond precision on long recordings."""
        t_ref = float(self.t[0]) if t_ref is None and len(self) else (t_ref or 0.0)
        return {
            "x": torch.as_tensor(self.x, dtype=torch.int32, device=device),
            "y": torch.as_tensor(self.y, dtype=torch.int32, device=device),
            "t": torch.as_tensor(self.t - t_ref, dtype=torch.float32, device=device),
            "p": torch.as_tensor(self.p, dtype=torch.float32, device=device),
        }
