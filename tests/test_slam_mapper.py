"""The mapper's structural bookkeeping: MonoGS' monocular covisibility pruning, and the origin tags
(which keyframe made each Gaussian) it relies on, carried through densification."""

import pytest
import torch

from motiongs import lie
from motiongs.gaussians import GaussianMap
from motiongs.slam.config import load_config
from motiongs.slam.mapper import Keyframe, Mapper

# views of six Gaussians (columns) by four window keyframes (rows)
SEEN = torch.tensor([[1, 1, 1, 1, 1, 0], [1, 1, 0, 1, 1, 0], [1, 0, 0, 0, 1, 0], [1, 0, 0, 0, 1, 1]], dtype=torch.bool)
ORIGIN = torch.tensor([0, 0, 1, 2, 3, 3])  # views per Gaussian: 4 2 1 2 4 1


def _mapper(device, filled: bool) -> Mapper:
    cfg = load_config("a0", ["keyframes.window=4", "mapping.min_covisible=2", "mapping.unconfirmed_keyframes=2"])
    K = torch.tensor([[20.0, 0, 8], [0, 20, 6], [0, 0, 1]], device=device)
    mapper = Mapper(cfg, K, 16, 12, torch.Generator().manual_seed(0))
    n = len(ORIGIN)
    means = torch.rand(n, 3, device=device) + torch.tensor([0.0, 0.0, 2.0], device=device)
    colours, scales = torch.rand(n, 3, device=device), torch.full((n,), 0.1, device=device)
    mapper.gmap = GaussianMap.from_points(means, colours, scales, 0.5)
    mapper.gmap.origin = ORIGIN.to(device)
    mapper.opt = mapper.gmap.optimizer(mapper._lrs())
    for i in range(4):
        kf = Keyframe(i, torch.zeros(12, 16, 3, device=device), None, 0.0, 0.0, torch.eye(4).expand(2, 4, 4),
                      torch.zeros(2, device=device), torch.ones(n, dtype=torch.bool, device=device))
        kf.seen = SEEN[i].to(device)
        mapper.keyframes.append(kf)
        mapper.window.add(i, kf.visible)
    mapper._window_filled = filled
    return mapper


def test_covisibility_pruning_drops_new_gaussians_that_few_keyframes_see(device):
    mapper = _mapper(device, filled=True)
    kept_means = mapper.gmap.means.detach()[[0, 1, 2, 4]]
    mapper._prune_unconfirmed()
    # candidates: made by the 2 newest keyframes (origin >= 2); of those, seen by <= 2 keyframes: #3 and #5
    assert mapper.gmap.origin.tolist() == [0, 0, 1, 3]
    torch.testing.assert_close(mapper.gmap.means.detach(), kept_means)
    assert all(len(kf.visible) == 4 and len(kf.seen) == 4 for kf in mapper.keyframes)
    assert mapper.keyframes[3].seen.tolist() == [True, False, False, True]
    assert all(len(v) == 4 for v in mapper.window.visible.values())


def test_covisibility_pruning_checks_every_gaussian_when_the_window_first_fills(device):
    mapper = _mapper(device, filled=False)
    mapper._prune_unconfirmed()
    assert mapper.gmap.origin.tolist() == [0, 3]  # the two that all four keyframes see
    assert mapper._window_filled


def test_covisibility_pruning_waits_for_a_full_window_and_fresh_views(device):
    mapper = _mapper(device, filled=True)
    mapper.keyframes[1].seen = None  # stale (a densify happened after its last render)
    mapper._prune_unconfirmed()
    assert len(mapper.gmap) == len(ORIGIN)
    mapper = _mapper(device, filled=True)
    mapper.window.ids.pop()  # not full
    mapper._prune_unconfirmed()
    assert len(mapper.gmap) == len(ORIGIN)


def test_origin_tags_survive_append_split_clone_and_prune(device):
    n = 8
    g = GaussianMap.from_points(torch.rand(n, 3, device=device) + 2, torch.rand(n, 3, device=device),
                                torch.linspace(0.01, 0.2, n, device=device), 0.5)
    g.origin = torch.arange(n, device=device)
    g.accumulate_grad(torch.ones(n, device=device), torch.ones(n, dtype=torch.bool, device=device))
    # every Gaussian is hot; the four largest (> 0.1 of the extent 1) split, the rest clone
    cloned, split, pruned, keep = g.densify_and_prune(1e-3, 1.0, 0.1, 0.0, 10.0, 1000, None,
                                                      torch.Generator().manual_seed(0))
    assert (cloned, split) == (4, 4) and pruned == 4  # the split parents give way to their children
    big = (torch.linspace(0.01, 0.2, n) > 0.1).nonzero()[:, 0].tolist()
    small = [i for i in range(n) if i not in big]
    assert g.origin.tolist() == small + small + big + big  # survivors, clones, then both children
    assert len(g.state_dict()["origin"]) == len(g) == len(g.detached().origin)


def test_shape_prior_trains_the_blur_addend_not_the_geometry(tmp_path, device):
    from motiongs.data.sequence import read_sequence
    from motiongs.sim.demo import demo_sequence
    from motiongs.slam import exposure
    from motiongs.slam.system import SLAM

    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=4, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config("a3", ["mapping.init_iters=0"]), device)
    f = seq.frames[1]  # a frame with motion in its exposure: its events give the Gaussians a streak
    slam.mapper.initialise(1, slam.image(1), slam.events(1), f.t_start, f.t_end, torch.eye(4))
    mapper = slam.mapper
    kf = mapper.keyframes[0]
    vs, ve, ctx, _ = mapper._exposure(kf)
    assert ctx.streak is not None and ctx.streak.requires_grad and bool((ctx.streak > 0).any())
    renders, _ = exposure.render_exposures(mapper.gmap, [(vs, ve, ctx)], mapper.K, mapper.width, mapper.height,
                                           mapper.cfg)
    shape = exposure.event_terms(renders[0], ctx, mapper.cfg, kf.image)["shape"]
    shape.backward()
    assert ctx.streak.grad is not None and float(ctx.streak.grad.abs().sum()) > 0
    for name, p in mapper.gmap.params.items():  # L_shape leaves the 3D Gaussians alone
        assert p.grad is None or float(p.grad.abs().sum()) == 0.0, name


def test_densification_reads_the_photometric_gradient_and_the_step_gets_the_whole_loss(tmp_path, device):
    from motiongs.data.sequence import read_sequence
    from motiongs.sim.demo import demo_sequence
    from motiongs.slam import exposure
    from motiongs.slam.system import SLAM

    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=4, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config("a2", ["mapping.init_iters=0"]), device)
    f = seq.frames[1]  # motion in its exposure: events, so L_LI is not zero
    slam.mapper.initialise(1, slam.image(1), slam.events(1), f.t_start, f.t_end, torch.eye(4))
    mapper = slam.mapper
    kf = mapper.keyframes[0]
    params = list(mapper.gmap.params.values())

    def loss_terms():
        renders, meta = exposure.render_exposures(mapper.gmap, [mapper._exposure(kf)], mapper.K, mapper.width,
                                                  mapper.height, mapper.cfg)
        photo, event, shape = mapper._keyframe_loss(kf, renders[0])
        return photo, event + shape, meta["means2d"]

    photo, rest, means2d = loss_terms()
    assert float(rest.detach()) > 0
    g_photo = torch.autograd.grad(photo, means2d, retain_graph=True)[0]
    g_total, *g_params = torch.autograd.grad(photo + rest, [means2d, *params])
    assert not torch.allclose(g_photo, g_total, rtol=0.1, atol=0.0)  # L_LI reaches the screen-space means
    tol = dict(rtol=1e-4, atol=1e-7)  # CUDA atomics may sum in another order
    for on, expected in ((True, g_photo), (False, g_total)):  # False is the default
        mapper.cfg.mapping.densify_on_photometric = on
        mapper.opt.zero_grad(set_to_none=True)
        photo, rest, means2d = loss_terms()
        torch.testing.assert_close(mapper._backward(photo, rest, [means2d])[0], expected, **tol)
        for p, g in zip(params, g_params):  # the optimiser steps on the whole loss either way
            torch.testing.assert_close(p.grad, g, **tol)


@pytest.mark.parametrize("moves", ["poses", "geometry"])
def test_event_moves_gives_l_li_to_the_poses_and_what_else_it_names(tmp_path, device, moves):
    """"poses": L_LI's gradient reaches the exposure poses and no Gaussian; "geometry": the poses and
    every Gaussian parameter but the colour (sh_dc), which fits the photometric term alone."""
    from motiongs.data.sequence import read_sequence
    from motiongs.sim.demo import demo_sequence
    from motiongs.slam import exposure
    from motiongs.slam.system import SLAM

    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=4, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config("a2", ["mapping.init_iters=0", f"mapping.event_moves={moves}"]), device)
    f = seq.frames[1]  # motion in its exposure: events, so L_LI is not zero
    slam.mapper.initialise(1, slam.image(1), slam.events(1), f.t_start, f.t_end, torch.eye(4))
    mapper, kf = slam.mapper, slam.mapper.keyframes[0]
    # motion inside the exposure: with T_start = T_end every sub-frame is the same view, and L_LI's
    # gradient to a Gaussian cancels between the sub-frames it differences
    kf.base[1] = lie.se3_exp(torch.tensor([0.02, -0.01, 0.0, 0.01, 0.03, 0.0], device=kf.base.device))
    names, params = list(mapper.gmap.params), list(mapper.gmap.params.values())

    def terms():
        renders, meta = exposure.render_exposures(mapper.gmap, [mapper._exposure(kf)], mapper.K, mapper.width,
                                                  mapper.height, mapper.cfg)
        return (*mapper._keyframe_loss(kf, renders[0]), meta["means2d"])

    photo, event, shape, _ = terms()
    assert float(event.detach()) > 0
    g_photo = torch.autograd.grad(photo + shape, params, retain_graph=True)
    g_full = torch.autograd.grad(photo + event + shape, [*params, kf.omega])
    photo, event, shape, means2d = terms()
    mapper.opt.zero_grad(set_to_none=True)
    mapper._event_to_leaves(event, mapper._event_leaves([kf], [kf]))
    mapper._backward(photo, shape, [means2d])
    tol = dict(rtol=1e-4, atol=1e-7)  # CUDA atomics may sum in another order
    reached = [n for n, g, g_all in zip(names, g_photo, g_full) if not torch.allclose(g, g_all, rtol=0.1, atol=1e-9)]
    assert {"means", "sh_dc"} <= set(reached)  # (on isotropic seeds the quaternions get no gradient)
    for name, p, g, g_all in zip(names, params, g_photo, g_full):
        # "poses": no Gaussian sees L_LI; "geometry": all but the colour
        torch.testing.assert_close(p.grad, g if moves == "poses" or name == "sh_dc" else g_all, **tol)
    torch.testing.assert_close(kf.omega.grad, g_full[-1], **tol)  # the exposure end pose gets all of it
    assert float(kf.omega.grad[1].abs().sum()) > 0


def _a2_with_one_keyframe(tmp_path, device):
    """An A2 system whose map holds one keyframe made of a frame with motion in its exposure (events, so
    L_LI is not zero): (slam, the frame)."""
    from motiongs.data.sequence import read_sequence
    from motiongs.sim.demo import demo_sequence
    from motiongs.slam.system import SLAM

    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=4, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config("a2", ["mapping.init_iters=0"]), device)
    f = seq.frames[1]
    slam.mapper.initialise(1, slam.image(1), slam.events(1), f.t_start, f.t_end, torch.eye(4))
    return slam, f


def _frame1_l_li(slam, events, ctx=None):
    """L_LI of frame 1's exposure rendered from the identity to a small motion inside it, under slam.cfg
    as it is now, in a fresh exposure context unless ``ctx``: (loss, render, context)."""
    from motiongs import lie
    from motiongs.slam import exposure

    f, gmap, cfg, size = slam.seq.frames[1], slam.mapper.gmap, slam.cfg, (slam.width, slam.height)
    vs, ve = torch.eye(4), lie.se3_exp(torch.tensor([0.03, 0.01, 0.0, 0.0, 0.02, 0.0]))
    ctx = ctx or exposure.prepare_exposure(gmap, vs, ve, slam.K, *size, events, f.t_start, f.t_end, cfg)
    res = exposure.render_exposure(gmap, vs, ve, slam.K, *size, ctx, cfg)
    return exposure.event_terms(res, ctx, cfg, slam.image(1), shape=False)["event"], res, ctx


def test_event_loss_switches_leave_l_li_out_of_the_window_ba_or_the_tracker(tmp_path, device):
    from motiongs.slam import exposure

    slam, f = _a2_with_one_keyframe(tmp_path, device)
    mapper, kf = slam.mapper, slam.mapper.keyframes[0]

    def ba_rest():
        renders, _ = exposure.render_exposures(mapper.gmap, [mapper._exposure(kf)], mapper.K, mapper.width,
                                               mapper.height, mapper.cfg)
        return float(sum(mapper._keyframe_loss(kf, renders[0])[1:]).detach())

    def tracking_loss():
        vs, ve = kf.viewmats(mapper.cfg)
        ctx = exposure.prepare_exposure(mapper.gmap, vs, ve, slam.K, slam.width, slam.height, slam.events(1),
                                        f.t_start, f.t_end, slam.cfg)
        mask = torch.ones(slam.height, slam.width, device=device)
        total, _, _ = slam.tracker._loss(mapper.gmap, (vs, ve, None), kf.brightness, kf.image, mask, ctx)
        return float(total.detach())

    both_ba, both_track = ba_rest(), tracking_loss()
    assert both_ba > 0
    slam.cfg.loss.event_in_mapping = False
    assert ba_rest() == 0.0 and tracking_loss() == both_track  # A2 has no L_shape: nothing else is in "rest"
    slam.cfg.loss.event_in_mapping, slam.cfg.loss.event_in_tracking = True, False
    without = tracking_loss()
    assert ba_rest() == both_ba and without < both_track
    slam.cfg.loss.event_in_tracking, slam.cfg.loss.event_tracking_scale = True, 0.25  # a quarter of L_LI
    assert tracking_loss() == pytest.approx(without + 0.25 * (both_track - without), rel=1e-5)
    assert ba_rest() == both_ba  # the window BA keeps the whole weight
    slam.cfg.loss.event_tracking_scale, slam.cfg.loss.lambda_evt = 1.0, 0.0
    assert tracking_loss() == pytest.approx(without, rel=1e-6)  # what remains is the photometric term


def test_the_final_refinement_can_leave_l_li_out(tmp_path, device):
    """mapping.final_refine_event_loss false: the refinement's loss has no L_LI, the window BA keeps it."""
    from motiongs.slam import exposure

    slam, _ = _a2_with_one_keyframe(tmp_path, device)
    mapper, kf = slam.mapper, slam.mapper.keyframes[0]
    renders, _ = exposure.render_exposures(mapper.gmap, [mapper._exposure(kf)], mapper.K, mapper.width,
                                           mapper.height, mapper.cfg)
    event = lambda refine: float(mapper._keyframe_loss(kf, renders[0], refine)[1].detach())
    assert event(False) > 0 and event(True) == event(False)  # the default: eq. 13 in the refinement too
    slam.cfg.mapping.final_refine_event_loss = False
    assert event(True) == 0.0 and event(False) > 0
    photo = lambda refine: float(mapper._keyframe_loss(kf, renders[0], refine)[0].detach())
    assert photo(True) == photo(False)


@pytest.mark.parametrize("downscale", [1, 2])
def test_pixel_alignment_decides_what_l_li_reads(tmp_path, device, downscale):
    """events.pixel_alignment: at full resolution (offset 0) every mode reads the ordinary sub-frames;
    downscaled, "render" reads an event view rendered through slam.exposure.event_camera (the same as
    an ordinary render with that K) and "sample" the ordinary sub-frames resampled: three different L_LI."""
    from motiongs import lie
    from motiongs.data.sequence import read_sequence
    from motiongs.sim.demo import demo_sequence
    from motiongs.slam import exposure
    from motiongs.slam.system import SLAM

    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=4, size=(32, 24), device=str(device)))
    # the per-bin form reads every pixel of every bin, so the three renders' differences show in its value
    # (the pairs' form reads this tiny exposure's 4 pairs and the hinge: differences of 1e-7)
    cfg = load_config("a2", ["mapping.init_iters=0", f"system.downscale={downscale}", "events.li_window=interval"])
    slam = SLAM(seq, cfg, device)
    f, events = seq.frames[1], slam.events(1)
    assert events.pixel_offset == (0.25 if downscale == 2 else 0.0)
    slam.mapper.initialise(1, slam.image(1), events, f.t_start, f.t_end, torch.eye(4))
    vs = torch.eye(4)
    ve = lie.se3_exp(torch.tensor([0.03, 0.01, 0.0, 0.0, 0.02, 0.0]))  # motion inside the exposure
    gmap, cfg, size = slam.mapper.gmap, slam.cfg, (slam.width, slam.height)

    def l_li(mode):
        cfg.events.pixel_alignment = mode
        loss, res, ctx = _frame1_l_li(slam, events)
        return float(loss.detach()), res, ctx

    plain, res, _ = l_li("none")
    assert res.event_subframes is None
    rendered, res, ctx = l_li("render")
    sampled, _, _ = l_li("sample")
    if downscale == 1:
        assert res.event_subframes is None and rendered == plain and sampled == plain
        return
    cfg.events.pixel_alignment = "none"
    moved = exposure.render_exposure(gmap, vs, ve, exposure.event_camera(slam.K, 0.25), *size, ctx, cfg)
    torch.testing.assert_close(res.event_subframes, moved.subframes)
    assert not torch.allclose(res.event_subframes, res.subframes)
    assert len({round(v, 6) for v in (plain, rendered, sampled)}) == 3
    # L_LI's screen-space gradient lands on the view's cameras, which the densification reads too
    cfg.events.pixel_alignment = "render"
    renders, meta = exposure.render_exposures(gmap, [(vs, ve, ctx), (vs, vs, ctx)], slam.K, *size, cfg)
    n = len(renders[0].times)
    views = [[slice(0, n), slice(2 * n, 3 * n)], [slice(n, 2 * n), slice(3 * n, 4 * n)]]
    assert exposure.camera_blocks(renders) == views
    means2d = meta["means2d"]
    means2d.retain_grad()
    exposure.event_terms(renders[0], ctx, cfg, slam.image(1), shape=False)["event"].backward()
    assert float(means2d.grad[:n].abs().sum()) == 0.0 and float(means2d.grad[2 * n:3 * n].abs().sum()) > 0.0


def test_li_window_events_pairs_the_exposures_events_once(tmp_path, device):
    """events.li_window = events: event_terms builds the exposure's event pairs once (kept in the
    context, reused by the next step), and L_LI differs from the per-bin form's; its gradient reaches
    the map."""
    slam, _ = _a2_with_one_keyframe(tmp_path, device)
    events, gmap, cfg = slam.mapper.keyframes[0].events, slam.mapper.gmap, slam.cfg

    def l_li(window, ctx=None):
        cfg.events.li_window = window
        loss, _, ctx = _frame1_l_li(slam, events, ctx)
        return loss, ctx

    loss, ctx = l_li("events")
    pairs = ctx.pairs
    assert pairs is not None and pairs.pixel.numel() > 0
    again, _ = l_li("events", ctx)
    assert ctx.pairs is pairs and float(again.detach()) == float(loss.detach())
    interval, ctx_i = l_li("interval")
    assert ctx_i.pairs is None and float(interval.detach()) != float(loss.detach())
    loss.backward()
    assert any(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in gmap.params.values())


@pytest.mark.parametrize("variant", ["a2", "a5"])
def test_li_resolution_sensor_compares_at_the_sensors_pixels(tmp_path, device, variant):
    """events.li_resolution = sensor, downscaled by 2: L_LI reads a render at the sensor's 32x24 through
    K scaled by 2 (the same as an ordinary render at that size, A5's blur addend and, render.scale_eps2d,
    the low-pass in px^2 x 4) against
    the sensor's own events; its screen-space gradient reaches the densification in working pixels (x 2)."""
    from motiongs import blur, lie
    from motiongs.data.sequence import read_sequence
    from motiongs.events import loss as event_loss
    from motiongs.sim.demo import demo_sequence
    from motiongs.slam import exposure
    from motiongs.slam.system import SLAM

    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=4, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config(variant, ["mapping.init_iters=0", "system.downscale=2",
                                           "events.li_resolution=sensor"]), device)
    f, events = seq.frames[1], slam.events(1)
    assert (slam.width, slam.height) == (16, 12) and events.source_scale == 2
    assert (events.source.width, events.source.height) == (32, 24) and len(events.source) > len(events)
    slam.mapper.initialise(1, slam.image(1), events, f.t_start, f.t_end, torch.eye(4))
    vs, ve = torch.eye(4), lie.se3_exp(torch.tensor([0.03, 0.01, 0.0, 0.0, 0.02, 0.0]))
    gmap, cfg, size = slam.mapper.gmap, slam.cfg, (slam.width, slam.height)
    ctx = exposure.prepare_exposure(gmap, vs, ve, slam.K, *size, events, f.t_start, f.t_end, cfg)
    res = exposure.render_exposure(gmap, vs, ve, slam.K, *size, ctx, cfg)
    n = len(res.times)
    assert res.event_scale == 2 and res.event_subframes.shape == (n, 24, 32, 3)
    K_sensor = exposure.sensor_camera(slam.K, 2, 0.0)
    torch.testing.assert_close(K_sensor[:2], 2 * slam.K[:2])
    add = ctx.covars2d_add
    assert (add is not None) == (variant == "a5")
    sub = (blur.subframe_viewmats(vs, ve, res.times), res.times, None if add is None else 4 * add)
    full = blur.render_exposures(*gmap.render_args(), [sub], K_sensor, 32, 24,
                                 **exposure.raster_kwargs(cfg, 2))[0][0]
    torch.testing.assert_close(res.event_subframes, full.subframes)
    # L_LI: the sensor-size render, completed by the observation repeated to that size, against all events
    image = slam.image(1)
    got = exposure.event_terms(res, ctx, cfg, image, shape=False)["event"]
    up = image.repeat_interleave(2, 0).repeat_interleave(2, 1)
    completed = full.subframes + (1.0 - full.alphas) * up
    want = event_loss.event_loss(completed, res.times, events.source, f.t_start, f.t_end,
                                 cfg.events.contrast_threshold, cfg.events)
    torch.testing.assert_close(got, want)
    assert ctx.frames[0].shape[1:] == (24, 32)
    # densification: the sensor views' cameras follow the exposures' in camera_blocks / screen_grads
    renders, meta = exposure.render_exposures(gmap, [(vs, ve, ctx), (vs, vs, ctx)], slam.K, *size, cfg)
    views = [[slice(0, n), slice(2 * n, 3 * n)], [slice(n, 2 * n), slice(3 * n, 4 * n)]]
    assert exposure.camera_blocks(renders) == views
    means = exposure.screen_means(meta)
    assert len(means) == 2 and means[1].shape[0] == 2 * n
    for m in means:
        m.retain_grad()
    exposure.event_terms(renders[0], ctx, cfg, image, shape=False)["event"].backward()
    assert means[0].grad is None and float(means[1].grad[:n].abs().sum()) > 0.0
    g, radii = exposure.screen_grads(meta, [torch.zeros_like(means[0]), means[1].grad])
    assert g.shape[0] == radii.shape[0] == 4 * n
    torch.testing.assert_close(g[2 * n:3 * n], 2 * means[1].grad[:n])
    assert float(g[:2 * n].abs().sum()) == 0.0
    # the window BA runs on it, its densification statistic fed by both rasterizer calls
    gmap.grad_accum.zero_()
    gmap.grad_count.zero_()
    slam.mapper.optimise(2)
    assert exposure.sensor_scale(slam.mapper.keyframes[0].ctx, cfg) == 2
    assert bool(torch.isfinite(slam.mapper.gmap.grad_accum).all()) and float(slam.mapper.gmap.grad_count.max()) > 0


@pytest.mark.parametrize("params", ["start_end", "mid_span"])
def test_the_first_keyframe_keeps_its_exposure_start_through_the_deltas_and_the_fold(params, device):
    cfg = load_config("a1", [f"tracking.exposure_params={params}"])
    base = torch.eye(4, device=device).expand(2, 4, 4).clone()
    kf = Keyframe(0, torch.zeros(12, 16, 3, device=device), None, 0.0, 0.0, base.clone(),
                  torch.zeros(2, device=device), torch.ones(1, dtype=torch.bool, device=device), fixed_start=True)
    with torch.no_grad():
        kf.rho.copy_(torch.tensor([[0.01, 0.0, 0.0], [0.0, 0.02, 0.0]]))
    vs, ve = kf.viewmats(cfg)
    assert torch.equal(vs, base[0]) and not torch.allclose(ve, base[1])
    kf.fold(cfg)
    assert torch.equal(kf.base[0], base[0]) and torch.allclose(kf.base[1], ve.detach())
    assert float(kf.rho.detach().abs().sum()) == 0.0


@pytest.mark.parametrize("gauge", [True, False])
def test_the_first_keyframe_keeps_its_brightness_under_the_gauge(tmp_path, device, gauge):
    """mapping.brightness_gauge: the window BA moves every pose keyframe's affine brightness but the
    first one's, which fixes the map's level (L_photo cannot: it is unchanged by an affine change of
    every colour and every brightness together); without the gauge the first one moves too."""
    from motiongs.data.sequence import read_sequence
    from motiongs.sim.demo import demo_sequence
    from motiongs.slam.system import SLAM

    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=4, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config("a1", ["mapping.init_iters=0", "mapping.pose_window=3", "blur.n0=3",
                                        f"mapping.brightness_gauge={str(gauge).lower()}"]), device)
    f0, f2 = seq.frames[0], seq.frames[2]
    mapper = slam.mapper
    mapper.initialise(0, slam.image(0), slam.events(0), f0.t_start, f0.t_end, torch.eye(4, device=device))
    # a second keyframe whose image is brighter than the map renders: its brightness has to move
    pose = torch.eye(4, device=device)
    visible = torch.ones(len(mapper.gmap), dtype=torch.bool, device=device)
    mapper.add_keyframe(2, (slam.image(2) * 1.3).clamp(0, 1), slam.events(2), f2.t_start, f2.t_end, pose, pose,
                        torch.zeros(2, device=device), visible)
    mapper.optimise(5)
    first, second = (kf.brightness.detach() for kf in mapper.keyframes)
    assert float(second.abs().sum()) > 1e-4
    if gauge:
        assert torch.equal(first, torch.zeros(2, device=first.device))
    else:
        assert float(first.abs().sum()) > 1e-4


@pytest.mark.parametrize("poses", [True, False])
def test_window_ba_with_poses_held_moves_only_the_structure(tmp_path, device, poses):
    """Mapper.optimise(poses=False) (mapping.bootstrap_poses false): the window BA moves the Gaussians and
    leaves every keyframe's exposure poses where they were; with poses it moves the newest keyframe's."""
    from conftest import two_keyframe_slam

    mapper = two_keyframe_slam(tmp_path, device).mapper
    before = [torch.stack(kf.viewmats(mapper.cfg)).detach().clone() for kf in mapper.keyframes]
    means = mapper.gmap.means.detach().clone()
    mapper.optimise(3, poses=poses)
    after = [torch.stack(kf.viewmats(mapper.cfg)).detach() for kf in mapper.keyframes]
    assert not torch.equal(mapper.gmap.means.detach(), means)
    assert torch.equal(after[0][0], before[0][0])  # the gauge either way
    assert torch.equal(after[1], before[1]) != poses


@pytest.mark.parametrize("ratio", [0.01, 1.0])
def test_final_refinement_decays_the_means_lr_on_one_schedule_however_it_is_called(device, ratio):
    """The means' lr over the final refinement falls log-linearly from lr_means x extent to ratio of it at
    the K-th iteration and stays there; K one-step calls follow the schedule of one K-step call, and the
    other parameters' lrs do not move (ratio 1: the constant lr of before)."""
    lrs = []
    for calls in ([1] * 5, [5]):
        mapper = _mapper(device, filled=True)
        mapper.cfg.mapping.final_refine_iters, mapper.cfg.mapping.final_refine_lr_ratio = 5, ratio
        others = {g["name"]: g["lr"] for g in mapper.opt.param_groups if g["name"] != "means"}
        seen = []
        for k in calls:
            mapper.final_refine(k)
            seen.append(next(g["lr"] for g in mapper.opt.param_groups if g["name"] == "means"))
        assert {g["name"]: g["lr"] for g in mapper.opt.param_groups if g["name"] != "means"} == others
        lrs.append(seen)
        base = mapper._lrs()["means"]
    expected = [base * ratio ** (k / 4) for k in range(5)]
    assert lrs[0] == pytest.approx(expected, rel=1e-12) and lrs[1] == pytest.approx(expected[-1:], rel=1e-12)
    mapper.final_refine(2)  # past K: held at the last value
    assert next(g["lr"] for g in mapper.opt.param_groups if g["name"] == "means") == pytest.approx(base * ratio)
    assert mapper.state_dict()["refine_iteration"] == 7


def test_li_coverage_detached_keeps_l_li_and_stops_its_gradient_into_the_completion(tmp_path, device):
    """events.li_coverage: "detached" scores the same L_LI as "complete" but passes none of its gradient
    through the completion's weight (1 - alpha), which "complete" does; the render's own colour still
    carries a gradient to the map."""
    slam, _ = _a2_with_one_keyframe(tmp_path, device)
    events, gmap, cfg = slam.mapper.keyframes[0].events, slam.mapper.gmap, slam.cfg

    def l_li(coverage):
        cfg.events.li_coverage = coverage
        loss, res, _ = _frame1_l_li(slam, events)
        alphas = res.event_alphas if res.event_alphas is not None else res.alphas
        alphas.retain_grad()  # before the backward: its gradient is kept
        gmap.params["opacity_logits"].grad = None
        loss.backward()
        return float(loss.detach()), alphas.grad, gmap.params["opacity_logits"].grad.clone()

    complete, alpha_grad, opacity_grad = l_li("complete")
    detached, alpha_grad_d, opacity_grad_d = l_li("detached")
    assert detached == complete
    assert alpha_grad is not None and float(alpha_grad.abs().sum()) > 0.0
    assert alpha_grad_d is None or float(alpha_grad_d.abs().sum()) == 0.0
    assert float(opacity_grad_d.abs().sum()) > 0.0 and not torch.allclose(opacity_grad_d, opacity_grad)


def _seeded_mapper(device, margin: float) -> tuple[Mapper, torch.Tensor]:
    """A mapper on a 16x12 image whose left column is red, right green, the rest blue, after
    initialise at the identity pose with no BA: (mapper, K)."""
    cfg = load_config("a0", [f"mapping.seed_margin={margin}", "mapping.init_depth_std=0"])
    K = torch.tensor([[20.0, 0, 8], [0, 20, 6], [0, 0, 1]], device=device)
    image = torch.zeros(12, 16, 3, device=device)
    image[..., 2] = 1.0
    image[:, 0] = torch.tensor([1.0, 0, 0], device=device)
    image[:, -1] = torch.tensor([0, 1.0, 0], device=device)
    mapper = Mapper(cfg, K, 16, 12, torch.Generator().manual_seed(0))
    mapper.initialise(0, image, None, 0.0, 0.0, torch.eye(4, device=device), iters=0)
    return mapper, K


def _image_coords(means: torch.Tensor, K: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    p = means.detach()  # [N, 3]; camera = world at the identity pose
    return K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2], K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]


def test_seed_margin_seeds_past_the_edges_coloured_by_the_nearest_edge_pixel(device):
    plain, K = _seeded_mapper(device, 0.0)
    u, v = _image_coords(plain.gmap.means, K)
    assert bool(((u > 0) & (u < 16) & (v > 0) & (v < 12)).all())  # MonoGS: inside the image only

    grown, K = _seeded_mapper(device, 0.25)  # 4 px left and right, 3 px above and below
    u, v = _image_coords(grown.gmap.means, K)
    assert bool(((u > -4) & (u < 20) & (v > -3) & (v < 15)).all())
    # the same density of seeds per pixel over the grown canvas: 2 per sample_stride pixels
    assert len(grown.gmap) == 24 * 18 * 2 // grown.cfg.mapping.sample_stride
    colours = grown.gmap.colors.detach()
    left, right = u < 1, u > 15
    assert int((u < 0).sum()) > 0 and int((u > 16).sum()) > 0
    for where, rgb in ((left, [1.0, 0, 0]), (right, [0, 1.0, 0]), (~left & ~right, [0, 0, 1.0])):
        assert torch.allclose(colours[where], torch.tensor(rgb, device=device).expand_as(colours[where]), atol=1e-5)


def test_seed_margin_keyframes_read_coverage_from_a_render_of_the_grown_canvas(device):
    """A second keyframe at the same pose draws its seeds over the grown canvas too, and where the first
    one's seeds already make the canvas opaque it keeps only covered_seed_fraction of them."""
    mapper, K = _seeded_mapper(device, 0.25)
    with torch.no_grad():
        mapper.gmap.params["opacity_logits"].fill_(10.0)  # opaque and 3 px wide: every canvas pixel covered
        mapper.gmap.params["log_scales"].fill_(float(torch.tensor(3 * 2.0 / 20).log()))
    before = len(mapper.gmap)
    eye = torch.eye(4, device=device)
    mapper.add_keyframe(1, mapper.keyframes[0].image, None, 0.0, 0.0, eye, eye, torch.zeros(2, device=device),
                        torch.ones(before, dtype=torch.bool, device=device))
    new = len(mapper.gmap) - before
    drawn = 24 * 18 // mapper.cfg.mapping.sample_stride
    assert 0 < new < 2 * mapper.cfg.mapping.covered_seed_fraction * drawn  # about a quarter of them kept
    u, _ = _image_coords(mapper.gmap.means[before:], K)
    assert bool(((u > -4) & (u < 20)).all()) and int(((u < 0) | (u > 16)).sum()) > 0


def test_seed_margin_out_of_range_is_a_clear_error():
    from motiongs.errors import ConfigError
    with pytest.raises(ConfigError, match="seed_margin"):
        load_config("a0", ["mapping.seed_margin=0.7"])
