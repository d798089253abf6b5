"""Score several runs of one sequence on the same frames: every frame that none of them made a keyframe.

The protocol (motiongs/eval/protocol.py) scores frames 0, 5, 10, ... less each run's own keyframes, so on a
short run every row has one or two frames, and each row its own. Here every run's final map (RUN/map.ply) is
rendered at its estimated poses (RUN/trajectory.txt) on the frames that all runs tracked and none made a
keyframe, at the working resolution (`eval.pose_refine.pose_refined_metrics` with 0 refinement steps: the
map and pose as the run left them), and the blurred input is scored on the same frames at that resolution:
the "dense" PSNR/SSIM columns of docs/results-log.md section 1 (twenty-fourth session). With `--refine-poses N`
each run is also scored with every pose refined N steps on the sharp ground truth (the map's own error,
without the pose's: `motiongs eval --refine-poses`, on the shared frames).

    python tools/common_frames.py RUN [RUN ...] [--device cpu] [--refine-poses 100]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from motiongs.data.sequence import load_frame_image, load_sharp_image, read_sequence
from motiongs.data.tum import read_tum
from motiongs.errors import DataError, MotionGSError
from motiongs.eval.command import recorded_sequence
from motiongs.eval.pose_refine import PoseRefineConfig, pose_refined_metrics
from motiongs.eval.protocol import frame_rows, read_keyframes, run_downscale, working_resolution_metrics


def common_frames(runs: list[Path], seq) -> list[int]:
    """Frames every run has a pose for and none made a keyframe (frame 0, always a keyframe, drops out)."""
    tracked = set(range(len(seq.frames)))
    keyframes: set[int] = set()
    for run in runs:
        rows = frame_rows(read_tum(run / "trajectory.txt"), seq)
        tracked &= {i for i, r in enumerate(rows) if r >= 0}
        keyframes |= set(read_keyframes(run / "keyframes.txt"))
    return sorted(i for i in tracked - keyframes if seq.frames[i].sharp_path is not None)


def score(runs: list[Path], device: str = "cpu", refine_poses: int = 0) -> dict:
    """{sequence, downscale, frames, blurred: {psnr, ssim}, runs: {RUN: {psnr, ssim[, psnr_refined,
    ssim_refined]}}} on the common frames; the refined pair with ``refine_poses`` > 0."""
    if not runs:
        raise ValueError("no run folder given")
    seqs = {recorded_sequence(run) for run in runs}
    if None in seqs or len(seqs) != 1:
        raise DataError(runs[0] / "config.yaml", f"the runs must record one and the same sequence, got {seqs}")
    scales = {run_downscale(run) for run in runs}
    if len(scales) != 1:
        raise DataError(runs[0] / "config.yaml", f"the runs work at different resolutions (system.downscale {scales})")
    seq_dir, s = seqs.pop(), scales.pop()
    seq = read_sequence(seq_dir, load_events=False)
    frames = common_frames(runs, seq)
    if not frames:
        raise DataError(seq_dir, "no frame with a sharp ground truth is tracked by every run and a keyframe of none")
    out = {"sequence": str(seq_dir), "downscale": s, "frames": frames, "runs": {}}
    for run in runs:
        m = pose_refined_metrics(run, seq, frames, s, torch.device(device), PoseRefineConfig(iters=0))
        out["runs"][str(run)] = {"psnr": m["psnr_pose_refined"], "ssim": m["ssim_pose_refined"]}
        if refine_poses > 0:
            m = pose_refined_metrics(run, seq, frames, s, torch.device(device), PoseRefineConfig(iters=refine_poses))
            out["runs"][str(run)].update(psnr_refined=m["psnr_pose_refined"], ssim_refined=m["ssim_pose_refined"])
    # the blurred input as the protocol scores a downscaled run's renders (mean per image at 1/s)
    blurred = working_resolution_metrics([(load_frame_image(seq, seq.frames[i]), load_sharp_image(seq, seq.frames[i]))
                                          for i in frames], s)
    out["blurred"] = {"psnr": blurred["psnr_working"], "ssim": blurred["ssim_working"]}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", type=Path, nargs="+", metavar="RUN", help="finished `motiongs map` run folders")
    p.add_argument("--device", default="cpu")
    p.add_argument("--refine-poses", type=int, default=0, metavar="N",
                   help="also score each run with its poses refined N steps on the sharp ground truth")
    args = p.parse_args(argv)
    if args.refine_poses < 0:
        p.error("--refine-poses must be >= 0")
    try:
        r = score(args.runs, args.device, args.refine_poses)
    except (MotionGSError, OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"{r['sequence']}: frames {', '.join(map(str, r['frames']))} at 1/{r['downscale']} of the resolution")
    print(f"  {'blurred input':40s} PSNR {r['blurred']['psnr']:6.2f} dB  SSIM {r['blurred']['ssim']:.3f}")
    for run, m in r["runs"].items():
        refined = f"  poses refined: PSNR {m['psnr_refined']:6.2f} dB  SSIM {m['ssim_refined']:.3f}" \
            if "psnr_refined" in m else ""
        print(f"  {run:40s} PSNR {m['psnr']:6.2f} dB  SSIM {m['ssim']:.3f}{refined}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
