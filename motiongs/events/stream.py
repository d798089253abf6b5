"""The event stream type: columns of (x, y, t, p), sorted by time, sliced by exposure window."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from motiongs.errors import DataError

UNSORTED_POLICIES = ("sort", "error")


@dataclass(frozen=True)
class EventStream:
    """Events of one sensor. Pixel (x, y) sits at (x + 0.5 - o, y + 0.5 - o) on the image plane, o =
    ``pixel_offset``: 0 for a sensor's own pixels, > 0 after ``downscaled`` (the kept source pixel lies
    up and left of its block's centre).

    Invariants (readers guarantee them): t sorted non-decreasing, 0 <= x < width, 0 <= y < height,
    p in {-1, +1}.
    """

    x: np.ndarray  # [M] int32
    y: np.ndarray  # [M] int32
    t: np.ndarray  # [M] float64 seconds, sorted
    p: np.ndarray  # [M] int8 in {-1, +1}
    width: int
    height: int
    pixel_offset: float = 0.0  # working pixels, in x and in y (class docstring)
    # the stream ``downscaled`` made this one from (the sensor's own pixels) and the factor: L_LI may
    # compare at the sensor's resolution (events.li_resolution = "sensor"). Sliced alongside.
    source: EventStream | None = field(default=None, repr=False, compare=False)
    source_scale: int = 1

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def from_arrays(
        cls,
        x: np.ndarray,  # [M] integer-valued
        y: np.ndarray,  # [M] integer-valued
        t: np.ndarray,  # [M] seconds
        p: np.ndarray,  # [M] in {0, 1} or {-1, +1} (bool: True = ON)
        width: int | None = None,
        height: int | None = None,
        *,
        source: str | Path | None = None,
        on_unsorted: str = "sort",
        allow_empty: bool = False,
    ) -> EventStream:
        """Validate raw columns and build a stream; every reader and the simulator come through here.

        Errors are ``DataError``s naming ``source`` (the file, if any): no events, NaN/inf, fractional
        or negative coordinates, coordinates outside a given sensor size, polarities that are not one
        of the two conventions {0, 1} (0 = OFF) or {-1, +1}. With no size given, the sensor is taken
        as (max x + 1) x (max y + 1). Timestamps out of order are stably sorted with a warning
        (``on_unsorted="sort"``, the default: real recordings interleave packets) or refused
        (``on_unsorted="error"``). No events is an error unless ``allow_empty`` (a static simulated
        camera), which needs the sensor size.
        """
        if on_unsorted not in UNSORTED_POLICIES:
            raise ValueError(f"on_unsorted must be one of {UNSORTED_POLICIES}, got {on_unsorted!r}")
        cols = {k: np.asarray(v).reshape(-1) for k, v in (("x", x), ("y", y), ("t", t), ("p", p))}
        n = {len(v) for v in cols.values()}
        if len(n) != 1:
            raise DataError(source, f"event columns differ in length: { {k: len(v) for k, v in cols.items()} }")
        if n == {0}:
            if not allow_empty:
                raise DataError(source, "contains no events")
            if width is None or height is None:
                raise DataError(source, "contains no events and states no sensor size")
            return cls.empty(width, height)
        t = cols["t"].astype(np.float64)
        for name in ("t", "x", "y", "p"):
            a = cols[name]
            if a.dtype.kind == "f" and not np.isfinite(a).all():
                i = int(np.flatnonzero(~np.isfinite(a))[0])
                raise DataError(source, f"event {i}: {name} is NaN or infinite")
        xy = {}
        for name, size in (("x", width), ("y", height)):
            a = cols[name]
            if a.dtype.kind == "f" and np.any(a != np.round(a)):
                i = int(np.flatnonzero(a != np.round(a))[0])
                raise DataError(source, f"event {i}: pixel coordinate {name}={a[i]} is not an integer")
            a = a.astype(np.int64)
            if a.min() < 0:
                i = int(np.argmin(a))
                raise DataError(source, f"event {i}: negative pixel coordinate {name}={a[i]}")
            if size is not None and a.max() >= size:
                i = int(np.argmax(a))
                dim = "width" if name == "x" else "height"
                raise DataError(source, f"event {i}: {name}={a[i]} outside the sensor ({dim} {size})")
            xy[name] = a.astype(np.int32)
        p = cols["p"]
        if p.dtype == bool:
            p = p.astype(np.int8)
        ok = (p == 1) | ((p == 0) if p.min() >= 0 else (p == -1))  # one convention per file
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise DataError(source, f"event {i}: polarity {p[i]} (the stream's polarities must be "
                                    f"all in {{0, 1}} or all in {{-1, +1}})")
        p = np.where(p > 0, 1, -1).astype(np.int8)
        order = None
        if np.any(np.diff(t) < 0):
            i = int(np.flatnonzero(np.diff(t) < 0)[0]) + 1
            n_bad = int(np.count_nonzero(np.diff(t) < 0))
            if on_unsorted == "error":
                raise DataError(source, f"event {i}: timestamps not sorted ({n_bad} steps back in time)")
            where = f"{source}: " if source is not None else ""
            warnings.warn(f"{where}{n_bad} events out of time order (first at event {i}); sorted them",
                          stacklevel=2)
            order = np.argsort(t, kind="stable")
        xs, ys = xy["x"], xy["y"]
        if order is not None:
            xs, ys, t, p = xs[order], ys[order], t[order], p[order]
        w = int(xs.max()) + 1 if width is None else int(width)
        h = int(ys.max()) + 1 if height is None else int(height)
        return cls(np.ascontiguousarray(xs), np.ascontiguousarray(ys), np.ascontiguousarray(t),
                   np.ascontiguousarray(p), w, h)

    @classmethod
    def empty(cls, width: int, height: int) -> EventStream:
        z = np.zeros(0, np.int32)
        return cls(z, z.copy(), np.zeros(0, np.float64), np.zeros(0, np.int8), int(width), int(height))

    @property
    def on_fraction(self) -> float:
        """Share of ON (+1) events."""
        return float(np.count_nonzero(self.p > 0)) / len(self) if len(self) else 0.0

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
        source = self.source.slice(t0, t1) if self.source is not None else None
        return EventStream(self.x[s], self.y[s], self.t[s], self.p[s], self.width, self.height, self.pixel_offset,
                           source, self.source_scale)

    def downscaled(self, s: int, width: int, height: int) -> EventStream:
        """The events at 1/``s`` of the resolution (a ``width`` x ``height`` sensor): one source pixel per
        s x s block. L_LI compares a pixel's event count with its log-intensity change, and a downscaled
        pixel's change is about the mean of its s^2 sources': summing them would count s^2 times too many,
        and their mean (fractional counts) fitted a lower contrast than the truth's on the suite
        (docs/results.md, "L_LI at the true renders"). The kept pixel is the block's top-left one, whose
        centre lies up and left of the block's centre: the result's ``pixel_offset`` says how far
        (``kept_pixel_offset``), and events.pixel_alignment how the SLAM meets it."""
        if s == 1 and (width, height) == (self.width, self.height):
            return self
        keep = (self.x % s == 0) & (self.y % s == 0) & (self.x // s < width) & (self.y // s < height)
        source, scale = (self, s) if self.source is None else (self.source, self.source_scale * s)
        return EventStream((self.x[keep] // s).astype(np.int32), (self.y[keep] // s).astype(np.int32),
                           self.t[keep], self.p[keep], width, height, self.kept_pixel_offset(s, self.pixel_offset),
                           source, scale)

    @staticmethod
    def kept_pixel_offset(s: int, source_offset: float = 0.0) -> float:
        """The ``pixel_offset`` of ``downscaled(s)`` of a stream whose own is ``source_offset``: the kept
        source pixel's centre s u + 1/2 - o_src lies at u + 1/2 - o with o = 1/2 - (1/2 - o_src) / s,
        e.g. (s - 1) / (2 s) = 0.25 at s = 2 from a sensor's own pixels."""
        return 0.5 - (0.5 - source_offset) / s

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
