"""Motion statistics of moving bars, the motion-aligned prior (eq. 5), L_shape (eq. 6), the blur addend."""

import dataclasses
import math

import pytest
import torch

from motiongs.events import MotionStats, associate, blur_covariance_addend, shape_loss, spatial_prior
from motiongs.events.modulation import minor_variance
from motiongs.slam.config import EventConfig

S = 128  # image side
BAR_W = 40.0  # bar width, pixels
EXPOSURE = 0.02  # seconds


def bar_events(direction, centre, width, travel, bright, n_per_crossing=2):
    """Events of a bar (a strip of ``width`` across ``direction``) moving ``travel`` pixels along
    ``direction`` during [0, EXPOSURE]: one burst where an edge crosses a pixel centre, at the crossing
    time. Bright bar: the leading edge brightens (+1), the trailing edge darkens (-1); dark bar: opposite."""
    ys, xs = torch.meshgrid(torch.arange(S, dtype=torch.float64), torch.arange(S, dtype=torch.float64), indexing="ij")
    s = (xs + 0.5 - centre[0]) * direction[0] + (ys + 0.5 - centre[1]) * direction[1]  # along the motion
    xs_all, ys_all, ts, ps = [], [], [], []
    for edge_offset, pol in ((width / 2, 1.0), (-width / 2, -1.0)):  # leading, trailing
        frac = (s - edge_offset) / travel  # the edge reaches the pixel at this fraction of the exposure
        hit = (frac >= 0) & (frac <= 1)
        for _ in range(n_per_crossing):
            xs_all.append(xs[hit])
            ys_all.append(ys[hit])
            ts.append(frac[hit] * EXPOSURE)
            ps.append(torch.full_like(frac[hit], pol if bright else -pol))
    t = torch.cat(ts)
    order = torch.argsort(t)
    return {"x": torch.cat(xs_all)[order].int(), "y": torch.cat(ys_all)[order].int(), "t": t[order].float(),
            "p": torch.cat(ps)[order].float()}


def axis_error_deg(phi, alpha):
    """Angle between two axes (mod pi), degrees."""
    d = torch.remainder(phi - alpha + math.pi / 2, math.pi) - math.pi / 2
    return d.abs() * 180 / math.pi


@pytest.mark.parametrize("bright", [True, False])
def test_moving_bar_direction_and_speed(device, rng, bright):
    cfg = EventConfig()
    alpha = float(torch.rand((), generator=rng) * 2 * math.pi)
    n = torch.tensor([math.cos(alpha), math.sin(alpha)], dtype=torch.float64)
    c0 = torch.tensor([S / 2, S / 2], dtype=torch.float64) + torch.rand(2, generator=rng, dtype=torch.float64)
    # Gaussians where the map puts them at the start of the exposure: on the leading edge, on the
    # trailing edge (sigma 6: their 3-sigma gate sees one edge only), and one covering the whole bar.
    # Travels of >= 8 px: below ~6 px the pixel grid clipped by the round gate biases phi by up to
    # 0.25 px / (travel / 2) (23 degrees at 3 px for sigma 4; see docs/method.md)
    means = torch.stack([c0 + n * BAR_W / 2, c0 - n * BAR_W / 2, c0]).float().to(device)
    covs = torch.stack([36 * torch.eye(2), 36 * torch.eye(2), 169 * torch.eye(2)]).float().to(device)
    sign = 1.0 if bright else -1.0
    nus = []
    for travel in (8.0, 12.0, 16.0):
        ev = bar_events(n, c0, BAR_W, travel, bright)
        ev = {k: v.to(device) for k, v in ev.items()}
        st = associate(ev, means, covs, 0.0, EXPOSURE, cfg=cfg, width=S, height=S)
        # the same edge Gaussian projected at MID-exposure sees its events spread symmetrically: v ~ 0
        mid = associate(ev, means[:1] + (n * travel / 2).float().to(device), covs[:1], 0.0, EXPOSURE, cfg=cfg,
                        width=S, height=S)
        assert mid.nu.item() < 0.1 * travel, "mid-exposure projection should not measure the motion"
        assert (st.count > 20).all()
        assert (axis_error_deg(st.phi.cpu().double(), alpha) < 10).all(), st.phi
        along = st.v.cpu().double() @ n
        # the edge Gaussians see one polarity: v = p * (mean displacement of the edge) along n
        assert along[0] * sign > 0 and along[1] * sign < 0
        # the whole-bar Gaussian sees a dipole: + and - events a bar width apart, v = +-w/2 along n
        assert along[2] * sign > 0
        assert abs(st.nu[2].item() - BAR_W / 2) < 0.1 * BAR_W / 2
        # an edge's events spread over [0, travel] ahead of it: nu ~ travel / 2 (the round gate weights
        # the far end a little less), up to the pixel grid (events sit on pixel centres)
        assert 0.4 * travel - 0.3 < st.nu[0].item() < 0.5 * travel + 0.3
        nus.append(st.nu.cpu())
    nus = torch.stack(nus)  # [speed, gaussian]
    assert (nus[1:, :2] > nus[:-1, :2]).all(), "nu of the edge Gaussians must grow with speed"


def _stats(phi, nu):
    return MotionStats(torch.stack([nu * torch.cos(phi), nu * torch.sin(phi)], -1), nu, phi,
                       torch.ones_like(nu, dtype=torch.int32))


def _random_covs(rng, n):
    A = torch.randn(n, 2, 2, generator=rng, dtype=torch.float64) * 3
    return A @ A.transpose(1, 2) + 0.1 * torch.eye(2, dtype=torch.float64)


@pytest.mark.parametrize("mode", ["minor_axis", "fixed"])
def test_prior_stretches_along_motion(device, rng, mode):
    cfg = dataclasses.replace(EventConfig(), sigma_perp_mode=mode, sigma_perp=1.5)
    n = 64
    phi = (torch.rand(n, generator=rng, dtype=torch.float64) * 2 - 1) * math.pi
    nu = torch.rand(n, generator=rng, dtype=torch.float64) * 30
    covs = _random_covs(rng, n)
    prior = spatial_prior(_stats(phi, nu), covs, cfg)
    evals, evecs = torch.linalg.eigh(prior)  # ascending
    s2 = minor_variance(covs) if mode == "minor_axis" else torch.full((n,), 1.5**2, dtype=torch.float64)
    torch.testing.assert_close(s2, torch.linalg.eigvalsh(covs)[:, 0] if mode == "minor_axis" else s2)
    kappa = 1 + cfg.beta * nu
    torch.testing.assert_close(evals[:, 0], s2)
    torch.testing.assert_close(evals[:, 1], kappa**2 * s2)
    assert (axis_error_deg(torch.atan2(evecs[:, 1, 1], evecs[:, 0, 1]), phi) < 1e-4).all()  # major axis = phi
    # only the axis matters: phi + pi gives the same prior; no motion gives an isotropic prior
    torch.testing.assert_close(spatial_prior(_stats(phi + math.pi, nu), covs, cfg), prior)
    iso = spatial_prior(_stats(phi, torch.zeros_like(nu)), covs, cfg)
    torch.testing.assert_close(iso, s2[:, None, None] * torch.eye(2, dtype=torch.float64).expand(n, 2, 2))


def test_minor_variance_elongated():
    covs = torch.tensor([[[1e6, 0.0], [0.0, 1e-4]], [[2.0, 1.0], [1.0, 2.0]], [[0.0, 0.0], [0.0, 0.0]]],
                        dtype=torch.float64)
    torch.testing.assert_close(minor_variance(covs), torch.tensor([1e-4, 1.0, 0.0], dtype=torch.float64))


def test_shape_loss_value_and_gradient(rng):
    n = 12
    cfg = EventConfig()
    covs = _random_covs(rng, n)
    stats = _stats(torch.rand(n, generator=rng, dtype=torch.float64) * 6, torch.rand(n, generator=rng) * 20)
    prior = spatial_prior(stats, covs, cfg)
    visible = torch.rand(n, generator=rng) > 0.3
    visible[0] = True
    hat = (covs + 0.3 * torch.randn(n, 2, 2, generator=rng, dtype=torch.float64)).requires_grad_(True)
    loss = shape_loss(hat, prior, visible)
    ref = sum(((hat[j] - prior[j]) ** 2).sum() for j in range(n) if visible[j]) / visible.sum()
    torch.testing.assert_close(loss, ref)
    assert torch.autograd.gradcheck(lambda h: shape_loss(h, prior, visible), (hat,))
    (g,) = torch.autograd.grad(loss, hat)
    assert (g[~visible] == 0).all() and (g[visible] != 0).any()
    # batched over cameras, and nothing visible
    torch.testing.assert_close(shape_loss(hat[None].expand(3, -1, -1, -1), prior[None].expand(3, -1, -1, -1),
                                          visible[None].expand(3, -1)), loss)
    z = shape_loss(hat, prior, torch.zeros(n, dtype=torch.bool))
    z.backward()
    assert z.item() == 0 and torch.isfinite(hat.grad).all()


def test_blur_addend_psd_bounded_along_motion(rng):
    cfg = EventConfig()
    n = 200
    phi = torch.rand(n, generator=rng, dtype=torch.float64) * 2 * math.pi
    nu = torch.rand(n, generator=rng, dtype=torch.float64) ** 3 * 1000  # includes absurd speeds
    covs = _random_covs(rng, n) * 10
    stats = _stats(phi, nu)
    add = blur_covariance_addend(stats, covs, cfg)
    evals, evecs = torch.linalg.eigh(add)
    assert (evals[:, 0].abs() < 1e-9 * (1 + evals[:, 1])).all()  # rank one, PSD
    assert (evals[:, 1] >= 0).all() and (evals[:, 1] <= cfg.max_blur_var * (1 + 1e-12)).all()
    big = evals[:, 1] > 1e-9
    assert (axis_error_deg(torch.atan2(evecs[big, 1, 1], evecs[big, 0, 1]), phi[big]) < 1e-4).all()
    # small motion: exactly the motion part of the prior, (kappa^2 - 1) sigma_perp^2
    small, covs_s = _stats(phi, torch.full_like(nu, 0.1)), covs / 100
    prior = spatial_prior(small, covs_s, cfg)
    motion_part = prior - minor_variance(covs_s)[:, None, None] * torch.eye(2, dtype=torch.float64)
    assert motion_part.abs().max() < 0.02 * cfg.max_blur_var  # where tanh(x) = x (1 - x^2 / 3 ...)
    torch.testing.assert_close(blur_covariance_addend(small, covs_s, cfg), motion_part, rtol=1e-3, atol=1e-9)
    # more sub-frames leave less streak per sub-frame; no motion, no addend
    tr = lambda a: a.diagonal(dim1=-2, dim2=-1).sum(-1)
    assert (tr(blur_covariance_addend(stats, covs, cfg, n_subframes=9)) <= tr(add) + 1e-12).all()
    assert (blur_covariance_addend(_stats(phi, torch.zeros_like(nu)), covs, cfg) == 0).all()
    # monotone in nu
    order = torch.argsort(nu)
    t = tr(blur_covariance_addend(_stats(torch.zeros_like(nu), nu[order]), covs[:1].expand(n, 2, 2), cfg))
    assert (t[1:] >= t[:-1]).all()
