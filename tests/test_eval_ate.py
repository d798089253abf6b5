"""ATE: Umeyama alignment, association, and agreement with evo on the same TUM files."""

import numpy as np
import pytest
import torch

from motiongs.data.tum import Trajectory, quat_wxyz_to_matrix, read_tum, write_tum
from motiongs.eval.ate import AlignmentError, apply_alignment, associate, ate, interpolate_poses, umeyama


def _np_rng(rng: torch.Generator) -> np.random.Generator:
    return np.random.default_rng(int(torch.randint(0, 2**31 - 1, (1,), generator=rng)))


def _random_rotation(g: np.random.Generator) -> np.ndarray:
    return quat_wxyz_to_matrix(g.normal(size=4))


def _random_trajectory(g: np.random.Generator, n: int, t0: float = 1.0, dt: float = 0.05) -> Trajectory:
    """A smooth random walk with random orientations, in metres."""
    c2w = np.tile(np.eye(4), (n, 1, 1))
    c2w[:, :3, 3] = np.cumsum(g.normal(scale=0.1, size=(n, 3)), axis=0)
    c2w[:, :3, :3] = quat_wxyz_to_matrix(g.normal(size=(n, 4)))
    return Trajectory(t=t0 + dt * np.arange(n), c2w=c2w)


def _similarity(traj: Trajectory, s: float, R: np.ndarray, t: np.ndarray) -> Trajectory:
    c2w = traj.c2w.copy()
    c2w[:, :3, :3] = R @ traj.c2w[:, :3, :3]
    c2w[:, :3, 3] = s * traj.positions @ R.T + t
    return Trajectory(t=traj.t.copy(), c2w=c2w)


def test_sim3_of_gt_gives_zero_ate_and_recovers_scale(rng):
    g = _np_rng(rng)
    gt = _random_trajectory(g, 40)
    s = float(g.uniform(2.0, 5.0) ** g.choice([-1.0, 1.0]))  # away from 1, so SE(3) must fail below
    R, t = _random_rotation(g), g.normal(size=3)
    # est = gt seen through the inverse similarity, so aligning est onto gt must find (s, R, t)
    est = _similarity(gt, 1.0 / s, R.T, -(R.T @ t) / s)
    res = ate(est, gt, alignment="sim3")
    assert res.rmse_cm < 1e-8 and res.max_cm < 1e-8
    assert res.scale == pytest.approx(s, rel=1e-10)
    np.testing.assert_allclose(res.rotation, R, atol=1e-10)
    np.testing.assert_allclose(res.translation, t, atol=1e-9)
    np.testing.assert_allclose(apply_alignment(est, res).positions, gt.positions, atol=1e-9)
    # SE(3) cannot undo a scale: a clearly non-zero error remains
    assert ate(est, gt, alignment="se3").rmse_cm > 1.0


def test_se3_alignment_undoes_a_rigid_motion_and_none_does_not(rng):
    g = _np_rng(rng)
    gt = _random_trajectory(g, 30)
    R, t = _random_rotation(g), g.normal(size=3) + 2.0
    est = _similarity(gt, 1.0, R, t)
    res = ate(est, gt, alignment="se3")
    assert res.rmse_cm < 1e-8 and res.scale == 1.0
    assert ate(est, gt, alignment="none").rmse_cm > 10.0


def test_statistics_of_a_known_offset(rng):
    """Without alignment, est = gt + d e_x gives every error |d|: rmse = mean = median = max."""
    g = _np_rng(rng)
    gt = _random_trajectory(g, 20)
    d = float(g.uniform(0.01, 0.5))
    est = Trajectory(t=gt.t.copy(), c2w=gt.c2w.copy())
    est.c2w[:, 0, 3] += d
    res = ate(est, gt, alignment="none")
    for v in (res.rmse_cm, res.mean_cm, res.median_cm, res.max_cm):
        assert v == pytest.approx(100 * d, rel=1e-9)


def test_umeyama_matches_brute_force_least_squares(rng):
    """The closed form is a minimum: no perturbation of (s, R, t) lowers the squared error."""
    g = _np_rng(rng)
    src = g.normal(size=(25, 3))
    dst = 1.7 * src @ _random_rotation(g).T + g.normal(size=3) + 0.05 * g.normal(size=(25, 3))
    s, R, t = umeyama(src, dst)
    assert np.linalg.det(R) == pytest.approx(1.0)
    cost = lambda s_, R_, t_: ((dst - s_ * src @ R_.T - t_) ** 2).sum()
    best = cost(s, R, t)
    for _ in range(50):
        w = g.normal(scale=1e-3, size=3)
        K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        dR = np.eye(3) + K + K @ K / 2
        assert cost(s * (1 + g.normal(scale=1e-3)), dR @ R, t + g.normal(scale=1e-3, size=3)) >= best - 1e-12


def test_umeyama_never_returns_a_reflection(rng):
    g = _np_rng(rng)
    src = g.normal(size=(10, 3))
    dst = src * np.array([1.0, 1.0, -1.0])  # a mirror image: the best rotation is not the mirror
    _, R, _ = umeyama(src, dst)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_too_few_pairs_and_no_overlap_raise(rng):
    g = _np_rng(rng)
    gt = _random_trajectory(g, 10)
    with pytest.raises(AlignmentError, match="at least 3"):
        ate(Trajectory(t=gt.t[:2].copy(), c2w=gt.c2w[:2].copy()), gt)
    late = Trajectory(t=gt.t + 100.0, c2w=gt.c2w.copy())
    with pytest.raises(AlignmentError, match="no estimated pose"):
        ate(late, gt)


def test_static_estimate_scores_the_spread_of_gt(rng):
    """An estimate that never moved aligns (scale 0) onto the gt centroid: ATE = rms distance to it."""
    g = _np_rng(rng)
    gt = _random_trajectory(g, 15)
    est = Trajectory(t=gt.t.copy(), c2w=np.tile(np.eye(4), (15, 1, 1)))
    res = ate(est, gt)
    spread = np.sqrt(((gt.positions - gt.positions.mean(0)) ** 2).sum(1).mean()) * 100
    assert res.rmse_cm == pytest.approx(spread, rel=1e-9)


def test_associate_nearest_within_tolerance():
    t_gt = np.array([0.0, 0.1, 0.2, 0.3])
    t_est = np.array([-0.5, 0.004, 0.149, 0.196, 0.36])
    ie, ig = associate(t_est, t_gt, max_dt=0.01)
    assert ie.tolist() == [1, 3] and ig.tolist() == [0, 2]
    ie, ig = associate(t_est, t_gt, max_dt=0.07)
    assert ie.tolist() == [1, 2, 3, 4] and ig.tolist() == [0, 1, 2, 3]


def test_interpolation_reproduces_a_constant_velocity_screw():
    """gt sampled at 0, 1, 2 s on a constant-rate rotation + translation; queries in between are exact."""
    axis_angle = lambda a: quat_wxyz_to_matrix(np.array([np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)]))
    c2w = np.tile(np.eye(4), (3, 1, 1))
    for i in range(3):
        c2w[i, :3, :3] = axis_angle(0.4 * i)
        c2w[i, :3, 3] = [0.3 * i, -0.1 * i, 0.0]
    gt = Trajectory(t=np.array([0.0, 1.0, 2.0]), c2w=c2w)
    keep, out = interpolate_poses(gt, np.array([-1.0, 0.25, 1.5, 2.0, 3.0]))
    assert keep.tolist() == [1, 2, 3]
    for tq, T in zip([0.25, 1.5, 2.0], out):
        np.testing.assert_allclose(T[:3, :3], axis_angle(0.4 * tq), atol=1e-12)
        np.testing.assert_allclose(T[:3, 3], [0.3 * tq, -0.1 * tq, 0.0], atol=1e-12)


def test_ate_matches_evo_on_the_same_tum_files(rng, tmp_path):
    evo_sync = pytest.importorskip("evo.core.sync")
    from evo.core import metrics
    from evo.tools import file_interface

    g = _np_rng(rng)
    gt = _random_trajectory(g, 120, dt=0.01)  # 100 Hz ground truth
    est = _random_trajectory(g, 24, t0=1.0 + 0.002, dt=0.05)  # sparser frames, 2 ms off the gt clock
    est.c2w[:, :3, 3] = 0.4 * gt.positions[::5][:24] @ _random_rotation(g).T + 0.03 * g.normal(size=(24, 3))
    write_tum(tmp_path / "gt.txt", gt)
    write_tum(tmp_path / "est.txt", est)

    ours = ate(read_tum(tmp_path / "est.txt"), read_tum(tmp_path / "gt.txt"), alignment="sim3", max_dt=0.01)

    ref = file_interface.read_tum_trajectory_file(str(tmp_path / "gt.txt"))
    e = file_interface.read_tum_trajectory_file(str(tmp_path / "est.txt"))
    ref, e = evo_sync.associate_trajectories(ref, e, max_diff=0.01)
    r_a, t_a, s = e.align(ref, correct_scale=True)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, e))
    stats = ape.get_all_statistics()

    assert ours.n_pairs == 24
    assert ours.scale == pytest.approx(s, rel=1e-9)
    assert ours.rmse_cm == pytest.approx(100 * stats["rmse"], rel=1e-9)
    assert ours.mean_cm == pytest.approx(100 * stats["mean"], rel=1e-9)
    assert ours.median_cm == pytest.approx(100 * stats["median"], rel=1e-9)
    assert ours.max_cm == pytest.approx(100 * stats["max"], rel=1e-9)
    # SE(3) as `evo_ape -a`
    ref = file_interface.read_tum_trajectory_file(str(tmp_path / "gt.txt"))
    e = file_interface.read_tum_trajectory_file(str(tmp_path / "est.txt"))
    ref, e = evo_sync.associate_trajectories(ref, e, max_diff=0.01)
    e.align(ref, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, e))
    ours_se3 = ate(read_tum(tmp_path / "est.txt"), read_tum(tmp_path / "gt.txt"), alignment="se3")
    assert ours_se3.rmse_cm == pytest.approx(100 * ape.get_statistic(metrics.StatisticsType.rmse), rel=1e-9)
