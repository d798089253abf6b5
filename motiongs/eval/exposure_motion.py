"""How well a run estimated the motion inside each exposure: the blur its model renders (eq. 1-2).

ATE scores where each exposure lies (its mid pose); a blur-aware tracker also estimates how far the
camera moved while the shutter was open (T_start -> T_end), which sets the blur of every render and
of every keyframe the map is fitted to. Against a ground truth sampled densely enough to resolve the
exposure, per frame:

- rotation: the angle of R_start^T R_end, estimate against truth (scale-free);
- translation: |p_end - p_start|, the estimate scaled by the ATE's Sim(3) scale, against truth, and the
  cosine between the two directions, each in its own exposure-start camera frame (the same sensor
  axes; the Sim(3) rotation, fitted to camera centres alone, leaves orientation free on a straight
  path, so it is not used).

Reported as medians over the frames whose true motion is measurable (ratios 1 = right, > 1 = the run
thinks the blur is longer than it was). A run without a blur model has no intra-exposure motion: its
ratios are 0. Inputs: RUN/exposure_start.txt and RUN/exposure_end.txt (TUM, one row per frame at the
exposure start and end times), written by `motiongs map`.
"""

from __future__ import annotations

import numpy as np

from motiongs.data.tum import Trajectory
from motiongs.errors import DataError
from motiongs.eval.ate import AlignmentError, interpolate_poses, relative_angle

START_NAME, END_NAME = "exposure_start.txt", "exposure_end.txt"
MIN_ROT_RAD = 1e-4  # true rotation below this is not measured (ratio undefined)
MIN_TRANS_M = 1e-4  # true translation below this: idem
MAX_GT_STEP = 0.5  # the ground truth must be sampled at least twice per exposure


def true_c2w(seq, i: int, times) -> np.ndarray:
    """Camera-to-world [T, 4, 4] of frame ``i`` at ``times`` [T] (seconds), interpolated in the sequence's
    ground truth (a DataError naming groundtruth.txt when there is none or it does not cover them)."""
    gt_file = seq.root / "groundtruth.txt"
    if seq.groundtruth is None:
        raise DataError(gt_file, "missing: the true exposure poses need the ground truth")
    times = np.asarray(times, dtype=np.float64)
    keep, c2w = interpolate_poses(seq.groundtruth, times)
    if len(keep) != len(times):
        raise DataError(gt_file, f"frame {i}: its exposure lies outside the ground truth's time span")
    return c2w


def true_exposure_c2w(seq, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Camera-to-world [4, 4] of frame ``i`` at its exposure start and end (`true_c2w`)."""
    f = seq.frames[i]
    c2w = true_c2w(seq, i, [f.t_start, f.t_end])
    return c2w[0], c2w[1]


def exposure_motion(start: Trajectory, end: Trajectory, gt: Trajectory, scale: float) -> dict:
    """Intra-exposure motion of ``start``/``end`` (row k of each = frame k) against ``gt``; ``scale``
    takes the estimate's translations to metres (the ATE's Sim(3) scale; 1 for metric runs)."""
    if len(start.t) != len(end.t) or len(start.t) == 0:
        raise AlignmentError(f"exposure start and end poses differ in number ({len(start.t)} vs {len(end.t)}) "
                             "or are empty")
    spans = end.t - start.t
    if np.any(spans < 0):
        raise AlignmentError("an exposure ends before it starts")
    steps = np.diff(gt.t)
    if len(steps) == 0 or np.median(steps) > MAX_GT_STEP * max(float(np.median(spans)), 1e-12):
        raise AlignmentError(f"the ground truth (median step {np.median(steps) if len(steps) else 0:.4f} s) does "
                             f"not resolve exposures of {np.median(spans):.4f} s")
    keep_s, gs = interpolate_poses(gt, start.t)
    keep_e, ge = interpolate_poses(gt, end.t)
    both = np.intersect1d(keep_s, keep_e)
    if len(both) == 0:
        raise AlignmentError("no exposure lies inside the ground truth's time span")
    gs = gs[np.searchsorted(keep_s, both)]
    ge = ge[np.searchsorted(keep_e, both)]
    es, ee = start.c2w[both], end.c2w[both]

    rot_gt, rot_est = relative_angle(gs[:, :3, :3], ge[:, :3, :3]), relative_angle(es[:, :3, :3], ee[:, :3, :3])
    # [F, 3] displacements in the exposure-start camera frame: R_start^T (p_end - p_start)
    d_gt = np.einsum("fji,fj->fi", gs[:, :3, :3], ge[:, :3, 3] - gs[:, :3, 3])
    d_est = scale * np.einsum("fji,fj->fi", es[:, :3, :3], ee[:, :3, 3] - es[:, :3, 3])
    n_gt, n_est = np.linalg.norm(d_gt, axis=1), np.linalg.norm(d_est, axis=1)
    rot_ok, trans_ok = rot_gt > MIN_ROT_RAD, n_gt > MIN_TRANS_M
    cos = (d_gt * d_est).sum(1) / np.maximum(n_gt * n_est, 1e-12)
    med = lambda x: float(np.median(x)) if len(x) else None  # noqa: E731
    return {
        "n_frames": int(len(both)),
        "rot_ratio_median": med(rot_est[rot_ok] / rot_gt[rot_ok]),
        "rot_err_deg_median": med(np.degrees(np.abs(rot_est - rot_gt))),
        "rot_gt_deg_median": med(np.degrees(rot_gt)),
        "trans_ratio_median": med(n_est[trans_ok] / n_gt[trans_ok]),
        "trans_cos_median": med(cos[trans_ok & (n_est > 0)]),
        "trans_gt_cm_median": med(100.0 * n_gt),
    }
