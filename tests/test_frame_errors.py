"""tools/frame_errors.py: per-frame and per-keyframe trajectory errors of a run against the truth."""

import cv2
import numpy as np
import pytest
from conftest import load_tool

from motiongs.data.sequence import SequenceWriter, read_sequence
from motiongs.data.tum import Trajectory, write_tum
from motiongs.data.types import Calibration

W, H, N = 8, 6, 12
KEYFRAMES = [0, 2, 4, 6, 8, 10, 11]


def _rot(v) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(v, np.float64))[0]


def _truth(rng) -> Trajectory:
    """A smooth random camera path sampled every 5 ms over the frames' 1.2 s."""
    g = np.random.default_rng(int(rng.initial_seed()) % 2**32)
    t = np.arange(0.0, 0.1 * N + 1e-9, 0.005)
    a, w = g.normal(0.0, 0.5, 3) + [1.0, 0.0, 0.0], g.normal(0.0, 0.5, 3)  # velocity m/s, angular velocity rad/s
    c2w = np.stack([np.block([[_rot(w * s), (a * s + 0.1 * np.sin(3 * s))[:, None]],
                              [np.zeros((1, 3)), np.ones((1, 1))]]) for s in t])
    return Trajectory(t=t, c2w=c2w)


def _sequence(root, gt):
    with SequenceWriter(root, Calibration(10.0, 10.0, W / 2, H / 2, W, H), {}) as wr:
        for i in range(N):
            wr.add_frame(0.1 * i + 0.025, 0.1 * i, 0.1 * i + 0.05, np.full((H, W, 3), 0.5, np.float32))
        if gt is not None:
            wr.set_groundtruth(gt)
    return read_sequence(root, load_events=False)


def _similar(traj: Trajectory, s: float, R: np.ndarray, t: np.ndarray) -> Trajectory:
    """traj in another similarity frame: p -> s R p + t, orientations rotated by R."""
    c2w = traj.c2w.copy()
    c2w[:, :3, :3] = R @ traj.c2w[:, :3, :3]
    c2w[:, :3, 3] = s * traj.positions @ R.T + t
    return Trajectory(t=traj.t.copy(), c2w=c2w)


def _run(root, seq, gt, frame0_offset=np.zeros(3)):
    """A run folder whose poses are the truth in another similarity frame, frame 0 (mid, start and end)
    moved by ``frame0_offset`` metres (in the truth's frame)."""
    from motiongs.eval.ate import interpolate_poses

    s, R, t = 0.5, _rot([0.3, -0.2, 0.5]), np.array([1.0, -2.0, 0.5])
    root.mkdir()
    for name, times in (("trajectory.txt", [f.t for f in seq.frames]),
                        ("exposure_start.txt", [f.t_start for f in seq.frames]),
                        ("exposure_end.txt", [f.t_end for f in seq.frames])):
        _, c2w = interpolate_poses(gt, np.array(times))
        c2w[0, :3, 3] += frame0_offset
        write_tum(root / name, _similar(Trajectory(t=np.array(times), c2w=c2w), s, R, t))
    (root / "keyframes.txt").write_text("".join(f"{k}\n" for k in KEYFRAMES))
    return root


def test_an_exact_similar_trajectory_has_no_error(tmp_path, rng):
    tool = load_tool("frame_errors")
    gt = _truth(rng)
    seq = _sequence(tmp_path / "seq", gt)
    r = tool.frame_errors(_run(tmp_path / "run", seq, gt), seq)
    assert r["scale"] == pytest.approx(2.0, rel=1e-6)  # undoes the run's 0.5
    assert len(r["frames"]) == N and [f["frame"] for f in r["frames"] if f["keyframe"]] == KEYFRAMES
    for f in r["frames"]:
        assert max(f["mid_cm"], f["start_cm"], f["end_cm"]) < 1e-6
        assert f["motion_cm"] == pytest.approx(f["true_motion_cm"], rel=1e-6) and f["true_motion_cm"] > 0.1
        assert f["direction_deg"] < 1e-3
    assert r["keyframe_rmse_cm"] < 1e-6


def test_a_displaced_first_keyframe_carries_the_error(tmp_path, rng):
    tool = load_tool("frame_errors")
    gt = _truth(rng)
    seq = _sequence(tmp_path / "seq", gt)
    r = tool.frame_errors(_run(tmp_path / "run", seq, gt, frame0_offset=np.array([0.03, 0.0, -0.04])), seq)
    mids = [f["mid_cm"] for f in r["frames"]]
    assert int(np.argmax(mids)) == 0 and mids[0] > 1.0  # 5 cm moved, partly absorbed by the alignment
    shares = [k["share"] for k in r["keyframes"]]
    assert sum(shares) == pytest.approx(1.0) and min(shares) >= 0.0
    assert r["keyframe_rmse_cm"] > 0.1  # what the alignment cannot absorb (exact poses give < 1e-6)
    assert r["keyframe_rmse_without_first_cm"] < 1e-6  # the other keyframes are exact


def test_a_reversed_exposure_points_the_other_way(tmp_path, rng):
    tool = load_tool("frame_errors")
    gt = _truth(rng)
    seq = _sequence(tmp_path / "seq", gt)
    run = _run(tmp_path / "run", seq, gt)
    start, end = (run / "exposure_start.txt").read_text(), (run / "exposure_end.txt").read_text()
    swap = lambda a, b: "".join(  # noqa: E731  a's stamps with b's poses
        la.split()[0] + " " + " ".join(lb.split()[1:]) + "\n" if not la.startswith("#") else la + "\n"
        for la, lb in zip(a.splitlines(), b.splitlines()))
    (run / "exposure_start.txt").write_text(swap(start, end))
    (run / "exposure_end.txt").write_text(swap(end, start))
    r = tool.frame_errors(run, seq)
    assert all(f["direction_deg"] > 179.0 for f in r["frames"])
    assert all(f["mid_cm"] < 1e-6 for f in r["frames"])  # the mid poses were not touched


def test_missing_ground_truth_names_the_file(tmp_path, rng, capsys):
    tool = load_tool("frame_errors")
    gt = _truth(rng)
    run = _run(tmp_path / "run", _sequence(tmp_path / "with_gt", gt), gt)
    _sequence(tmp_path / "seq", None)
    assert tool.main([str(run), "--gt", str(tmp_path / "seq")]) == 1
    err = capsys.readouterr().err
    assert "groundtruth.txt" in err and "missing" in err


def test_prints_a_row_per_frame_and_writes_json(tmp_path, rng, capsys):
    import json

    tool = load_tool("frame_errors")
    gt = _truth(rng)
    seq = _sequence(tmp_path / "seq", gt)
    run = _run(tmp_path / "run", seq, gt, frame0_offset=np.array([0.02, 0.0, 0.0]))
    assert tool.main([str(run), "--gt", str(tmp_path / "seq"), "--json", str(tmp_path / "e.json")]) == 0
    out = capsys.readouterr().out
    assert "without the first keyframe" in out and len([ln for ln in out.splitlines() if ln[:5].strip().isdigit()]) == N
    data = json.loads((tmp_path / "e.json").read_text())
    assert data[0]["frames"][0]["frame"] == 0 and len(data[0]["keyframes"]) == len(KEYFRAMES)


def test_a_drifting_scale_shows_in_the_keyframe_steps(tmp_path, rng):
    """Each frame-to-frame step lengthened by a factor growing along the run (monocular scale drift): the
    keyframe steps against the truth rise monotonically; the exact run's steps are all 1."""
    tool = load_tool("frame_errors")
    gt = _truth(rng)
    seq = _sequence(tmp_path / "seq", gt)
    exact = tool.frame_errors(_run(tmp_path / "exact", seq, gt), seq)
    steps = [k["step_scale"] for k in exact["keyframes"]]
    assert steps[-1] is None and max(abs(s - 1.0) for s in steps[:-1]) < 1e-6
    run = _run(tmp_path / "run", seq, gt)
    traj = tool.read_tum(run / "trajectory.txt")
    drift = float(np.random.default_rng().uniform(0.3, 0.8))  # the scale grows by this over the run
    c2w = traj.c2w.copy()
    grow = 1.0 + drift * (traj.t[1:] - traj.t[0]) / (traj.t[-1] - traj.t[0])  # [N - 1], one per step
    steps = grow[:, None] * np.diff(traj.positions, axis=0)
    c2w[1:, :3, 3] = traj.positions[0] + np.cumsum(steps, axis=0)
    write_tum(run / "trajectory.txt", Trajectory(t=traj.t, c2w=c2w))
    steps = [k["step_scale"] for k in tool.frame_errors(run, seq)["keyframes"]][:-1]
    assert all(b > a for a, b in zip(steps, steps[1:])) and steps[-1] / steps[0] > 1.0 + 0.5 * drift
