"""The intra-exposure motion metric against synthetic trajectories whose blur is known."""

import numpy as np
import pytest
import torch

from motiongs import lie
from motiongs.data.tum import Trajectory
from motiongs.eval.ate import AlignmentError, ate
from motiongs.eval.exposure_motion import exposure_motion


def _path(t: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """c2w [T, 4, 4] of a camera under a constant twist ``rate`` [6] (per second) from a tilted start."""
    base = lie.se3_exp(torch.tensor([0.3, -0.2, 1.0, 0.1, 0.4, -0.2], dtype=torch.float64))
    return np.stack([(lie.se3_exp(torch.from_numpy(ti * rate)) @ base).numpy() for ti in t])


@pytest.mark.parametrize("blur_factor", [0.5, 1.0, 2.5])
def test_a_run_that_stretches_each_exposure_k_times_scores_k(rng, blur_factor):
    gen = np.random.default_rng(int(torch.randint(0, 2**31, (1,), generator=rng)))
    rate = np.concatenate([gen.uniform(-0.5, 0.5, 3), gen.uniform(-0.6, 0.6, 3)])  # m/s, rad/s
    gt_t = np.arange(0.0, 1.0, 0.005)
    gt = Trajectory(t=gt_t, c2w=_path(gt_t, rate))
    starts = np.arange(0.05, 0.9, 0.05)
    mids, half = starts + 0.02, 0.02 * blur_factor
    # the estimate: the truth in another frame (scale 0.4, rotated, shifted), its exposures k times longer
    s, R = 0.4, lie.se3_exp(torch.tensor([0, 0, 0, 0.3, -0.5, 0.2], dtype=torch.float64)).numpy()[:3, :3]
    to_est = np.eye(4)
    to_est[:3, :3], to_est[:3, 3] = R.T, np.array([1.0, 2.0, -0.5])

    def est_at(t):
        c2w = _path(t, rate)
        c2w[:, :3, 3] *= s
        return to_est @ c2w

    start = Trajectory(t=starts, c2w=est_at(mids - half))
    end = Trajectory(t=starts + 0.04, c2w=est_at(mids + half))
    mid = Trajectory(t=mids, c2w=est_at(mids))
    m = exposure_motion(start, end, gt, ate(mid, gt, max_dt=0.003).scale)
    assert m["n_frames"] == len(starts)
    assert m["rot_ratio_median"] == pytest.approx(blur_factor, rel=1e-3)
    assert m["trans_ratio_median"] == pytest.approx(blur_factor, rel=2e-2)  # chord vs arc of the helix
    assert m["trans_cos_median"] > 0.999
    true_deg = np.degrees(np.linalg.norm(rate[3:]) * 0.04)
    assert m["rot_gt_deg_median"] == pytest.approx(true_deg, rel=1e-3)
    assert m["rot_err_deg_median"] == pytest.approx(abs(blur_factor - 1) * true_deg, abs=1e-3 * true_deg + 1e-9)


def test_a_ground_truth_too_sparse_for_the_exposure_is_refused():
    gt_t = np.arange(0.0, 1.0, 0.05)  # 20 Hz against 40 ms exposures
    gt = Trajectory(t=gt_t, c2w=_path(gt_t, np.full(6, 0.2)))
    est = Trajectory(t=gt_t[2:10], c2w=gt.c2w[2:10])
    end = Trajectory(t=gt_t[2:10] + 0.04, c2w=gt.c2w[2:10])
    with pytest.raises(AlignmentError, match="does not resolve"):
        exposure_motion(est, end, gt, 1.0)
