"""Relative pose error: the TUM benchmark's RPE (Sturm et al. 2012; evo's `evo_rpe`).

For frame pairs (i, i + delta) of the associated trajectories, E_i = (Q_i^-1 Q_{i+delta})^-1 (P_i^-1 P_{i+delta})
with P the estimate and Q the ground truth (camera-to-world): the error of the motion between the two
frames, whatever went wrong before them. ATE mixes that with where the trajectory started to drift (in a
monocular run, mostly the scale of its first map); RPE is how well each step is tracked. A monocular
estimate's translations are multiplied by ``scale`` first (the ATE's Sim(3) scale), as `evo_rpe -as` does.

Beside the errors, the median ratio of each step's length to the truth's, for translation and rotation
apart: a run that explains a translation by a rotation (the monocular ambiguity of a flat or misplaced
map) shows a rotation ratio above 1 with a translation ratio at or below 1, which the RMSEs do not tell apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motiongs.data.tum import Trajectory
from motiongs.eval.ate import AlignmentError, associate, relative_angle

# true steps shorter than these have no meaningful ratio (a camera at rest, a pure translation's rotation)
MIN_STEP_M = 1e-4
MIN_STEP_DEG = 1e-2


@dataclass
class RPEResult:
    delta: int  # frames between the two poses of a pair
    trans_rmse_cm: float  # RMSE of |translation of E_i|
    rot_rmse_deg: float  # RMSE of the rotation angle of E_i
    n_pairs: int
    trans_ratio_median: float | None  # median |estimated step| x scale / |true step| (None: no true step)
    rot_ratio_median: float | None  # median estimated / true rotation angle of a step

    def summary(self) -> dict:
        return {"delta_frames": self.delta, "trans_rmse_cm": self.trans_rmse_cm,
                "rot_rmse_deg": self.rot_rmse_deg, "n_pairs": self.n_pairs,
                "trans_ratio_median": self.trans_ratio_median, "rot_ratio_median": self.rot_ratio_median}


def _median_ratio(est: np.ndarray, true: np.ndarray, floor: float) -> float | None:
    """Median of est / true over the entries whose true value exceeds floor; [K] arrays."""
    keep = true > floor
    return float(np.median(est[keep] / true[keep])) if keep.any() else None


def rpe(est: Trajectory, gt: Trajectory, delta: int = 1, scale: float = 1.0, max_dt: float = 0.01) -> RPEResult:
    """RPE over the estimate's poses that have a ground-truth pose within max_dt, paired delta apart."""
    if delta < 1:
        raise ValueError(f"delta must be at least 1, got {delta}")
    if not np.isfinite(scale) or scale <= 0:
        raise AlignmentError(f"scale must be a positive number, got {scale}")
    ie, ig = associate(est.t, gt.t, max_dt)
    if len(ie) <= delta:
        raise AlignmentError(f"{len(ie)} poses with ground truth: too few for pairs {delta} frame(s) apart")
    P = est.c2w[ie].copy()  # [M, 4, 4]
    P[:, :3, 3] *= scale
    Q = gt.c2w[ig]  # [M, 4, 4]
    rel_est = np.linalg.inv(P[:-delta]) @ P[delta:]  # [M - delta, 4, 4]
    rel_gt = np.linalg.inv(Q[:-delta]) @ Q[delta:]
    E = np.linalg.inv(rel_gt) @ rel_est  # [M - delta, 4, 4]
    trans = np.linalg.norm(E[:, :3, 3], axis=1) * 100.0
    rot = np.degrees(relative_angle(rel_gt[:, :3, :3], rel_est[:, :3, :3]))  # angle of E's rotation
    eye = np.broadcast_to(np.eye(3), rel_gt[:, :3, :3].shape)
    trans_ratio = _median_ratio(np.linalg.norm(rel_est[:, :3, 3], axis=1), np.linalg.norm(rel_gt[:, :3, 3], axis=1),
                                MIN_STEP_M)
    rot_ratio = _median_ratio(np.degrees(relative_angle(eye, rel_est[:, :3, :3])),
                              np.degrees(relative_angle(eye, rel_gt[:, :3, :3])), MIN_STEP_DEG)
    return RPEResult(delta=delta, trans_rmse_cm=float(np.sqrt(np.mean(trans ** 2))),
                     rot_rmse_deg=float(np.sqrt(np.mean(rot ** 2))), n_pairs=len(E),
                     trans_ratio_median=trans_ratio, rot_ratio_median=rot_ratio)
