"""The SLAM system's checkpoints: a run resumed from its checkpoint continues at the saved frame with
the saved map and poses. And the concurrent front-end/back-end mode runs a sequence to the end."""

import pytest
import torch

from motiongs.data.sequence import read_sequence
from motiongs.errors import DataError
from motiongs.sim.demo import demo_sequence
from motiongs.slam.config import load_config
from motiongs.slam.system import CHECKPOINT, SLAM

TINY = ["tracking.iters=6", "mapping.init_iters=15", "mapping.iters=3", "mapping.final_refine_iters=2",
        "blur.n0=3", "system.sequential=true", "system.max_frames=6", "system.checkpoint_every=3"]


def test_resume_continues_from_checkpoint(tmp_path, device):
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device)))
    cfg = load_config("a2", TINY)
    first = SLAM(seq, cfg, device)
    first.run(checkpoint_dir=tmp_path)
    saved = torch.load(tmp_path / CHECKPOINT, weights_only=False)
    assert saved["next_frame"] == 3

    second = SLAM(seq, cfg, device)
    stepped = []
    step = second._step
    second._step = lambda i, backend: (stepped.append(i), step(i, backend))
    state = second.run(checkpoint_dir=tmp_path, resume=True)
    assert stepped == [3, 4, 5]
    assert sorted(state.records) == list(range(6))
    for i in range(3):
        if i not in saved["keyframes"]:  # non-keyframe poses are final once tracked
            torch.testing.assert_close(state.records[i].viewmat_start.cpu(), saved["records"][i]["viewmat_start"])
    assert state.keyframes[: len(saved["keyframes"])] == saved["keyframes"]
    assert len(second.mapper.gmap) > 0 and len(second.mapper.keyframes) == len(state.keyframes)

    # nothing of the optimisation is lost: the Gaussians' Adam moments and the densification
    # statistics come back as saved (a fresh Adam would jolt every parameter by ~lr)
    third = SLAM(seq, cfg, device)
    assert third._load_checkpoint(tmp_path / CHECKPOINT) == 3
    mapper = saved["mapper"]
    want = mapper["optimizer"]["state"]
    got = third.mapper.opt.state_dict()["state"]
    assert sorted(got) == sorted(want) and len(want) > 0
    for k in want:
        assert float(want[k]["exp_avg_sq"].abs().sum()) > 0
        for key in ("exp_avg", "exp_avg_sq", "step"):
            torch.testing.assert_close(torch.as_tensor(got[k][key]).cpu(), torch.as_tensor(want[k][key]).cpu())
    accum, count = mapper["densify_stats"]
    torch.testing.assert_close(third.mapper.gmap.grad_accum.cpu(), accum)
    torch.testing.assert_close(third.mapper.gmap.grad_count.cpu(), count)


@pytest.mark.parametrize("motion_model", ["geodesic", "quadratic"])
def test_a_resumed_run_ends_where_the_uninterrupted_one_does(tmp_path, device, motion_model):
    """Sequential mode is deterministic and a checkpoint holds all of the optimisation's state, so a
    run resumed from its checkpoint ends with the same poses and map as the run that went through
    (with blur.motion_model "quadratic" the paths' bends too, tracked and refined by the BA)."""
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device)))
    cfg = load_config("a2", [*TINY, f"blur.motion_model={motion_model}"])
    (tmp_path / "a").mkdir()
    straight = SLAM(seq, cfg, device)
    straight.run(checkpoint_dir=tmp_path / "a")
    resumed = SLAM(seq, cfg, device)
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / CHECKPOINT).write_bytes((tmp_path / "a" / CHECKPOINT).read_bytes())  # saved at frame 3
    resumed.run(checkpoint_dir=tmp_path / "b", resume=True)
    assert straight.state.keyframes == resumed.state.keyframes
    for i in range(6):
        torch.testing.assert_close(resumed.state.records[i].viewmat_end, straight.state.records[i].viewmat_end)
        bend, want = resumed.state.records[i].bend, straight.state.records[i].bend
        if motion_model == "geodesic":
            assert bend is None and want is None
        elif i > 0:  # (frame 0's exposure, the gauge, is made with no bend; the BA may give it one)
            assert float(want.abs().max()) > 0  # the tracker (and the BA for keyframes) bent the path
            torch.testing.assert_close(bend, want)
    for name, value in straight.mapper.gmap.params.items():
        torch.testing.assert_close(resumed.mapper.gmap.params[name], value)


def test_concurrent_mode_runs_to_the_end(tmp_path, device):
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device)))
    cfg = load_config("a1", TINY + ["system.sequential=false", "system.checkpoint_every=0"])
    slam = SLAM(seq, cfg, device)
    state = slam.run()
    assert sorted(state.records) == list(range(6))
    assert len(slam.mapper.keyframes) == len(state.keyframes) >= 1
    assert all(torch.isfinite(r.viewmat_start).all() for r in state.records.values())


def test_last_frame_makes_the_run_end_on_a_keyframe(tmp_path, device):
    """keyframes.last_frame: the last frame the run tracks (system.max_frames) becomes a keyframe and is
    mapped, where the other rules (here set so that none fires) would leave it a tracked frame."""
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=7, size=(32, 24), device=str(device)))
    quiet = [*TINY, "system.checkpoint_every=0", "keyframes.translation=100", "keyframes.overlap=0"]
    plain = SLAM(seq, load_config("a0", quiet), device)
    plain.run()
    ends = SLAM(seq, load_config("a0", [*quiet, "keyframes.last_frame=true"]), device)
    ends.run()
    assert plain.state.keyframes == [0] and ends.state.keyframes == [0, 5]  # max_frames 6 of the 7 frames
    assert ends.state.records[5].keyframe and len(ends.mapper.keyframes) == 2


def test_downscale_scales_images_intrinsics_and_events(tmp_path, device):
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config("a5", ["system.downscale=2"]), device)
    assert (slam.width, slam.height) == (16, 12) and slam.full_size == (32, 24)
    assert slam.image(2).shape == (12, 16, 3)
    torch.testing.assert_close(slam.K[:2], slam.K_full[:2] / 2)
    ev, full = slam.events(2), seq.events.slice(seq.frames[2].t_start, seq.frames[2].t_end)
    one_per_block = (full.x % 2 == 0) & (full.y % 2 == 0)  # the events of one source pixel per 2x2 block
    assert len(ev) == int(one_per_block.sum()) > 0 and ev.x.max() < 16 and ev.y.max() < 12
    assert (ev.x == full.x[one_per_block] // 2).all() and (ev.t == full.t[one_per_block]).all()


def test_depth_input_seeds_gaussians_at_the_measured_depth(tmp_path, device):
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config("a0", ["system.depth_input=true", "system.downscale=2"]), device)
    depth = slam.depth(0)  # [12, 16], the ground truth taken to the working resolution
    assert depth.shape == (12, 16) and bool((depth > 0).all())
    slam.mapper.initialise(0, slam.image(0), None, 0.0, 0.0, torch.eye(4), iters=0, depth=depth)
    means = slam.mapper.gmap.means.detach()  # frame 0 is the identity: world = camera coordinates
    uv = means @ slam.K.T
    u, v = (uv[:, 0] / uv[:, 2]).floor().long(), (uv[:, 1] / uv[:, 2]).floor().long()
    torch.testing.assert_close(means[:, 2], depth[v, u])
    # monocular (the default) seeds around init_depth_mean instead
    mono = SLAM(seq, load_config("a0", ["system.downscale=2"]), device)
    assert mono.depth(0) is None


def test_init_depth_input_seeds_the_first_keyframe_alone_at_its_depth(tmp_path, device):
    """system.init_depth_input: frame 0's map from its depth map (the scale from one depth frame), every
    later keyframe monocular (no depth handed to the mapper)."""
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config("a0", ["system.init_depth_input=true", "system.downscale=2",
                                        "mapping.init_iters=0"]), device)
    assert slam.depth(3) is None and slam.depth(0) is None  # a later keyframe's, and frame 0 asked as any frame
    depth = slam.depth(0, first=True)  # [12, 16]
    slam._step(0, None)  # the run's own first step: initialise the map
    means = slam.mapper.gmap.means.detach()
    uv = means @ slam.K.T
    u, v = (uv[:, 0] / uv[:, 2]).floor().long(), (uv[:, 1] / uv[:, 2]).floor().long()
    torch.testing.assert_close(means[:, 2], depth[v, u])
    for f in (seq.root / "depth").iterdir():
        if not f.name.startswith(seq.frames[0].depth_path.stem):
            f.unlink()  # the later frames' depth maps are not needed ...
    assert SLAM(read_sequence(seq.root), load_config("a0", ["system.init_depth_input=true"]), device)
    seq.frames[0].depth_path.unlink()  # ... the first one is
    with pytest.raises(DataError, match="init_depth_input needs the first frame's depth map"):
        SLAM(read_sequence(seq.root), load_config("a0", ["system.init_depth_input=true"]), device)


def test_depth_input_without_depth_maps_is_a_clear_error(tmp_path, device):
    root = demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device))
    for f in (root / "depth").iterdir():
        f.unlink()
    with pytest.raises(DataError, match="depth_input needs a depth map"):
        SLAM(read_sequence(root), load_config("a0", ["system.depth_input=true"]), device)


def test_the_trajectory_reads_a_bent_exposure_at_its_own_mid_pose(rng):
    """trajectory.txt holds each frame's pose at its timestamp on the exposure's path: with a bend, the
    bent mid pose (FrameRecord.mid), not the geodesic's midpoint."""
    from types import SimpleNamespace

    from motiongs import lie
    from motiongs.slam import exposure
    from motiongs.slam.outputs import frame_c2w
    from motiongs.slam.system import FrameRecord

    vs = lie.se3_exp(0.1 * torch.randn(6, generator=rng))
    ve = lie.se3_exp(0.1 * torch.randn(6, generator=rng)) @ vs
    bend = 0.05 * torch.randn(6, generator=rng)
    frame = SimpleNamespace(t_start=1.0, t_end=1.02, t=1.01)
    for b in (None, bend):
        rec = FrameRecord(vs, ve, torch.zeros(2), bend=b)
        want = lie.se3_inverse(exposure.mid_pose(vs.double(), ve.double(), None if b is None else b.double()))
        assert torch.allclose(torch.from_numpy(frame_c2w(rec, frame)), want, atol=1e-6)
        assert torch.allclose(rec.mid, exposure.mid_pose(vs, ve, b))
    geodesic_mid = lie.se3_inverse(exposure.mid_pose(vs, ve)).double()
    bent = torch.from_numpy(frame_c2w(FrameRecord(vs, ve, torch.zeros(2), bend=bend), frame))
    assert (bent - geodesic_mid).abs().max() > 1e-3


def _runs_same_map(tmp_path, device, base: list[str], option: str):
    """The 6-frame demo run with A2 and ``base``, then again with ``option`` added (an option that acts
    after the final refinement): (sequence, plain, with option), asserted to share keyframes and map."""
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device)))
    plain = SLAM(seq, load_config("a2", base), device)
    plain.run()
    other = SLAM(seq, load_config("a2", [*base, option]), device)
    other.run()
    assert other.state.keyframes == plain.state.keyframes
    for name, value in plain.mapper.gmap.params.items():
        torch.testing.assert_close(other.mapper.gmap.params[name], value)
    return seq, plain, other


def test_final_retrack_tracks_non_keyframes_again_and_keeps_only_gains(tmp_path, device):
    """tracking.final_retrack: after the final refinement each non-keyframe is tracked again against the
    final map from its own poses (and bend); it keeps new poses only where they lower its loss there.
    Keyframes and the map are untouched; the rest of the run is the same as without it (sequential
    mode is deterministic)."""
    base = [*TINY, "blur.motion_model=quadratic", "system.checkpoint_every=0"]
    seq, plain, again = _runs_same_map(tmp_path, device, base, "tracking.final_retrack=true")
    final, moved = again.mapper.snapshot(), 0
    for i, old in plain.state.records.items():
        new = again.state.records[i]
        if old.keyframe:
            torch.testing.assert_close(new.viewmat_end, old.viewmat_end)
            continue
        if torch.equal(new.viewmat_end, old.viewmat_end):
            continue
        moved += 1
        f, image, events = seq.frames[i], again.image(i), again.events(i)
        # the frame's tracking loss on the final map at each record's poses
        loss = [again.tracker.track(final, image, r.viewmat_start, r.viewmat_end, events, f.t_start, f.t_end,
                                    r.brightness, init_bend=r.bend, iters=0).loss for r in (new, old)]
        assert loss[0] < loss[1]
    assert moved > 0  # the map moved after these frames were tracked: tracking again finds a better fit
    assert len(again.state.retracked) == moved and plain.state.retracked is None


def test_final_retrack_keyframes_tracks_the_keyframes_again_too(tmp_path, device):
    """tracking.final_retrack_keyframes: the retrack also takes the keyframes, from their BA poses and
    brightness; a keyframe that moves keeps its flag and lowers its loss on the final map, the map and
    the keyframe list are as without the option, and the non-keyframes are retracked as before."""
    base = [*TINY, "blur.motion_model=quadratic", "system.checkpoint_every=0", "tracking.final_retrack=true"]
    seq, plain, slam = _runs_same_map(tmp_path, device, base, "tracking.final_retrack_keyframes=true")
    final = slam.mapper.snapshot()
    brightness = {kf.frame_index: kf.brightness.detach() for kf in slam.mapper.keyframes}
    moved_keyframes = [i for i in slam.state.retracked if i in slam.state.keyframes]
    assert moved_keyframes  # the final refinement moved the map after the BA placed them
    assert [i for i in slam.state.retracked if i not in slam.state.keyframes] == plain.state.retracked
    for i in slam.state.keyframes:
        new, old = slam.state.records[i], plain.state.records[i]
        assert new.keyframe
        if i not in moved_keyframes:
            torch.testing.assert_close(new.viewmat_end, old.viewmat_end)
            continue
        f, image, events = seq.frames[i], slam.image(i), slam.events(i)
        # the keyframe's tracking loss on the final map: at the BA's poses and brightness, and at the new ones
        at = ((old, brightness[i]), (new, new.brightness))
        loss = [slam.tracker.track(final, image, r.viewmat_start, r.viewmat_end, events, f.t_start, f.t_end, b,
                                   init_bend=r.bend, iters=0).loss for r, b in at]
        assert loss[1] < loss[0]


def test_retrack_event_loss_puts_li_into_the_retrack_only(tmp_path, device, monkeypatch):
    """tracking.retrack_event_loss: the retrack of an A*-map run (L_LI kept out of the first tracking)
    tracks and scores with lambda_evt L_LI; the first tracking and the map are as without the retrack."""
    from dataclasses import replace

    from motiongs.slam import system
    from motiongs.slam.tracker import Tracker

    built = []  # event_in_tracking of every tracker the system builds

    class Recording(Tracker):
        def __init__(self, cfg, *args, **kwargs):
            built.append(cfg.loss.event_in_tracking)
            super().__init__(cfg, *args, **kwargs)

    monkeypatch.setattr(system, "Tracker", Recording)
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device)))
    base = [*TINY, "loss.event_in_tracking=false", "system.checkpoint_every=0"]
    plain = SLAM(seq, load_config("a2", base), device)
    plain.run()
    slam = SLAM(seq, load_config("a2", [*base, "tracking.final_retrack=true", "tracking.retrack_event_loss=true"]),
                device)
    slam.run()
    assert built == [False, False, True]  # each run's own tracker without L_LI, the retrack's with it
    assert slam.state.keyframes == plain.state.keyframes
    for name, value in plain.mapper.gmap.params.items():
        torch.testing.assert_close(slam.mapper.gmap.params[name], value)
    cfg = slam.cfg
    with_li = Tracker(replace(cfg, loss=replace(cfg.loss, event_in_tracking=True)), slam.K, slam.width, slam.height)
    final = slam.mapper.snapshot()
    for i, first in plain.state.records.items():
        new = slam.state.records[i]
        if i not in slam.state.retracked:
            torch.testing.assert_close(new.viewmat_end, first.viewmat_end)
            continue
        f, image, events = seq.frames[i], slam.image(i), slam.events(i)
        score = [with_li.track(final, image, r.viewmat_start, r.viewmat_end, events, f.t_start, f.t_end,
                               r.brightness, iters=0).loss for r in (new, first)]
        assert score[0] < score[1]  # kept where L_photo + lambda_evt L_LI is lower on the final map
    assert slam.state.retracked


def test_zero_tracking_iterations_score_the_initial_poses_and_bend(tmp_path, device):
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=2, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config("a1", [*TINY, "blur.motion_model=quadratic"]), device)
    slam.run()
    rec, f = slam.state.records[1], seq.frames[1]
    bend = torch.tensor([1e-3, -2e-3, 0.0, 2e-3, 0.0, -1e-3])
    res = slam.tracker.track(slam.mapper.snapshot(), slam.image(1), rec.viewmat_start, rec.viewmat_end, None,
                             f.t_start, f.t_end, rec.brightness, init_bend=bend, iters=0)
    assert res.iters == 0
    torch.testing.assert_close(res.viewmat_start, rec.viewmat_start)
    torch.testing.assert_close(res.viewmat_end, rec.viewmat_end)
    torch.testing.assert_close(res.bend.cpu(), bend)


@pytest.mark.parametrize("sequential,poses", [(True, True), (False, True), (True, False), (False, False)])
def test_bootstrap_gives_the_first_keyframes_after_frame_0_their_own_ba_iterations(tmp_path, device, monkeypatch,
                                                                                  sequential, poses):
    """mapping.bootstrap_keyframes: the first N keyframes after frame 0 get bootstrap_iters window BA
    iterations, later ones mapping.iters, frame 0 its init_iters; in the back-end thread too; with
    mapping.bootstrap_poses false those iterations hold the window's poses."""
    from motiongs.slam.mapper import Mapper

    calls = []
    real = Mapper.optimise

    def counting(self, iters, refine=False, every_pose=False, poses=True):
        if not refine and not every_pose:
            calls.append(iters if poses else (iters, "held"))
        return real(self, iters, refine, every_pose, poses)

    monkeypatch.setattr(Mapper, "optimise", counting)
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device)))
    cfg = load_config("a1", [*TINY, "system.checkpoint_every=0", "keyframes.max_frame_gap=1",
                             f"system.sequential={str(sequential).lower()}", "mapping.bootstrap_keyframes=2",
                             "mapping.bootstrap_iters=7", f"mapping.bootstrap_poses={str(poses).lower()}"])
    slam = SLAM(seq, cfg, device)
    slam.run()
    assert slam.state.keyframes == [0, 1, 2, 3, 4, 5]  # a gap of 1: every frame a keyframe
    boot = 7 if poses else (7, "held")
    assert calls == [15, boot, boot, 3, 3, 3]  # init_iters, bootstrap_iters twice, then mapping.iters


def test_final_ba_moves_every_keyframe_and_carries_the_frames_between(tmp_path, device):
    """mapping.final_ba_iters: after the last keyframe the BA moves the poses of keyframes the window BA
    no longer reached (pose_window 1: only the newest moved before), never keyframe 0's exposure start,
    and adds no Gaussian; each non-keyframe moves by the keyframes' moves (right factors of their mid
    poses) interpolated at its time, so a frame next to one keyframe keeps its pose relative to it. Up to
    the last keyframe the run is the plain one (sequential mode is deterministic)."""
    base = [*TINY, "system.checkpoint_every=0", "mapping.pose_window=1", "keyframes.max_frame_gap=2"]
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device)))
    plain = SLAM(seq, load_config("a1", [*base, "mapping.final_refine_iters=0"]), device)
    plain.run()
    slam = SLAM(seq, load_config("a1", [*base, "mapping.final_refine_iters=0", "mapping.final_ba_iters=8"]), device)
    slam.run()
    kfs = slam.state.keyframes
    assert kfs == plain.state.keyframes and len(kfs) >= 3
    assert len(slam.mapper.gmap) == len(plain.mapper.gmap)
    new, old = slam.state.records, plain.state.records
    torch.testing.assert_close(new[0].viewmat_start, old[0].viewmat_start, rtol=0, atol=0)  # the gauge
    early = kfs[1:-1]  # out of the window BA's reach since the next keyframe came
    assert any(float((new[i].viewmat_end - old[i].viewmat_end).abs().max()) > 1e-6 for i in early)
    from motiongs import lie

    move = {k: torch.linalg.inv(old[k].mid.double()) @ new[k].mid.double() for k in kfs}
    assert len(kfs) < len(new)  # frames between keyframes to carry
    for i in (i for i in new if not new[i].keyframe):
        a = max(k for k in kfs if k < i)
        b = min((k for k in kfs if k > i), default=None)
        t = [seq.frames[k].t for k in (a, i, b or a)]
        m = move[a] if b is None else lie.interpolate(move[a], move[b], (t[1] - t[0]) / (t[2] - t[0]))
        for which in ("viewmat_start", "viewmat_end"):
            torch.testing.assert_close(getattr(new[i], which).double(), getattr(old[i], which).double() @ m,
                                       rtol=0, atol=1e-4)
    # the carry interpolates: a frame's move is neither neighbour's where they differ
    i = next(i for i in new if not new[i].keyframe and any(k > i for k in kfs))
    a, b = max(k for k in kfs if k < i), min(k for k in kfs if k > i)
    got = torch.linalg.inv(old[i].viewmat_end.double()) @ new[i].viewmat_end.double()
    assert float((move[a] - move[b]).abs().max()) > 1e-4  # the BA moved the two keyframes differently
    assert float((got - move[a]).abs().max()) > 1e-6 and float((got - move[b]).abs().max()) > 1e-6


def test_keyframe_records_take_the_window_bas_brightness(tmp_path, device):
    """The window BA refines each keyframe's affine brightness (a, b) with its poses (all but keyframe 0's,
    the gauge); the frame records, which the next frame's tracker starts from and the retrack reads, carry
    the BA's values, not the tracker's."""
    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=6, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config("a1", [*TINY, "system.checkpoint_every=0", "keyframes.max_frame_gap=2"]), device)
    slam.run()
    kfs = {kf.frame_index: kf.brightness.detach() for kf in slam.mapper.keyframes}
    assert len(kfs) >= 3 and any(float(b.abs().max()) > 0 for b in kfs.values())
    for i, b in kfs.items():
        torch.testing.assert_close(slam.state.records[i].brightness, b, rtol=0, atol=0)
