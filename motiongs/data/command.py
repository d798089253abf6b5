"""Check a sequence folder before running SLAM (`motiongs inspect SEQ`): what was read, and what looks wrong."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

GT_MATCH_S = 0.01  # s, the pose association tolerance of `motiongs eval` (motiongs.eval.protocol.MAX_DT)


def _stats(a: np.ndarray) -> dict | None:
    if len(a) == 0:
        return None
    return {"min": float(np.min(a)), "median": float(np.median(a)), "max": float(np.max(a))}


def _count_frames(n: int, what: str) -> str:
    """'1 frame has ...' / '3 frames have ...' (``what`` written for the plural)."""
    if n == 1:
        what = "has" + what[4:] if what.startswith("have") else what
        return f"1 frame {what}"
    return f"{n} frames {what}"


def inspect_sequence(root: str | Path, *, load_events: bool = True) -> dict:
    """Read ``root`` with ``read_sequence`` and summarise it as a JSON-ready dict (``warnings``: what a
    user should look at). Bad input raises ``DataError`` as ``read_sequence`` does."""
    from motiongs.data.sequence import read_sequence

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        seq = read_sequence(root, load_events=load_events)
    notes = [str(w.message) for w in caught]
    c, meta, frames = seq.calib, seq.meta, seq.frames
    t = np.array([f.t for f in frames])
    t0 = np.array([f.t_start for f in frames])
    t1 = np.array([f.t_end for f in frames])
    exposure = t1 - t0
    span = float(t[-1] - t[0])
    n = len(frames)

    report: dict = {
        "folder": str(seq.root),
        "image_size": [c.width, c.height],
        "intrinsics": {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
                       "distortion": [float(v) for v in np.asarray(c.dist).reshape(-1)],
                       "distorted": c.distorted},
        "frames": {"count": n, "t_first": float(t[0]), "t_last": float(t[-1]), "span_s": span,
                   "rate_hz": (n - 1) / span if n > 1 and span > 0 else None,
                   "exposure_source": meta.get("exposure_source"), "exposure_s": _stats(exposure)},
    }

    n_zero = int(np.count_nonzero(exposure <= 0))
    if n_zero:
        notes.append(f"{_count_frames(n_zero, 'have zero exposure')} (source: {meta.get('exposure_source')}); "
                     "they are taken as sharp")
    n_overlap = int(np.count_nonzero(t1[:-1] > t0[1:]))
    if n_overlap:
        notes.append(f"{_count_frames(n_overlap, 'have an exposure that overlaps the next frame')} "
                     "(check the units of exposures.txt / exposure_s)")

    ev = seq.events
    events: dict = {"file": None if seq.events_path is None else str(seq.events_path), "loaded": ev is not None}
    if seq.events_path is None:
        notes.append("no events file (events.h5|.hdf5|.npz|.txt|.aedat4): SLAM runs without the event loss")
    if ev is not None:
        m = len(ev)
        per_frame = np.searchsorted(ev.t, t1, side="right") - np.searchsorted(ev.t, t0, side="left")
        events.update({
            "count": m, "t_first": float(ev.t[0]) if m else None, "t_last": float(ev.t[-1]) if m else None,
            "duration_s": ev.duration, "rate_per_s": m / ev.duration if ev.duration > 0 else None,
            "on_fraction": ev.on_fraction if m else None,
            "per_frame_exposure_median": float(np.median(per_frame)),
        })
        if m == 0:
            notes.append("the events file holds no events")
        else:
            outside = int(np.count_nonzero((t0 < ev.t[0]) | (t1 > ev.t[-1])))
            if outside:
                notes.append(f"{_count_frames(outside, 'have an exposure reaching outside the event time span')} "
                             f"[{ev.t[0]:.6f}, {ev.t[-1]:.6f}] s")
            empty = int(np.count_nonzero((per_frame == 0) & (exposure > 0)))
            if empty and empty > outside:
                notes.append(_count_frames(empty, "have no events during exposure"))
            if not 0.05 <= ev.on_fraction <= 0.95:
                notes.append(f"ON fraction is {ev.on_fraction:.3f}: check the polarity convention")
    report["events"] = events

    gt = seq.groundtruth
    report["groundtruth"] = {"present": gt is not None}
    if gt is not None:
        outside = int(np.count_nonzero((t < gt.t[0]) | (t > gt.t[-1])))
        j = np.clip(np.searchsorted(gt.t, t), 1, max(len(gt) - 1, 1))
        nearest = np.minimum(np.abs(t - gt.t[j - 1]), np.abs(t - gt.t[np.minimum(j, len(gt) - 1)]))
        far = int(np.count_nonzero(nearest > GT_MATCH_S))
        report["groundtruth"].update({
            "poses": len(gt), "t_first": float(gt.t[0]), "t_last": float(gt.t[-1]),
            "span_s": float(gt.t[-1] - gt.t[0]), "covers_frames": outside == 0,
            "frames_outside_span": outside, "frames_without_pose_within_10ms": far,
        })
        if outside:
            notes.append(f"ground truth [{gt.t[0]:.6f}, {gt.t[-1]:.6f}] s does not cover "
                         f"{outside} frame timestamp{'s' if outside != 1 else ''}")
        elif far:
            notes.append(f"{_count_frames(far, 'have no ground-truth pose within 10 ms')} "
                         "(`motiongs eval` skips them unless --association interpolate)")
    else:
        notes.append("no groundtruth.txt: `motiongs eval` needs ground truth for ATE")

    n_sharp = sum(f.sharp_path is not None for f in frames)
    n_depth = sum(f.depth_path is not None for f in frames)
    report["sharp_images"] = {"present": n_sharp > 0, "frames": n_sharp}
    report["depth"] = {"present": n_depth > 0, "frames": n_depth}
    for name, k in (("sharp images", n_sharp), ("depth maps", n_depth)):
        if 0 < k < n:
            notes.append(f"{name} for {k} of {n} frames only")
    report["contrast_threshold"] = meta.get("contrast_threshold")
    if ev is not None and len(ev) and meta.get("contrast_threshold") is None:
        notes.append("meta.yaml states no contrast_threshold: the config's value is used")
    report["warnings"] = notes
    return report


def _g(v, spec: str = ".6g", unit: str = "") -> str:
    return "-" if v is None else f"{format(v, spec)}{unit}"


def print_table(r: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"motiongs inspect {r['folder']}", show_header=True)
    table.add_column("item")
    table.add_column("value")
    k, fr, ev, gt = r["intrinsics"], r["frames"], r["events"], r["groundtruth"]
    table.add_row("image size", f"{r['image_size'][0]}x{r['image_size'][1]}")
    table.add_row("intrinsics fx fy cx cy", " ".join(_g(k[n], ".4f") for n in ("fx", "fy", "cx", "cy")))
    table.add_row("distortion", " ".join(_g(v, ".4g") for v in k["distortion"]) if k["distorted"] else "none")
    table.add_row("frames", str(fr["count"]))
    table.add_row("time span", f"{fr['t_first']:.6f} .. {fr['t_last']:.6f} s ({fr['span_s']:.3f} s)")
    table.add_row("frame rate", _g(fr["rate_hz"], ".2f", " Hz"))
    ex = fr["exposure_s"] or {}
    table.add_row("exposure source", str(fr["exposure_source"]))
    table.add_row("exposure min / median / max",
                  " / ".join(_g(None if ex.get(n) is None else 1e3 * ex[n], ".3f") for n in ("min", "median", "max"))
                  + " ms")
    table.add_row("events file", ev["file"] or "none")
    if ev["loaded"]:
        table.add_row("events", f"{ev['count']:,}")
        table.add_row("event duration", _g(ev["duration_s"], ".3f", " s"))
        table.add_row("event rate", _g(ev["rate_per_s"], ",.0f", " ev/s"))
        table.add_row("ON fraction", _g(ev["on_fraction"], ".3f"))
        table.add_row("events per exposure (median)", _g(ev["per_frame_exposure_median"], ",.0f"))
    elif ev["file"]:
        table.add_row("events", "not read (--no-events)")
    if gt["present"]:
        covers = "yes" if gt["covers_frames"] else f"no ({gt['frames_outside_span']} outside)"
        table.add_row("ground truth", f"{gt['poses']} poses, {gt['t_first']:.6f} .. {gt['t_last']:.6f} s "
                                      f"({gt['span_s']:.3f} s), covers frames: {covers}")
    else:
        table.add_row("ground truth", "none")
    for key, name in (("sharp_images", "sharp images"), ("depth", "depth")):
        table.add_row(name, f"{r[key]['frames']} frames" if r[key]["present"] else "none")
    table.add_row("contrast threshold", _g(r["contrast_threshold"], ".4g"))
    console = Console()
    console.print(table)
    for msg in r["warnings"]:
        console.print(f"[yellow]warning:[/yellow] {msg}", highlight=False)
    if not r["warnings"]:
        console.print("[green]no warnings[/green]")


def run(args: argparse.Namespace) -> int:
    report = inspect_sequence(args.seq, load_events=not args.no_events)
    if args.json:
        json.dump(report, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print_table(report)
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("inspect", help="check a sequence folder: sizes, times, exposures, events, ground truth",
                              description=__doc__.splitlines()[0])
    p.add_argument("seq", metavar="SEQ", help="sequence folder (DESIGN §5, ECD-compatible)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of a table")
    p.add_argument("--no-events", action="store_true", help="do not read the events file (faster on big recordings)")
    p.set_defaults(func=run)
