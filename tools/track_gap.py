"""Does the tracker's loss prefer the pose the sharp ground truth prefers? For eval frames of a finished
run: A = the frame tracked again against the run's final map, from its saved exposure poses; R = A's
mid-exposure pose refined on the sharp ground truth (as `motiongs eval --refine-poses`); B = A's exposure
moved by that same correction and scored by the tracker (no step); C = B tracked. A loss at B above A's,
with C back at A, says the tracking objective's minimum lies off the pose the ground truth wants (a
bias no retrack can close); a lower one says the tracker stopped short.

    python tools/track_gap.py RUN_DIR SEQUENCE_DIR --frames 2,4,8 [--events]

``--events`` puts lambda_evt L_LI into the tracker (as tracking.retrack_event_loss does) where the run's
config keeps it out. The bend of a bent path starts at zero (the run does not save it). About ten
minutes a frame at 160x120 on a 2-core CPU with the blur model. docs/results-log.md section 1 (forty-fifth
session) reports it.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from motiongs import lie
from motiongs.data.sequence import load_sharp_image, read_sequence
from motiongs.data.tum import read_tum
from motiongs.errors import DataError, MotionGSError
from motiongs.eval.pose_refine import MapRenderer, PoseRefineConfig, psnr_of, refine_pose, viewmat_at
from motiongs.eval.protocol import frame_rows, to_working_resolution
from motiongs.gaussians import GaussianMap
from motiongs.slam import exposure
from motiongs.slam.config import load_config
from motiongs.slam.system import SLAM


def _rot_deg(T: torch.Tensor) -> float:
    return float(np.degrees(float(lie.se3_log(T.double())[3:].norm())))


def track_gap(run_dir: Path, seq_dir: Path, frames: list[int], events: bool = False,
              refine_iters: int = 100) -> list[dict]:
    """One row per frame: PSNR at A, R, C (working resolution), the tracking loss at A, B, C, and the
    rotation of R and of C from A's mid pose, degrees (see the module docstring)."""
    for name in ("map.ply", "trajectory.txt", "exposure_start.txt", "exposure_end.txt", "config.yaml"):
        if not (run_dir / name).is_file():
            raise DataError(run_dir / name, "missing: not a finished run folder")
    cfg = load_config(str(run_dir / "config.yaml"))
    cfg.system.progress = False
    if events:
        cfg = replace(cfg, loss=replace(cfg.loss, event_in_tracking=True))
    seq = read_sequence(seq_dir, load_events=cfg.method.uses_events)
    slam = SLAM(seq, cfg, torch.device("cpu"))
    gmap = GaussianMap.load_ply(run_dir / "map.ply").detached()
    mids, starts, ends = (read_tum(run_dir / n) for n in ("trajectory.txt", "exposure_start.txt", "exposure_end.txt"))
    rows = frame_rows(mids, seq)  # the three files hold one row per frame, in the same order
    tracker = slam.tracker  # built from cfg, L_LI in it with --events
    render = MapRenderer.of_run(gmap, seq.calib, max(1, cfg.system.downscale), cfg)
    out = []
    for i in frames:
        f = seq.frames[i]
        if f.sharp_path is None or rows[i] < 0:
            raise MotionGSError(f"{run_dir}: frame {i} has no sharp ground truth or no estimated pose")
        gt = torch.from_numpy(np.ascontiguousarray(to_working_resolution(load_sharp_image(seq, f),
                                                                         max(1, cfg.system.downscale)))).float()
        img, ev = slam.image(i), slam.events(i)
        a = tracker.track(gmap, img, viewmat_at(starts, rows[i]).float(), viewmat_at(ends, rows[i]).float(), ev,
                          f.t_start, f.t_end)
        mid_a = exposure.mid_pose(a.viewmat_start, a.viewmat_end, a.bend)
        refined = refine_pose(lambda v: render(v)[0], mid_a.double(), gt, PoseRefineConfig(iters=refine_iters))
        move = refined.float() @ torch.linalg.inv(mid_a)
        b_args = (gmap, img, move @ a.viewmat_start, move @ a.viewmat_end, ev, f.t_start, f.t_end, a.brightness)
        b = tracker.track(*b_args, init_bend=a.bend, iters=0)
        c = tracker.track(*b_args, init_bend=a.bend)
        mid_c = exposure.mid_pose(c.viewmat_start, c.viewmat_end, c.bend)
        with torch.no_grad():
            psnr = [psnr_of(render(v)[0], gt) for v in (mid_a, refined.float(), mid_c)]
        out.append({"frame": i, "psnr_a": psnr[0], "psnr_r": psnr[1], "psnr_c": psnr[2], "loss_a": a.loss,
                    "loss_b": b.loss, "loss_c": c.loss, "r_from_a_deg": _rot_deg(move),
                    "c_from_a_deg": _rot_deg(mid_c @ torch.linalg.inv(mid_a))})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("sequence", type=Path)
    ap.add_argument("--frames", required=True, help="comma-separated eval frames")
    ap.add_argument("--events", action="store_true", help="lambda_evt L_LI in the tracker")
    ap.add_argument("--refine-iters", type=int, default=100)
    args = ap.parse_args(argv)
    try:
        frames = [int(x) for x in args.frames.split(",")]
    except ValueError:
        print(f"error: --frames must be comma-separated integers, not {args.frames!r}", file=sys.stderr)
        return 2
    print("frame  PSNR A / R / C [dB]     tracking loss A / B / C     R, C from A [deg]")
    try:
        for r in track_gap(args.run_dir, args.sequence, frames, args.events, args.refine_iters):
            print(f"{r['frame']:5d}  {r['psnr_a']:5.2f} / {r['psnr_r']:5.2f} / {r['psnr_c']:5.2f}   "
                  f"{r['loss_a']:.5f} / {r['loss_b']:.5f} / {r['loss_c']:.5f}   "
                  f"{r['r_from_a_deg']:.3f}, {r['c_from_a_deg']:.3f}", flush=True)
    except MotionGSError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
