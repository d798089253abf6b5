"""Where a finished run's PSNR goes, frame by frame: the share of the render the final map leaves empty,
how much of it lies in a band along the image's edge, how much of the frame's squared error the empty
pixels hold, and how much PSNR a pose refined on the sharp ground truth gains (the correction's size).

    python tools/render_gap.py RUN_DIR SEQUENCE_DIR [--band 0.05] [--refine-iters 100] [--frames 1,2|keyframes]

``--frames keyframes`` scores the run's keyframes instead of its eval frames: their poses were fitted with
the map, so what a refinement on the ground truth gains there is the map's own misregistration, not a
tracker's error.

The empty share and the error are taken at full resolution (as the protocol's PSNR); the pose refinement
at the run's working resolution (as `motiongs eval --refine-poses`). docs/results-log.md section 1
(forty-fifth session) reports it: with every run ending on a keyframe the empty pixels held 1-3 % of the
squared error, and sub-degree pose corrections gained up to 7 dB on single frames.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from motiongs import lie
from motiongs.data.sequence import load_sharp_image, read_sequence
from motiongs.data.tum import read_tum
from motiongs.errors import DataError, MotionGSError
from motiongs.eval.pose_refine import MapRenderer, PoseRefineConfig, psnr_of, refine_pose, viewmat_at
from motiongs.eval.protocol import frame_rows, read_keyframes, to_working_resolution
from motiongs.gaussians import GaussianMap
from motiongs.slam.config import load_config


def empty_error_share(img: np.ndarray, alpha: np.ndarray, gt: np.ndarray, visible_alpha: float,
                      band: int) -> dict:
    """img, gt [H, W, 3]; alpha [H, W]. {empty: share of pixels with alpha <= visible_alpha, in_band: share
    of those within ``band`` px of an edge, error_share: their share of the squared error}."""
    se = ((img.astype(np.float64) - gt.astype(np.float64)) ** 2).sum(-1)
    empty = alpha <= visible_alpha
    edge = np.zeros_like(empty)
    edge[:band], edge[-band:], edge[:, :band], edge[:, -band:] = True, True, True, True
    n_empty = int(empty.sum())
    return {"empty": float(empty.mean()), "in_band": float((empty & edge).sum() / n_empty) if n_empty else 0.0,
            "error_share": float(se[empty].sum() / se.sum()) if se.sum() > 0 else 0.0}


def render_gap(run_dir: Path, seq_dir: Path, band_share: float, refine_iters: int,
               frames: list[int] | str | None = None) -> list[dict]:
    """One row per frame: ``frames`` (indices), "keyframes" (the run's keyframes.txt) or None (the eval
    frames of the run's metrics.json); see the module docstring."""
    for name in ("map.ply", "trajectory.txt", "metrics.json", "config.yaml"):
        if not (run_dir / name).is_file():
            raise DataError(run_dir / name, "missing: not a finished run folder")
    seq = read_sequence(seq_dir, load_events=False)
    cfg = load_config(str(run_dir / "config.yaml"))
    if frames is None:
        frames = json.loads((run_dir / "metrics.json").read_text()).get("eval_frames", [])
    elif frames == "keyframes":
        frames = read_keyframes(run_dir / "keyframes.txt")
    bad = [i for i in frames if not 0 <= i < len(seq.frames)]
    if bad:
        raise MotionGSError(f"{seq_dir}: frames {bad} out of range (the sequence has {len(seq.frames)})")
    gmap = GaussianMap.load_ply(run_dir / "map.ply")
    est = read_tum(run_dir / "trajectory.txt")
    rows = frame_rows(est, seq)
    s = max(1, cfg.system.downscale)
    # full size as the protocol renders it (its low-pass scaled: render.scale_eps2d), the working size as the run
    full, working = MapRenderer.of_run(gmap, seq.calib, 1, cfg), MapRenderer.of_run(gmap, seq.calib, s, cfg)
    band = max(1, round(band_share * seq.calib.width))
    out = []
    for i in frames:
        f = seq.frames[i]
        if f.sharp_path is None or rows[i] < 0:
            continue
        gt = load_sharp_image(seq, f)
        viewmat = viewmat_at(est, rows[i])
        with torch.no_grad():
            img, alpha = full(viewmat)
        row = {"frame": i, **empty_error_share(img.clamp(0, 1).cpu().numpy(), alpha.cpu().numpy(), gt,
                                                 cfg.tracking.visible_alpha, band)}
        gt_w = torch.from_numpy(np.ascontiguousarray(to_working_resolution(gt, s))).float().to(gmap.device)
        refined = refine_pose(lambda v: working(v)[0], viewmat, gt_w, PoseRefineConfig(iters=refine_iters))
        with torch.no_grad():
            row["psnr_working"], row["psnr_refined"] = (psnr_of(working(v)[0], gt_w) for v in (viewmat, refined))
        xi = lie.se3_log(refined @ torch.linalg.inv(viewmat))  # the correction, in the camera frame
        row["correction_deg"] = float(np.degrees(float(xi[3:].norm())))
        row["correction_trans"] = float(xi[:3].norm())  # map units
        out.append(row)
    return out


def _line(label: str, r: dict) -> str:
    return (f"{label:>5}  {100 * r['empty']:9.2f}  {100 * r['in_band']:16.1f}  {100 * r['error_share']:19.1f}  "
            f"{r['psnr_working']:12.2f} -> {r['psnr_refined']:5.2f}  {r['correction_deg']:.3f} / "
            f"{r['correction_trans']:.4f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("sequence", type=Path)
    ap.add_argument("--band", type=float, default=0.05, help="edge band, share of the image width")
    ap.add_argument("--refine-iters", type=int, default=100)
    ap.add_argument("--frames", default=None,
                    help="comma-separated frame indices, or 'keyframes' (default: the run's eval frames)")
    args = ap.parse_args(argv)
    frames = args.frames
    if frames not in (None, "keyframes"):
        try:
            frames = [int(x) for x in frames.split(",")]
        except ValueError:
            print(f"error: --frames wants comma-separated frame indices or 'keyframes', got {frames!r}",
                  file=sys.stderr)
            return 2
    try:
        rows = render_gap(args.run_dir, args.sequence, args.band, args.refine_iters, frames)
    except MotionGSError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print("frame  empty [%]  in edge band [%]  its error share [%]  PSNR working -> refined  correction [deg / units]")
    for r in rows:
        print(_line(str(r["frame"]), r))
    if rows:
        print(_line("mean", {k: float(np.mean([r[k] for r in rows])) for k in rows[0] if k != "frame"}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
