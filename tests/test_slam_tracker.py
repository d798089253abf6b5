"""The tracker on a tiny synthetic case: a textured wall of Gaussians rendered by the reference
renderer at a known (blurred) exposure; the tracker starts from a perturbed pose and must recover it."""

import pytest
import torch

from motiongs import blur, lie
from motiongs.gaussians import GaussianMap
from motiongs.slam import exposure, losses
from motiongs.slam.config import Config
from motiongs.slam.tracker import Tracker, predict

W, H = 32, 24


def wall(rng, device, n=256):
    """Gaussians on a jittered grid at 1.5-3 m depth, random colours: a textured relief whose parallax
    separates sideways translation from rotation."""
    side = int(n ** 0.5)
    u, v = torch.meshgrid(torch.linspace(-1.0, 1.0, side), torch.linspace(-0.75, 0.75, side), indexing="xy")
    depth = 1.5 + 1.5 * torch.rand(side * side, generator=rng)
    pts = torch.stack([u.reshape(-1) * depth, v.reshape(-1) * depth, depth], -1)
    pts[:, :2] += 0.02 * torch.randn(side * side, 2, generator=rng)
    rgb = torch.rand(side * side, 3, generator=rng)
    return GaussianMap.from_points(pts.to(device), rgb.to(device), 0.04 * depth.to(device),
                                   opacity=0.9)


def intrinsics(device):
    return torch.tensor([[20.0, 0, W / 2], [0, 20.0, H / 2], [0, 0, 1]], device=device)


def pose(xi, device):
    return lie.se3_exp(torch.tensor(xi, dtype=torch.float32, device=device))


def position_error(a, b):  # camera centres of two viewmats
    return (lie.se3_inverse(a)[:3, 3] - lie.se3_inverse(b)[:3, 3]).norm().item()


@pytest.mark.parametrize("blur_model,params", [(False, "start_end"), (True, "start_end"), (True, "mid_span")])
def test_tracker_recovers_perturbed_pose(rng, device, blur_model, params):
    cfg = Config()
    cfg.method.blur_model = blur_model
    cfg.tracking.exposure_params = params
    cfg.method.event_loss = False
    cfg.blur.n0 = 3
    # the default budget (100, as MonoGS): at 60 iterations the slowest of 32 seeded draws had only
    # reached 0.30 of its initial error, too close to the bound below for a test drawn fresh each run
    cfg.tracking.converge_eps = 1e-6
    K = intrinsics(device)
    g = wall(rng, device)
    T0 = pose([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], device)
    T1 = pose([0.06, 0.01, 0.0, 0.0, 0.02, 0.0], device) if blur_model else T0
    with torch.no_grad():
        target = blur.render_blurred(*g.render_args(), T0, T1, K, W, H, cfg.blur.n0).image
    dx = (torch.rand(6, generator=rng) - 0.5) * torch.tensor([0.06, 0.06, 0.06, 0.03, 0.03, 0.03])
    start = lie.apply_delta(T0, dx.to(device))
    end = lie.apply_delta(T1, dx.to(device))
    err0 = position_error(start, T0) + position_error(end, T1)
    res = Tracker(cfg, K, W, H).track(g, target, start, end, None, 0.0, 0.01)
    err = position_error(res.viewmat_start, T0) + position_error(res.viewmat_end, T1)
    assert err < 0.35 * err0 + 2e-3, (err0, err)
    assert not res.failed and res.inlier_ratio > 0.8
    assert res.visible.sum() > 50 and 1.5 < res.mean_depth < 3.0


def test_midpoint_convergence_stops_no_later_and_still_places_the_exposure(rng, device):
    """converge_on="mid" tests the mean of the two pose updates, never larger than the whole update, so
    on the same problem it stops at or before "all" (the trajectories agree until then)."""
    K = intrinsics(device)
    g = wall(rng, device)
    T0 = pose([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], device)
    T1 = pose([0.06, 0.01, 0.0, 0.0, 0.02, 0.0], device)
    dx = ((torch.rand(6, generator=rng) - 0.5) * torch.tensor([0.06, 0.06, 0.06, 0.03, 0.03, 0.03])).to(device)
    results = {}
    for mode in ("all", "mid"):
        cfg = Config()
        cfg.method.event_loss = False
        cfg.blur.n0 = 3
        cfg.tracking.converge_on = mode
        with torch.no_grad():
            target = blur.render_blurred(*g.render_args(), T0, T1, K, W, H, cfg.blur.n0).image
        results[mode] = Tracker(cfg, K, W, H).track(g, target, lie.apply_delta(T0, dx), lie.apply_delta(T1, dx),
                                                    None, 0.0, 0.01)
    assert results["mid"].iters <= results["all"].iters
    mid_true = lie.interpolate(T0, T1, 0.5)
    mid_start = lie.interpolate(lie.apply_delta(T0, dx), lie.apply_delta(T1, dx), 0.5)
    r = results["mid"]
    err = position_error(lie.interpolate(r.viewmat_start, r.viewmat_end, 0.5), mid_true)
    assert err < 0.5 * position_error(mid_start, mid_true) + 2e-3


def test_exposure_deltas_map_the_common_and_span_parts_to_start_and_end():
    cfg = Config()
    params = torch.randn(2, 6, dtype=torch.float64)
    assert torch.equal(exposure.exposure_deltas(params, cfg), params)  # "start_end": the deltas themselves
    cfg.tracking.exposure_params, cfg.tracking.span_lr_scale = "mid_span", 0.25
    d = exposure.exposure_deltas(params, cfg)
    assert torch.allclose(d[0], params[0] - 0.25 * params[1]) and torch.allclose(d[1], params[0] + 0.25 * params[1])
    cfg.method.blur_model = False  # one pose: the span part has no say
    d = exposure.exposure_deltas(params, cfg)
    assert torch.equal(d[0], params[0]) and torch.equal(d[1], params[0])
    cfg.method.blur_model = True  # a third row, the bend's delta (blur.motion_model "quadratic"), passes through
    bent = torch.randn(3, 6, dtype=torch.float64)
    for mode in ("start_end", "mid_span"):
        cfg.tracking.exposure_params = mode
        d = exposure.exposure_deltas(bent, cfg)
        assert d.shape == (3, 6) and torch.equal(d[2], bent[2])
        assert torch.equal(d[:2], exposure.exposure_deltas(bent[:2], cfg))


def test_pose_rows_count_the_exposure_parameters():
    cfg = Config()
    assert exposure.pose_rows(cfg) == 2 and not exposure.bends(cfg)  # the paper's model: start and end
    cfg.blur.motion_model = "quadratic"
    assert exposure.pose_rows(cfg) == 3 and exposure.bends(cfg)
    cfg.method.blur_model = False  # A0: one sharp pose, nothing to bend
    assert exposure.pose_rows(cfg) == 1 and not exposure.bends(cfg)


def curved_exposure(rng, device, n=9):
    """A wall seen through an exposure whose path bends: its mid pose turned 0.08 rad about x off the
    geodesic's midpoint (about 1.6 px here). (K [3, 3], the wall, T_start, T_end [4, 4], the true mid pose
    [4, 4], the blurred image [H, W, 3])."""
    K, g = intrinsics(device), wall(rng, device)
    T0, T1 = pose([0.0] * 6, device), pose([0.0, 0.0, 0.0, 0.0, 0.15, 0.0], device)
    true_bend = torch.tensor([0.0, 0.0, 0.0, 0.08, 0.0, 0.0])
    poses = exposure.subframe_poses(T0, T1, blur.sample_times(n), true_bend)
    with torch.no_grad():
        target = blur.render_exposures(*g.render_args(), [(poses, blur.sample_times(n), None)], K, W, H)[0][0].image
    return K, g, T0, T1, exposure.mid_pose(T0, T1, true_bend), target


def bend_config(model: str = "quadratic", n: int = 9, iters: int = 200) -> Config:
    cfg = Config()
    cfg.method.event_loss = False
    cfg.blur.n0, cfg.blur.motion_model, cfg.tracking.converge_eps, cfg.tracking.iters = n, model, 1e-6, iters
    return cfg


def test_tracker_finds_the_bend_of_a_curved_exposure(rng, device):
    """The observation is the exposure integral along a path that bends (`curved_exposure`). Started at
    the true start and end with no bend, the quadratic model finds it (the mid pose to a few mrad) and
    fits the image far better than eq. 2's geodesic, which cannot bend."""
    K, g, T0, T1, true_mid, target = curved_exposure(rng, device)
    results = {}
    for model in ("geodesic", "quadratic"):
        # 200 iterations: the bend converges more slowly than the ends (at 100 some walls stop at 4 mrad)
        res = Tracker(bend_config(model), K, W, H).track(g, target, T0, T1, None, 0.0, 0.01)
        mid = exposure.mid_pose(res.viewmat_start, res.viewmat_end, res.bend)
        results[model] = res, float(lie.so3_log(mid[:3, :3] @ true_mid[:3, :3].T).norm())
    (geo, geo_err), (quad, quad_err) = results["geodesic"], results["quadratic"]
    assert geo.bend is None and quad.bend.shape == (6,)
    assert abs(float(quad.bend[3]) - 0.08) < 0.02, quad.bend
    assert quad_err < 0.1 * geo_err and quad_err < 5e-3, (quad_err, geo_err)
    assert quad.loss < 0.25 * geo.loss, (quad.loss, geo.loss)


def test_the_bend_waits_for_its_start_iteration_and_shrinks_under_its_prior(rng, device):
    """tracking.bend_start_iter at or past the iterations: the bend stays zero, so the quadratic model's
    poses are eq. 2's geodesic tracker's (a zero bend is that path exactly). tracking.bend_prior: the bend
    the image asks for (`curved_exposure`, 0.08 rad) is pulled towards zero."""
    K, g, T0, T1, _, target = curved_exposure(rng, device)
    track = lambda cfg: Tracker(cfg, K, W, H).track(g, target, T0, T1, None, 0.0, 0.01)
    geo = track(bend_config("geodesic", iters=15))
    held = bend_config(iters=15)
    held.tracking.bend_start_iter = 15
    waited = track(held)
    assert torch.equal(waited.bend, torch.zeros(6)) and waited.iters == 15
    for a, b in ((waited.viewmat_start, geo.viewmat_start), (waited.viewmat_end, geo.viewmat_end)):
        assert torch.allclose(a, b, atol=1e-5), (a - b).abs().max()
    free = track(bend_config(iters=30))
    pulled = bend_config(iters=30)
    pulled.tracking.bend_prior = 10.0
    shrunk = track(pulled)
    assert float(free.bend[3]) > 0.02, free.bend  # on its way to 0.08
    assert abs(float(shrunk.bend[3])) < 0.5 * float(free.bend[3]), (shrunk.bend, free.bend)


def test_the_motion_prior_holds_the_exposure_s_motion_near_the_prediction(rng, device):
    """tracking.motion_prior: started from a prediction with half the true motion inside the exposure,
    the tracker lengthens it towards the truth without the prior and stays near the prediction with a
    strong one."""
    cfg = Config()
    cfg.method.event_loss = False
    cfg.blur.n0, cfg.tracking.iters = 5, 40
    K, g = intrinsics(device), wall(rng, device)
    T0, T1 = pose([0.0] * 6, device), pose([0.05, 0.0, 0.0, 0.0, 0.03, 0.0], device)
    with torch.no_grad():
        target = blur.render_blurred(*g.render_args(), T0, T1, K, W, H, cfg.blur.n0).image
    p0, p1 = lie.interpolate(T0, T1, 0.25), lie.interpolate(T0, T1, 0.75)  # the prediction: half the motion

    def motion(res):  # |Log(T_end T_start^-1)|
        return float(lie.se3_log(res.viewmat_end.double() @ lie.se3_inverse(res.viewmat_start.double())).norm())

    free = Tracker(cfg, K, W, H).track(g, target, p0, p1, None, 0.0, 0.01)
    cfg.tracking.motion_prior = 100.0
    held = Tracker(cfg, K, W, H).track(g, target, p0, p1, None, 0.0, 0.01)
    half = 0.5 * float(lie.se3_log(T1.double() @ lie.se3_inverse(T0.double())).norm())
    assert motion(free) > 1.4 * half, (motion(free), half)  # the image asks for the whole motion ...
    assert abs(motion(held) - half) < 0.5 * (motion(free) - half), (motion(held), motion(free), half)  # ... held


def test_a_frozen_span_moves_both_exposure_poses_by_the_same_delta(rng, device):
    """mid_span with span_lr_scale 0: the tracker may move the exposure, not change its motion."""
    cfg = Config()
    cfg.method.event_loss = False
    cfg.blur.n0, cfg.tracking.iters = 3, 20
    cfg.tracking.exposure_params, cfg.tracking.span_lr_scale = "mid_span", 0.0
    K, g = intrinsics(device), wall(rng, device)
    T0, T1 = pose([0.0] * 6, device), pose([0.06, 0.01, 0.0, 0.0, 0.02, 0.0], device)
    with torch.no_grad():
        target = blur.render_blurred(*g.render_args(), T0, T1, K, W, H, cfg.blur.n0).image
    dx = ((torch.rand(6, generator=rng) - 0.5) * torch.tensor([0.06, 0.06, 0.06, 0.03, 0.03, 0.03])).to(device)
    s0, s1 = lie.apply_delta(T0, dx), lie.apply_delta(T0, -dx)  # a wrong span (of -2 dx) it must keep
    res = Tracker(cfg, K, W, H).track(g, target, s0, s1, None, 0.0, 0.01)
    d0 = res.viewmat_start.double() @ lie.se3_inverse(s0.double())
    d1 = res.viewmat_end.double() @ lie.se3_inverse(s1.double())
    assert not torch.allclose(d0, torch.eye(4, dtype=torch.float64, device=d0.device), atol=1e-4)  # it moved
    assert torch.allclose(d0, d1, atol=1e-5)


def test_tracker_flags_failure_on_unrelated_image(rng, device):
    cfg = Config()
    cfg.method.blur_model = False
    cfg.tracking.iters = 5
    K = intrinsics(device)
    g = wall(rng, device)
    noise = torch.rand(H, W, 3, generator=rng).to(device)
    res = Tracker(cfg, K, W, H).track(g, noise, torch.eye(4, device=device), torch.eye(4, device=device),
                                      None, 0.0, 0.01)
    assert res.failed and res.inlier_ratio < cfg.tracking.min_inlier_ratio


def test_tracker_flags_failure_when_the_map_covers_little_of_the_frame(rng, device):
    # the frame shows the whole wall, the map holds only its right edge (8-18 % of the informative
    # pixels in 20 seeded draws): the covered pixels fit, so the inlier ratio (of covered pixels) passes,
    # but a pose that sees so little of the map is not a tracked pose
    cfg = Config()
    cfg.method.blur_model = False
    cfg.tracking.iters = 5
    cfg.tracking.min_coverage = 0.3  # above what this edge covers, far below the whole wall's
    K, g, T0 = intrinsics(device), wall(rng, device), torch.eye(4, device=device)
    with torch.no_grad():
        target = blur.render_blurred(*g.render_args(), T0, T0, K, W, H, 1).image
    edge = g.detached()
    edge.keep(g.means[:, 0] / g.means[:, 2] > 0.6)  # the grid's three rightmost columns
    res = Tracker(cfg, K, W, H).track(edge, target, T0, T0, None, 0.0, 0.01)
    assert res.inlier_ratio >= cfg.tracking.min_inlier_ratio, res.inlier_ratio  # the old signal passes it
    assert res.coverage < cfg.tracking.min_coverage and res.failed, res.coverage
    whole = Tracker(cfg, K, W, H).track(g, target, T0, T0, None, 0.0, 0.01)
    assert whole.coverage > 0.8 and not whole.failed, (whole.coverage, whole.inlier_ratio)


def test_constant_velocity_prediction(device):
    Ta, Tb = pose([0, 0, 0, 0, 0, 0], device), pose([0.1, 0, 0, 0, 0.05, 0], device)
    # two frames at mid times 0.005 and 0.105, no blur model: the next mid pose continues the motion
    s, e = predict([(Ta, Ta, 0.0, 0.01, None), (Tb, Tb, 0.1, 0.11, None)], 0.2, 0.21, blur_model=False)
    torch.testing.assert_close(s, pose([0.2, 0, 0, 0, 0.1, 0], device) @ lie.se3_inverse(pose([0.1, 0, 0, 0, 0.05, 0],
                                                                                              device)) @ Tb,
                               atol=1e-5, rtol=1e-5)
    assert torch.equal(s, e)
    # one frame with the blur model: its own exposure motion is extrapolated
    s, e = predict([(Ta, Tb, 0.0, 0.1, None)], 0.1, 0.2, blur_model=True)
    torch.testing.assert_close(s, Tb, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(e, Tb @ Tb, atol=1e-5, rtol=1e-5)


def test_prediction_follows_the_bent_mid_poses(device, rng):
    """On a bent path the frame's pose estimate is its bent mid pose: the velocity comes from those. Two
    frames whose (start, end) are off a constant-velocity truth but whose bends put their mid poses on
    it: the prediction lands on the truth, and ignoring the bends (eq. 2's midpoints) does not."""
    xi = torch.randn(6, generator=rng) * torch.tensor([0.3, 0.3, 0.3, 0.5, 0.5, 0.5])  # [6] per second
    V0 = lie.se3_exp(0.3 * torch.randn(6, generator=rng))
    truth = lambda t: lie.se3_exp(t * xi) @ V0
    prev = []
    for ts in (0.0, 0.1):
        te = ts + 0.02
        vs, ve = (lie.se3_exp(0.02 * torch.randn(6, generator=rng)) @ truth(t) for t in (ts, te))
        bend = lie.se3_log(truth(0.5 * (ts + te)) @ lie.se3_inverse(exposure.mid_pose(vs, ve)))  # [6]
        prev.append((vs.to(device), ve.to(device), ts, te, bend.to(device)))
    s, e = predict(prev, 0.2, 0.22, blur_model=True)
    torch.testing.assert_close(s.cpu(), truth(0.2), atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(e.cpu(), truth(0.22), atol=1e-4, rtol=1e-4)
    flat, _ = predict([p[:4] + (None,) for p in prev], 0.2, 0.22, blur_model=True)
    assert (lie.se3_log(flat.cpu() @ lie.se3_inverse(truth(0.2)))).norm() > 5e-3  # 1.7e-2 the least of 500 seeds


def test_information_mask_drops_dark_and_flat(device):
    img = torch.full((32, 32, 3), 0.5, device=device)
    img[:, 16:] = 0.9  # one vertical edge
    img[:8] = 0.0  # a dark band
    m = losses.information_mask(img, rgb_boundary=0.01, grad_factor=1.5, block=32)
    assert m[10:, 15:17].all()  # the edge is kept
    assert not m[10:, :14].any() and not m[10:, 18:].any()  # flat regions are dropped
    assert not m[:8].any()  # dark pixels carry no information, even at the band's border


def event_case(rng, device):
    """A2 config, a wall, a true exposure T0 -> T1 (8 cm sideways), its dense sub-frames [33, H, W, 3] and
    their ESIM event stream."""
    import numpy as np

    from motiongs.events.stream import EventStream
    from motiongs.sim.esim import EventSimulator, log_luminance
    from motiongs.sim.params import EventParams

    cfg = Config()
    cfg.method.spatial_modulation = cfg.method.temporal_modulation = False  # A2: blur model + L_LI
    cfg.blur.n0 = 5
    K = intrinsics(device)
    g = wall(rng, device)
    T0 = pose([0.0] * 6, device)
    T1 = pose([0.08, 0.0, 0.0, 0.0, 0.0, 0.0], device)
    with torch.no_grad():  # dense sub-frames: the blurred target and an ESIM event stream
        sub = blur.render_blurred(*g.render_args(), T0, T1, K, W, H, 33).subframes[..., :3]
    params = EventParams(threshold_sigma=0.0, refractory_s=0.0)
    esim = EventSimulator(params, W, H, "cpu", np.random.default_rng(0))
    times = np.linspace(0.0, 0.01, 33)
    esim.reset(log_luminance(sub[0].cpu(), params.log_eps), times[0])
    cols = [esim.step(log_luminance(s.cpu(), params.log_eps), t) for s, t in zip(sub[1:], times[1:])]
    pix, t_ev, p = (torch.cat(c).numpy() for c in zip(*cols))
    order = np.argsort(t_ev, kind="stable")
    events = EventStream.from_arrays(pix[order] % W, pix[order] // W, t_ev[order], p[order], W, H)
    assert len(events) > 100
    return cfg, K, g, T0, T1, sub, events


@pytest.mark.parametrize("event_moves", ["exposure", "span"])
def test_events_recover_the_direction_of_motion_in_the_exposure(rng, device, event_moves):
    """A blurred image is the same whichever way the camera moved during the exposure; the events are
    not. From a start with no intra-exposure motion (T_start = T_end = the mid pose), the tracker with
    L_LI must split the poses the right way round: T_start towards the true start, T_end towards the end.
    With ``event_moves: span`` L_LI moves only the span, which is where this information lies."""
    cfg, K, g, T0, T1, sub, events = event_case(rng, device)
    cfg.tracking.event_moves = event_moves
    # the split of the exposure keeps opening for a while: at 60 iterations the span stayed under 3 cm
    # for 9 of 120 wall draws (seeds 0-119; 1 at 100), at 150 for none of those that failed
    cfg.tracking.iters = 150
    cfg.tracking.converge_eps = 1e-7
    mid = lie.interpolate(T0, T1, 0.5)
    res = Tracker(cfg, K, W, H).track(g, sub.mean(0), mid, mid, events, 0.0, 0.01)
    d = lambda a, b: position_error(a, b)
    assert d(res.viewmat_start, T0) < d(res.viewmat_start, T1), "T_start moved towards the end"
    assert d(res.viewmat_end, T1) < d(res.viewmat_end, T0), "T_end moved towards the start"
    # and the intra-exposure motion is recovered to a fair part of its 8 cm: between a quarter and twice
    # it. Measured over 343 wall draws (seeds 100-299, both modes): 0.033-0.143 m, median 0.072, the
    # direction right in all (the bounds 0.03-0.13, set from 24 draws, failed a .ci/run at 0.130)
    span = d(res.viewmat_start, res.viewmat_end)
    assert 0.02 < span < 0.16, span


def test_without_common_motion_keeps_only_what_changes_the_span():
    cfg = Config()
    g = torch.randn(2, 3, dtype=torch.float64)
    out = exposure.without_common_motion(g, cfg)  # "start_end": no part along (c, c)
    assert torch.allclose(out.sum(0), torch.zeros(3, dtype=torch.float64))
    assert torch.allclose(out, 0.5 * torch.stack([g[0] - g[1], g[1] - g[0]]))
    anti = torch.stack([g[0], -g[0]])
    assert torch.allclose(exposure.without_common_motion(anti, cfg), anti)  # a pure span change stays
    cfg.tracking.exposure_params = "mid_span"
    out = exposure.without_common_motion(g, cfg)
    assert torch.equal(out[0], torch.zeros(3, dtype=torch.float64)) and torch.equal(out[1], g[1])
    bent = torch.randn(3, 3, dtype=torch.float64)  # the bend's row is motion inside the exposure: kept
    for mode in ("start_end", "mid_span"):
        cfg.tracking.exposure_params = mode
        out = exposure.without_common_motion(bent, cfg)
        assert torch.equal(out[2], bent[2]) and torch.allclose(out[:2], exposure.without_common_motion(bent[:2], cfg))


def test_event_term_waits_for_its_start_iteration(rng, device):
    """tracking.event_start_iter: before it the tracker is the photometric one exactly, and a frame whose
    pose moves by L_LI alone stays put (without stopping as converged while L_LI is still to come)."""
    cfg, K, g, T0, T1, sub, events = event_case(rng, device)
    cfg.tracking.iters, cfg.tracking.converge_eps = 8, 0.0
    s0, s1 = lie.interpolate(T0, T1, 0.4), lie.interpolate(T0, T1, 0.6)

    def track(**changes):
        for key, value in changes.items():
            section, name = key.split("__")
            setattr(getattr(cfg, section), name, value)
        return Tracker(cfg, K, W, H).track(g, sub.mean(0), s0, s1, events, 0.0, 0.01)

    waited = track(tracking__event_start_iter=8)
    plain = track(loss__event_in_tracking=False)
    assert torch.equal(waited.viewmat_start, plain.viewmat_start) and torch.equal(waited.viewmat_end, plain.viewmat_end)
    cfg.loss.event_in_tracking, cfg.loss.lambda_photo = True, 0.0
    still = track(tracking__event_start_iter=8)
    assert torch.equal(still.viewmat_start, s0) and torch.equal(still.viewmat_end, s1)
    # a zero step during the wait is no convergence: with any step "converged", it stops at the first
    # step L_LI takes (the fifth), having moved
    late = track(tracking__event_start_iter=4, tracking__converge_eps=1.0)
    assert late.converged and late.iters == 5 and position_error(late.viewmat_start, s0) > 1e-4


@pytest.mark.parametrize("params", ["start_end", "mid_span"])
def test_span_only_event_term_leaves_where_the_exposure_lies_to_the_image(rng, device, params):
    """L_LI alone (lambda_photo 0): with ``event_moves: span`` the start and end poses move by opposite
    deltas (the exposure opens about a fixed middle); with "exposure" they do not."""
    cfg, K, g, T0, T1, sub, events = event_case(rng, device)
    cfg.loss.lambda_photo = 0.0
    cfg.tracking.exposure_params = params
    cfg.tracking.iters, cfg.tracking.converge_eps = 30, 0.0
    s0, s1 = lie.interpolate(T0, T1, 0.4), lie.interpolate(T0, T1, 0.6)  # a short span, off the truth

    def deltas(moves):  # [2, 6] left deltas of the tracked start and end from where they began
        cfg.tracking.event_moves = moves
        res = Tracker(cfg, K, W, H).track(g, sub.mean(0), s0, s1, events, 0.0, 0.01)
        return torch.stack([lie.se3_log(res.viewmat_start.double() @ lie.se3_inverse(s0.double())),
                            lie.se3_log(res.viewmat_end.double() @ lie.se3_inverse(s1.double()))])

    span_only, free = deltas("span"), deltas("exposure")
    assert span_only.norm() > 1e-3  # L_LI moved the poses
    assert span_only.sum(0).norm() < 1e-3 * span_only.norm()
    assert free.sum(0).norm() > 0.05 * free.norm()


@pytest.mark.parametrize("blur_model", [False, True])
def test_prepare_exposure_sub_frames_follow_the_image_motion_floor(rng, device, blur_model):
    """blur.max_subframe_px: the exposure gets enough sub-frames that the map moves at most that many px
    between two (`blur.image_motion_px` at the given poses); off (0), or without the blur model, as before."""
    cfg = Config()
    cfg.method.blur_model = blur_model
    cfg.method.event_loss = False
    K, g = intrinsics(device), wall(rng, device)
    T0 = pose([0.0] * 6, device).cpu()
    T1 = pose([0.3 + 0.1 * float(torch.rand(1, generator=rng)), 0.0, 0.0, 0.0, 0.0, 0.0], device).cpu()
    n = exposure.prepare_exposure(g, T0, T1, K, W, H, None, 0.0, 0.01, cfg).n_samples
    assert n == (cfg.blur.n0 if blur_model else 1)
    cfg.blur.max_subframe_px = 0.25
    motion = blur.image_motion_px(g.means, T0, T1, K, W, H, quantile=cfg.blur.motion_quantile,
                                  near_plane=cfg.render.near_plane)
    # 0.3-0.4 m sideways at 1.5-3 m (and jitter), f = 20 px: 2-5 px, more than n0's 8 intervals hold
    assert motion > (cfg.blur.n0 - 1) * cfg.blur.max_subframe_px
    n = exposure.prepare_exposure(g, T0, T1, K, W, H, None, 0.0, 0.01, cfg).n_samples
    if blur_model:
        assert n == blur.motion_samples(motion, cfg.blur) > cfg.blur.n0
        assert motion / (n - 1) <= cfg.blur.max_subframe_px
    else:
        assert n == 1
