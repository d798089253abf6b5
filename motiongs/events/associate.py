"""Event-Gaussian association and motion statistics (paper eqs. 3-4) through the event hash grid.

``EventGrid`` indexes the events of one exposure window once (kernels/hashgrid.py); ``query`` can then
be called any number of times (tracking iterations, sub-windows). ``associate`` does both in one call.
Nothing here is differentiable: the statistics are measurements that steer the spatial and temporal
modulation, not functions of the map parameters.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import warp as wp

from motiongs import warp_bridge
from motiongs.errors import ConfigError
from motiongs.events.stream import EventStream
from motiongs.kernels import hashgrid
from motiongs.slam.config import EventConfig


class MotionStats(NamedTuple):
    """Per-Gaussian motion statistics of eq. 4 (pixels, radians)."""

    v: torch.Tensor  # [N, 2] polarity-weighted mean displacement of the associated events
    nu: torch.Tensor  # [N] |v|
    phi: torch.Tensor  # [N] atan2(v_y, v_x)
    count: torch.Tensor  # [N] int32, number of associated events


def _check_cfg(cfg: EventConfig) -> None:
    if cfg.grid_levels < 1 or cfg.grid_time_bins < 1 or int(cfg.grid_base_cell) != cfg.grid_base_cell \
            or cfg.grid_base_cell < 1:
        raise ConfigError("events: need grid_levels >= 1, grid_time_bins >= 1, grid_base_cell a whole number >= 1")
    if cfg.grid_time_bins >= 1 << 15:
        raise ConfigError("events.grid_time_bins must be < 32768")


def _event_columns(events, t0: float, t1: float, device: torch.device | None):
    """(x, y, t, p) tensors and the window in their time base. An EventStream is sliced to [t0, t1]
    first and re-based at t0, so float32 times keep full precision."""
    if isinstance(events, EventStream):
        sl = events.slice(t0, t1)
        cols = sl.to_torch(device if device is not None else "cpu", t_ref=t0)
        return cols, 0.0, float(t1) - float(t0), events.width, events.height
    missing = {"x", "y", "t", "p"} - set(events)
    if missing:
        raise ValueError(f"events dict lacks {sorted(missing)}")
    return events, float(t0), float(t1), None, None


class EventGrid:
    """The events of one window [t0, t1] (both ends included), indexed on their device."""

    def __init__(self, events, t0: float, t1: float, *, cfg: EventConfig, width: int | None = None,
                 height: int | None = None, device: torch.device | str | None = None):
        _check_cfg(cfg)
        if not t1 >= t0:
            raise ValueError(f"time window [{t0}, {t1}] is empty or reversed")
        cols, self.t0, self.t1, w, h = _event_columns(events, t0, t1, device)
        x = cols["x"].to(device=device if device is not None else cols["x"].device, dtype=torch.int32).contiguous()
        self.device = x.device  # with its index: "cuda" -> cuda:0
        y = cols["y"].to(device=self.device, dtype=torch.int32).contiguous()
        t = cols["t"].to(device=self.device, dtype=torch.float32).contiguous()
        p = cols["p"].to(device=self.device, dtype=torch.float32).contiguous()
        m = x.numel()
        if width is None or height is None:  # a bare dict: the sensor is the events' bounding box
            w = w if w is not None else (int(x.max()) + 1 if m else 1)
            h = h if h is not None else (int(y.max()) + 1 if m else 1)
        self.width, self.height = int(width or w), int(height or h)
        self.cell = int(cfg.grid_base_cell)
        self.n_levels = int(cfg.grid_levels)
        self.n_bins = int(cfg.grid_time_bins)
        self.n_events = m
        span = self.t1 - self.t0
        self.inv_bin = self.n_bins / span if span > 0 else 0.0

        # per-level dense tables over (bin, cell_y, cell_x)
        nx = [(((self.width - 1) // self.cell) >> lv) + 1 for lv in range(self.n_levels)]
        ny = [(((self.height - 1) // self.cell) >> lv) + 1 for lv in range(self.n_levels)]
        sizes = [self.n_bins * a * b for a, b in zip(nx, ny)]
        off = [sum(sizes[:lv]) for lv in range(self.n_levels)]
        if max(nx[0], ny[0]) > 1 << 16:
            raise ConfigError(f"events.grid_base_cell {self.cell} is too small for a {self.width}x{self.height} sensor")
        ints = dict(dtype=torch.int32, device=self.device)
        self.level_nx = torch.tensor(nx, **ints)
        self.level_ny = torch.tensor(ny, **ints)
        self.level_off = torch.tensor(off, **ints)
        self.cell_start = torch.empty(sum(sizes), **ints)
        self.cell_end = torch.empty(sum(sizes), **ints)
        # sorted (x + .5, y + .5, t, p); at least one row: zero-size Warp arrays are trouble on CUDA
        self.events = torch.empty((max(m, 1), 4), dtype=torch.float32, device=self.device)
        W = warp_bridge.to_warp
        with warp_bridge.scoped(x):
            # Warp views made once: every query reuses them
            self._grid_args = [W(self.events, dtype=wp.vec4), W(self.cell_start), W(self.cell_end),
                               W(self.level_nx), W(self.level_ny), W(self.level_off)]
            # Warp's memset: torch's threaded fill is slow on a busy CPU
            self._grid_args[1].zero_()
            self._grid_args[2].zero_()
        if m == 0:
            return
        keys = torch.empty(2 * m, dtype=torch.int64, device=self.device)  # radix sort needs 2x capacity
        order = torch.empty(2 * m, **ints)
        with warp_bridge.scoped(x) as dev:
            xw, yw, tw, pw = W(x), W(y), W(t), W(p)
            kw, ow = W(keys), W(order)
            wp.launch(hashgrid.cell_keys, dim=m, device=dev,
                      inputs=[xw, yw, tw, self.t0, self.t1, self.inv_bin, self.n_bins, self.cell,
                              self.width, self.height, kw, ow])
            wp.utils.radix_sort_pairs(kw, ow, m)
            ev_w, start_w, end_w, nx_w, ny_w, off_w = self._grid_args
            wp.launch(hashgrid.gather_sorted, dim=m, device=dev, inputs=[ow, xw, yw, tw, pw, ev_w])
            wp.launch(hashgrid.cell_ranges, dim=m, device=dev,
                      inputs=[kw, ow, xw, yw, m, self.n_levels, self.cell, nx_w, ny_w, off_w, start_w, end_w])

    def query(self, means2d: torch.Tensor, covars2d: torch.Tensor, tau: float = 9.0, *, eps: float = 1e-6,
              t0: float | None = None, t1: float | None = None, valid: torch.Tensor | None = None) -> MotionStats:
        """Motion statistics of every Gaussian from the events in [t0, t1] (default: the grid's window,
        in the grid's time base) within its Mahalanobis gate ``d^T Sigma^-1 d <= tau``.
        Gaussians with ``valid`` False or a non-positive-definite covariance get count 0, v 0."""
        # means2d [N, 2], covars2d [N, 2, 2], valid [N] bool
        n = means2d.shape[0]
        if means2d.shape != (n, 2) or covars2d.shape != (n, 2, 2):
            raise ValueError(f"expected means2d [N, 2] and covars2d [N, 2, 2], got {tuple(means2d.shape)}, "
                             f"{tuple(covars2d.shape)}")
        if means2d.device != self.device or covars2d.device != self.device:
            raise ValueError(f"Gaussians on {means2d.device} but events on {self.device}")
        if not 0.0 <= tau < float("inf"):
            raise ValueError(f"tau must be a finite number >= 0, got {tau}")
        if valid is not None and valid.shape != (n,):
            raise ValueError(f"expected valid [{n}], got {tuple(valid.shape)}")
        q0 = self.t0 if t0 is None else float(t0)
        q1 = self.t1 if t1 is None else float(t1)
        mu = means2d.detach().to(torch.float32).contiguous()
        cov = covars2d.detach().to(torch.float32).contiguous()
        ok = torch.ones(n, dtype=torch.uint8, device=self.device) if valid is None else \
            valid.to(device=self.device, dtype=torch.uint8).contiguous()
        # the kernel writes every entry
        v = torch.empty((n, 2), dtype=torch.float32, device=self.device)
        nu = torch.empty(n, dtype=torch.float32, device=self.device)
        phi = torch.empty(n, dtype=torch.float32, device=self.device)
        count = torch.empty(n, dtype=torch.int32, device=self.device)
        if n == 0:
            return MotionStats(v, nu, phi, count)
        W = warp_bridge.to_warp
        with warp_bridge.scoped(mu) as dev:
            wp.launch(hashgrid.query_stats, dim=n, device=dev,
                      inputs=[*self._grid_args, self.n_levels, self.cell,
                              self.width, self.height, self.t0, self.inv_bin, self.n_bins,
                              W(mu, dtype=wp.vec2), W(cov, dtype=wp.mat22), W(ok), q0, q1, float(tau),
                              float(eps), W(v, dtype=wp.vec2), W(nu), W(phi), W(count)])
        return MotionStats(v, nu, phi, count)


def associate(events, means2d: torch.Tensor, covars2d: torch.Tensor, t0: float, t1: float,
              tau: float | None = None, *, cfg: EventConfig, valid: torch.Tensor | None = None,
              width: int | None = None, height: int | None = None) -> MotionStats:
    """Eqs. 3-4 for one exposure window [t0, t1]: build the grid and query it once.

    ``events``: an EventStream (t0, t1 in its absolute seconds) or a dict from ``EventStream.to_torch``
    (t0, t1 in that dict's time base; pass only the window's events for speed). ``tau`` defaults to
    ``cfg.tau``. Runs on the device of ``means2d``.

    Project the Gaussians with the exposure-START pose: then an edge's events spread ahead of it and
    nu ~ half its travel; projected at mid-exposure they spread symmetrically and v ~ 0
    (docs/method.md, "What v means physically")."""
    # means2d [N, 2], covars2d [N, 2, 2], valid [N] bool
    grid = EventGrid(events, t0, t1, cfg=cfg, width=width, height=height, device=means2d.device)
    return grid.query(means2d, covars2d, cfg.tau if tau is None else tau, eps=cfg.eps, valid=valid)
