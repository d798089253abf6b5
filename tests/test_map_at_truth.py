"""tools/map_at_truth.py: the mapper alone at a simulated sequence's true exposure poses."""

import numpy as np
import pytest
import torch
from conftest import load_tool

from motiongs.cli import main as motiongs_main
from motiongs.data.sequence import read_sequence


def test_map_at_truth_reproduces_a_frame_between_its_keyframes(tmp_path, device, capsys):
    """tools/map_at_truth.py: a map built at the true exposure poses (seeded from the true depth)
    renders a frame between its keyframes well above a blank guess; bad frames are named."""
    seq_dir = tmp_path / "seq"
    assert motiongs_main(["simulate", str(seq_dir), "--frames", "5", "--size", "32x24", "--device", str(device),
                          "--set", "scene.texture_size=16"]) == 0
    tool = load_tool("map_at_truth")
    from motiongs.slam.config import load_config

    cfg = load_config("ablation/a2.yaml", [*tool.AT_TRUTH, "mapping.final_refine_iters=5"])
    result = tool.map_at_truth(read_sequence(seq_dir), cfg, device, [0, 2, 3], [1], iters=5, log=lambda m: None,
                               out=tmp_path / "frames")
    assert result["mean"] > 15.0 and result["gaussians"] > 0
    assert set(result["blurred"]) == {1} and 10.0 < result["blurred"][1] < 80.0  # the do-nothing reference
    # seeded at the true depth, the map's depth at keyframe 0 is the truth's, far closer than a flat plane
    truth_seeded = result["first_depth"]
    assert truth_seeded["corr"] > 0.9 and truth_seeded["rel_err"] < 0.5 * truth_seeded["flat_rel_err"]
    flat = tool.map_at_truth(read_sequence(seq_dir), load_config("ablation/a2.yaml", [
        *tool.AT_TRUTH, "mapping.final_refine_iters=5", "system.depth_input=false"]), device, [0, 2, 3], [1],
        iters=5, log=lambda m: None)["first_depth"]  # the monocular start: a plane at init_depth_mean
    assert flat["rel_err"] > 2 * truth_seeded["rel_err"] and flat["corr"] < truth_seeded["corr"]
    # the start's plane sweep at the true poses (before keyframe 2 is added, against frames 1 and 2)
    logged = []
    swept = tool.map_at_truth(read_sequence(seq_dir), load_config("ablation/a2.yaml", [
        *tool.AT_TRUTH, "mapping.final_refine_iters=5", "system.depth_input=false", "start.sweep_frame=2",
        "start.sweep_min_score=0.3", "start.sweep_patch=5", "start.sweep_planes=24"]), device, [0, 2, 3], [1],
        iters=5, log=logged.append)
    assert swept["start_sweep"]["moved"] > 0 and 0 < swept["start_sweep"]["reliable"] <= 1
    assert any(m.startswith("start: the sweep against frames 1..2 at the true poses") for m in logged)
    assert swept["first_depth"]["corr"] > flat["corr"] + 0.1  # its shape nearer the truth's (0.44 against 0.15)

    saved = np.load(tmp_path / "frames" / "frame_0001.npz")
    assert saved["render"].shape == saved["gt"].shape == (24, 32, 3)
    assert result["motion"]["n_frames"] == 2  # keyframes 2 and 3 at the truth: their motion is the truth's
    assert result["motion"]["rot_err_deg_median"] < 1e-3
    # its mid pose, the geodesic's midpoint, is off the true mid pose by the truth's own curvature alone
    seq = read_sequence(seq_dir)
    geodesic = [tool.mid_pose_error(seq, i, [v.double() for v in tool.true_viewmats(seq, i)]) for i in (2, 3)]
    assert abs(result["motion"]["mid_cm_median"] - float(np.median([g[0] for g in geodesic]))) < 1e-3
    # without a blur model a keyframe is one sharp render at its exposure start pose, and the frame (sharp
    # or blurred) shows the mid-exposure view: the A0 map must be built at the true MID poses
    a0 = load_config("ablation/a0.yaml", [*tool.AT_TRUTH, "system.input=sharp", "mapping.final_refine_iters=0"])
    sharp = tool.map_at_truth(read_sequence(seq_dir), a0, device, [0, 2, 3], [1], iters=2, log=lambda m: None)
    assert sharp["motion"]["mid_cm_median"] < 1e-3 and sharp["motion"]["mid_deg_median"] < 1e-3
    cfg.mapping.pose_window = 3  # from the mid pose, the BA moves the exposure poses
    moved = tool.map_at_truth(read_sequence(seq_dir), cfg, device, [0, 2, 3], [1], iters=5, log=lambda m: None,
                              start="mid")
    assert moved["motion"]["rot_ratio_median"] is not None and moved["motion"]["rot_err_deg_median"] > 0
    # the scored and the A0 pose is the ground truth's at the exposure's middle in time (the pose the sharp
    # frame is rendered at), which is not the geodesic midpoint of the true start and end poses
    f = seq.frames[3]
    row = int(np.argmin(np.abs(seq.groundtruth.t - f.t_mid)))
    assert abs(seq.groundtruth.t[row] - f.t_mid) < 1e-9  # the simulator samples the truth there
    mid = tool.true_mid_viewmat(seq, 3)
    torch.testing.assert_close(mid, torch.linalg.inv(torch.from_numpy(seq.groundtruth.c2w[row])).float(),
                               rtol=0, atol=1e-5)
    cs, ce = tool.start_poses(seq, 3, "velocity")  # the true mid pose, a constant-velocity span
    from motiongs.slam import exposure

    torch.testing.assert_close(exposure.mid_pose(cs, ce), mid, rtol=0, atol=1e-5)
    assert float((ce - cs).abs().max()) > 1e-4
    assert tool.main([str(seq_dir), "--keyframes", "0,2,3", "--eval-frames", "1", "--iters", "2", "--start", "velocity",
                      "--set", "mapping.pose_window=3", "--set", "mapping.final_refine_iters=1",
                      "--device", str(device)]) == 0
    printed = capsys.readouterr().out
    assert "mid pose" in printed and "blurred input on those frames" in printed
    assert "keyframe 0's map depth against the truth" in printed
    assert tool.main([str(seq_dir), "--keyframes", "0,1", "--start", "velocity", "--device", str(device)]) == 2
    assert "two frames before" in capsys.readouterr().err
    assert tool.main([str(seq_dir), "--keyframes", "0,9", "--eval-frames", "1", "--device", str(device)]) == 2
    assert "outside" in capsys.readouterr().err


def test_map_at_truth_score_every_gives_the_curve_of_the_same_run(tmp_path, device):
    """--score-every: the last keyframe's BA in chunks, scored after each; the chunked run ends on the same
    map as the unchunked one (same iterations, same densify schedule), so its last score is that run's."""
    seq_dir = tmp_path / "seq"
    assert motiongs_main(["simulate", str(seq_dir), "--frames", "3", "--size", "32x24", "--device", str(device),
                          "--set", "scene.texture_size=16"]) == 0
    tool = load_tool("map_at_truth")
    assert tool._chunks(7, 3) == [(3, 3), (6, 3), (7, 1)] and tool._chunks(7, 0) == [(7, 7)]
    assert tool._chunks(3, 5) == [(3, 3)]
    from motiongs.slam.config import load_config

    overrides = [*tool.AT_TRUTH, "mapping.final_refine_iters=0", "mapping.densify_every=4"]
    seq = read_sequence(seq_dir)
    whole = tool.map_at_truth(seq, load_config("ablation/a2.yaml", overrides), device, [0], [1, 2], iters=9,
                              log=lambda m: None)
    chunked = tool.map_at_truth(seq, load_config("ablation/a2.yaml", overrides), device, [0], [1, 2], iters=9,
                                log=lambda m: None, score_every=4)
    assert whole["curve"] == [] and [k for k, _ in chunked["curve"]] == [4, 8, 9]
    assert abs(chunked["curve"][-1][1] - chunked["mean"]) < 1e-9  # no final refinement: the last chunk is the map
    assert abs(chunked["mean"] - whole["mean"]) < 1e-3 and chunked["gaussians"] == whole["gaussians"]
    # the final refinement in chunks too: its curve ends on the map the unchunked refinement leaves
    overrides = [*tool.AT_TRUTH, "mapping.final_refine_iters=7", "mapping.densify_every=4"]
    whole = tool.map_at_truth(seq, load_config("ablation/a2.yaml", overrides), device, [0, 2], [1], iters=3,
                              log=lambda m: None)
    chunked = tool.map_at_truth(seq, load_config("ablation/a2.yaml", overrides), device, [0, 2], [1], iters=3,
                                log=lambda m: None, score_every=3)
    assert whole["refine_curve"] == [] and [k for k, _ in chunked["refine_curve"]] == [3, 6, 7]
    assert [k for k, _ in chunked["curve"]] == []  # the last keyframe's 3 iterations are one chunk
    assert abs(chunked["refine_curve"][-1][1] - chunked["mean"]) < 1e-9
    assert abs(chunked["mean"] - whole["mean"]) < 1e-3 and chunked["gaussians"] == whole["gaussians"]


def test_map_at_truth_true_motion_renders_the_sub_frames_at_the_true_poses(tmp_path, device, capsys):
    """--motion true: a keyframe's sub-frames sit at the ground truth's poses at their times (the middle one
    at the true mid pose, off the geodesic's midpoint by the truth's own curvature); the map is built and
    scored as usual; a pose the BA may move is refused, and a context's poses must match its sub-frames."""
    seq_dir = tmp_path / "seq"
    assert motiongs_main(["simulate", str(seq_dir), "--frames", "4", "--size", "32x24", "--device", str(device),
                          "--set", "scene.texture_size=16"]) == 0
    tool = load_tool("map_at_truth")
    from motiongs import blur
    from motiongs.eval.exposure_motion import true_c2w
    from motiongs.slam import exposure
    from motiongs.slam.config import load_config
    from motiongs.slam.system import SLAM

    seq = read_sequence(seq_dir)
    cfg = load_config("ablation/a1.yaml", [*tool.AT_TRUTH, "mapping.final_refine_iters=0", "blur.n0=5",
                                           "blur.max_subframe_px=0"])
    slam = SLAM(seq, cfg, device)
    mapper = tool.TrueMotionMapper(seq, cfg, slam.K, slam.width, slam.height, slam.mapper.gen)
    f, (vs, ve) = seq.frames[2], tool.true_viewmats(seq, 2)
    mapper.initialise(2, slam.image(2), None, f.t_start, f.t_end, vs.to(device), iters=0, depth=slam.depth(2))
    mapper.keyframes[0].base[1] = ve.to(device)
    _, _, ctx, _ = mapper._exposure(mapper.keyframes[0])
    assert ctx.n_samples == 5
    t = f.t_start + np.arange(5) / 4 * (f.t_end - f.t_start)
    expected = torch.linalg.inv(torch.from_numpy(true_c2w(seq, 2, t))).float()
    torch.testing.assert_close(ctx.subframe_viewmats.cpu(), expected, rtol=0, atol=1e-5)
    torch.testing.assert_close(ctx.subframe_viewmats[2].cpu(), tool.true_mid_viewmat(seq, 2), rtol=0, atol=1e-5)
    torch.testing.assert_close(ctx.subframe_viewmats[0].cpu(), vs, rtol=0, atol=1e-5)  # the ends: the true ends
    geodesic = blur.subframe_viewmats(vs, ve, blur.sample_times(5, dtype=torch.float32))
    assert float((ctx.subframe_viewmats[2].cpu() - geodesic[2]).abs().max()) > 1e-4  # the truth curves

    result = tool.map_at_truth(seq, cfg, device, [0, 2], [1], iters=3, log=lambda m: None, motion="true")
    assert result["mean"] > 15.0 and result["gaussians"] > 0

    ctx.subframe_viewmats = ctx.subframe_viewmats[:2]  # poses for 2 sub-frames, an exposure of 5
    with pytest.raises(ValueError, match="5 sub-frames"):
        exposure.render_exposures(mapper.gmap, [(vs.to(device), ve.to(device), ctx)], slam.K, slam.width,
                                  slam.height, cfg)
    with pytest.raises(ValueError, match="--start truth"):
        tool.map_at_truth(seq, cfg, device, [0, 2], [1], iters=1, log=lambda m: None, motion="true", start="mid")
    assert tool.main([str(seq_dir), "--keyframes", "0,2", "--eval-frames", "1", "--motion", "true",
                      "--set", "mapping.pose_window=3", "--device", str(device)]) == 2
    assert "pose_window=0" in capsys.readouterr().err


def test_map_at_truth_quadratic_motion_bends_each_path_through_the_true_mid_pose(tmp_path, device):
    """--motion quadratic: every keyframe's bend puts its mid pose at the true mid-exposure pose (off the
    geodesic's midpoint where the truth curves), the ends stay the true ends, the poses stay frozen, and
    the map is built and scored; without blur.motion_model=quadratic it is refused."""
    seq_dir = tmp_path / "seq"
    assert motiongs_main(["simulate", str(seq_dir), "--frames", "4", "--size", "32x24", "--device", str(device),
                          "--set", "scene.texture_size=16"]) == 0
    tool = load_tool("map_at_truth")
    from motiongs import lie
    from motiongs.slam import exposure
    from motiongs.slam.config import load_config

    seq = read_sequence(seq_dir)
    sets = [*tool.AT_TRUTH, "mapping.final_refine_iters=0", "blur.n0=5"]
    cfg = load_config("ablation/a1.yaml", [*sets, "blur.motion_model=quadratic"])
    result = tool.map_at_truth(seq, cfg, device, [0, 2], [1], iters=3, log=lambda m: None, motion="quadratic")
    assert result["mean"] > 15.0 and result["gaussians"] > 0
    kfs = result["mapper"].keyframes
    for kf in kfs:
        vs, ve = (v.detach().cpu() for v in kf.viewmats(cfg))
        want_vs, want_ve = tool.true_viewmats(seq, kf.frame_index)
        torch.testing.assert_close(vs, want_vs, rtol=0, atol=1e-5)
        torch.testing.assert_close(ve, want_ve, rtol=0, atol=1e-5)
        mid = exposure.mid_pose(vs, ve, kf.bend(cfg).detach().cpu())
        torch.testing.assert_close(mid, tool.true_mid_viewmat(seq, kf.frame_index), rtol=0, atol=1e-5)
        assert float(lie.se3_log(mid @ lie.se3_inverse(exposure.mid_pose(vs, ve))).norm()) > 1e-5  # it bends
    assert result["motion"]["mid_cm_median"] < 1e-2 and result["motion"]["mid_deg_median"] < 1e-3
    with pytest.raises(ValueError, match="motion_model=quadratic"):
        tool.map_at_truth(seq, load_config("ablation/a1.yaml", sets), device, [0, 2], [1], iters=1,
                          log=lambda m: None, motion="quadratic")


def test_map_at_truth_span_scale_cuts_every_true_exposure_about_its_middle(tmp_path, device):
    """--span-scale F: each keyframe's exposure is the middle F of its true geodesic (the same mid pose,
    F times the twist), frozen there, so the keyframes' motion against the truth reads F; with the bend,
    the path still passes the true mid pose. Refused with a moving start or the true sub-frame poses."""
    seq_dir = tmp_path / "seq"
    assert motiongs_main(["simulate", str(seq_dir), "--frames", "4", "--size", "32x24", "--device", str(device),
                          "--set", "scene.texture_size=16"]) == 0
    tool = load_tool("map_at_truth")
    from motiongs import lie
    from motiongs.slam import exposure
    from motiongs.slam.config import load_config

    seq = read_sequence(seq_dir)
    factor = float(np.random.default_rng().uniform(0.3, 0.9))
    vs, ve = tool.true_viewmats(seq, 2)
    cs, ce = tool.scaled_span(vs, ve, factor)
    twist = lambda a, b: lie.se3_log(b.double() @ lie.se3_inverse(a.double()))
    torch.testing.assert_close(twist(cs, ce), factor * twist(vs, ve), rtol=1e-3, atol=1e-6)
    torch.testing.assert_close(exposure.mid_pose(cs, ce), exposure.mid_pose(vs, ve), rtol=0, atol=1e-5)
    for got, want in zip(tool.scaled_span(vs, ve, 1.0), (vs, ve)):  # the whole span: the true exposure
        torch.testing.assert_close(got, want, rtol=0, atol=1e-6)

    sets = [*tool.AT_TRUTH, "mapping.final_refine_iters=0", "blur.n0=5", "blur.motion_model=quadratic"]
    cfg = load_config("ablation/a1.yaml", sets)
    result = tool.map_at_truth(seq, cfg, device, [0, 2, 3], [1], iters=2, log=lambda m: None, motion="quadratic",
                               span_scale=factor)
    assert result["mean"] > 15.0
    assert abs(result["motion"]["rot_ratio_median"] - factor) < 0.02
    for kf in result["mapper"].keyframes:
        mid = exposure.mid_pose(*(v.detach().cpu() for v in kf.viewmats(cfg)), kf.bend(cfg).detach().cpu())
        torch.testing.assert_close(mid, tool.true_mid_viewmat(seq, kf.frame_index), rtol=0, atol=1e-5)
    for bad in ({"start": "mid"}, {"motion": "true"}, {"span_scale": -1.0}):
        with pytest.raises(ValueError, match="span-scale"):
            tool.map_at_truth(seq, cfg, device, [0, 2], [1], iters=1, log=lambda m: None,
                              **{"span_scale": 0.5, **bad})
