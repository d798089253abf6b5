"""tools/render_gap.py and tools/track_gap.py: the empty pixels' share of the squared error, the per-frame
report of a run, and where the tracker's loss puts a frame against the ground truth's pose."""

import numpy as np
from conftest import load_tool


def test_empty_error_share_counts_the_empty_pixels_their_edge_band_and_their_error():
    tool = load_tool("render_gap")
    gt = np.full((6, 8, 3), 0.5)
    img = gt.copy()
    alpha = np.ones((6, 8))
    alpha[0, 0] = alpha[3, 4] = 0.0  # one empty pixel on the edge, one inside
    img[0, 0] = img[3, 4] = 0.0  # empty renders black: squared error 3 * 0.25 each
    img[2, 2] += 0.1  # a covered pixel off by 0.1 in every channel: 3 * 0.01
    r = tool.empty_error_share(img, alpha, gt, visible_alpha=0.5, band=1)
    assert r["empty"] == 2 / 48 and r["in_band"] == 0.5
    assert np.isclose(r["error_share"], 1.5 / 1.53)
    none = tool.empty_error_share(img, np.ones((6, 8)), gt, visible_alpha=0.5, band=1)
    assert none["empty"] == 0.0 and none["in_band"] == 0.0 and none["error_share"] == 0.0


def _tiny_run(tmp_path, device, config="a0"):
    from motiongs.cli import main
    from motiongs.sim.demo import demo_sequence

    seq = demo_sequence(tmp_path / "seq", frames=11, size=(32, 24), device=str(device))
    run = tmp_path / "run"
    assert main(["map", str(seq), "--out", str(run), "--config", config, "--device", str(device),
                 "--set", "tracking.iters=5", "--set", "mapping.init_iters=20", "--set", "mapping.iters=2",
                 "--set", "mapping.final_refine_iters=2", "--set", "system.progress=false",
                 "--set", "keyframes.translation=0.2", "--set", "keyframes.overlap=0.5"]) == 0
    return seq, run


def test_render_gap_reports_every_eval_frame_of_a_run(tmp_path, device, capsys):
    tool = load_tool("render_gap")
    seq, run = _tiny_run(tmp_path, device)
    rows = tool.render_gap(run, seq, band_share=0.1, refine_iters=3)
    assert [r["frame"] for r in rows] == [5, 10]  # the run's eval frames (no keyframes among them)
    for r in rows:
        assert 0.0 <= r["empty"] <= 1.0 and 0.0 <= r["error_share"] <= 1.0
        assert 0.0 < r["psnr_working"] < 100.0 and r["correction_deg"] >= 0.0
    capsys.readouterr()
    assert tool.main([str(run), str(seq), "--refine-iters", "2"]) == 0
    assert " mean" in capsys.readouterr().out
    assert tool.main([str(tmp_path / "nowhere"), str(seq)]) == 2
    assert "map.ply" in capsys.readouterr().err
    # the keyframes instead (their poses fitted with the map), or frames named
    keyframes = [int(x) for x in (run / "keyframes.txt").read_text().split()]
    assert [r["frame"] for r in tool.render_gap(run, seq, 0.1, 2, "keyframes")] == keyframes
    assert [r["frame"] for r in tool.render_gap(run, seq, 0.1, 2, [3])] == [3]
    assert tool.main([str(run), str(seq), "--frames", "3,x"]) == 2
    assert "--frames" in capsys.readouterr().err
    assert tool.main([str(run), str(seq), "--frames", "99"]) == 2
    assert "out of range" in capsys.readouterr().err


def test_track_gap_scores_the_tracked_the_refined_and_the_retracked_pose(tmp_path, device, capsys):
    tool = load_tool("track_gap")
    seq, run = _tiny_run(tmp_path, device, config="a1")
    (r,) = tool.track_gap(run, seq, [5], refine_iters=3)
    assert r["frame"] == 5 and r["r_from_a_deg"] > 0.0 and r["c_from_a_deg"] >= 0.0
    for k in ("psnr_a", "psnr_r", "psnr_c"):
        assert 0.0 < r[k] < 100.0
    # with no refinement R is A's own mid pose, so B is A's exposure unmoved and scores A's loss
    (same,) = tool.track_gap(run, seq, [5], refine_iters=0)
    assert same["r_from_a_deg"] < 1e-3 and abs(same["psnr_r"] - same["psnr_a"]) < 1e-3
    assert abs(same["loss_b"] - same["loss_a"]) <= 1e-4 * same["loss_a"]
    capsys.readouterr()
    assert tool.main([str(run), str(seq), "--frames", "5,x"]) == 2
    assert "--frames" in capsys.readouterr().err
    assert tool.main([str(tmp_path / "nowhere"), str(seq), "--frames", "5"]) == 2
    assert "map.ply" in capsys.readouterr().err
