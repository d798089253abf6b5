"""Is the event loss L_LI lowest at the truth? On a sequence made by `motiongs simulate`, the
simulator's own sharp renders at the sub-frame times of a few exposures (block means at the SLAM's
working resolution; with the SLAM's events.pixel_alignment, default render: box means around the
kept event pixels) are scored by L_LI against the sequence's events, beside perturbed renders:
log-contrast change scaled, spatially blurred, sharpened, an additive level (darker or brighter) or a
gain, exposure span stretched, the exposure shifted in time (the same motion, placed earlier or later
on the path), no motion. A
calibrated loss ranks the truth first (or within a few per cent of the best); a candidate that beats
the truth clearly is what the event term pulls a map toward.

    python tools/event_loss_at_truth.py data/suite/living_lowlight --downscale 2 --frames 4,8,12,16,20

docs/results.md ("L_LI at the true renders") reports it on the suite.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
import torch
import torch.nn.functional as F

from motiongs.data.sequence import read_sequence
from motiongs.errors import DataError
from motiongs.events.loss import at_event_pixels, event_loss, exposure_frames, exposure_pairs
from motiongs.events.stream import EventStream
from motiongs.sim.generate import build_world
from motiongs.sim.params import load_params
from motiongs.slam.config import LI_GAINS, LI_WINDOWS, PIXEL_ALIGNMENTS, EventConfig

LOG_EPS = EventConfig.log_eps  # as the simulator's
CONTRAST_SCALES = (0.5, 0.8, 1.25, 1.6, 2.0)
BLUR_SIGMAS_PX = (0.5, 1.0)  # at the working resolution
SHARPEN_AMOUNT = 0.7  # unsharp mask: x + amount (x - blur_1px(x))
SPAN_SCALES = (0.6, 1.4)
TIME_SHIFTS = (-0.5, -0.25, -0.125, 0.125, 0.25, 0.5)  # in exposure lengths
# an additive level (the frames' intensity units): log changes are invariant to a gain but not to an
# offset, so a loss that prefers a darker map than the truth shows it here
OFFSETS = (-0.04, -0.02, -0.01, 0.01, 0.02)
GAINS = (0.9, 1.1)  # a sanity row: L_LI should barely see a gain


def block_mean(rgb: torch.Tensor, s: int) -> torch.Tensor:
    """[C, H, W, 3] -> [C, H // s, W // s, 3]: what the SLAM's INTER_AREA resize makes of an integer factor."""
    if s == 1:
        return rgb
    return F.avg_pool2d(rgb.permute(0, 3, 1, 2), s).permute(0, 2, 3, 1)


def kept_pixel_box_mean(rgb: torch.Tensor, s: int) -> torch.Tensor:
    """[C, H, W, 3] -> [C, H // s, W // s, 3]: the mean over an s x s box centred on each block's KEPT
    source pixel (the top-left one, whose events ``EventStream.downscaled`` keeps) instead of on the
    block's centre: what a working-resolution render with the principal point moved by
    ``kept_pixel_offset`` sees (events.pixel_alignment = render). Borders replicated."""
    if s == 1:
        return rgb
    h, w = rgb.shape[1] // s, rgb.shape[2] // s
    x = rgb.permute(0, 3, 1, 2).repeat_interleave(2, -1).repeat_interleave(2, -2)  # half-pixel grid
    x = F.pad(x, (s - 1, s + 1, s - 1, s + 1), mode="replicate")  # box k starts at half-pixel 2sk + 1 - s
    return F.avg_pool2d(x, 2 * s)[:, :, :h, :w].permute(0, 2, 3, 1)


def gaussian_blur(img: torch.Tensor, sigma: float) -> torch.Tensor:
    """[C, H, W, 3] separable Gaussian blur (replicated borders)."""
    r = int(math.ceil(3 * sigma))
    k = torch.exp(-0.5 * (torch.arange(-r, r + 1, dtype=img.dtype) / sigma) ** 2)
    k = k / k.sum()
    x = img.permute(0, 3, 1, 2).reshape(-1, 1, *img.shape[1:3])
    x = F.conv2d(F.pad(x, (r, r, 0, 0), mode="replicate"), k.view(1, 1, 1, -1))
    x = F.conv2d(F.pad(x, (0, 0, r, r), mode="replicate"), k.view(1, 1, -1, 1))
    return x.reshape(img.shape[0], 3, *img.shape[1:3]).permute(0, 2, 3, 1)


def candidates(render_at, t0: float, t1: float, n: int, s: int, down=block_mean) -> dict[str, torch.Tensor]:
    """Sub-frame renders [n, h, w, 3] at the working resolution (``down``: full -> working): the truth
    and its perturbations."""
    truth = down(render_at(np.linspace(t0, t1, n)), s)
    out = {"truth": truth}
    log_y = torch.log(LOG_EPS + truth)
    for a in CONTRAST_SCALES:  # the log-intensity change since the exposure start, scaled
        out[f"contrast x{a}"] = torch.exp(log_y[:1] + a * (log_y - log_y[:1])) - LOG_EPS
    for sigma in BLUR_SIGMAS_PX:
        out[f"blur {sigma} px"] = gaussian_blur(truth, sigma)
    out["sharpened"] = (truth + SHARPEN_AMOUNT * (truth - gaussian_blur(truth, 1.0))).clamp_min(0)
    for d in OFFSETS:
        out[f"offset {d:+g}"] = (truth + d).clamp_min(0)
    for g in GAINS:
        out[f"gain x{g}"] = g * truth
    mid, half = 0.5 * (t0 + t1), 0.5 * (t1 - t0)
    for k in SPAN_SCALES:
        out[f"exposure span x{k}"] = down(render_at(np.linspace(mid - k * half, mid + k * half, n)), s)
    for d in TIME_SHIFTS:  # where the exposure lies on the path: what the tracker's mid pose sets
        out[f"shifted {d:+g} exposure"] = down(render_at(np.linspace(t0, t1, n) + d * (t1 - t0)), s)
    out["no motion"] = down(render_at(np.full(n, mid)), s)
    return out


def block_sum_events(e: EventStream, s: int, width: int, height: int) -> EventStream:
    """Every event, moved to its s x s block (its frames are divided by s^2 below: the blocks' mean)."""
    keep = (e.x // s < width) & (e.y // s < height)
    return EventStream((e.x[keep] // s).astype(np.int32), (e.y[keep] // s).astype(np.int32), e.t[keep], e.p[keep],
                       width, height)


def losses_at_truth(seq, frames: list[int], *, downscale: int = 2, subframes: int = 9, events: str = "slam",
                    device: str = "cpu", log=print, align: str = "render",
                    li_gain: str = "fixed") -> dict[str, dict[str, float]]:
    """{li_window: {candidate: L_LI averaged over ``frames``}} for a simulated sequence (module docstring)."""
    if seq.meta.get("generator") != "motiongs simulate" or "params" not in seq.meta:
        raise DataError(seq.root / "meta.yaml", "not written by `motiongs simulate` (no simulator params): "
                                               "the true renders cannot be rebuilt")
    if seq.events is None:
        raise DataError(seq.root, "the sequence has no events")
    bad = [i for i in frames if not 0 <= i < len(seq.frames)]
    if bad:
        raise DataError(seq.root, f"frames {bad} outside 0..{len(seq.frames) - 1}")
    s, n = downscale, subframes
    world = build_world(load_params(None, seq.meta["params"]), device)
    w, h = seq.calib.width // s, seq.calib.height // s
    if events == "slam":
        stream, count_scale = seq.events.downscaled(s, w, h), 1.0
    else:
        stream, count_scale = block_sum_events(seq.events, s, w, h), float(s * s)
    theta = float(seq.meta.get("contrast_threshold", EventConfig.contrast_threshold))

    def render_at(times):
        return world.renderer.render(world.path.c2w(times))[0].double().cpu()

    times = torch.linspace(0, 1, n)
    # "events" pairs a pixel's own events: it has no meaning for block sums
    windows = LI_WINDOWS if events == "slam" else tuple(w for w in LI_WINDOWS if w != "events")
    losses: dict[str, dict[str, list[float]]] = {win: {} for win in windows}
    aligned = align if events == "slam" else "none"  # the block sums of "mean" have no offset
    down = kept_pixel_box_mean if aligned == "render" else block_mean
    for i in frames:
        f = seq.frames[i]
        cands = candidates(render_at, f.t_start, f.t_end, n, s, down)
        if aligned == "sample":  # sampled where the kept events were seen
            cands = {name: at_event_pixels(img, stream.pixel_offset) for name, img in cands.items()}
        sums, counts = exposure_frames(stream, times, f.t_start, f.t_end, h, w, device)
        pairs = exposure_pairs(stream, f.t_start, f.t_end, h, w, device) if "events" in windows else None
        for window in windows:
            cfg = EventConfig(li_window=window, li_gain=li_gain)
            for name, img in cands.items():
                v = event_loss(img.float(), times, None, 0.0, 1.0, theta, cfg, frames=(sums / count_scale, counts),
                               pairs=pairs)
                losses[window].setdefault(name, []).append(float(v))
        log(f"frame {i}: {len(stream.slice(f.t_start, f.t_end))} events at {w}x{h}")
    return {win: {name: float(np.mean(v)) for name, v in rows.items()} for win, rows in losses.items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sequence", help="a sequence folder written by `motiongs simulate`")
    p.add_argument("--downscale", type=int, default=2, help="the SLAM's system.downscale (default 2)")
    p.add_argument("--frames", default="4,8,12,16,20", help="comma list of frame indices")
    p.add_argument("--subframes", type=int, default=9, help="sub-frames per exposure (blur.n0)")
    p.add_argument("--events", choices=("slam", "mean"), default="slam",
                   help="slam: one source pixel per block (what the SLAM does); mean: every event, block sums / s^2")
    p.add_argument("--pixel-alignment", choices=PIXEL_ALIGNMENTS, default=EventConfig.pixel_alignment,
                   help="the SLAM's events.pixel_alignment: none (block-centred renders), sample (bilinear at "
                        "the kept event pixels), render (boxes centred on the kept event pixels; the "
                        "default, as the SLAM's)")
    p.add_argument("--li-gain", choices=LI_GAINS, default=EventConfig.li_gain,
                   help="events.li_gain: fixed (the sequence's threshold) or fitted (each exposure's own)")
    p.add_argument("--device", default="cpu")
    args = p.parse_args(argv)
    try:
        frames = [int(v) for v in args.frames.split(",")]
        result = losses_at_truth(read_sequence(args.sequence), frames, downscale=args.downscale,
                                 subframes=args.subframes, events=args.events, device=args.device,
                                 align=args.pixel_alignment, li_gain=args.li_gain,
                                 log=lambda m: print(m, flush=True))
    except (DataError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for window, rows in result.items():
        truth = rows["truth"]
        print(f"\nL_LI, li_window={window}, li_gain={args.li_gain}, events={args.events}, "
              f"mean over frames {args.frames}")
        print(f"  {'renders':20s} {'L_LI':>9s}  vs truth")
        for name, v in sorted(rows.items(), key=lambda kv: kv[1]):
            print(f"  {name:20s} {v:9.5f}  {100 * (v / truth - 1):+7.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
