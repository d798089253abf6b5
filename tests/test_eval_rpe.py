"""RPE: invariance to the frame the estimate lives in, a glitch in closed form, and bad input."""

import numpy as np
import pytest
import torch

from motiongs.data.tum import Trajectory, quat_wxyz_to_matrix
from motiongs.eval.ate import AlignmentError
from motiongs.eval.rpe import rpe


def _np_rng(rng: torch.Generator) -> np.random.Generator:
    return np.random.default_rng(int(torch.randint(0, 2**31 - 1, (1,), generator=rng)))


def _trajectory(g: np.random.Generator, n: int) -> Trajectory:
    c2w = np.tile(np.eye(4), (n, 1, 1))
    c2w[:, :3, 3] = np.cumsum(g.normal(scale=0.1, size=(n, 3)), axis=0)
    c2w[:, :3, :3] = quat_wxyz_to_matrix(g.normal(size=(n, 4)))
    return Trajectory(t=0.5 + 0.05 * np.arange(n), c2w=c2w)


def _left(G: np.ndarray, traj: Trajectory, rows: slice = slice(None)) -> Trajectory:
    """traj with the world-frame transform G [4, 4] applied to the poses in rows."""
    c2w = traj.c2w.copy()
    c2w[rows] = G @ c2w[rows]
    return Trajectory(t=traj.t.copy(), c2w=c2w)


def _rigid(g: np.random.Generator, angle_deg: float | None = None, shift: float = 1.0) -> np.ndarray:
    G = np.eye(4)
    if angle_deg is None:
        G[:3, :3] = quat_wxyz_to_matrix(g.normal(size=4))
    else:
        axis = g.normal(size=3)
        axis /= np.linalg.norm(axis)
        h = np.radians(angle_deg) / 2
        G[:3, :3] = quat_wxyz_to_matrix(np.concatenate([[np.cos(h)], np.sin(h) * axis]))
    G[:3, 3] = g.normal(scale=shift, size=3)
    return G


def test_rpe_ignores_the_world_frame_and_scale_of_the_estimate(rng):
    g = _np_rng(rng)
    gt = _trajectory(g, 25)
    s = float(g.uniform(2.0, 4.0))
    est = _left(_rigid(g), gt)
    est.c2w[:, :3, 3] /= s  # a monocular run: another world frame, another scale
    for delta in (1, 3):
        r = rpe(est, gt, delta=delta, scale=s)
        assert r.trans_rmse_cm < 1e-8 and r.rot_rmse_deg < 1e-6 and r.n_pairs == 25 - delta
    # without the scale the steps are 1/s as long: the error is the rest of each step
    steps = np.linalg.norm(np.diff(gt.positions, axis=0), axis=1)
    want = np.sqrt(np.mean((steps * (1 - 1 / s)) ** 2)) * 100
    assert rpe(est, gt, scale=1.0).trans_rmse_cm == pytest.approx(want, rel=1e-9)


def test_a_glitch_costs_one_pair(rng):
    """Frames k.. moved by G in the world frame: only the pair (k-1, k) sees it, with G's angle and,
    for a pure translation, G's length."""
    g = _np_rng(rng)
    n, k = 20, int(g.integers(3, 17))
    gt = _trajectory(g, n)
    angle = float(g.uniform(1.0, 10.0))
    G = _rigid(g, angle_deg=angle)
    r = rpe(_left(G, gt, slice(k, None)), gt)
    assert r.rot_rmse_deg == pytest.approx(angle / np.sqrt(n - 1), rel=1e-9)
    T = np.eye(4)
    T[:3, 3] = g.normal(scale=0.2, size=3)
    r = rpe(_left(T, gt, slice(k, None)), gt)
    assert r.trans_rmse_cm == pytest.approx(100 * np.linalg.norm(T[:3, 3]) / np.sqrt(n - 1), rel=1e-9)
    assert r.rot_rmse_deg < 1e-6


def test_rpe_pairs_only_poses_with_ground_truth(rng):
    g = _np_rng(rng)
    gt = _trajectory(g, 12)
    est = Trajectory(t=np.concatenate([gt.t, [99.0]]), c2w=np.concatenate([gt.c2w, gt.c2w[-1:]]))
    assert rpe(est, gt).n_pairs == 11  # the stamp without ground truth is dropped


def test_rpe_bad_input(rng):
    g = _np_rng(rng)
    gt = _trajectory(g, 3)
    with pytest.raises(AlignmentError, match="too few"):
        rpe(gt, gt, delta=3)
    with pytest.raises(AlignmentError, match="scale"):
        rpe(gt, gt, scale=float("nan"))
    with pytest.raises(ValueError, match="delta"):
        rpe(gt, gt, delta=0)


def test_step_ratios_tell_rotation_from_translation(rng):
    """An estimate whose steps turn m times and move k times as far as the truth's (in another world
    frame and scale) has median step ratios m and k, whatever its RMSEs."""
    g = _np_rng(rng)
    n = 15
    axis = g.normal(size=3)
    axis /= np.linalg.norm(axis)
    angles = np.cumsum(g.uniform(0.01, 0.05, size=n))  # radians, every step turns
    k, m, s = float(g.uniform(0.3, 0.8)), float(g.uniform(1.2, 2.5)), float(g.uniform(2.0, 4.0))

    def about_axis(a):  # [n] angles -> [n, 3, 3]
        return quat_wxyz_to_matrix(np.stack([np.cos(a / 2), *(np.sin(a / 2)[None] * axis[:, None])], -1))

    positions = np.cumsum(g.normal(scale=0.05, size=(n, 3)), axis=0)
    gt = Trajectory(t=0.5 + 0.05 * np.arange(n), c2w=np.tile(np.eye(4), (n, 1, 1)))
    gt.c2w[:, :3, :3], gt.c2w[:, :3, 3] = about_axis(angles), positions
    est = Trajectory(t=gt.t.copy(), c2w=gt.c2w.copy())
    est.c2w[:, :3, :3] = about_axis(m * angles)
    # each step's translation in the camera frame is k times the truth's
    steps_cam = np.einsum("nji,nj->ni", gt.c2w[:-1, :3, :3], np.diff(positions, axis=0))
    steps_world = np.einsum("nij,nj->ni", est.c2w[:-1, :3, :3], k * steps_cam)
    est.c2w[:, :3, 3] = np.concatenate([positions[:1], positions[:1] + np.cumsum(steps_world, axis=0)]) / s
    est = _left(_rigid(g), est)
    r = rpe(est, gt, scale=s)
    assert r.trans_ratio_median == pytest.approx(k, rel=1e-9)
    assert r.rot_ratio_median == pytest.approx(m, rel=1e-6)
    assert r.trans_rmse_cm > 0.1 and r.rot_rmse_deg > 0.1
    same = rpe(gt, gt)
    assert same.trans_ratio_median == pytest.approx(1.0) and same.rot_ratio_median == pytest.approx(1.0)


def test_step_ratios_without_true_motion_are_none(rng):
    g = _np_rng(rng)
    gt = _trajectory(g, 6)
    gt.c2w[:] = gt.c2w[0]  # a camera at rest: no step to compare with
    r = rpe(gt, gt)
    assert r.trans_ratio_median is None and r.rot_ratio_median is None
    assert "trans_ratio_median" in r.summary()
