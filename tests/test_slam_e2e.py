"""End to end: a tiny simulated sequence through `motiongs map` -> eval, then `motiongs track` against
the saved map. Asserts that tracking succeeded (ATE far below the camera's own motion) and that the
outputs open with the standard readers."""

import dataclasses
import json

import numpy as np
import pytest
from conftest import DEVICE, load_tool
from plyfile import PlyData

from motiongs.blur import num_samples
from motiongs.cli import main
from motiongs.data.sequence import read_sequence
from motiongs.data.tum import read_tum
from motiongs.sim.demo import demo_sequence
from motiongs.slam.config import load_config

TINY = ["--set", "tracking.iters=12", "--set", "mapping.init_iters=40", "--set", "mapping.iters=4",
        "--set", "mapping.final_refine_iters=5", "--set", "mapping.densify_every=20", "--set", "blur.n0=5",
        "--set", "system.sequential=true", "--set", "system.progress=false",
        # TUM-style keyframe thresholds: fewer keyframes, so that frame 5 stays an evaluation frame
        "--set", "keyframes.translation=0.08", "--set", "keyframes.overlap=0.9",
        "--set", "keyframes.min_translation=0.05"]


@pytest.fixture(scope="module")
def tiny_sequence(tmp_path_factory):
    # LPIPS needs >= 31 px; 11 frames leave two evaluation candidates (frames 5 and 10), so one is
    # rarely a keyframe too (an 8-frame sequence left none on the GPU once); generated on the test device
    return demo_sequence(tmp_path_factory.mktemp("seq") / "tiny", frames=11, size=(48, 36), device=DEVICE)


def spread_cm(seq):
    """RMS distance of the ground-truth camera positions at the frames from their mean: the ATE of
    a camera that stands still."""
    gt = seq.groundtruth
    rows = [int(np.argmin(np.abs(gt.t - f.t))) for f in seq.frames]
    positions = gt.positions[rows]
    return 100 * float(np.sqrt(((positions - positions.mean(0)) ** 2).sum(1).mean()))


def check_run(run, seq):
    """The outputs open with the standard readers; returns metrics.json."""
    est = read_tum(run / "trajectory.txt")
    assert len(est) == len(seq.frames)
    np.testing.assert_allclose(est.t, [f.t for f in seq.frames])
    ply = PlyData.read(str(run / "map.ply"))
    assert len(ply["vertex"]) > 50 and "f_dc_0" in ply["vertex"].data.dtype.names
    for name in ("exposure_start.txt", "exposure_end.txt"):  # the poses at each exposure's start and end
        ends = read_tum(run / name)
        np.testing.assert_allclose(ends.t, [f.t_start if name.endswith("start.txt") else f.t_end for f in seq.frames])
    for name in ("config.yaml", "keyframes.txt", "trajectory.png", "side_by_side.png"):
        assert (run / name).is_file(), name
    assert not (run / "checkpoint.pt").exists()
    return json.loads((run / "metrics.json").read_text())


@pytest.mark.parametrize("config", ["a0", "a1"])
def test_map_eval_tracks(tmp_path, tiny_sequence, device, config, capsys):
    """Frames only (A0: one sharp pose; A1: the exposure integral): tracking succeeds, i.e. the ATE
    is under half that of a camera standing still, with CPU-test-sized iteration counts."""
    run = tmp_path / "run"
    stride = ["--set", "system.eval_every=2"] if config == "a0" else []  # the A0 run: every 2nd frame scored
    assert main(["map", str(tiny_sequence), "--out", str(run), "--config", config, "--device", str(device),
                 *TINY, *stride]) == 0
    printed = capsys.readouterr().out
    assert "ATE RMSE" in printed and "PSNR" in printed
    seq = read_sequence(tiny_sequence, load_events=False)
    metrics = check_run(run, seq)
    ate_cm = metrics["ate_all_frames"]["rmse_cm"]
    assert ate_cm < 0.5 * spread_cm(seq), (ate_cm, spread_cm(seq))
    assert metrics["psnr"] is not None and metrics["psnr"] > 12.0
    every = 2 if config == "a0" else 5
    keyframes = {int(k) for k in (run / "keyframes.txt").read_text().split()}
    assert metrics["eval_every"] == every
    assert metrics["eval_frames"] == [i for i in range(0, len(seq.frames), every) if i not in keyframes]
    assert metrics["n_eval_frames"] == len(metrics["eval_frames"])  # a render was saved for each
    assert metrics["n_tracking_failures"] <= 2
    assert metrics["non_finite_gradients"] == {}  # a healthy run needs no guard (motiongs/slam/finite.py)
    assert metrics["tracking_coverage_min"] > 0.5  # the map covers the frames it tracked
    per_frame = metrics["tracking_per_frame"]  # one record per frame, keyframes marked as keyframes.txt
    assert [r["frame"] for r in per_frame] == list(range(len(seq.frames)))
    assert {r["frame"] for r in per_frame if r["keyframe"]} == keyframes
    assert min(r["coverage"] for r in per_frame) == metrics["tracking_coverage_min"]
    empty = metrics["render_empty_per_frame"]  # each saved render's share of pixels the map leaves empty
    assert [r["frame"] for r in empty] == metrics["eval_frames"]
    assert all(0.0 <= r["empty"] < 0.5 for r in empty)  # the map covers most of every scored view
    motion = metrics["exposure_motion"]  # the blur the run estimated, against the truth
    assert motion["n_frames"] == len(seq.frames) and motion["rot_gt_deg_median"] > 0
    if config == "a0":  # one sharp pose per frame: no motion inside the exposure
        assert motion["rot_ratio_median"] == 0.0 and motion["trans_ratio_median"] == 0.0
    else:
        assert motion["rot_ratio_median"] > 0.0
        # tools/span_scan.py on the run: both scans share the mid pose at alpha 0
        (row,) = load_tool("span_scan").scan(run, [3], alphas=(0.0, 1.0), device=str(device), betas=(0.0, 0.5))
        assert row["est"][0][1] == pytest.approx(row["gt"][0][1], rel=1e-6)
        assert row["path"][0][1] == pytest.approx(row["est"][1][1], rel=1e-6)  # beta 0 = alpha 1: the run's exposure
        assert row["path"][1][1] != row["path"][0][1]
        assert all(np.isfinite(c[1]) and c[1] > 0 and c[2] is None for c in row["est"] + row["gt"] + row["path"])
        assert row["rot_gt_deg"] > 0
        # tools/term_pull.py: no event term in A1, so no event gradient; a tracker held still does not move
        (pull,) = load_tool("term_pull").pull(run, [3], device=str(device), overrides=("tracking.iters=0",))
        assert pull["grad"]["event_rho"] is None and pull["grad"]["photo_rho"] > 0
        assert all(t["moved"] < 1e-6 and t["err_after"] == pytest.approx(t["err_before"], abs=1e-6)
                   and t["rot_after"] == pytest.approx(pull["rot_need"], abs=1e-3) for t in pull["trackers"].values())
        assert pull["turn_gt"] > 0


def test_full_system_map_then_track(tmp_path, tiny_sequence, device, capsys):
    """A5 (events, both modulations) end to end, then `track` against its frozen map. With these tiny
    iteration counts the event term does not yet help (docs/method.md, Tracking): asserted here is
    that both runs complete, write readable outputs and do not lose the camera (ATE below that of
    standing still)."""
    run, out = tmp_path / "run", tmp_path / "track"
    assert main(["map", str(tiny_sequence), "--out", str(run), "--config", "a5", "--device", str(device),
                 *TINY]) == 0
    seq = read_sequence(tiny_sequence, load_events=False)
    metrics = check_run(run, seq)
    assert metrics["ate_all_frames"]["rmse_cm"] < spread_cm(seq)
    assert metrics["subframes_mean"] >= 3
    # tools/term_pull.py on the run: both terms pull the pose; the two trackers move it differently
    tool = load_tool("term_pull")
    (pull,) = tool.pull(run, [4], device=str(device))
    g = pull["grad"]
    assert g["photo_rho"] > 0 and g["event_rho"] > 0 and g["event_omega"] > 0 and -1 <= g["rho_cos"] <= 1
    moved = {name: t["moved"] for name, t in pull["trackers"].items()}
    assert set(moved) == {"run's", "no L_LI"} and all(m > 0 for m in moved.values())
    assert moved["run's"] != moved["no L_LI"]
    # tools/subframe_counts.py on the run: eq. 8 at the run's own poses, from the mean motion it measured
    counts = load_tool("subframe_counts").counts
    rows = counts(run, [3, 9], frames=[0, 4], device=str(device))
    cfg = load_config(str(run / "config.yaml"))
    for r, i in zip(rows, (0, 4)):
        dt = seq.frames[i].t_end - seq.frames[i].t_start
        assert 0 < r["associated"] <= r["visible"] and 0 < r["nu_dt"] <= r["gate_px"]
        assert r["nu_dt"] <= r["nu_p95"] and r["travel_px"] > 0
        for n0 in (3, 9):
            at_n0 = dataclasses.replace(cfg.blur, n0=n0)
            assert r["n"][n0] == num_samples(r["nu_dt"] / dt, dt, at_n0) >= n0
    (fast,) = counts(run, [9], frames=[4], device=str(device), overrides=("blur.alpha=10",))
    assert fast["n"][9] > 9  # a steep response: the count rises with the measured motion
    capsys.readouterr()
    assert tool.main([str(run), "--frames", "1"]) == 1
    assert "frame 1 needs two frames before it" in capsys.readouterr().err
    assert main(["track", str(tiny_sequence), "--map", str(run), "--out", str(out), "--device", str(device),
                 *TINY]) == 0
    printed = capsys.readouterr().out  # no keyframes: the ATE over all frames is the one shown
    assert "cm all frames" in printed and "keyframes" not in printed.split("ATE RMSE")[1].split("\n")[0]
    est2 = read_tum(out / "trajectory.txt")
    assert len(est2) == len(seq.frames)
    assert json.loads((out / "metrics.json").read_text())["ate_all_frames"]["rmse_cm"] < spread_cm(seq)


def test_bad_inputs_are_named(tmp_path, capsys):
    assert main(["map", str(tmp_path / "missing"), "--out", str(tmp_path / "r")]) == 2
    assert "sequence folder not found" in capsys.readouterr().err
    assert main(["map", str(tmp_path), "--config", "a5", "--set", "tracking.itres=3"]) == 2
    assert "unknown key 'itres'" in capsys.readouterr().err
    assert main(["track", str(tmp_path), "--map", str(tmp_path / "nomap")]) == 2
    assert "no map.ply" in capsys.readouterr().err
