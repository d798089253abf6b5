"""Event frames against a torch scatter oracle; L_LI zero for consistent renders, growing when wrong."""

import math

import numpy as np
import pytest
import torch

from motiongs.events import EventStream, event_frames, event_loss, exposure_frames
from motiongs.events.loss import luminance
from motiongs.slam.config import EventConfig

H, W = 19, 23
THETA = 0.2


def frames_oracle(ev, times, h, w):
    """Scatter in torch: bin k-1 holds times[k-1] < t <= times[k]."""
    t = ev["t"].float().cpu()
    k = torch.searchsorted(times.float().cpu(), t, right=False)  # first index with times[k] >= t
    x, y, p = ev["x"].long().cpu(), ev["y"].long().cpu(), ev["p"].float().cpu()
    ok = (k >= 1) & (k <= times.numel() - 1) & (t > times[0]) & (x >= 0) & (x < w) & (y >= 0) & (y < h)
    sums = torch.zeros(times.numel() - 1, h, w)
    counts = torch.zeros_like(sums)
    sums.index_put_((k[ok] - 1, y[ok], x[ok]), p[ok], accumulate=True)
    counts.index_put_((k[ok] - 1, y[ok], x[ok]), torch.ones(int(ok.sum())), accumulate=True)
    return sums, counts


def random_events(rng, m, t_lo, t_hi, times=None):
    ev = {"x": torch.randint(-1, W + 1, (m,), generator=rng, dtype=torch.int32),
          "y": torch.randint(-1, H + 1, (m,), generator=rng, dtype=torch.int32),
          "t": (t_lo + (t_hi - t_lo) * torch.rand(m, generator=rng, dtype=torch.float64)).float(),
          "p": (torch.randint(0, 2, (m,), generator=rng) * 2 - 1).float()}
    if times is not None:  # events exactly on the bin edges
        idx = torch.randint(0, times.numel(), (m // 5,), generator=rng)
        ev["t"][: m // 5] = times[idx]
    return ev


@pytest.mark.parametrize("n", [2, 5, 9])
def test_event_frames_match_scatter(device, rng, n):
    inner = torch.sort(torch.rand(n - 2, generator=rng, dtype=torch.float64)).values
    times = (0.1 + 0.5 * torch.cat([torch.zeros(1, dtype=torch.float64), inner, torch.ones(1, dtype=torch.float64)]))
    times = times.float()
    ev = random_events(rng, 20000, 0.0, 0.7, times)
    sums, counts = event_frames({k: v.to(device) for k, v in ev.items()}, times.to(device), H, W)
    ref_s, ref_c = frames_oracle(ev, times, H, W)
    assert sums.device.type == device.type and sums.shape == (n - 1, H, W)
    assert torch.equal(sums.cpu(), ref_s) and torch.equal(counts.cpu(), ref_c)
    assert ref_c.sum() > 1000


def consistent_scene(rng, n, h=H, w=W):
    """Sub-frames whose log-luminance steps by exactly theta x the events of each interval."""
    e = torch.randint(-1, 2, (n - 1, h, w), generator=rng).double()
    e[:, ::3, ::2] = 0  # pixels without events too
    l0 = -2.0 + torch.rand(h, w, generator=rng, dtype=torch.float64) * 0.5
    logs = torch.cat([l0[None], l0[None] + THETA * torch.cumsum(e, 0)])  # [n, H, W]
    cfg = EventConfig()
    y = torch.exp(logs) - cfg.log_eps
    frames = y[..., None].expand(n, h, w, 3).float()  # grey: Y = R = G = B
    times = torch.linspace(0, 1, n).double()  # float32 values: the loss's bin edges are the same numbers
    xs, ys, ts, ps = [], [], [], []
    for k in range(1, n):
        kk, yy, xx = torch.nonzero(e[k - 1:k] != 0, as_tuple=True)
        lo, hi = times[k - 1].item(), times[k].item()
        tt = lo + (hi - lo) * (0.05 + 0.95 * torch.rand(len(yy), generator=rng, dtype=torch.float64))
        tt[::7] = hi  # on the edge: belongs to this interval
        xs.append(xx), ys.append(yy), ts.append(tt), ps.append(e[k - 1][yy, xx])
    t = torch.cat(ts)
    o = torch.argsort(t)
    ev = {"x": torch.cat(xs)[o].int(), "y": torch.cat(ys)[o].int(), "t": t[o], "p": torch.cat(ps)[o].float()}
    return frames, times, ev


def test_loss_zero_when_consistent_and_grows_with_shift(device, rng):
    cfg = EventConfig(li_window="interval")  # the scene steps per bin (the pairs: test_event_pairs_*)
    n = 6
    frames, times, ev = consistent_scene(rng, n)
    t0, t1 = 2.0, 2.05  # exposure in the events' time base
    evd = {"x": ev["x"], "y": ev["y"], "t": (t0 + (t1 - t0) * ev["t"]).float(), "p": ev["p"]}
    evd = {k: v.to(device) for k, v in evd.items()}
    loss = lambda f: event_loss(f.to(device), times.to(device), evd, t0, t1, THETA, cfg).item()
    base = loss(frames)
    assert base < 1e-4, base
    shifted = [loss(torch.roll(frames, s, dims=2)) for s in (1, 2, 3)]
    assert shifted[0] > 100 * max(base, 1e-4)
    # a wrong time order (sub-frames reversed) is just as inconsistent
    assert loss(frames.flip(0)) > 100 * max(base, 1e-4)


def test_stream_and_dict_inputs_agree(device, rng):
    cfg = EventConfig(li_window="interval")  # the scene steps per bin
    frames, times, ev = consistent_scene(rng, 4)
    t0, t1 = 1000.0, 1000.04  # absolute seconds, late in a recording
    t_abs = t0 + (t1 - t0) * ev["t"]
    stream = EventStream(ev["x"].numpy(), ev["y"].numpy(), t_abs.numpy(), ev["p"].numpy().astype(np.int8), W, H)
    a = event_loss(frames.to(device), times.to(device), stream, t0, t1, THETA, cfg)
    cols = stream.to_torch(device, t_ref=t0)
    b = event_loss(frames.to(device), times.to(device), cols, 0.0, t1 - t0, THETA, cfg)
    torch.testing.assert_close(a, b)
    assert a.item() < 1e-4
    pairs = EventConfig(li_window="events")  # the pairs, too, read both inputs alike
    torch.testing.assert_close(event_loss(frames.to(device), times.to(device), stream, t0, t1, THETA, pairs),
                               event_loss(frames.to(device), times.to(device), cols, 0.0, t1 - t0, THETA, pairs))
    # frames computed once per exposure give the same loss, for consistent and shifted renders
    frames_once = exposure_frames(stream, times.to(device), t0, t1, H, W, device)
    for f in (frames, torch.roll(frames, 1, dims=1)):
        f = f.to(device)
        torch.testing.assert_close(event_loss(f, times.to(device), None, t0, t1, THETA, cfg, frames=frames_once),
                                   event_loss(f, times.to(device), stream, t0, t1, THETA, cfg))
    with pytest.raises(ValueError):
        event_loss(frames[:3].to(device), times[:3].to(device), None, t0, t1, THETA, cfg, frames=frames_once)


def sine_scene(shift, h=24, w=32, n_fine=400, times=None, travel=6.0):
    """A smooth texture translating by ``travel`` pixels over the exposure; linear RGB."""
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float64) + 0.5, torch.arange(w, dtype=torch.float64) + 0.5,
                            indexing="ij")

    def image(t):
        u = xs - travel * t - shift
        return 0.45 + 0.3 * torch.sin(2 * math.pi * u / 11) * torch.cos(2 * math.pi * ys / 13) \
            + 0.1 * torch.sin(2 * math.pi * (u + ys) / 7)

    if times is not None:
        return torch.stack([image(t) for t in times.tolist()])[..., None].expand(-1, h, w, 3).float()
    return image


def esim_events(image, n_fine=400, log_eps=1e-3, preroll=0.0):
    """ESIM-style: per pixel a reference log level; one event per threshold crossing at fine steps.
    ``preroll`` > 0 starts the references at t = -preroll (a sensor does not reset them at the exposure
    start); only events in (0, 1] are returned."""
    ts = torch.linspace(-preroll, 1, round(n_fine * (1 + preroll)) + 1, dtype=torch.float64)
    ref = torch.log(log_eps + image(-preroll))
    out = []
    for t in ts[1:].tolist():
        lv = torch.log(log_eps + image(t))
        k = torch.trunc((lv - ref) / THETA)
        ref = ref + k * THETA
        if t <= 0.0:
            continue
        for j in range(1, int(k.abs().max().item()) + 1):
            yy, xx = torch.nonzero(k.abs() >= j, as_tuple=True)
            out.append((xx, yy, torch.full((len(xx),), t, dtype=torch.float64), torch.sign(k[yy, xx])))
    x, y, t, p = (torch.cat(c) for c in zip(*out))
    return {"x": x.int(), "y": y.int(), "t": t.float(), "p": p.float()}


@pytest.mark.parametrize("window", ["interval", "cumulative", "events"])
def test_loss_minimal_at_true_motion(device, window):
    """ESIM events of a moving texture: the loss of renders at the true motion is the smallest, and it
    grows with the error of a constant offset (a wrong pose)."""
    cfg = EventConfig(li_window=window)
    ev = {k: v.to(device) for k, v in esim_events(sine_scene(0.0)).items()}
    times = torch.linspace(0, 1, 9, dtype=torch.float64)
    loss = lambda s: event_loss(sine_scene(s, times=times).to(device), times.float().to(device), ev, 0.0, 1.0,
                                THETA, cfg).item()
    vals = {s: loss(s) for s in (0.0, 0.5, 1.0, 2.0, -0.5, -1.0, -2.0)}
    assert vals[0.0] < vals[0.5] < vals[1.0] < vals[2.0]
    assert vals[0.0] < vals[-0.5] < vals[-1.0] < vals[-2.0]


@pytest.mark.parametrize("window", ["cumulative", "events"])
def test_windows_fit_the_true_contrast_of_a_slow_edge(device, window):
    """A texture moving 2 px in the exposure, 17 sub-frames: a bin holds 0 or 1 event where the change
    is a fraction of theta. Renders whose log change since t_0 is scaled by a: over windows from t_0, or
    between a pixel's consecutive events, the loss is lowest near a = 1 (per bin it is lowest at a = 2,
    the overshoot the docstring explains; checked below)."""
    image = sine_scene(0.0, travel=2.0)
    ev = {k: v.to(device) for k, v in esim_events(image, n_fine=800, preroll=1.0).items()}
    times = torch.linspace(0, 1, 17, dtype=torch.float64)
    log0 = torch.log(1e-3 + image(0.0))
    scales = [0.6, 0.8, 0.9, 1.0, 1.1, 1.2, 1.4, 1.7, 2.0]

    def loss(a, win):
        logs = torch.stack([log0 + a * (torch.log(1e-3 + image(t)) - log0) for t in times.tolist()])
        frames = (torch.exp(logs) - 1e-3)[..., None].expand(-1, -1, -1, 3).float().to(device)
        return event_loss(frames, times.float().to(device), ev, 0.0, 1.0, THETA, EventConfig(li_window=win))

    assert 0.9 <= min(scales, key=lambda a: loss(a, window).item()) <= 1.1
    assert min(scales, key=lambda a: loss(a, "interval").item()) >= 1.4


def test_event_pairs_join_consecutive_events_of_a_pixel(device):
    """exposure_pairs: per pixel, each event with the one before it (times normalised to the exposure),
    across interleaved pixels; a pixel's single event pairs with nothing; events outside are dropped."""
    from motiongs.events.loss import exposure_pairs

    t0, t1 = 10.0, 10.5
    x = np.array([3, 1, 3, 2, 3, 1, 4], dtype=np.int32)
    y = np.array([0, 2, 0, 1, 0, 2, 0], dtype=np.int32)
    t = np.array([9.9, 10.1, 10.15, 10.2, 10.3, 10.4, 10.6])
    p = np.array([1, -1, 1, 1, -1, 1, 1], dtype=np.int8)
    pairs = exposure_pairs(EventStream.from_arrays(x, y, t, p, W, H), t0, t1, H, W, device)
    got = sorted(zip(pairs.pixel.tolist(), pairs.t0.tolist(), pairs.t1.tolist(), pairs.polarity.tolist()))
    want = sorted([(2 * W + 1, 0.2, 0.8, 1.0), (3, 0.3, 0.6, -1.0)])  # (1, 2): -1 then +1; (3, 0): +1 then -1
    assert len(got) == len(want)
    for g, e in zip(got, want):
        assert g[0] == e[0] and g[3] == e[3]
        assert g[1] == pytest.approx(e[1], abs=1e-5) and g[2] == pytest.approx(e[2], abs=1e-5)
    # a dict of columns: events off the sensor (a column past W would alias the next row) are left out
    cols = {"x": torch.tensor([W, 0, W, 0], dtype=torch.int32), "y": torch.tensor([0, 1, 0, 1], dtype=torch.int32),
            "t": torch.tensor([0.1, 0.2, 0.3, 0.4]), "p": torch.tensor([1.0, 1.0, 1.0, -1.0])}
    pairs = exposure_pairs({k: v.to(device) for k, v in cols.items()}, 0.0, 1.0, H, W, device)
    assert pairs.pixel.tolist() == [W] and pairs.polarity.tolist() == [-1.0]


def test_event_pairs_fit_a_log_linear_ramp_exactly(device):
    """One pixel whose log-luminance rises linearly by 3.5 thresholds in the exposure fires at k/3.5,
    k = 1..3: the change between consecutive events is one threshold, which the renders (linear in
    log between sub-frames, so interpolated exactly) reproduce; a ramp 1.5x steeper does not."""
    times = torch.linspace(0, 1, 5, dtype=torch.float64)
    t_ev = np.array([1, 2, 3]) / 3.5
    stream = EventStream.from_arrays(np.full(3, 2, np.int32), np.full(3, 1, np.int32), t_ev, np.ones(3, np.int8), W, H)
    cfg = EventConfig(li_window="events", no_event_weight=0.0)  # the pairs alone

    def loss(a):
        log_y = math.log(0.3) + a * 3.5 * THETA * times  # [n]
        img = torch.full((5, H, W, 1), 0.3, dtype=torch.float64)
        img[:, 1, 2, 0] = torch.exp(log_y) - cfg.log_eps
        return event_loss(img.to(device), times.to(device), stream, 0.0, 1.0, THETA, cfg).item()

    assert loss(1.0) < 1e-9 < 1e-4 < loss(1.5)


@pytest.mark.parametrize("window", ["interval", "cumulative", "events"])
def test_loss_gradient_matches_finite_differences(device, rng, window):
    cfg = EventConfig(li_window=window)
    n, h, w = 3, 5, 6
    frames = (0.2 + 0.6 * torch.rand(n, h, w, 3, generator=rng, dtype=torch.float64)).to(device).requires_grad_(True)
    ev = random_events(rng, 200, 0.0, 1.0)
    ev["x"] = ev["x"].clamp(0, w - 1)
    ev["y"] = ev["y"].clamp(0, h - 1)
    ev = {k: v.to(device) for k, v in ev.items()}
    times = torch.tensor([0.0, 0.4, 1.0], dtype=torch.float64, device=device)
    f = lambda fr: event_loss(fr, times, ev, 0.0, 1.0, THETA, cfg)
    assert torch.autograd.gradcheck(f, (frames,), eps=1e-6, atol=1e-6)
    # black renders stay finite (log eps), no events at all is fine
    zero = torch.zeros(n, h, w, 3, dtype=torch.float64, device=device, requires_grad=True)
    event_loss(zero, times, {k: v[:0] for k, v in ev.items()}, 0.0, 1.0, THETA, cfg).backward()
    assert torch.isfinite(zero.grad).all()


def test_luminance_weights():
    rgb = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]])
    torch.testing.assert_close(luminance(rgb), torch.tensor([0.2126, 0.7152, 0.0722, 1.0]))


@pytest.mark.parametrize("s", [2, 4])
def test_renders_are_sampled_where_the_kept_events_were_seen(rng, s):
    """A smooth image at full resolution, block-averaged by s (the SLAM's downscale): sampled by
    at_event_pixels it gives, inside the image, the full-resolution values at the source pixels that
    EventStream.downscaled keeps (bilinear sampling of a plane is exact)."""
    from motiongs.events.loss import at_event_pixels

    h, w = 6 * s, 8 * s
    a, b, c = (float(v) for v in torch.rand(3, generator=rng))
    y, x = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij")
    full = (c + a * x + b * y)[None, :, :, None]  # [1, H, W, 1], a plane of pixel-centre values
    low = full.reshape(1, h // s, s, w // s, s, 1).mean((2, 4))  # [1, H/s, W/s, 1] block means
    stream = EventStream.from_arrays(np.arange(w), np.zeros(w, dtype=np.int64), np.linspace(0, 1, w),
                                     np.ones(w, dtype=np.int8), w, h).downscaled(s, w // s, h // s)
    kept_x = np.arange(w)[(np.arange(w) % s == 0)]  # the source columns whose events survive
    assert np.array_equal(stream.x * s, kept_x)
    assert stream.pixel_offset == (s - 1) / (2 * s)
    sampled = at_event_pixels(low, stream.pixel_offset)
    kept = full[:, ::s, ::s]  # the top-left source pixel of each block
    torch.testing.assert_close(sampled[:, 1:, 1:], kept[:, 1:, 1:], rtol=0, atol=1e-12)
    assert not torch.allclose(low[:, 1:, 1:], kept[:, 1:, 1:])  # the block centre is elsewhere
    assert at_event_pixels(low, 0.0) is low
    with pytest.raises(ValueError, match="offset"):
        at_event_pixels(low, 1.0)


@pytest.mark.parametrize("s", [2, 4])
def test_the_event_camera_sees_what_the_kept_source_pixels_see(rng, device, s):
    """events.pixel_alignment = render: a working-resolution render through slam.exposure.event_camera
    (principal point moved by the downscaled stream's pixel_offset) shows at each pixel what the
    full-resolution render shows at the source pixel whose events downscaled keeps. Both are point
    samples of the same Gaussians (eps2d = 0: no footprint dilation), so they agree to float32; the
    ordinary working render (block-centred) does not."""
    from motiongs.render import rasterization
    from motiongs.slam.exposure import event_camera

    n, (w, h) = 6, (8 * s, 6 * s)
    K_full = torch.tensor([[1.2 * w, 0.0, 0.5 * w], [0.0, 1.2 * w, 0.5 * h], [0.0, 0.0, 1.0]])
    K_work = K_full * torch.tensor([1.0 / s, 1.0 / s, 1.0])[:, None]  # as SLAM scales it
    means = torch.cat([torch.rand(n, 2, generator=rng) - 0.5, 3.0 + torch.rand(n, 1, generator=rng)], 1)
    quats = torch.nn.functional.normalize(torch.randn(n, 4, generator=rng), dim=1)
    scales = 0.15 + 0.2 * torch.rand(n, 3, generator=rng)  # 2-5 working px: no culling decides here
    colors, opac = torch.rand(n, 3, generator=rng), 0.3 + 0.6 * torch.rand(n, generator=rng)
    stream = EventStream.empty(w, h).downscaled(s, w // s, h // s)

    def render(K, width, height):
        out, _, _ = rasterization(*(v.to(device) for v in (means, quats, scales, opac, colors)),
                                  torch.eye(4, device=device)[None], K.to(device)[None], width, height, eps2d=0.0)
        return out[0].cpu()

    kept = render(K_full, w, h)[::s, ::s]  # the top-left source pixel of each block
    seen = render(event_camera(K_work, stream.pixel_offset), w // s, h // s)
    plain = render(K_work, w // s, h // s)
    torch.testing.assert_close(seen, kept, rtol=0, atol=2e-5)
    assert (plain - kept).abs().max() > 100 * (seen - kept).abs().max()


@pytest.mark.parametrize("window", ["interval", "events"])
def test_fitted_gain_makes_the_loss_blind_to_contrast_not_to_motion(device, window):
    """events.li_gain = fitted: the log-linear ramp's events fit a ramp 1.5x (or 0.7x) too steep as well
    as the true one (the per-exposure threshold absorbs the contrast), which the fixed threshold does
    not; a wrong position of the moving texture still costs (the gain does not absorb motion)."""
    times = torch.linspace(0, 1, 5, dtype=torch.float64)
    t_ev = np.array([1, 2, 3]) / 3.5
    stream = EventStream.from_arrays(np.full(3, 2, np.int32), np.full(3, 1, np.int32), t_ev, np.ones(3, np.int8), W, H)
    fixed = EventConfig(li_window="events", no_event_weight=0.0)
    fitted = EventConfig(li_window="events", no_event_weight=0.0, li_gain="fitted")

    def ramp_loss(a, cfg):
        img = torch.full((5, H, W, 1), 0.3, dtype=torch.float64)
        img[:, 1, 2, 0] = torch.exp(math.log(0.3) + a * 3.5 * THETA * times) - cfg.log_eps
        return event_loss(img.to(device), times.to(device), stream, 0.0, 1.0, THETA, cfg).item()

    if window == "events":
        assert ramp_loss(1.5, fixed) > 1e-4 and ramp_loss(0.7, fixed) > 1e-4
        assert max(ramp_loss(a, fitted) for a in (0.7, 1.0, 1.5)) < 1e-9
    cfg = EventConfig(li_window=window, li_gain="fitted")
    ev = {k: v.to(device) for k, v in esim_events(sine_scene(0.0)).items()}
    times9 = torch.linspace(0, 1, 9, dtype=torch.float64)
    loss = lambda s: event_loss(sine_scene(s, times=times9).to(device), times9.float().to(device), ev, 0.0, 1.0,
                                THETA, cfg).item()
    vals = {s: loss(s) for s in (0.0, 1.0, 2.0, -1.0, -2.0)}
    assert vals[0.0] < vals[1.0] < vals[2.0] and vals[0.0] < vals[-1.0] < vals[-2.0]


@pytest.mark.parametrize("window", ["interval", "cumulative", "events"])
def test_fitted_gain_is_the_fixed_loss_at_the_fitted_threshold(device, rng, window):
    """The fitted form equals L_LI at theta / g with g the least-squares gain (float64 oracle below),
    in value and in gradient (g carries no gradient); g is clamped to li_gain_bounds."""
    from motiongs.events.loss import _at_times, exposure_pairs, fitted_gain

    image = sine_scene(0.0)
    ev = {k: v.to(device) for k, v in esim_events(image).items()}
    times = torch.tensor([0.0, 0.3, 0.55, 1.0], dtype=torch.float64, device=device)
    # renders of the scene with a random contrast and noise: the gain to fit is not 1
    a_true = 0.6 + 0.8 * torch.rand((), generator=rng, dtype=torch.float64)
    log0 = torch.log(1e-3 + image(0.0))
    logs = torch.stack([log0 + a_true * (torch.log(1e-3 + image(t)) - log0) for t in times.tolist()])
    frames = (torch.exp(logs)[..., None].expand(-1, -1, -1, 3)
              * (1 + 0.05 * torch.rand(*logs.shape, 3, generator=rng, dtype=torch.float64))).to(device)
    n, h, w = frames.shape[:3]
    cfg = EventConfig(li_window=window, li_gain="fitted", li_gain_bounds=(0.05, 20.0))
    log_y = torch.log(cfg.log_eps + luminance(frames))
    if window == "events":  # the oracle: sum(p c) / sum(c^2) over the pairs
        pairs = exposure_pairs(ev, 0.0, 1.0, h, w, device)
        flat = log_y.reshape(n, h * w)
        c = (_at_times(flat, times, pairs.pixel, pairs.t1) - _at_times(flat, times, pairs.pixel, pairs.t0)) / THETA
        e = pairs.polarity.double()
    else:  # over the bins with events
        sums, counts = event_frames(ev, times, h, w)
        sums, counts = sums.double(), counts.double()
        dl = (log_y[1:] - (log_y[:1] if window == "cumulative" else log_y[:-1])) / THETA
        if window == "cumulative":
            sums, counts = sums.cumsum(0), counts.cumsum(0)
        c, e = dl[counts > 0], sums[counts > 0]
    g = float((e * c).sum() / (c * c).sum())
    assert 0.05 < g < 20.0
    a = frames.clone().requires_grad_(True)
    b = frames.clone().requires_grad_(True)
    got = event_loss(a, times, ev, 0.0, 1.0, THETA, cfg)
    want = event_loss(b, times, ev, 0.0, 1.0, THETA / g, EventConfig(li_window=window))
    got.backward()
    want.backward()
    assert got.item() == pytest.approx(want.item(), rel=1e-9)
    torch.testing.assert_close(a.grad, b.grad, rtol=1e-7, atol=1e-12)
    # the bounds clamp it; no predicted change at all keeps the stated threshold
    assert fitted_gain(e, c, (0.25, 0.5)).item() == pytest.approx(min(max(g, 0.25), 0.5))
    assert fitted_gain(e, 0.0 * c, (0.25, 4.0)).item() == 1.0


# -- reading the renders between sub-frames (events.li_interp) -------------------------------------------

def test_cubic_between_sub_frames_meets_smooth_changes_closer_than_a_line(rng, device):
    """`_at_times`: both forms return the sub-frames at their own times; on eq. 9's equal spacing the
    cubic form is exact for a quadratic in time away from the ends, and follows a texture moving
    about a third of its period per sub-frame several times closer than the linear form."""
    from motiongs.events.loss import _at_times

    n, pixels = 9, 64
    times = torch.linspace(0, 1, n, dtype=torch.float64, device=device)
    pixel = torch.randint(0, pixels, (500,), generator=rng).to(device)
    t = torch.rand(500, generator=rng, dtype=torch.float64).to(device)
    c = torch.randn(3, pixels, generator=rng, dtype=torch.float64).to(device)
    quad = lambda tt, px: c[0, px] + c[1, px] * tt + c[2, px] * tt ** 2
    values = quad(times[:, None], torch.arange(pixels, device=device)[None])  # [n, pixels]
    knot = torch.randint(0, n, (500,), generator=rng).to(device)
    for interp in ("linear", "cubic"):
        torch.testing.assert_close(_at_times(values, times, pixel, times[knot], interp), values[knot, pixel])
    inner = (t > times[1]) & (t < times[-2])
    torch.testing.assert_close(_at_times(values, times, pixel, t, "cubic")[inner], quad(t, pixel)[inner])
    # a sinusoid whose phase moves 1.3 rad per sub-frame (a 3 px stripe period moving 0.63 px)
    phase = 2 * torch.pi * torch.rand(pixels, generator=rng, dtype=torch.float64).to(device)
    wave = lambda tt, px: torch.sin(1.3 * (n - 1) * tt + phase[px])
    values = wave(times[:, None], torch.arange(pixels, device=device)[None])
    err = {i: (_at_times(values, times, pixel, t, i) - wave(t, pixel)).pow(2).mean().sqrt()
           for i in ("linear", "cubic")}
    assert err["cubic"] < 0.5 * err["linear"]


def test_li_interp_cubic_reaches_the_loss_and_its_gradient(device):
    """events.li_interp: the cubic form changes L_LI (between-sub-frame events read differently) and
    gives finite gradients; with two sub-frames there is no neighbour and both forms agree."""
    image = sine_scene(0.0)
    ev = {k: v.to(device) for k, v in esim_events(image).items()}
    out = {}
    for n in (2, 5):
        times = torch.linspace(0, 1, n, dtype=torch.float64)
        frames = sine_scene(0.0, times=times).to(device)
        for interp in ("linear", "cubic"):
            x = frames.clone().requires_grad_(True)
            loss = event_loss(x, times.float().to(device), ev, 0.0, 1.0, THETA, EventConfig(li_interp=interp))
            loss.backward()
            assert torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0
            out[n, interp] = float(loss.detach())
    assert out[2, "linear"] == pytest.approx(out[2, "cubic"])
    assert out[5, "linear"] != pytest.approx(out[5, "cubic"])
