"""The event hash grid against a brute-force float64 oracle: identical event sets, equal statistics."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from motiongs.errors import ConfigError
from motiongs.events import EventGrid, EventStream, associate
from motiongs.slam.config import EventConfig

W, H = 61, 47  # deliberately not multiples of any cell side
T0, T1 = 0.25, 0.75  # exactly representable in float32


def oracle(ev, means, covs, q0, q1, tau, eps, valid=None):
    """All pairs in float64; times compared in float32 exactly as the kernel does."""
    x = ev["x"].double().cpu() + 0.5
    y = ev["y"].double().cpu() + 0.5
    t = ev["t"].float().cpu()
    p = ev["p"].double().cpu()
    mu = means.double().cpu()
    cov = covs.double().cpu()
    a, b, c = cov[:, 0, 0], 0.5 * (cov[:, 0, 1] + cov[:, 1, 0]), cov[:, 1, 1]
    det = a * c - b * b
    dx = x[None, :] - mu[:, :1]  # [N, M]
    dy = y[None, :] - mu[:, 1:]
    q = (c[:, None] * dx * dx - 2 * b[:, None] * dx * dy + a[:, None] * dy * dy) / det[:, None]
    in_t = (t >= torch.tensor(q0, dtype=torch.float32)) & (t <= torch.tensor(q1, dtype=torch.float32))
    ok = (det > 0) & (a > 0) & (c > 0)
    if valid is not None:
        ok &= valid.cpu()
    mask = (q <= tau) & in_t[None, :] & ok[:, None]
    w = mask.double() * p[None, :]
    s_abs = (mask.double() * p.abs()[None, :]).sum(1)
    v = torch.stack([(w * dx).sum(1), (w * dy).sum(1)], 1) / (s_abs[:, None] + eps)
    return mask, q, v


def random_events(rng, m, t_lo=0.0, t_hi=1.0):
    ev = {
        "x": torch.randint(0, W, (m,), generator=rng, dtype=torch.int32),
        "y": torch.randint(0, H, (m,), generator=rng, dtype=torch.int32),
        "t": (t_lo + (t_hi - t_lo) * torch.rand(m, generator=rng, dtype=torch.float64)).float(),
        "p": (torch.randint(0, 2, (m,), generator=rng) * 2 - 1).float(),
    }
    # events exactly on the window ends, and one float32 step outside them
    k = max(m // 20, 1)
    ev["t"][:k] = T0
    ev["t"][k:2 * k] = T1
    ev["t"][2 * k:3 * k] = float(np.nextafter(np.float32(T0), np.float32(-1)))
    ev["t"][3 * k:4 * k] = float(np.nextafter(np.float32(T1), np.float32(2)))
    return ev


def random_gaussians(rng, n):
    """Means on and beyond the image border; std from 0.05 px (tiny) to the image size (huge)."""
    means = torch.rand(n, 2, generator=rng, dtype=torch.float64) * torch.tensor([W + 24.0, H + 24.0]) - 12.0
    log_s = torch.empty(n, 2, dtype=torch.float64).uniform_(np.log(0.05), np.log(60.0), generator=rng)
    s = log_s.exp()
    th = torch.rand(n, generator=rng, dtype=torch.float64) * np.pi
    R = torch.stack([torch.cos(th), -torch.sin(th), torch.sin(th), torch.cos(th)], 1).view(n, 2, 2)
    covs = R @ torch.diag_embed(s * s) @ R.transpose(1, 2)
    covs[0] = torch.tensor([[4.0, 2.0], [2.0, 1.0]])  # singular: no events
    return means.float(), covs.float()


def drop_borderline(ev, means, covs, tau):
    """Remove events whose gate decision is within float rounding of tau for some Gaussian, so the
    set is well defined in float32 and the comparison can demand identical sets."""
    _, q, _ = oracle(ev, means, covs, -1e9, 1e9, tau, 0.0)
    close = ((q - tau).abs() <= 1e-4 * tau).any(0)
    keep = ~close
    return {k: v[keep] for k, v in ev.items()}


def to(ev, device):
    return {k: v.to(device) for k, v in ev.items()}


def check(stats, mask, v_ref):
    assert torch.equal(stats.count.cpu().long(), mask.sum(1)), "associated event sets differ from brute force"
    assert torch.isfinite(stats.v).all() and torch.isfinite(stats.phi).all()
    torch.testing.assert_close(stats.v.cpu().double(), v_ref, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(stats.nu.cpu().double(), v_ref.norm(dim=1), rtol=1e-4, atol=1e-4)
    has = v_ref.norm(dim=1) > 1e-3
    phi_ref = torch.atan2(v_ref[:, 1], v_ref[:, 0])
    dphi = torch.remainder(stats.phi.cpu().double() - phi_ref + np.pi, 2 * np.pi) - np.pi
    assert dphi[has].abs().max() < 1e-3 if has.any() else True


@pytest.mark.parametrize("levels,cell", [(5, 4), (1, 4), (3, 1), (2, 9)])
@pytest.mark.parametrize("tau", [9.0, 4.0, 16.0])
def test_query_matches_brute_force(device, rng, levels, cell, tau):
    cfg = dataclasses.replace(EventConfig(), grid_levels=levels, grid_base_cell=cell)
    ev = random_events(rng, 3000)
    means, covs = random_gaussians(rng, 300)
    ev = drop_borderline(ev, means, covs, tau)
    valid = torch.rand(300, generator=rng) > 0.1
    stats = associate(to(ev, device), means.to(device), covs.to(device), T0, T1, tau, cfg=cfg,
                      valid=valid.to(device), width=W, height=H)
    assert stats.v.device.type == device.type
    mask, _, v_ref = oracle(ev, means, covs, T0, T1, tau, cfg.eps, valid)
    assert mask.sum() > 1000  # the test exercises many associations
    assert stats.count[0] == 0  # singular covariance
    check(stats, mask, v_ref)


def test_grid_queried_twice_and_subwindow(device, rng):
    cfg = EventConfig()
    ev = random_events(rng, 4000)
    means, covs = random_gaussians(rng, 200)
    ev = drop_borderline(ev, means, covs, cfg.tau)
    grid = EventGrid(to(ev, device), T0, T1, cfg=cfg, width=W, height=H)
    for q0, q1 in [(T0, T1), (0.375, 0.5), (0.3, 0.3), (0.5, 0.4), (0.0, 0.3), (0.7, 2.0)]:
        stats = grid.query(means.to(device), covs.to(device), cfg.tau, eps=cfg.eps, t0=q0, t1=q1)
        mask, _, v_ref = oracle(ev, means, covs, max(q0, T0), min(q1, T1), cfg.tau, cfg.eps)
        check(stats, mask, v_ref)


def test_window_end_events_are_included(device):
    cfg = EventConfig()
    ev = {"x": torch.tensor([10, 10, 10, 10], dtype=torch.int32), "y": torch.tensor([5, 5, 5, 5], dtype=torch.int32),
          "t": torch.tensor([T0, T1, np.nextafter(np.float32(T0), np.float32(-1)),
                             np.nextafter(np.float32(T1), np.float32(2))], dtype=torch.float32),
          "p": torch.tensor([1.0, 1.0, 1.0, 1.0])}
    means = torch.tensor([[10.5, 6.5]], device=device)  # events sit 1 px above, at (10.5, 5.5)
    covs = torch.eye(2, device=device)[None]
    stats = associate(to(ev, device), means, covs, T0, T1, cfg=cfg, width=W, height=H)
    assert stats.count.item() == 2
    torch.testing.assert_close(stats.v.cpu(), torch.tensor([[0.0, -2.0 / (2.0 + cfg.eps)]]))


def test_empty_window_and_no_events(device, rng):
    cfg = EventConfig()
    means, covs = random_gaussians(rng, 50)
    ev = random_events(rng, 500, t_lo=2.0, t_hi=3.0)  # all after the window (bar the boundary ones)
    ev = {k: v[4 * 25:] for k, v in ev.items()}
    for e in (ev, {k: v[:0] for k, v in ev.items()}):
        stats = associate(to(e, device), means.to(device), covs.to(device), T0, T1, cfg=cfg, width=W, height=H)
        assert (stats.count == 0).all()
        assert (stats.v == 0).all() and (stats.nu == 0).all() and (stats.phi == 0).all()
    stats = associate(to(ev, device), means[:0].to(device), covs[:0].to(device), T0, T1, cfg=cfg, width=W, height=H)
    assert stats.v.shape == (0, 2)


def test_non_finite_gaussians_get_nothing(device, rng):
    cfg = EventConfig()
    ev = random_events(rng, 2000)
    means = torch.tensor([[float("nan"), 5.0], [10.0, float("inf")], [20.0, 20.0], [20.0, 20.0]], device=device)
    covs = torch.eye(2, device=device).repeat(4, 1, 1) * 100
    covs[2, 0, 0] = float("nan")
    covs[3] = -covs[3]  # negative definite
    stats = associate(to(ev, device), means, covs, T0, T1, cfg=cfg, width=W, height=H)
    assert (stats.count == 0).all() and torch.isfinite(stats.v).all() and torch.isfinite(stats.phi).all()


def test_event_stream_input_absolute_times(device, rng):
    """An EventStream is sliced and re-based at t0, so late timestamps keep microsecond resolution."""
    cfg = EventConfig()
    ev = random_events(rng, 3000)
    means, covs = random_gaussians(rng, 100)
    ev = drop_borderline(ev, means, covs, cfg.tau)
    base = 5000.0  # seconds into a recording
    t_abs = np.sort(base + ev["t"].double().numpy())
    order = np.argsort(base + ev["t"].double().numpy(), kind="stable")
    stream = EventStream(ev["x"].numpy()[order], ev["y"].numpy()[order], t_abs,
                         ev["p"].numpy()[order].astype(np.int8), W, H)
    stats = associate(stream, means.to(device), covs.to(device), base + T0, base + T1, cfg=cfg)
    ref = {k: v[torch.from_numpy(order)] for k, v in ev.items()}
    mask, _, v_ref = oracle(ref, means, covs, T0, T1, cfg.tau, cfg.eps)
    check(stats, mask, v_ref)


def test_events_outside_sensor_are_ignored(device):
    cfg = EventConfig()
    ev = {"x": torch.tensor([3, W, -1], dtype=torch.int32), "y": torch.tensor([3, 3, 3], dtype=torch.int32),
          "t": torch.full((3,), 0.5), "p": torch.ones(3)}
    means = torch.tensor([[3.5, 3.5], [W + 0.5, 3.5], [-0.5, 3.5]], device=device)
    covs = torch.eye(2, device=device).expand(3, 2, 2).contiguous()
    stats = associate(to(ev, device), means, covs, T0, T1, cfg=cfg, width=W, height=H)
    assert stats.count.tolist() == [1, 0, 0]


def test_bad_config_and_window(device):
    means, covs = torch.zeros(1, 2, device=device), torch.eye(2, device=device)[None]
    ev = {"x": torch.zeros(1, dtype=torch.int32), "y": torch.zeros(1, dtype=torch.int32),
          "t": torch.zeros(1), "p": torch.ones(1)}
    with pytest.raises(ConfigError):
        associate(ev, means, covs, 0.0, 1.0, cfg=dataclasses.replace(EventConfig(), grid_levels=0))
    with pytest.raises(ValueError):
        associate(ev, means, covs, 1.0, 0.0, cfg=EventConfig())


ECD = Path(__file__).resolve().parents[2] / "shared" / "data" / "ecd_shapes_first0.79s_events" / "events.txt"


@pytest.mark.skipif(not ECD.is_file(), reason="real ECD recording not present")
def test_real_events_match_brute_force(device, rng):
    """Real DAVIS240C events (clustered on edges, repeated timestamps), windows of 30 ms."""
    cfg = EventConfig()
    t, x, y, p = np.loadtxt(ECD, unpack=True)
    for t0 in (0.1, 0.5):
        sel = (t >= t0 - 0.01) & (t <= t0 + 0.04)
        ev = {"x": torch.from_numpy(x[sel]).int(), "y": torch.from_numpy(y[sel]).int(),
              "t": torch.from_numpy(t[sel] - t0).float(), "p": torch.from_numpy(p[sel] * 2 - 1).float()}
        n = 400
        means = torch.rand(n, 2, generator=rng) * torch.tensor([240.0, 180.0])
        s = torch.empty(n, 2).uniform_(0.5, 8.0, generator=rng)
        covs = torch.diag_embed(s * s)
        covs[:, 0, 1] = covs[:, 1, 0] = 0.5 * s[:, 0] * s[:, 1] * (torch.rand(n, generator=rng) * 2 - 1)
        ev = drop_borderline(ev, means, covs, cfg.tau)
        stats = associate(to(ev, device), means.to(device), covs.to(device), 0.0, 0.03, cfg=cfg, width=240, height=180)
        mask, _, v_ref = oracle(ev, means, covs, 0.0, 0.03, cfg.tau, cfg.eps)
        assert mask.sum() > 500
        check(stats, mask, v_ref)
