"""motiongs.slam.sweep (the start's plane sweep), Mapper.restructure and the system's start.sweep_frame."""

import json

import pytest
import torch

from motiongs.slam import sweep
from motiongs.slam.config import ConfigError, load_config

W, H = 48, 36
K = torch.tensor([[40.0, 0.0, W / 2], [0.0, 40.0, H / 2], [0.0, 0.0, 1.0]], dtype=torch.float64)
NEAR_Z, FAR_Z = 1.5, 2.5  # the scene: a textured step, x < 0 at NEAR_Z, x >= 0 at FAR_Z


def _texture(gen: torch.Generator):
    """A random sum of sinusoids over the planes' (x, y): grey values around 0.5."""
    freq = torch.rand(6, 2, generator=gen, dtype=torch.float64) * 12 + 3
    phase = torch.rand(6, generator=gen, dtype=torch.float64) * 6.28
    return lambda x, y: 0.5 + 0.08 * torch.sin(freq[:, 0] * x[..., None] + freq[:, 1] * y[..., None] + phase).sum(-1)


def _view(tex, centre: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Ray-cast the step from a camera at ``centre`` [3] looking along +z: (grey [H, W], depth [H, W])."""
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64) + 0.5, torch.arange(W, dtype=torch.float64) + 0.5,
                          indexing="ij")
    dx, dy = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
    best = torch.full((H, W), float("inf"), dtype=torch.float64)
    image = torch.zeros(H, W, dtype=torch.float64)
    for z, side in ((NEAR_Z, -1.0), (FAR_Z, 1.0)):
        s = z - centre[2]  # ray parameter where it meets the plane (the ray's z step is 1)
        x, y = centre[0] + s * dx, centre[1] + s * dy
        hit = ((x < 0) if side < 0 else (x >= 0)) & (s < best)
        best = torch.where(hit, s, best)
        image = torch.where(hit, tex(x, y), image)
    return image, best


def _ref_to_src(centre: torch.Tensor) -> torch.Tensor:  # [4, 4]: a camera translated by centre, no rotation
    T = torch.eye(4, dtype=torch.float64)
    T[:3, 3] = -centre
    return T


def test_the_sweep_finds_a_steps_two_depths(rng):
    tex = _texture(rng)
    ref, truth = _view(tex, torch.zeros(3, dtype=torch.float64))
    centres = [torch.tensor([bx, by, 0.0], dtype=torch.float64) for bx, by in
               (torch.rand(3, 2, generator=rng, dtype=torch.float64) * 0.1 + 0.05).tolist()]
    res = sweep.plane_sweep(ref, [(_view(tex, c)[0], _ref_to_src(c)) for c in centres], K, 1.0, 4.0,
                            planes=48, patch=7, min_score=0.8)
    ok = res.reliable
    assert ok.float().mean() > 0.5  # textured everywhere: most pixels are reliable
    err = ((res.depth - truth).abs() / truth)[ok]
    # (the step's occlusion band, about a window wide on each side, is where the rest lie: 0.78-0.91 over 30 seeds)
    assert err.median() < 0.03 and (err < 0.05).double().mean() > 0.7
    # both sides of the step found, each at its own depth
    left, right = ok & (truth < 2.0), ok & (truth > 2.0)
    assert left.sum() > 50 and right.sum() > 50
    assert abs(res.depth[left].median() - NEAR_Z) < 0.05 and abs(res.depth[right].median() - FAR_Z) < 0.08


def test_a_flat_image_is_unreliable_and_the_sweep_rejects_bad_arguments():
    flat = torch.full((H, W), 0.5, dtype=torch.float64)
    res = sweep.plane_sweep(flat, [(flat, _ref_to_src(torch.tensor([0.1, 0.0, 0.0], dtype=torch.float64)))], K,
                            1.0, 4.0, planes=8)
    assert not bool(res.reliable.any())
    with pytest.raises(ValueError, match="at least one source"):
        sweep.plane_sweep(flat, [], K, 1.0, 4.0)
    with pytest.raises(ValueError, match="at least 3 planes"):
        sweep.plane_sweep(flat, [(flat, torch.eye(4, dtype=torch.float64))], K, 1.0, 4.0, planes=2)
    with pytest.raises(ValueError, match="0 < near < far"):
        sweep.plane_sweep(flat, [(flat, torch.eye(4, dtype=torch.float64))], K, 2.0, 1.0)


def test_start_depth_is_none_without_texture_and_the_plane_where_the_config_asks(rng):
    from motiongs.slam.config import StartConfig

    flat = torch.full((H, W), 0.5, dtype=torch.float64)
    shift = _ref_to_src(torch.tensor([0.1, 0.0, 0.0], dtype=torch.float64))
    depth, found = sweep.start_depth(StartConfig(sweep_planes=8), 2.0, flat, [(flat, shift)], K)
    assert depth is None and found["reliable"] == 0.0
    tex = _texture(rng)
    ref = _view(tex, torch.zeros(3, dtype=torch.float64))[0]
    centres = torch.tensor([[0.1, 0.02, 0.0], [0.05, 0.1, 0.0]], dtype=torch.float64)
    sources = [(_view(tex, c)[0], _ref_to_src(c)) for c in centres]
    st = StartConfig(sweep_planes=48, sweep_patch=7, sweep_min_score=0.8)
    dense, found = sweep.start_depth(st, 2.0, ref, sources, K)
    assert not found["plane"] and found["plane_inliers"] < 0.7  # the step is no plane
    st.sweep_plane_inliers, st.sweep_plane_tolerance = 0.5, 1.0  # a tolerance of 100 %: every depth fits
    plane, found = sweep.start_depth(st, 2.0, ref, sources, K)
    assert found["plane"] and not torch.allclose(plane, dense)


def test_filled_keeps_reliable_depths_and_interpolates_between_them():
    depth = torch.full((10, 20), 7.0)
    depth[:, :10], depth[:, 10:] = 1.0, 2.0
    reliable = torch.zeros(10, 20, dtype=torch.bool)
    reliable[:, :3], reliable[:, 17:] = True, True
    out = sweep.filled(depth, reliable, sigma=4.0)
    assert torch.equal(out[reliable], depth[reliable])
    middle = out[:, 8:12]  # between the two sides: in inverse depth between 1 and 1/2
    assert bool((middle > 1.0).all() and (middle < 2.0).all())
    assert bool((out[:, 4] < out[:, 15]).all())  # nearer the near side, nearer
    with pytest.raises(ValueError, match="no reliable pixel"):
        sweep.filled(depth, torch.zeros_like(reliable), sigma=4.0)


def test_fit_plane_recovers_a_tilted_plane_through_outliers_and_tells_a_step_from_it(rng):
    # a plane n . X = d seen from the camera: inverse depth (n . ray) / d, linear in the ray
    n = torch.tensor([0.2, -0.1, 1.0], dtype=torch.float64) + 0.05 * torch.randn(3, generator=rng, dtype=torch.float64)
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64) + 0.5, torch.arange(W, dtype=torch.float64) + 0.5,
                          indexing="ij")
    rays = torch.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], torch.ones_like(u)], -1)
    truth = 2.0 / (rays @ n)
    noisy = truth.clone()
    outliers = torch.rand(H, W, generator=rng) < 0.2
    noisy[outliers] *= 1.5  # a fifth of the pixels far off
    reliable = torch.ones(H, W, dtype=torch.bool)
    plane, inliers = sweep.fit_plane(noisy, reliable, K, tolerance=0.1)
    assert ((plane - truth).abs() / truth).max() < 1e-6
    assert abs(inliers - (1 - outliers.double().mean())) < 1e-9  # the 1.5x ones lie 0.5 off it
    step = _view(_texture(rng), torch.zeros(3, dtype=torch.float64))[1]  # depths 1.5 | 2.5
    assert sweep.fit_plane(step, reliable, K, tolerance=0.1)[1] < 0.7  # one side at most
    assert sweep.fit_plane(step, torch.zeros_like(reliable), K, tolerance=0.1)[1] == 0.0  # nothing to fit


def test_median_filtered_removes_a_speck_and_keeps_an_edge():
    depth = torch.ones(12, 12)
    depth[:, 6:] = 2.0
    depth[3, 2] = 9.0
    out = sweep.median_filtered(depth, 3)
    assert out[3, 2] == 1.0 and torch.equal(out[:, :5], torch.ones(12, 5)) and torch.equal(out[:, 7:], depth[:, 7:])
    assert torch.equal(sweep.median_filtered(depth, 1), depth)


def test_restructure_moves_gaussians_along_the_rays_of_the_view(device):
    from motiongs.gaussians import GaussianMap
    from motiongs.slam.mapper import Mapper

    cfg = load_config("a0")
    Kf = K.float().to(device)
    mapper = Mapper(cfg, Kf, W, H, torch.Generator().manual_seed(0))
    pts = torch.tensor([[0.1, -0.05, 2.0], [0.0, 0.0, -1.0], [5.0, 0.0, 1.0]], device=device)  # in, behind, outside
    mapper.gmap = GaussianMap.from_points(pts.clone(), torch.full((3, 3), 0.5, device=device),
                                          torch.full((3,), 0.01, device=device), 0.5)
    before = mapper.gmap.params["log_scales"].detach().clone()
    depth = torch.full((H, W), 3.0, device=device)
    assert mapper.restructure(torch.eye(4), depth) == 1
    means = mapper.gmap.params["means"].detach()
    assert torch.allclose(means[0], pts[0] * 1.5, atol=1e-6)  # same ray, depth 2 -> 3
    assert torch.equal(means[1:], pts[1:])
    growth = mapper.gmap.params["log_scales"].detach() - before
    assert torch.allclose(growth[0], torch.full((3,), 1.5, device=device).log(), atol=1e-6)
    assert torch.equal(growth[1:], torch.zeros_like(growth[1:]))
    # keep_scale: the structure moves, the median depth stays (two Gaussians on one ray side by side)
    pts2 = torch.tensor([[0.0, 0.0, 2.0], [0.2, 0.0, 2.0], [-0.2, 0.0, 2.0]], device=device)
    mapper.gmap = GaussianMap.from_points(pts2.clone(), torch.full((3, 3), 0.5, device=device),
                                          torch.full((3,), 0.01, device=device), 0.5)
    steps = torch.full((H, W), 3.0, device=device)
    steps[:, : W // 2 - 2] = 1.5  # the left one nearer
    assert mapper.restructure(torch.eye(4), steps, keep_scale=True) == 3
    z = mapper.gmap.params["means"].detach()[:, 2]
    assert torch.allclose(z, torch.tensor([2.0, 2.0, 1.0], device=device), atol=1e-5)  # ratios 1, 1, 1/2


def test_the_system_moves_the_start_at_the_sweep_frame(tmp_path, device, capsys):
    from motiongs.cli import main as motiongs_main

    seq_dir = tmp_path / "seq"
    assert motiongs_main(["simulate", str(seq_dir), "--frames", "4", "--size", "32x24", "--device", str(device)]) == 0
    out = tmp_path / "run"
    sets = ["mapping.init_iters=5", "mapping.iters=2", "tracking.iters=3", "mapping.final_refine_iters=0",
            "start.sweep_frame=2", "start.sweep_min_score=0.3", "start.sweep_planes=16", "start.sweep_patch=5",
            "system.progress=false"]
    args = ["map", str(seq_dir), "--config", "a0", "--device", str(device), "--out", str(out)]
    assert motiongs_main([*args, *(x for s in sets for x in ("--set", s))]) == 0
    done = json.loads((out / "metrics.json").read_text())["start_sweep"]
    assert done["frame"] == 2 and done["moved"] > 0 and 0.0 < done["reliable"] <= 1.0
    assert done["plane"] is False  # start.sweep_plane_deviation 0: the dense depth
    planar = tmp_path / "planar"  # a tolerance of 100 %: every depth fits the plane
    args = [*args[:-1], str(planar), "--set", "start.sweep_plane_inliers=0.5", "--set", "start.sweep_plane_tolerance=1",
            "--set", "start.sweep_median=3"]
    assert motiongs_main([*args, *(x for s in sets for x in ("--set", s))]) == 0
    done = json.loads((planar / "metrics.json").read_text())["start_sweep"]
    assert done["plane"] is True and done["plane_inliers"] > 0.5
    late = ["map", str(seq_dir), "--config", "a0", "--device", str(device), "--out", str(tmp_path / "late"),
            "--set", "start.sweep_frame=4"]  # frames 0..3
    assert motiongs_main(late) == 2
    assert "start.sweep_frame 4 is not a frame of this run" in capsys.readouterr().err


def test_a_second_round_tracks_the_start_frames_again_and_moves_keyframes_with_them(tmp_path, device):
    """`StartConfig.sweep_rounds`: frames 1..n tracked again against the map; a keyframe's new poses go to
    the mapper (its BA poses), the gauge keyframe's start stays; a frame keeps its poses where the new ones
    fit the map no better."""
    from conftest import two_keyframe_slam

    from motiongs.slam.system import FrameRecord

    slam = two_keyframe_slam(tmp_path, device)  # keyframes 0 and 2 at the identity; frame 2's true pose is not
    eye, b = torch.eye(4), torch.zeros(2, device=device)
    slam.state.records = {0: FrameRecord(eye, eye, b, keyframe=True), 1: FrameRecord(eye, eye, b),
                          2: FrameRecord(eye, eye, b, keyframe=True)}
    slam.tracker.cfg.tracking.iters = 5
    changed = slam._track_start_again(2)
    assert set(changed) == {1, 2}  # the map was not made at the identity for frames 1 and 2
    for i in (1, 2):
        rec = slam.state.records[i]
        assert rec.keyframe == (i == 2)
        assert not torch.equal(rec.viewmat_start, eye)
    kf0, kf2 = slam.mapper.keyframes
    start, end, _ = kf2.exposure_pose(slam.cfg)
    assert torch.allclose(start, slam.state.records[2].viewmat_start.to(start))  # the BA's poses are the new ones
    assert torch.allclose(end, slam.state.records[2].viewmat_end.to(end))
    before = kf0.base[0].clone()
    kf0.set_pose(2 * eye, 3 * eye, None)  # the gauge keyframe: its start fixed
    assert torch.equal(kf0.base[0], before) and torch.equal(kf0.base[1], 3 * eye.to(before))


def test_the_system_runs_sweep_rounds_and_records_them(tmp_path, device):
    from motiongs.cli import main as motiongs_main

    seq_dir = tmp_path / "seq"
    assert motiongs_main(["simulate", str(seq_dir), "--frames", "4", "--size", "32x24", "--device", str(device)]) == 0
    sets = ["mapping.init_iters=5", "mapping.iters=2", "tracking.iters=3", "mapping.final_refine_iters=0",
            "start.sweep_frame=2", "start.sweep_min_score=0.3", "start.sweep_planes=16", "start.sweep_patch=5",
            "system.progress=false", "system.sequential=true", "keyframes.max_frame_gap=1"]
    runs = {}
    for rounds in (1, 2):
        out = tmp_path / f"r{rounds}"
        args = ["map", str(seq_dir), "--config", "a0", "--device", str(device), "--out", str(out),
                "--set", f"start.sweep_rounds={rounds}"]
        assert motiongs_main([*args, *(x for s in sets for x in ("--set", s))]) == 0
        runs[rounds] = (json.loads((out / "metrics.json").read_text())["start_sweep"],
                        (out / "trajectory.txt").read_text())
    one, two = runs[1][0], runs[2][0]
    assert "rounds" not in one and len(two["rounds"]) == 2 and len(two["retracked"]) == 1
    assert two["rounds"][0]["median_depth"] == pytest.approx(one["median_depth"])  # round 1 is the single sweep
    assert set(two["retracked"][0]) <= {1, 2} and two["retracked"][0]  # the moved map moves their poses
    assert two["rounds"][1] != two["rounds"][0] and runs[2][1] != runs[1][1]  # so the second sweep differs


@pytest.mark.parametrize("bad", ["start.sweep_patch=4", "start.sweep_near=3.0", "start.sweep_frame=-1",
                                 "start.sweep_median=2", "start.sweep_plane_inliers=1.5",
                                 "start.sweep_plane_tolerance=0", "start.sweep_rounds=0"])
def test_bad_sweep_settings_are_refused(bad):
    with pytest.raises(ConfigError):
        load_config("a0", [bad])
