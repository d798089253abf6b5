"""The non-finite gradient guard (motiongs/slam/finite.py): one NaN gradient must not reach Adam's moments
(a pose or Gaussian stepped with it stays NaN for good), and a run whose poses are not finite says so
instead of failing in its own trajectory reader."""

import json

import conftest
import pytest
import torch
from test_slam_tracker import H, W, intrinsics, pose, position_error, wall

from motiongs import blur
from motiongs.errors import MotionGSError
from motiongs.slam import losses
from motiongs.slam.config import Config
from motiongs.slam.finite import NonFiniteGuard
from motiongs.slam.tracker import Tracker


def test_guard_zeroes_only_the_bad_entries_and_counts_them_by_name(device):
    a = torch.zeros(4, device=device, requires_grad=True)
    b = torch.zeros(2, 3, requires_grad=True)  # another device than a's on a GPU run (poses live on the host)
    c = torch.zeros(3, device=device, requires_grad=True)  # no gradient: skipped
    a.grad = torch.tensor([1.0, float("nan"), float("inf"), -2.0], device=device)
    b.grad = torch.tensor([[float("-inf"), 0.5, 0.0], [0.0, 0.0, float("nan")]])
    guard = NonFiniteGuard({"earlier": 3})
    guard.zero_("x", [a, b, c])
    guard.zero_("y", [a])  # already clean
    assert a.grad.tolist() == [1.0, 0.0, 0.0, -2.0] and b.grad.tolist() == [[0.0, 0.5, 0.0], [0.0, 0.0, 0.0]]
    assert guard.counts() == {"earlier": 3, "x": 4}
    a.grad[0] = float("nan")
    guard.zero_("y", [a])
    assert guard.counts() == {"earlier": 3, "x": 4, "y": 1}  # counts add up across reads


def _nan_gradient_once(monkeypatch):
    """losses.photometric_loss with a term that adds 0 to its value but NaN to every gradient through the
    render (0 x d sqrt(x)/dx at x = 0), on its first call only. Returns the list of calls made."""
    calls, real = [], losses.photometric_loss

    def patched(pred, *args, **kwargs):
        value = real(pred, *args, **kwargs)
        calls.append(1)
        return value + torch.sqrt(0.0 * pred.sum()) if len(calls) == 1 else value

    monkeypatch.setattr(losses, "photometric_loss", patched)
    return calls


def test_tracker_steps_past_a_nan_gradient(rng, device, monkeypatch):
    cfg = Config()
    cfg.method.blur_model, cfg.method.event_loss, cfg.blur.n0 = False, False, 3
    cfg.tracking.converge_eps = 1e-6
    K, g = intrinsics(device), wall(rng, device)
    T0 = pose([0.0] * 6, device)
    with torch.no_grad():
        target = blur.render_blurred(*g.render_args(), T0, T0, K, W, H, cfg.blur.n0).image
    start = pose([0.02, -0.015, 0.01, 0.0, 0.01, 0.0], device)
    calls = _nan_gradient_once(monkeypatch)
    tracker = Tracker(cfg, K, W, H)
    res = tracker.track(g, target, start, start, None, 0.0, 0.01)
    assert len(calls) > 2
    assert bool(torch.isfinite(res.viewmat_start).all()) and bool(torch.isfinite(res.brightness).all())
    assert position_error(res.viewmat_start, T0) < 0.5 * position_error(start, T0)  # it went on tracking
    # the first step's whole gradient: one pose's six entries and the two of the brightness
    assert tracker.guard.counts() == {"tracking poses": 6, "tracking brightness": 2}


@pytest.fixture
def two_keyframe_slam(tmp_path, device):
    return conftest.two_keyframe_slam(tmp_path, device)


def test_global_ba_steps_past_a_nan_gradient(two_keyframe_slam, monkeypatch):
    mapper = two_keyframe_slam.mapper
    means = mapper.gmap.means.detach().clone()
    calls = _nan_gradient_once(monkeypatch)
    mapper.global_ba(3)
    assert len(calls) >= 3
    for name, p in mapper.gmap.params.items():
        assert bool(torch.isfinite(p).all()), name
    for kf in mapper.keyframes:
        assert all(bool(torch.isfinite(v).all()) for v in kf.viewmats(mapper.cfg))
    assert not torch.equal(mapper.gmap.means.detach(), means)  # the later iterations still moved the map
    counts = mapper.guard.counts()
    assert counts["map"] > 0 and counts["keyframe poses"] > 0, counts


def test_a_run_with_non_finite_poses_is_reported_not_evaluated(two_keyframe_slam, tmp_path):
    from motiongs.slam.outputs import write_run
    from motiongs.slam.system import FrameRecord

    slam = two_keyframe_slam
    eye = torch.eye(4)
    nan = eye * float("nan")
    slam.state.records = {0: FrameRecord(eye, eye, torch.zeros(2)), 1: FrameRecord(nan, eye, torch.zeros(2))}
    slam.state.keyframes = [0]
    with pytest.raises(MotionGSError, match=r"diverged: the poses of frames \[1\] are not finite"):
        write_run(tmp_path / "run", slam, slam.cfg)
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["non_finite_gradients"] == {}
    assert (tmp_path / "run" / "trajectory.txt").is_file() and not (tmp_path / "run" / "renders").exists()
