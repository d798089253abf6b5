"""How many events a sequence's exposures hold per pixel and per pixel of image motion (results.md section 6 (d)).

For each of the first N frames: the events inside its exposure window [t_start, t_end], per pixel of the
sensor, and that divided by the frame's blur length in pixels (the simulator's `blur_px_per_frame` in
meta.yaml: the largest projected path of a scene point inside the exposure). A scene with less texture
contrast fires fewer events for the same motion; this is the measurement a rule for λ_evt from the scene
would start from (office_harsh, which wants λ_evt 0.25, against the living sequences at 0.5).

    python tools/event_density.py SEQ [SEQ ...] [--frames 15]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from motiongs.data.sequence import read_sequence
from motiongs.errors import DataError, MotionGSError


def event_density(seq_dir: str | Path, frames: int | None = None) -> dict:
    """{frames, blur_px_mean, events_per_px, events_per_px_per_blur_px} over the first ``frames`` frames
    (all when None): per-frame means, and per blur pixel the per-frame ratio's mean."""
    seq = read_sequence(seq_dir)
    if seq.events is None or len(seq.events) == 0:
        raise DataError(seq.root, "holds no events")
    blur = seq.meta.get("blur_px_per_frame")
    if not blur:
        raise DataError(seq.root / "meta.yaml", "has no blur_px_per_frame (a sequence `motiongs simulate` wrote)")
    n = min(len(seq.frames), len(blur), frames or len(seq.frames))
    t = seq.events.t  # [M] sorted seconds
    counts = np.array([np.searchsorted(t, f.t_end, "right") - np.searchsorted(t, f.t_start, "left")
                       for f in seq.frames[:n]], dtype=np.float64)  # [n]
    per_px = counts / (seq.calib.width * seq.calib.height)
    blur_px = np.asarray(blur[:n], dtype=np.float64)
    moving = blur_px > 0
    return {"frames": n, "blur_px_mean": float(blur_px.mean()), "events_per_px": float(per_px.mean()),
            "events_per_px_per_blur_px": float(np.mean(per_px[moving] / blur_px[moving])) if moving.any() else None}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sequences", type=Path, nargs="+", metavar="SEQ", help="sequence folders (`motiongs simulate`)")
    p.add_argument("--frames", type=int, default=None, metavar="N", help="the first N frames (default all)")
    args = p.parse_args(argv)
    if args.frames is not None and args.frames < 1:
        p.error("--frames must be >= 1")
    for s in args.sequences:
        try:
            d = event_density(s, args.frames)
        except (MotionGSError, OSError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 1
        per_blur = "–" if d["events_per_px_per_blur_px"] is None else f"{d['events_per_px_per_blur_px']:.4f}"
        print(f"{s.name:20s} {d['frames']:3d} frames  blur {d['blur_px_mean']:6.2f} px  "
              f"events/px/exposure {d['events_per_px']:.3f}  per px of blur {per_blur}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
