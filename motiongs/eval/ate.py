"""Absolute trajectory error: timestamp association, Umeyama alignment, RMSE in centimetres.

The error is computed on camera positions (camera-to-world translations), like evo's `evo_ape -a[s]`
with its default translation part. Trajectories are in metres; errors are reported in centimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motiongs.data.tum import Trajectory, matrix_to_quat_wxyz, quat_wxyz_to_matrix
from motiongs.errors import MotionGSError

ALIGNMENTS = ("sim3", "se3", "none")
ASSOCIATIONS = ("nearest", "interpolate")


class AlignmentError(MotionGSError):
    """Too few or degenerate pose pairs to align or score a trajectory."""


@dataclass
class ATEResult:
    rmse_cm: float
    mean_cm: float
    median_cm: float
    max_cm: float
    n_pairs: int
    scale: float  # s of the alignment (1 for se3/none)
    rotation: np.ndarray  # [3, 3] R of the alignment
    translation: np.ndarray  # [3] t of the alignment: p_gt ~ s R p_est + t
    errors_cm: np.ndarray  # [P] per-pair position errors

    def summary(self) -> dict:
        return {
            "rmse_cm": self.rmse_cm, "mean_cm": self.mean_cm, "median_cm": self.median_cm,
            "max_cm": self.max_cm, "n_pairs": self.n_pairs, "scale": self.scale,
        }


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares similarity (s, R, t) minimising sum |dst - (s R src + t)|^2 (Umeyama 1991).

    src, dst: [P, 3]. Returns s (1.0 when with_scale is False), R [3, 3] (det +1), t [3].
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise ValueError(f"umeyama: expected two [P, 3] arrays, got {src.shape} and {dst.shape}")
    if len(src) < 3:
        raise AlignmentError(f"alignment needs at least 3 pose pairs, got {len(src)}")
    mu_src, mu_dst = src.mean(0), dst.mean(0)
    a, b = src - mu_src, dst - mu_dst
    cov = b.T @ a / len(src)  # [3, 3] cross-covariance dst-src
    U, d, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:  # reflection -> flip the weakest axis
        S[2, 2] = -1.0
    R = U @ S @ Vt
    if with_scale:
        var_src = (a * a).sum() / len(src)
        if var_src < 1e-18:
            # the estimate never moved: the best similarity collapses it onto the gt centroid
            return 0.0, R, mu_dst
        s = float((d * np.diag(S)).sum() / var_src)
    else:
        s = 1.0
    t = mu_dst - s * R @ mu_src
    return s, R, t


def relative_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """[F] angle in radians of R = Ra^T Rb for rotation stacks [F, 3, 3], as atan2(|R - R^T| / 2,
    (trace R - 1) / 2): exact near 0 (Ra = Rb gives a symmetric R, so exactly 0), where arccos of the
    trace alone loses half the digits."""
    R = np.einsum("fki,fkj->fij", Ra, Rb)
    skew = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1)
    return np.arctan2(0.5 * np.linalg.norm(skew, axis=1), 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0))


def associate(t_est: np.ndarray, t_gt: np.ndarray, max_dt: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """For each estimated stamp, the nearest ground-truth stamp within max_dt seconds (as evo).

    t_est [E], t_gt [G] sorted. Returns (idx_est [P], idx_gt [P]); unmatched estimates are dropped.
    """
    t_est = np.asarray(t_est, dtype=np.float64)
    t_gt = np.asarray(t_gt, dtype=np.float64)
    hi = np.clip(np.searchsorted(t_gt, t_est), 0, len(t_gt) - 1)
    lo = np.clip(hi - 1, 0, len(t_gt) - 1)
    pick = np.where(np.abs(t_gt[lo] - t_est) <= np.abs(t_gt[hi] - t_est), lo, hi)
    ok = np.abs(t_gt[pick] - t_est) <= max_dt
    return np.nonzero(ok)[0], pick[ok]


def interpolate_poses(traj: Trajectory, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses of traj at stamps t inside its time span: linear translation, slerp rotation.

    Returns (keep [P] indices into t that lie in the span, c2w [P, 4, 4]).
    """
    t = np.asarray(t, dtype=np.float64)
    keep = np.nonzero((t >= traj.t[0]) & (t <= traj.t[-1]))[0]
    tq = t[keep]
    hi = np.clip(np.searchsorted(traj.t, tq, side="right"), 1, len(traj.t) - 1)
    lo = hi - 1
    span = traj.t[hi] - traj.t[lo]
    w = np.where(span > 0, (tq - traj.t[lo]) / np.where(span > 0, span, 1.0), 0.0)
    if len(traj.t) == 1:
        lo = hi = np.zeros_like(keep)
        w = np.zeros(len(keep))
    q0 = matrix_to_quat_wxyz(traj.c2w[lo, :3, :3])
    q1 = matrix_to_quat_wxyz(traj.c2w[hi, :3, :3])
    q1 = np.where((q0 * q1).sum(-1, keepdims=True) < 0, -q1, q1)  # shortest arc
    cos = np.clip((q0 * q1).sum(-1), -1.0, 1.0)
    theta = np.arccos(cos)
    sin = np.sin(theta)
    small = sin < 1e-9
    k0 = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / np.where(small, 1.0, sin))
    k1 = np.where(small, w, np.sin(w * theta) / np.where(small, 1.0, sin))
    q = k0[:, None] * q0 + k1[:, None] * q1
    c2w = np.tile(np.eye(4), (len(keep), 1, 1))
    c2w[:, :3, :3] = quat_wxyz_to_matrix(q)
    c2w[:, :3, 3] = (1.0 - w)[:, None] * traj.c2w[lo, :3, 3] + w[:, None] * traj.c2w[hi, :3, 3]
    return keep, c2w


def paired_positions(est: Trajectory, gt: Trajectory, association: str = "nearest",
                     max_dt: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Matched camera positions (p_est [P, 3], p_gt [P, 3])."""
    if association == "nearest":
        ie, ig = associate(est.t, gt.t, max_dt)
        return est.positions[ie], gt.positions[ig]
    if association == "interpolate":
        keep, c2w = interpolate_poses(gt, est.t)
        return est.positions[keep], c2w[:, :3, 3]
    raise ValueError(f"association must be one of {ASSOCIATIONS}, got {association!r}")


def ate(est: Trajectory, gt: Trajectory, alignment: str = "sim3", association: str = "nearest",
        max_dt: float = 0.01) -> ATEResult:
    """ATE of est against gt after aligning est onto gt (sim3 for monocular runs, se3, or none)."""
    if alignment not in ALIGNMENTS:
        raise ValueError(f"alignment must be one of {ALIGNMENTS}, got {alignment!r}")
    p_est, p_gt = paired_positions(est, gt, association, max_dt)
    if len(p_est) == 0:
        where = f"within {max_dt} s" if association == "nearest" else "inside the ground truth's time span"
        raise AlignmentError(f"no estimated pose has a ground-truth pose {where}")
    if alignment == "none":
        s, R, t = 1.0, np.eye(3), np.zeros(3)
    else:
        s, R, t = umeyama(p_est, p_gt, with_scale=alignment == "sim3")
    err = np.linalg.norm(p_est @ (s * R).T + t - p_gt, axis=1) * 100.0  # [P] cm
    return ATEResult(
        rmse_cm=float(np.sqrt(np.mean(err ** 2))), mean_cm=float(err.mean()),
        median_cm=float(np.median(err)), max_cm=float(err.max()), n_pairs=len(err),
        scale=float(s), rotation=R, translation=t, errors_cm=err,
    )


def apply_alignment(traj: Trajectory, result: ATEResult) -> Trajectory:
    """traj mapped by the alignment of result (positions scaled, rotated, shifted), e.g. for plots."""
    c2w = traj.c2w.copy()
    c2w[:, :3, :3] = result.rotation @ traj.c2w[:, :3, :3]
    c2w[:, :3, 3] = traj.positions @ (result.scale * result.rotation).T + result.translation
    return Trajectory(t=traj.t.copy(), c2w=c2w)
