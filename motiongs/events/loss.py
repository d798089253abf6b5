"""The event alignment loss L_LI (paper eq. 12) on event frames between consecutive sub-frames.

The paper writes L_LI per event, with the render at t_i and at t_i - delta; rendering at every event
time is out of reach, and the exposure integral (eq. 1) already renders the sub-frames t_0 < ... <
t_{n-1}. So the events are summed per pixel between consecutive sub-frame times (kernels/eventframes.py)
and compared with the rendered log-luminance change over the same interval, in event units:

    r = E_k - (log(eps + Y(t_k)) - log(eps + Y(t_{k-1}))) / theta        (pixels with events)
    h = max(|log(eps + Y(t_k)) - log(eps + Y(t_{k-1}))| / theta - 1, 0)   (pixels without events)

L_LI = mean over intervals and pixels of rho(r) or w0 rho(h), rho the Charbonnier sqrt(x^2 + e^2) - e.
A pixel with no event only says that its change stayed below one threshold, hence the hinge.

``events.li_window``: "interval" compares each bin (t_{k-1}, t_k] as above; "cumulative" compares the
windows (t_0, t_k] (event sums from the exposure start); "events" compares, at each pixel, the change
between consecutive events, which is one threshold of the later event's sign (eq. 12 with Delta the
time since the pixel's previous event), the renders interpolated in log to the event times
(linearly, or ``events.li_interp: cubic``); the bins without events keep the hinge. Per bin, a slow
edge gives 0 or 1 event where the change is a fraction of theta: the L1-like rho then fits 1 where one fell
and the hinge leaves the empty bins free, so the fitted change overshoots (ESIM events of a texture
moving 1-2 px in the exposure: the loss is lowest for a log-contrast change 1.4-2x the true one at 9-33
bins). Over windows from t_0 the quantisation error stays within one event and does not pile up;
between two events of a pixel there is none (in the ideal sensor model), which costs the first event
of each pixel in the exposure (no earlier one to pair with).

``events.li_gain: fitted`` scales the predicted changes by the gain g that fits them to the events
best in least squares, per exposure (g = sum(E c) / sum(c^2) over the compared terms, clamped to
``li_gain_bounds``, no gradient): the exposure's own contrast threshold theta / g instead of the
stated one. What L_LI then asks of the renders is where and when the log intensity changes, not by
how much, so it cannot pull the map's contrast towards the events' (a render smoother than the
sensor's pixel changes less than its events say: docs/results.md section 5). Real sensors' thresholds
are rarely known to better than tens of percent.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import warp as wp

from motiongs import warp_bridge
from motiongs.events.stream import EventStream
from motiongs.kernels import eventframes
from motiongs.slam.config import EventConfig

LUMA = (0.2126, 0.7152, 0.0722)  # Rec. 709 luminance of linear RGB


def event_frames(events: dict, times: torch.Tensor, height: int, width: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Polarity sums and event counts per pixel for the bins (times[k-1], times[k]], k = 1 .. n-1.
    ``times`` are in the time base of ``events["t"]``. Runs on the device of the events."""
    # times [n] -> sums [n - 1, H, W], counts [n - 1, H, W]
    x = events["x"].to(torch.int32).contiguous()
    dev_t = x.device
    y = events["y"].to(device=dev_t, dtype=torch.int32).contiguous()
    t = events["t"].to(device=dev_t, dtype=torch.float32).contiguous()
    p = events["p"].to(device=dev_t, dtype=torch.float32).contiguous()
    tt = times.to(device=dev_t, dtype=torch.float32).contiguous()
    n = tt.numel()
    if n >= 2 and bool((tt[1:] < tt[:-1]).any()):
        raise ValueError("sub-frame times must be non-decreasing")
    if n < 2 or x.numel() == 0:  # no Warp arrays of size zero (trouble on CUDA)
        sums = torch.zeros((max(n - 1, 0), height, width), dtype=torch.float32, device=dev_t)
        return sums, torch.zeros_like(sums)
    sums = torch.empty((n - 1, height, width), dtype=torch.float32, device=dev_t)
    counts = torch.empty_like(sums)
    W = warp_bridge.to_warp
    with warp_bridge.scoped(x) as dev:
        W(sums).zero_()  # Warp's memset: torch's threaded fill is slow on a busy CPU
        W(counts).zero_()
        wp.launch(eventframes.polarity_frames, dim=x.numel(), device=dev,
                  inputs=[W(x), W(y), W(t), W(p), W(tt), n, W(sums), W(counts)])
    return sums, counts


def luminance(images: torch.Tensor, weights: tuple[float, float, float] = LUMA) -> torch.Tensor:
    """Y of linear RGB [..., 3] (or a single channel [..., 1]) -> [...]; ``weights`` (R, G, B)."""
    if images.shape[-1] == 1:
        return images[..., 0]
    if images.shape[-1] != 3:
        raise ValueError(f"expected RGB [..., 3] or grey [..., 1] images, got {tuple(images.shape)}")
    return (images * images.new_tensor(weights)).sum(-1)


def at_event_pixels(images: torch.Tensor, offset: float) -> torch.Tensor:
    """Renders [..., H, W, C] sampled (bilinear) where the events of a stream with ``pixel_offset`` =
    ``offset`` (in [0, 1)) were seen: ``offset`` pixels up and left of each pixel's centre (edges
    replicated). events.pixel_alignment = "sample". Without an alignment L_LI compares each event with
    the log-intensity change a fraction of a pixel away, which moves its minimum along the image
    motion: at the simulator's true renders of living_lowlight at 160x120 it preferred renders 6 ms
    later than the truth by 23 % (docs/results.md section 5)."""
    if not 0.0 <= offset < 1.0:
        raise ValueError(f"at_event_pixels: offset must be in [0, 1), got {offset}")
    if offset == 0.0:
        return images
    o = offset
    up = torch.cat([images[..., :1, :, :], images[..., :-1, :, :]], -3)  # row above (replicated at the top)
    rows = (1.0 - o) * images + o * up
    left = torch.cat([rows[..., :, :1, :], rows[..., :, :-1, :]], -2)  # column to the left
    return (1.0 - o) * rows + o * left


def charbonnier(r: torch.Tensor, eps: float) -> torch.Tensor:
    """sqrt(r^2 + eps^2) - eps: quadratic near 0, linear in the tails, 0 at 0."""
    return torch.sqrt(r * r + eps * eps) - eps


def _exposure_columns(events, t_start: float, t_end: float, device) -> tuple[dict, float, float]:
    """The events of one exposure as tensor columns, with the time base and span that normalise them."""
    if isinstance(events, EventStream):
        cols = events.slice(t_start, t_end).to_torch(device if device is not None else "cpu", t_ref=t_start)
        return cols, 0.0, float(t_end) - float(t_start)
    if device is not None:
        events = {k: v.to(device) for k, v in events.items()}
    return events, float(t_start), float(t_end) - float(t_start)


def exposure_frames(events, times: torch.Tensor, t_start: float, t_end: float, height: int, width: int,
                    device: torch.device | str | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Event frames of one exposure for sub-frame ``times`` [n] normalised to it (0 = t_start, 1 = t_end).
    ``events``: an EventStream (t_start, t_end in its absolute seconds; sliced, re-based and copied to
    ``device``) or a dict from ``EventStream.to_torch`` (t_start, t_end in that dict's time base).
    The frames depend only on the events and the times: compute them once per exposure and pass them
    to ``event_loss(..., frames=)`` in every optimisation step."""
    # times [n] -> sums [n - 1, H, W], counts [n - 1, H, W]
    cols, base, span = _exposure_columns(events, t_start, t_end, device)
    # absolute times in float64 first, so the float32 bin edges are the nearest to the true ones
    abs_times = (base + times.detach().to(torch.float64) * span).to(torch.float32)
    return event_frames(cols, abs_times, height, width)


@dataclass(frozen=True)
class EventPairs:
    """Consecutive events of one pixel inside one exposure (``li_window: events``)."""

    pixel: torch.Tensor  # [P] int64, y * W + x
    t0: torch.Tensor  # [P] float32, the earlier event's time normalised to the exposure (0 = start)
    t1: torch.Tensor  # [P] float32, the later event's
    polarity: torch.Tensor  # [P] float32, the later event's sign (+-1)


def exposure_pairs(events, t_start: float, t_end: float, height: int, width: int,
                   device: torch.device | str | None = None) -> EventPairs:
    """The pairs of consecutive events of each pixel in [t_start, t_end] (``events`` as in
    ``exposure_frames``; time-ordered, as every EventStream is; events off the sensor or outside the
    exposure are left out). Computed once per exposure, like the frames, and passed to
    ``event_loss(..., pairs=)``."""
    cols, base, span = _exposure_columns(events, t_start, t_end, device)
    x, y = cols["x"].long(), cols["y"].long()
    t = ((cols["t"].double() - base) / span).float()
    inside = (x >= 0) & (x < width) & (y >= 0) & (y < height) & (t >= 0.0) & (t <= 1.0)
    pixel, t, p = (y * width + x)[inside], t[inside], cols["p"].float()[inside]
    order = torch.argsort(pixel, stable=True)  # by pixel; each pixel's events stay in time order
    pixel, t, p = pixel[order], t[order], p[order]
    same = pixel[1:] == pixel[:-1]
    return EventPairs(pixel[1:][same], t[:-1][same], t[1:][same], p[1:][same])


def _at_times(values: torch.Tensor, times: torch.Tensor, pixel: torch.Tensor, t: torch.Tensor,
              interp: str = "linear") -> torch.Tensor:
    """values [n, H * W] at ``times`` [n] (sorted), interpolated to (pixel [P], t [P]) -> [P].

    "linear": between the two sub-frames around t. "cubic" (events.li_interp): the cubic Hermite
    curve through them with central-difference slopes (one-sided at the ends), which on eq. 9's
    equally spaced times is the Catmull-Rom spline: a texture of period P moving v px per sub-frame
    is met to O((v / P)^4) instead of O((v / P)^2) (docs/method.md, "L_LI between sub-frames")."""
    n = times.numel()
    k = (torch.searchsorted(times.contiguous(), t.contiguous(), right=True) - 1).clamp(0, n - 2)
    t_a, t_b = times[k], times[k + 1]
    dt = (t_b - t_a).clamp_min(1e-12)
    f = ((t - t_a) / dt).clamp(0.0, 1.0)
    p_a, p_b = values[k, pixel], values[k + 1, pixel]
    if interp == "linear" or n < 3:
        return (1.0 - f) * p_a + f * p_b
    k_prev, k_next = (k - 1).clamp_min(0), (k + 2).clamp_max(n - 1)
    slope_a = (p_b - values[k_prev, pixel]) / (t_b - times[k_prev]).clamp_min(1e-12)
    slope_b = (values[k_next, pixel] - p_a) / (times[k_next] - t_a).clamp_min(1e-12)
    f2 = f * f
    f3 = f2 * f
    return ((2 * f3 - 3 * f2 + 1) * p_a + (f3 - 2 * f2 + f) * dt * slope_a
            + (3 * f2 - 2 * f3) * p_b + (f3 - f2) * dt * slope_b)


def fitted_gain(measured: torch.Tensor, predicted: torch.Tensor, bounds: tuple[float, float]) -> torch.Tensor:
    """The least-squares gain g of ``predicted`` [...] to ``measured`` [...] (events.li_gain: fitted),
    clamped to ``bounds``, detached: L_LI is then scored at the exposure's best-fitting threshold and
    its gradient does not also move the gain (at the L2 optimum the two agree to first order)."""
    c = predicted.detach()
    den = (c * c).sum()
    gain = ((measured.detach().to(c) * c).sum() / den.clamp_min(1e-12)).clamp(bounds[0], bounds[1])
    # nothing predicted to change: no gain to fit, keep the stated threshold (no host sync to ask)
    return torch.where(den > 0, gain, torch.ones_like(gain))


def event_loss(subframes: torch.Tensor, times: torch.Tensor, events, t_start: float, t_end: float,
               theta: float, cfg: EventConfig, *, frames: tuple[torch.Tensor, torch.Tensor] | None = None,
               pairs: EventPairs | None = None) -> torch.Tensor:
    """L_LI of one exposure. ``subframes`` [n, H, W, 3] linear RGB (or [n, H, W, 1] luminance) are the
    sharp renders at ``times`` [n], NORMALISED to the exposure: 0 = t_start, 1 = t_end (as in eq. 2).
    ``events`` as in ``exposure_frames``; or pass ``frames`` from it (and, for ``li_window: events``,
    ``pairs`` from ``exposure_pairs``; then ``events`` is not read). Differentiable w.r.t. subframes."""
    # subframes [n, H, W, C], times [n]
    n, h, w = subframes.shape[:3]
    if times.shape != (n,):
        raise ValueError(f"expected {n} sub-frame times, got shape {tuple(times.shape)}")
    if not theta > 0:
        raise ValueError(f"contrast threshold must be > 0, got {theta}")
    if n < 2:
        return subframes.sum() * 0.0
    if frames is None:
        frames = exposure_frames(events, times, t_start, t_end, h, w, subframes.device)
    sums, counts = frames
    if sums.shape != (n - 1, h, w) or counts.shape != sums.shape:
        raise ValueError(f"event frames {tuple(sums.shape)} do not fit {n} sub-frames of {h}x{w}")
    sums, counts = sums.to(subframes), counts.to(subframes)

    log_y = torch.log(cfg.log_eps + luminance(subframes).clamp_min(0))  # [n, H, W]
    if cfg.li_window == "cumulative":  # windows (t_0, t_k]: module docstring
        sums, counts = sums.cumsum(0), counts.cumsum(0)
        dl = (log_y[1:] - log_y[:1]) / theta  # [n - 1, H, W], in events
    else:
        dl = (log_y[1:] - log_y[:-1]) / theta
    with_events = counts > 0
    fit = cfg.li_gain == "fitted"
    if cfg.li_window == "events":  # pixels' consecutive events instead of the bins with events
        if pairs is None:
            pairs = exposure_pairs(events, t_start, t_end, h, w, subframes.device)
        flat, tt = log_y.reshape(n, h * w), times.to(log_y)
        at = lambda t: _at_times(flat, tt, pairs.pixel, t, cfg.li_interp)
        change = (at(pairs.t1) - at(pairs.t0)) / theta
        polarity = pairs.polarity.to(log_y)
        if fit:  # fitted on the pairs (none: g = 1)
            gain = fitted_gain(polarity, change, cfg.li_gain_bounds)
            change, dl = gain * change, gain * dl
    elif fit:  # fitted on the bins with events: the terms rho(E - g dl) compares
        on_bins = lambda v: torch.where(with_events, v, 0.0)
        dl = fitted_gain(on_bins(sums), on_bins(dl), cfg.li_gain_bounds) * dl
    off = charbonnier(torch.relu(dl.abs() - 1.0), cfg.charbonnier_eps)  # the hinge of event-free bins
    if cfg.li_window == "events":
        on = charbonnier(polarity - change, cfg.charbonnier_eps)
        return (on.sum() + cfg.no_event_weight * torch.where(with_events, 0.0, off).sum()) / sums.numel()
    on = charbonnier(sums - dl, cfg.charbonnier_eps)
    return torch.where(with_events, on, cfg.no_event_weight * off).mean()
