"""tools/two_view_depth.py: two-view depths against a start's true depth map."""

import numpy as np
import torch
from conftest import load_tool

from motiongs.sim.demo import demo_sequence

tv = load_tool("two_view_depth")
K = np.array([[200.0, 0.0, 80.0], [0.0, 200.0, 60.0], [0.0, 0.0, 1.0]])


def _project(X: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:  # X [n, 3] world = camera a
    x = (X @ R.T + t) @ K.T
    return (x[:, :2] / x[:, 2:]).astype(np.float32)


def test_triangulate_recovers_depths_up_to_one_scale(rng):
    rng = np.random.default_rng(int(torch.randint(0, 2**31, (1,), generator=rng)))  # the fresh seed, for numpy
    n = 200
    X = np.column_stack([rng.uniform(-1.0, 1.0, n), rng.uniform(-0.7, 0.7, n), rng.uniform(1.0, 3.0, n)])
    angle = rng.uniform(0.02, 0.06)
    R = np.array([[np.cos(angle), 0.0, np.sin(angle)], [0.0, 1.0, 0.0], [-np.sin(angle), 0.0, np.cos(angle)]])
    t = np.array([rng.uniform(0.1, 0.3), rng.uniform(-0.05, 0.05), 0.02])
    pa, pb = _project(X, np.eye(3), np.zeros(3)), _project(X, R, t)
    pts, z = tv.triangulate(pa, pb, K)
    assert len(z) > 0.9 * n  # exact matches: nearly every one an inlier in front of both cameras
    truth = X[[int(np.argmin(np.abs(pa - p).sum(1))) for p in pts], 2]
    row = tv.agreement(z, truth)
    assert row["corr"] > 0.999 and row["rel_err"] < 1e-3
    assert row["flat_rel_err"] > 0.1  # depths 1-3 m: no plane fits them


def test_agreement_scores_a_scaled_copy_perfect_and_a_plane_by_its_spread():
    truth = np.array([1.0, 2.0, 4.0])
    row = tv.agreement(truth * 0.37, truth)  # monocular: only the shape counts
    assert row["n"] == 3 and abs(row["corr"] - 1.0) < 1e-12 and row["rel_err"] < 1e-12
    assert abs(row["flat_rel_err"] - 0.5) < 1e-12  # the median 2 against 1, 2, 4: errors 1, 0, 0.5


def test_too_few_matches_give_no_depths():
    pts, z = tv.triangulate(np.zeros((5, 2), np.float32), np.ones((5, 2), np.float32), K)
    assert len(pts) == len(z) == 0


def test_the_command_prints_each_pair_and_refuses_frame_zero(tmp_path, capsys, device):
    root = demo_sequence(tmp_path / "seq", frames=4, size=(64, 48), device=str(device))
    assert tv.main([str(root), "--frames", "2,3", "--sharp"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n0-") == 2 and "0-2" in out and "0-3" in out
    assert tv.main([str(root), "--frames", "0"]) == 2
    assert "--frames must lie in 1..3" in capsys.readouterr().err


def test_the_sweep_mode_scores_each_frame_and_all_together(tmp_path, capsys, device):
    root = demo_sequence(tmp_path / "seq", frames=4, size=(64, 48), device=str(device))
    assert tv.main([str(root), "--frames", "2,3", "--sweep", "--sharp", "--downscale", "1"]) == 0
    out = capsys.readouterr().out
    assert "views  reliable" in out and out.count("\n0-") == 3 and "0-all" in out
