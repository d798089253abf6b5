"""ESIM-style event generation from densely rendered log intensity, every pixel at once (torch).

The model (after ESIM, Rebecq et al. 2018; reimplemented): each pixel keeps a reference level r
(the log intensity at its last event, or at the start). Between two consecutive renders the log
intensity L moves linearly from L_prev to L in time; each crossing of a level r + k C_pos (rising) or
r - k C_neg (falling), k = 1, 2, ..., is one event, timestamped by linear interpolation, and moves
the reference to that level. Thresholds carry a fixed per-pixel mismatch (v2e style), clamped below
at ``threshold_min``. An event closer than the refractory period to the pixel's last *emitted* event
is dropped, but its crossing still moves the reference. Optional shot-noise events arrive at
random pixels and times and leave the references alone.

Because the thresholds are fixed per pixel, L_prev always lies within (r - C_neg, r + C_pos), so a
step emits floor((L - r) / C_pos) rising or floor((r - L) / C_neg) falling events, and the events of
one step at one pixel are evenly spaced in time: the refractory rule then has a closed form (emit the
first allowed event and every m-th after it, m = ceil(refractory / spacing)) and stays vectorised.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from motiongs.sim.params import EventParams

# Rec. 709 / sRGB primaries, linear RGB -> luminance Y
LUMA = (0.2126, 0.7152, 0.0722)


def log_luminance(rgb: torch.Tensor, eps: float) -> torch.Tensor:  # [..., 3] linear -> [...] float64
    y = rgb[..., 0].double() * LUMA[0] + rgb[..., 1].double() * LUMA[1] + rgb[..., 2].double() * LUMA[2]
    return torch.log(eps + y)


class EventSimulator:
    """Feed log-intensity renders in time order with ``step``; it returns that step's events."""

    def __init__(self, params: EventParams, width: int, height: int, device: torch.device | str,
                 rng: np.random.Generator):
        self.params = params
        self.width, self.height = width, height
        self.device = torch.device(device)
        n = width * height
        # mismatch drawn on the host so the same seed gives the same sensor on every device
        draw = lambda c: np.maximum(c + params.threshold_sigma * rng.standard_normal(n), params.threshold_min)
        self.c_pos = torch.as_tensor(draw(params.threshold_pos), dtype=torch.float64, device=self.device)  # [P]
        self.c_neg = torch.as_tensor(draw(params.threshold_neg), dtype=torch.float64, device=self.device)  # [P]
        self.ref: torch.Tensor | None = None  # [P] reference levels
        self.last_L: torch.Tensor | None = None  # [P]
        self.last_t = 0.0
        self.last_event = torch.full((n,), -math.inf, dtype=torch.float64, device=self.device)  # [P]

    def reset(self, L: torch.Tensor, t: float) -> None:
        """Start (or restart) at log intensity L [P] (or [H, W]) at time t: references = L."""
        self.ref = L.reshape(-1).to(self.device, torch.float64).clone()
        self.last_L = self.ref.clone()
        self.last_t = float(t)

    def step(self, L: torch.Tensor, t: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Advance to log intensity L [P] (or [H, W]) at time t > last time.

        Returns (pixel [M] int64 = y * W + x, t [M] float64, p [M] int8), grouped by pixel, each
        pixel's events in time order (not globally sorted)."""
        if self.ref is None:
            raise RuntimeError("EventSimulator.step before reset")
        L = L.reshape(-1).to(self.device, torch.float64)
        t0, t1 = self.last_t, float(t)
        if not t1 > t0:
            raise ValueError(f"render times must increase: {t1} after {t0}")
        ref, L0 = self.ref, self.last_L
        n_pos = torch.floor((L - ref) / self.c_pos).clamp_(min=0)
        n_neg = torch.floor((ref - L) / self.c_neg).clamp_(min=0)
        n = (n_pos + n_neg).long()  # [P], only one of the two is non-zero
        pix = torch.nonzero(n, as_tuple=True)[0]
        counts = n[pix]
        rising = n_pos[pix] > 0
        pol = torch.where(rising, 1.0, -1.0).double()
        C = torch.where(rising, self.c_pos[pix], self.c_neg[pix])
        # the reference moves by every crossing, emitted or dropped by the refractory period
        self.ref = ref.index_add(0, pix, pol * counts.double() * C)
        self.last_L, self.last_t = L, t1
        if len(pix) == 0:
            empty = torch.empty(0, device=self.device)
            return empty.long(), empty.double(), empty.to(torch.int8)

        # one row per crossing: its pixel and its index k = 1..n within the pixel
        rows = torch.repeat_interleave(torch.arange(len(pix), device=self.device), counts)
        first_row = torch.cumsum(counts, 0) - counts
        k = (torch.arange(len(rows), device=self.device) - first_row[rows] + 1).double()
        dL = (L[pix] - L0[pix]).abs()  # > 0 wherever a level was crossed
        spacing = C * (t1 - t0) / dL  # time between successive crossings at the pixel
        # time of crossing k: the level r + pol k C reached along the linear segment L0 -> L
        frac = ((ref[pix] + pol * C)[rows] - L0[pix][rows]).abs() / dL[rows]
        # clamped: rounding must not push an event out of its step (the stream's order depends on it)
        t_ev = (t0 + frac * (t1 - t0) + (k - 1) * spacing[rows]).clamp_(t0, t1)

        r = self.params.refractory_s
        if r > 0:
            ok = t_ev >= self.last_event[pix][rows] + r
            big = torch.full((len(pix),), math.inf, dtype=torch.float64, device=self.device)
            k_first = big.scatter_reduce(0, rows[ok], k[ok], reduce="amin")  # first allowed crossing
            m = torch.ceil(r / spacing * (1 - 1e-12)).clamp_(min=1)  # crossings per refractory period
            keep = ok & (torch.remainder(k - k_first[rows], m[rows]) == 0)
        else:
            keep = torch.ones_like(t_ev, dtype=torch.bool)
        rows, t_ev = rows[keep], t_ev[keep]
        ev_pix = pix[rows]
        self.last_event = self.last_event.scatter_reduce(0, ev_pix, t_ev, reduce="amax")
        return ev_pix, t_ev, torch.where(rising[rows], 1, -1).to(torch.int8)

    def noise_events(self, t0: float, t1: float, rng: np.random.Generator):
        """Shot-noise events, ``noise_rate_hz`` per pixel, uniform in (t0, t1]: (pixel, t, p) numpy."""
        rate = self.params.noise_rate_hz * self.width * self.height * max(t1 - t0, 0.0)
        m = int(rng.poisson(rate)) if rate > 0 else 0
        pix = rng.integers(0, self.width * self.height, m)
        t = t1 - (t1 - t0) * rng.random(m)  # random() is in [0, 1): t in (t0, t1]
        p = np.where(rng.random(m) < 0.5, 1, -1).astype(np.int8)
        return pix.astype(np.int64), t, p
