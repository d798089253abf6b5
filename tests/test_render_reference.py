"""The dense torch reference itself: SH basis, projection and the literal per-pixel blending loop."""

import math

import numpy as np
import pytest
import torch

from motiongs import reference
from motiongs.errors import ConfigError
from motiongs.sh import num_sh_bases, sh_basis


def test_sh_basis_is_orthonormal():
    # Products of basis functions are polynomials of degree <= 6 on the sphere: Gauss-Legendre in
    # cos(theta) times a uniform grid in phi integrates them exactly.
    nodes, weights = np.polynomial.legendre.leggauss(8)
    phi = torch.arange(16, dtype=torch.float64) * (2 * math.pi / 16)
    ct = torch.tensor(nodes)
    st = torch.sqrt(1 - ct**2)
    dirs = torch.stack(
        [st[:, None] * torch.cos(phi), st[:, None] * torch.sin(phi), ct[:, None].expand(-1, 16)], dim=-1
    ).reshape(-1, 3)
    w = (torch.tensor(weights)[:, None] * (2 * math.pi / 16)).expand(-1, 16).reshape(-1)
    basis = sh_basis(3, dirs)  # [P, 16]
    gram = (basis * w[:, None]).T @ basis
    assert basis.shape[1] == num_sh_bases(3)
    torch.testing.assert_close(gram, torch.eye(16, dtype=torch.float64), atol=1e-12, rtol=0)


def _scene(rng, n, c, dt=torch.float64):
    means = torch.randn(n, 3, generator=rng, dtype=dt) * 0.6
    means[:, 2] += 3.0
    quats = torch.randn(n, 4, generator=rng, dtype=dt)
    scales = torch.rand(n, 3, generator=rng, dtype=dt) * 0.25 + 0.02
    opac = torch.rand(n, generator=rng, dtype=dt)
    colors = torch.rand(n, 3, generator=rng, dtype=dt)
    viewmats = torch.eye(4, dtype=dt).repeat(c, 1, 1)
    viewmats[:, :3, 3] = torch.randn(c, 3, generator=rng, dtype=dt) * 0.05
    Ks = torch.tensor([[18.0, 0, 6.5], [0, 18.0, 5.0], [0, 0, 1]], dtype=dt).repeat(c, 1, 1)
    return means, quats, scales, opac, colors, viewmats, Ks


def _literal_loop(means2d, conics, opac, colors, depths, radii, w, h):
    """The image model exactly as worded in DESIGN section 3, one pixel at a time."""
    n_cams, n = depths.shape
    out = torch.zeros(n_cams, h, w, colors.shape[-1], dtype=torch.float64)
    alpha_out = torch.zeros(n_cams, h, w, 1, dtype=torch.float64)
    for ci in range(n_cams):
        order = sorted(range(n), key=lambda i: (float(depths[ci, i]), i))
        for py in range(h):
            for px in range(w):
                t = 1.0
                for i in order:
                    if radii[ci, i].max() <= 0:
                        continue
                    dx = px + 0.5 - float(means2d[ci, i, 0])
                    dy = py + 0.5 - float(means2d[ci, i, 1])
                    a, b, c = (float(v) for v in conics[ci, i])
                    q = a * dx * dx + 2 * b * dx * dy + c * dy * dy
                    if q < 0:
                        continue
                    alpha = min(0.999, float(opac[i]) * math.exp(-q / 2))
                    if alpha < 1 / 255:
                        continue
                    if t * (1 - alpha) <= 1e-4:
                        break
                    out[ci, py, px] += alpha * t * colors[ci, i]
                    t *= 1 - alpha
                alpha_out[ci, py, px, 0] = 1 - t
    return out, alpha_out


@pytest.mark.parametrize("opacity_scale", [1.0, 40.0])  # 40: opaque stacks that saturate T
def test_dense_blend_matches_literal_loop(rng, opacity_scale):
    means, quats, scales, opac, colors, viewmats, Ks = _scene(rng, 12, 2)
    opac = (opac * opacity_scale).clamp_max(1.0)
    scales = scales * (3.0 if opacity_scale > 1 else 1.0)
    w, h = 13, 10
    renders, alphas, meta = reference.rasterization(means, quats, scales, opac, colors, viewmats, Ks, w, h)
    cols = colors[None].expand(2, -1, -1)
    want, want_alpha = _literal_loop(meta["means2d"], meta["conics"], opac, cols, meta["depths"], meta["radii"], w, h)
    torch.testing.assert_close(renders, want, atol=1e-12, rtol=0)
    torch.testing.assert_close(alphas, want_alpha, atol=1e-12, rtol=0)
    if opacity_scale > 1:
        assert (alphas > 1 - 1e-3).any()  # the saturation branch was exercised


def test_projection_of_a_point_on_the_axis(rng):
    # A round Gaussian of std s at depth z on the optical axis: 2D std f s / z, centred at (cx, cy).
    means = torch.tensor([[0.0, 0.0, 2.0]], dtype=torch.float64)
    s, f = 0.1, 50.0
    Ks = torch.tensor([[[f, 0, 8.0], [0, f, 6.0], [0, 0, 1]]], dtype=torch.float64)
    out = reference.project(
        means[None], (s * s * torch.eye(3, dtype=torch.float64))[None, None], Ks, 16, 12, 0.01, 1e10, 0.3
    )
    means2d, covars2d, conics, depths, radii = out
    torch.testing.assert_close(means2d[0, 0], torch.tensor([8.0, 6.0], dtype=torch.float64))
    var = (f * s / 2.0) ** 2
    torch.testing.assert_close(covars2d[0, 0], var * torch.eye(2, dtype=torch.float64))
    torch.testing.assert_close(conics[0, 0], torch.tensor([1 / (var + 0.3), 0, 1 / (var + 0.3)], dtype=torch.float64))
    assert radii[0, 0].tolist() == [math.ceil(3.33 * math.sqrt(var + 0.3))] * 2
    assert depths[0, 0] == 2.0


def test_bad_options_are_config_errors(rng):
    args = _scene(rng, 3, 1)
    with pytest.raises(ConfigError, match="render_mode"):
        reference.rasterization(*args, 8, 8, render_mode="rgb")
    with pytest.raises(ConfigError, match="sh_degree"):
        reference.rasterization(*args[:4], torch.zeros(3, 16, 3, dtype=torch.float64), *args[5:], 8, 8, sh_degree=4)
