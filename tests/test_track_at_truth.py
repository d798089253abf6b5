"""tools/track_at_truth.py: the trackers alone against a map built at a simulated sequence's true poses."""

import math

from conftest import load_tool, true_pose_map

from motiongs.slam.config import load_config


def test_track_at_truth_localises_against_the_true_map(tmp_path, device, capsys):
    """A map from the sharp frames at the true poses; a tracker that does not move (0 iterations) keeps
    frame 0's true exposure poses, so its error there is the truth's own (A1) or 0 (A0); the A1 tracker
    reports every frame's error and the motion inside the exposures; a bad frame count is named."""
    seq_dir, seq, built = true_pose_map(tmp_path, device)
    tool = load_tool("track_at_truth")
    assert math.isnan(built["mean"])  # no eval frames: a map to track against
    still = tool.track_at_truth(seq, load_config("ablation/a1.yaml", ["tracking.iters=0"]), built["map"], device, 4)
    # its mid pose, the geodesic's midpoint of the true exposure poses, is off the true mid pose (where the
    # ATE looks) by the truth's own curvature inside the exposure alone
    truth = load_tool("map_at_truth")
    cm, deg = truth.mid_pose_error(seq, 0, [v.double() for v in truth.true_viewmats(seq, 0)])
    assert abs(still["trans_cm"][0] - cm) < 1e-4 and abs(still["rot_deg"][0] - deg) < 1e-3
    # no bend misses the truth's whole bend, whose rotation is that same offset of the geodesic's midpoint
    assert still["bend_rot_deg"] == still["true_bend_rot_deg"] and abs(still["true_bend_rot_deg"][0] - deg) < 1e-3
    still = tool.track_at_truth(seq, load_config("ablation/a0.yaml", ["tracking.iters=0"]), built["map"], device, 4)
    assert still["trans_cm"][0] < 1e-4 and still["rot_deg"][0] < 1e-3  # A0: one pose, the true mid pose
    result = tool.track_at_truth(seq, load_config("ablation/a1.yaml", ["tracking.iters=10"]), built["map"], device, 4)
    assert len(result["trans_cm"]) == len(result["rot_deg"]) == 4
    assert all(math.isfinite(e) for e in result["trans_cm"] + result["rot_deg"])
    assert result["motion"]["n_frames"] == 4 and result["motion"]["rot_err_deg_median"] is not None
    assert tool.main([str(seq_dir), "--frames", "9", "--iters", "1", "--variants", "a0", "--device", str(device)]) == 2
    assert "--frames must lie in 1..4" in capsys.readouterr().err
    # a variant's own overrides follow its name after colons; a bad one is named before any map is built
    assert tool.main([str(seq_dir), "--frames", "2", "--variants", "a1:tracking.nope=1", "--device", str(device)]) == 2
    err = capsys.readouterr()
    assert "tracking.nope" in err.err and "map:" not in err.out
    ply = tmp_path / "true_map.ply"
    assert tool.main([str(seq_dir), "--frames", "2", "--iters", "1", "--device", str(device), "--save-map", str(ply),
                      "--variants", "a1:tracking.iters=0:blur.motion_model=quadratic,a1:tracking.iters=3"]) == 0
    out = capsys.readouterr().out
    assert "a1:tracking.iters=0:blur.motion_model=quadratic: mid pose RMSE" in out
    assert f"per frame cm: {cm:.2f} " in out  # no tracking, zero bend: frame 0 stays at the true exposure poses
    assert f"per frame bend deg off: {deg:.3f} " in out  # and its bend misses the truth's by the truth's own
    # the saved map serves a later run unchanged: the same tracker gives the same poses against it
    assert tool.main([str(seq_dir), "--frames", "2", "--device", str(device), "--map", str(ply),
                      "--variants", "a1:tracking.iters=3"]) == 0
    again = capsys.readouterr().out
    tracked = lambda text: [ln for ln in text.splitlines() if "per frame cm" in ln][-1]
    assert tracked(again) == tracked(out) and "Gaussians" in again.splitlines()[0]
    assert tool.main([str(seq_dir), "--frames", "2", "--device", str(device), "--map", str(tmp_path / "no.ply")]) == 2
    assert "no.ply" in capsys.readouterr().err
