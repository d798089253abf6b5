"""Where do L_photo and L_LI have their minimum when the map is right? On a sequence made by `motiongs
simulate`, a map is built at the true poses from the sharp frames (`tools/map_at_truth.py`: A0,
seeded from the true depth), frozen, and for each frame given both terms of the tracker's loss (eq. 10,
the variant's config) are evaluated with the true exposure shifted as a whole along the camera's own
x, y and z axes, and turned about them (rx, ry, rz): a common left delta of both exposure poses,
metres and radians; and with the motion inside the exposure scaled about its geodesic midpoint
(span: 0 is no motion, 1 the truth's). A term whose minimum lies at 0 (span: 1) is unbiased there;
how much it rises over the scan is how sharply it localises, and L_LI's rise over L_photo's (printed
per axis and as a mean over the pose axes) how much more sharply the event term does at the weights
scanned. With ``--true-bend`` (and
blur.motion_model quadratic) the path is bent through the true mid-exposure pose, the bend carried
along unchanged: the terms of the right path model rather than eq. 2's geodesic.

    python tools/scan_at_truth.py data/suite/office_harsh --frames 8,14 --set system.downscale=2
    python tools/scan_at_truth.py data/harsh/living_shaky --frames 1,2 --map true_map.ply ...  # a saved map

docs/results-log.md section 1 (twenty-third and forty-eighth sessions) reports it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from motiongs import lie
from motiongs.data.sequence import read_sequence
from motiongs.errors import MotionGSError
from motiongs.gaussians import GaussianMap
from motiongs.slam import exposure
from motiongs.slam.config import load_config
from motiongs.slam.system import SLAM
from motiongs.slam.tracker import Tracker
from motiongs.warp_bridge import resolve_device

sys.path.insert(0, str(Path(__file__).parent))  # tools/ is no package: a sibling script imports so
import map_at_truth as MAP_AT_TRUTH  # noqa: E402

SHIFTS_M = (-0.02, -0.01, -0.005, 0.0, 0.005, 0.01, 0.02)
TURNS_RAD = (-0.035, -0.0175, -0.0087, 0.0, 0.0087, 0.0175, 0.035)  # 0.5, 1 and 2 degrees each way
SPAN_SCALES = (0.0, 0.5, 0.8, 1.0, 1.25, 1.6, 2.0)
AXES = ("x", "y", "z", "rx", "ry", "rz", "span")  # the delta's rows (rho, omega), camera frame; the span


def scan(seq, cfg, gmap, device: torch.device, frames: list[int], shifts=SHIFTS_M, turns=TURNS_RAD,
         spans=SPAN_SCALES, true_bend: bool = False) -> list[dict]:
    """Per frame {"frame", "axes": {"x"|"y"|"z": [(shift m, lambda_photo L_photo, lambda_evt L_LI or None)],
    "rx"|"ry"|"rz": [(turn rad, ...)], "span": [(scale, ...)]}} at the frozen map ``gmap`` (a GaussianMap in
    the world frame, metric). ``true_bend``: each exposure bent through its true mid pose
    (`map_at_truth.true_bend`; cfg's blur.motion_model must be quadratic)."""
    slam = SLAM(seq, cfg, device)  # the inputs as a run of cfg sees them (resolution, events)
    tracker = Tracker(cfg, slam.K, slam.width, slam.height)
    cached = exposure.CachedArgs(gmap.detached())
    lam = tracker._event_weight()  # lambda_evt of eq. 10 as the tracker weighs it
    rows = []
    for i in frames:
        if not 0 <= i < len(seq.frames):
            raise MotionGSError(f"{seq.root}: frame {i} outside 0..{len(seq.frames) - 1}")
        f = seq.frames[i]
        vs, ve = MAP_AT_TRUTH.as_rendered(cfg, seq, i, *MAP_AT_TRUTH.true_viewmats(seq, i))
        image, events = slam.image(i), slam.events(i)
        ctx, mask = tracker.frame_inputs(cached, vs, ve, image, events, f.t_start, f.t_end)
        bend = MAP_AT_TRUTH.true_bend(seq, i, vs, ve) if true_bend else None
        axes = {}
        for a, (name, steps) in enumerate(zip(AXES, (shifts,) * 3 + (turns,) * 3 + (spans,))):
            cells = []
            for s in steps:
                if name == "span":  # the motion scaled about the midpoint: eq. 2's geodesic at (1 -+ s) / 2
                    shifted = lie.interpolate(vs, ve, torch.tensor([0.5 * (1 - s), 0.5 * (1 + s)]))  # [2, 4, 4]
                else:  # a common left delta on row a of (rho, omega)
                    delta = torch.zeros(2, 6)
                    delta[:, a] = float(s)
                    shifted = lie.apply_delta(torch.stack([vs, ve]), delta)
                with torch.no_grad():
                    photo, event, _, _ = tracker._terms(cached, (shifted[0], shifted[1], bend),
                                                        torch.zeros(2, device=device), image, mask, ctx)
                cells.append((float(s), float(photo),
                              None if event is None else lam * float(event)))
            axes[name] = cells
        rows.append({"frame": i, "axes": axes})
    return rows


def lowest_at(axis: str, cells: list[tuple], values: list[float]) -> str:
    """Where ``values`` (one per cell of ``axis``) is least: millimetres, degrees on a turn axis, the scale
    of the span."""
    step = cells[int(np.argmin(values))][0]
    if axis == "span":
        return f"x{step:.2f}"
    return f"{step * 1000:+.0f} mm" if axis in ("x", "y", "z") else f"{np.degrees(step):+.1f} deg"


def rise(values: list[float]) -> float:
    """How much a term rises over a scan: its largest value less its least."""
    return max(values) - min(values)


def rise_ratio(cells: list[tuple]) -> float:
    """lambda_evt L_LI's rise over L_photo's on one axis: how much more sharply the event term localises
    the exposure there than the photometric term, at the weights scanned (cells of `scan`; needs L_LI)."""
    return rise([c[2] for c in cells]) / max(rise([c[1] for c in cells]), 1e-12)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sequence", type=Path, help="a sequence written by `motiongs simulate` (sharp frames, depth)")
    p.add_argument("--frames", default="8,14", help="frames to scan, comma-separated")
    p.add_argument("--keyframes", default="", help="the true-pose map's keyframes (default: every 4th frame)")
    p.add_argument("--iters", type=int, default=60, help="window BA iterations per keyframe of that map")
    p.add_argument("--map", default=None, metavar="PLY",
                   help="scan at this map (tools/track_at_truth.py --save-map) instead of building one")
    p.add_argument("--config", default="ablation/a2.yaml", help="the tracker whose loss is scanned")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="config overrides for the map and the scanned loss alike, e.g. system.downscale=2")
    p.add_argument("--true-bend", action="store_true",
                   help="bend each exposure's path through its true mid pose (with blur.motion_model=quadratic)")
    p.add_argument("--device", default="cpu")
    args = p.parse_args(argv)
    try:
        device = resolve_device(args.device)
        seq = read_sequence(args.sequence)
        frames = [int(x) for x in args.frames.split(",")]
        keyframes = ([int(x) for x in args.keyframes.split(",")] if args.keyframes
                     else list(range(0, len(seq.frames), 4)))
        cfg = load_config(args.config, args.overrides)
        if args.true_bend and cfg.blur.motion_model != "quadratic":  # before a map is built
            raise MotionGSError("--true-bend needs the bent path: --set blur.motion_model=quadratic")
        if args.map:
            gmap = GaussianMap.load_ply(args.map, device)
        else:
            map_cfg = load_config("ablation/a0.yaml", [*args.overrides, *MAP_AT_TRUTH.AT_TRUTH, "system.input=sharp"])
            gmap = MAP_AT_TRUTH.map_at_truth(seq, map_cfg, device, keyframes, [], iters=args.iters,
                                             log=lambda m: print(m, file=sys.stderr))["map"]
        rows = scan(seq, cfg, gmap, device, frames, true_bend=args.true_bend)
    except (MotionGSError, OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    for r in rows:
        print(f"frame {r['frame']}:")
        ratios = {}  # axis -> L_LI's rise over L_photo's
        for name, cells in r["axes"].items():
            line = f"  {name}: L_photo lowest at {lowest_at(name, cells, [c[1] for c in cells])}"
            line += f" (rise {rise([c[1] for c in cells]):.4f})"
            if cells[0][2] is not None:
                ev, ratios[name] = [c[2] for c in cells], rise_ratio(cells)
                line += (f", lambda L_LI at {lowest_at(name, cells, ev)} (rise {rise(ev):.4f}, "
                         f"{ratios[name]:.2f}x L_photo's)")
            print(line)
        if ratios:
            pose = [ratios[a] for a in AXES[:6]]  # the pose axes, not the span
            print(f"  L_LI's rise over L_photo's on the pose axes: mean {np.mean(pose):.2f} "
                  f"({min(pose):.2f}-{max(pose):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
