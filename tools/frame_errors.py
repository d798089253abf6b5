"""Where a finished run's trajectory error lies, frame by frame.

Per frame, after the run's Sim(3) alignment on all frames (the one the ATE on all frames uses): the
mid-exposure position's error, the exposure start's and end's errors under the same alignment (from
RUN/exposure_start.txt and exposure_end.txt, where the run wrote them), and the length of the camera's
path inside the exposure against the truth's (the estimate scaled by the alignment) and the angle between
the two displacements (in the world frame, after the alignment). Then the keyframes,
aligned alone as the keyframe ATE is: each keyframe's error and its share of the squared error, and the
keyframe RMSE with the first keyframe left out and the rest aligned again, and each keyframe-to-keyframe
step's length against the truth's under that alignment (1 = right; a trend along the run is monocular scale
drift, which one Sim(3) leaves at the ends). The first keyframe holds the monocular gauge (its exposure start
never moves in the BA); docs/results-log.md section 1 found it holding 46-55 % of the event rows' squared
keyframe error (forty-ninth session): scale drift, the event rows' first step 1.2-1.45 times the truth's
length on the living sequences and 0.7-0.8 on office_harsh, their last 0.85-1.0 and 1.05-1.2 (fiftieth).

    python tools/frame_errors.py RUN [RUN ...] [--gt SEQUENCE] [--json OUT]

The ground truth is the sequence the run recorded (RUN/config.yaml) unless ``--gt`` names it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from motiongs.data.sequence import read_sequence
from motiongs.data.tum import Trajectory, read_tum
from motiongs.errors import DataError, MotionGSError
from motiongs.eval.ate import AlignmentError, apply_alignment, ate
from motiongs.eval.command import recorded_sequence
from motiongs.eval.exposure_motion import END_NAME, START_NAME, true_c2w
from motiongs.eval.protocol import frame_rows, read_keyframes, rows_at


def frame_errors(run_dir: Path, seq) -> dict:
    """{frames: [{frame, keyframe, mid_cm, start_cm, end_cm, motion_cm, true_motion_cm, direction_deg}], scale,
    keyframes: [{frame, error_cm, share, step_scale}], keyframe_rmse_cm, keyframe_rmse_without_first_cm} (module
    docstring; step_scale: the step from this keyframe to the next, None at the last); start/end/motion/
    direction entries are None without the run's exposure files (direction also where either displacement
    is zero)."""
    traj_path = run_dir / "trajectory.txt"
    if not traj_path.is_file():
        raise DataError(traj_path, "missing: not a finished run folder")
    if seq.groundtruth is None:
        raise DataError(seq.root / "groundtruth.txt", "missing: the frame errors need the ground truth")
    est = read_tum(traj_path)
    rows = frame_rows(est, seq)
    if not (rows >= 0).any():
        raise DataError(traj_path, f"no timestamp matches a frame of {seq.root} (a run of another sequence?)")
    keyframes = read_keyframes(run_dir / "keyframes.txt")
    bad = [k for k in keyframes if not 0 <= k < len(seq.frames) or rows[k] < 0]
    if bad:
        raise DataError(run_dir / "keyframes.txt", f"keyframe {bad[0]} is not a tracked frame of the sequence")
    alignment = ate(est, seq.groundtruth)
    aligned = apply_alignment(est, alignment)
    ends = None  # (aligned start and end trajectories, their row of each frame)
    if (run_dir / START_NAME).is_file() and (run_dir / END_NAME).is_file():
        s_traj, e_traj = read_tum(run_dir / START_NAME), read_tum(run_dir / END_NAME)
        ends = (apply_alignment(s_traj, alignment), apply_alignment(e_traj, alignment),
                rows_at(s_traj, np.array([f.t_start for f in seq.frames])),
                rows_at(e_traj, np.array([f.t_end for f in seq.frames])))
    frames, true_mid = [], {}
    for i, f in enumerate(seq.frames):
        if rows[i] < 0:
            continue
        true = true_c2w(seq, i, [est.t[rows[i]], f.t_start, f.t_end])[:, :3, 3]  # [3, 3] mid, start, end
        true_mid[i] = true[0]
        row = {"frame": i, "keyframe": i in keyframes,
               "mid_cm": float(100 * np.linalg.norm(aligned.positions[rows[i]] - true[0])), "start_cm": None,
               "end_cm": None, "motion_cm": None, "true_motion_cm": None, "direction_deg": None}
        if ends is not None and ends[2][i] >= 0 and ends[3][i] >= 0:
            p0, p1 = ends[0].positions[ends[2][i]], ends[1].positions[ends[3][i]]
            d_est, d_true = p1 - p0, true[2] - true[1]
            norms = np.linalg.norm(d_est) * np.linalg.norm(d_true)
            if norms > 0:
                row["direction_deg"] = float(np.degrees(np.arccos(np.clip(d_est @ d_true / norms, -1.0, 1.0))))
            row.update(start_cm=float(100 * np.linalg.norm(p0 - true[1])),
                       end_cm=float(100 * np.linalg.norm(p1 - true[2])),
                       motion_cm=float(100 * np.linalg.norm(d_est)), true_motion_cm=float(100 * np.linalg.norm(d_true)))
        frames.append(row)

    out = {"run": str(run_dir), "sequence": str(seq.root), "scale": alignment.scale, "frames": frames,
           "keyframes": [], "keyframe_rmse_cm": None, "keyframe_rmse_without_first_cm": None}
    if len(keyframes) >= 3:
        kf = sorted(keyframes)
        sub = lambda ks: Trajectory(t=est.t[rows[ks]], c2w=est.c2w[rows[ks]])  # noqa: E731
        res = ate(sub(kf), seq.groundtruth)
        sq = res.errors_cm ** 2
        pos = est.positions[rows[kf]]  # [K, 3]
        steps = [_step_scale(res.scale * (pos[j + 1] - pos[j]), true_mid[kf[j + 1]] - true_mid[kf[j]])
                 for j in range(len(kf) - 1)] + [None]
        out["keyframes"] = [{"frame": k, "error_cm": float(e), "share": float(s / sq.sum()) if sq.sum() else 0.0,
                             "step_scale": st} for k, e, s, st in zip(kf, res.errors_cm, sq, steps)]
        out["keyframe_rmse_cm"] = res.rmse_cm
        try:
            out["keyframe_rmse_without_first_cm"] = ate(sub(kf[1:]), seq.groundtruth).rmse_cm
        except AlignmentError:  # the rest too few or degenerate to align
            pass
    return out


def _step_scale(d_est: np.ndarray, d_true: np.ndarray) -> float | None:
    """|d_est| / |d_true| (both [3]); None where the truth did not move."""
    n = float(np.linalg.norm(d_true))
    return float(np.linalg.norm(d_est)) / n if n > 1e-9 else None


def _cm(v) -> str:
    return "–" if v is None or not np.isfinite(v) else f"{v:.2f}"


def report(r: dict) -> str:
    lines = [f"{r['run']} (ground truth {r['sequence']}; Sim(3) scale {r['scale']:.3f})",
             "frame  key  mid [cm]  start [cm]  end [cm]  motion / true [cm]  direction [deg]"]
    for f in r["frames"]:
        motion = "–" if f["motion_cm"] is None else f"{f['motion_cm']:.2f} / {f['true_motion_cm']:.2f}"
        lines.append(f"{f['frame']:5d}  {'K' if f['keyframe'] else ' ':>3}  {_cm(f['mid_cm']):>8}  "
                     f"{_cm(f['start_cm']):>10}  {_cm(f['end_cm']):>8}  {motion:>18}  "
                     f"{'–' if f['direction_deg'] is None else format(f['direction_deg'], '.0f'):>15}")
    if r["keyframes"]:
        lines.append("keyframes aligned alone: " + "  ".join(
            f"{k['frame']}: {k['error_cm']:.2f} cm ({100 * k['share']:.0f} %)" for k in r["keyframes"]))
        lines.append(f"keyframe RMSE {_cm(r['keyframe_rmse_cm'])} cm; without the first keyframe (aligned again) "
                     f"{_cm(r['keyframe_rmse_without_first_cm'])} cm")
        kfs = r["keyframes"]
        lines.append("keyframe steps / truth: " + "  ".join(
            f"{a['frame']}-{b['frame']}: {'–' if a['step_scale'] is None else format(a['step_scale'], '.2f')}"
            for a, b in zip(kfs, kfs[1:])))
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="finished `motiongs map` run folders")
    p.add_argument("--gt", type=Path, default=None, help="the sequence folder (default: the one each run recorded)")
    p.add_argument("--json", type=Path, default=None, help="also write the numbers of every run here")
    args = p.parse_args(argv)
    results = []
    try:
        for run in args.runs:
            seq_dir = args.gt or recorded_sequence(run)
            if seq_dir is None:
                raise DataError(run / "config.yaml", "records no sequence: pass --gt SEQUENCE")
            r = frame_errors(run, read_sequence(seq_dir, load_events=False))
            print(report(r), flush=True)
            results.append(r)
    except MotionGSError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
