"""The Warp tile rasterizer against the dense float64 reference: forward, meta and every gradient."""

import math

import pytest
import torch
from test_render_common import assert_grad_close, call, compare, random_scene, small_poses

from motiongs import reference, render, warp_bridge
from motiongs.sh import colors_from_sh

ALL = ("means", "quats", "scales", "opacities", "colors", "viewmats")


@pytest.mark.parametrize("n_cams", [1, 3])
@pytest.mark.parametrize("render_mode", ["RGB", "D", "ED", "RGB+D", "RGB+ED"])
def test_modes_and_cameras(rng, device, n_cams, render_mode):
    w, h = 33, 17
    scene = random_scene(rng, 40, n_cams, w, h, device)
    compare(rng, scene, w, h, ALL, render_mode=render_mode)


@pytest.mark.parametrize("sh_degree", [0, 1, 2, 3])
def test_sh_degrees(rng, device, sh_degree):
    w, h = 24, 20
    scene = random_scene(rng, 30, 2, w, h, device, sh_degree=sh_degree)
    compare(rng, scene, w, h, ALL, sh_degree=sh_degree)


@pytest.mark.parametrize("render_mode", ["RGB", "RGB+ED"])
def test_backgrounds_and_covars2d_add(rng, device, render_mode):
    w, h = 30, 18
    scene = random_scene(rng, 40, 3, w, h, device)
    a = torch.randn(3, 40, 2, 2, generator=rng, dtype=torch.float64)
    scene["covars2d_add"] = (a @ a.transpose(-1, -2)).to(device)  # positive semi-definite stretch
    bg = torch.rand(3, 3, generator=rng, dtype=torch.float64).to(device)
    compare(rng, scene, w, h, ALL + ("covars2d_add",), backgrounds=bg, render_mode=render_mode)


@pytest.mark.parametrize("render_mode", ["RGB", "RGB+ED"])
def test_covars2d_add_conserving_energy(rng, device, render_mode):
    w, h = 27, 19
    scene = random_scene(rng, 40, 2, w, h, device)
    a = torch.randn(2, 40, 2, 2, generator=rng, dtype=torch.float64)
    scene["covars2d_add"] = (a @ a.transpose(-1, -2)).to(device)
    compare(rng, scene, w, h, ALL + ("covars2d_add",), render_mode=render_mode, conserve_add_energy=True)


def test_add_compensation_keeps_a_footprints_integral(device):
    """One Gaussian alone (its alpha is its kernel: nothing to blend) sums over the image to its kernel's
    integral where alpha >= 1/255: 2 pi sqrt(det S) (o - 1/255) for opacity o and covariance S (eps2d in).
    With conserve_add_energy the widened footprint S + A keeps the sharp one's integral, o sqrt(det S)
    (its opacity o sqrt(det S / det(S + A))); with the opacity kept ("peak") it grows with sqrt(det)."""
    w, h = 64, 48
    f64 = dict(dtype=torch.float64, device=device)
    means = torch.tensor([[0.0, 0.0, 2.0]], **f64)
    quats = torch.tensor([[1.0, 0.0, 0.0, 0.0]], **f64)
    scales = torch.tensor([[0.06, 0.06, 0.06]], **f64)  # 3 px at f / z = 50
    o, colors = 0.9, torch.ones(1, 3, **f64)
    viewmats = torch.eye(4, **f64)[None]
    Ks = torch.tensor([[[100.0, 0, 32.0], [0, 100.0, 24.0], [0, 0, 1]]], **f64)
    add = torch.tensor([[[[12.0, 3.0], [3.0, 5.0]]]], **f64)  # [1, 1, 2, 2], px^2
    sums = {}
    for name, a, conserve in (("sharp", None, False), ("peak", add, False), ("conserve", add, True)):
        _, alphas, _ = render.rasterization(means, quats, scales, torch.tensor([o], **f64), colors, viewmats, Ks,
                                            w, h, covars2d_add=a, conserve_add_energy=conserve)
        sums[name] = alphas.double().sum().item()
    s_sharp = (9.0 + 0.3) * torch.eye(2, **f64)  # (50 * 0.06)^2 px^2 + eps2d
    root_sharp, root_wide = (torch.linalg.det(m).sqrt().item() for m in (s_sharp, s_sharp + add[0, 0]))
    gain = root_wide / root_sharp
    assert gain > 1.8  # the addend matters at this size
    integral = lambda root, opacity: 2 * math.pi * root * (opacity - 1 / 255)
    assert sums["sharp"] == pytest.approx(integral(root_sharp, o), rel=2e-3)
    assert sums["peak"] == pytest.approx(integral(root_wide, o), rel=2e-3)
    assert sums["conserve"] == pytest.approx(integral(root_wide, o / gain), rel=2e-3)
    assert sums["conserve"] == pytest.approx(sums["sharp"], rel=0.01)  # (less only by the 1/255 cut)


def test_covars_replace_quats_and_scales(rng, device):
    w, h = 21, 21
    scene = random_scene(rng, 30, 2, w, h, device)
    scene["covars"] = reference.quat_scale_to_covar(scene.pop("quats"), scene.pop("scales"))
    compare(rng, scene, w, h, ("means", "covars", "opacities", "colors", "viewmats"))


@pytest.mark.parametrize("tile_size", [4, 8, 16])
def test_tile_sizes(rng, device, tile_size):
    w, h = 19, 13
    scene = random_scene(rng, 30, 2, w, h, device)
    compare(rng, scene, w, h, ALL, tile_size=tile_size)


def test_float32_inputs_keep_their_dtype(rng, device):
    w, h = 16, 16
    scene = {k: v.float() for k, v in random_scene(rng, 20, 1, w, h, device).items()}
    for k in ALL:
        scene[k].requires_grad_()
    renders, alphas, meta = call(render.rasterization, scene, w, h)
    renders.sum().backward()
    assert renders.dtype == torch.float32 and renders.device == scene["means"].device
    assert all(scene[k].grad is not None and scene[k].grad.dtype == torch.float32 for k in ALL)


def test_tile_exact_binning_changes_nothing_but_the_lists(rng, device, monkeypatch):
    w, h = 40, 24
    scene = random_scene(rng, 60, 2, w, h, device)
    scene["scales"][:, 0] *= 6.0  # elongated Gaussians: their boxes hold many tiles they never reach
    scene["opacities"][:20] *= 0.05  # faint ones reach alpha >= 1/255 only near their centre
    results = []
    for exact in (False, True):
        monkeypatch.setattr(render, "TILE_EXACT", exact)
        leaves = {k: v.clone().requires_grad_(k in ALL) for k, v in scene.items()}
        renders, alphas, meta = call(render.rasterization, leaves, w, h, tile_size=8)
        (renders.sum() + alphas.sum()).backward()
        p = reference.prepare(*(leaves[k].detach() for k in ("means", "quats", "scales", "opacities", "colors",
                                                            "viewmats", "Ks")), w, h)
        means_c, covars_c = reference.world_to_camera(p.means, p.covars, p.viewmats)
        m2, _, con, d, r = render._Project.apply(means_c.float().contiguous(), covars_c.float().contiguous(),
                                                 p.Ks.float().contiguous(), None, w, h, 0.01, 1e10, 0.3)
        ops = p.opacities.float()[None].expand(2, -1).contiguous()
        with warp_bridge.scoped(m2):  # Warp on torch's stream, as inside rasterization()
            _, ids = render._bin(m2, con, ops, r, d, 8, 5, 3)
        results.append((renders.detach(), alphas.detach(), {k: leaves[k].grad for k in ALL}, ids.numel()))
    (r0, a0, g0, n0), (r1, a1, g1, n1) = results
    assert n1 < n0  # shorter lists
    torch.testing.assert_close(r1, r0, atol=1e-7, rtol=0)
    torch.testing.assert_close(a1, a0, atol=1e-7, rtol=0)
    # On the CPU the backward's float32 sums run in one fixed order, so the shorter lists change them by
    # rounding only. On CUDA the per-Gaussian sums are atomics whose order varies from run to run: on an
    # H200 the same comparison differed by up to 2.4e-6 of the largest gradient (3 runs), so the bound
    # there is 2e-5 of it; the agreement with the float64 oracle is checked elsewhere at 1e-3.
    rel = 1e-6 if device.type == "cpu" else 2e-5
    for k in ALL:
        torch.testing.assert_close(g1[k], g0[k], atol=rel * g0[k].abs().max().item(), rtol=0)


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_preprocessing_kernels_match_torch(rng, device, degree):
    """Warp covariance and SH kernels (and their generated adjoints) against the float64 torch versions."""
    n, c = 50, 3
    quats = torch.randn(n, 4, generator=rng, dtype=torch.float64).to(device).requires_grad_()
    scales = torch.rand(n, 3, generator=rng, dtype=torch.float64).to(device).requires_grad_()
    means = torch.randn(n, 3, generator=rng, dtype=torch.float64).to(device).requires_grad_()
    coeffs = torch.randn(n, 16, 3, generator=rng, dtype=torch.float64).to(device).requires_grad_()
    viewmats = small_poses(rng, c).to(device).requires_grad_()
    w_cov = torch.randn(n, 3, 3, generator=rng, dtype=torch.float64).to(device)
    w_col = torch.randn(c, n, 3, generator=rng, dtype=torch.float64).to(device)
    outs = []
    for cov_fn, sh_fn in ((render._covariance, render._sh_colors), (reference.quat_scale_to_covar, colors_from_sh)):
        cov = cov_fn(quats, scales)
        col = sh_fn(degree, means, coeffs, viewmats)
        loss = (cov.double() * w_cov).sum() + (col.double() * w_col).sum()
        leaves = [quats, scales, means, coeffs, viewmats]
        grads = torch.autograd.grad(loss, leaves, allow_unused=True)  # degree 0 ignores the direction
        grads = [torch.zeros_like(x) if g is None else g for g, x in zip(grads, leaves)]
        outs.append((cov.double(), col.double(), grads))
    (cov1, col1, g1), (cov0, col0, g0) = outs
    torch.testing.assert_close(cov1, cov0, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(col1, col0, atol=1e-6, rtol=1e-5)
    for name, a, b in zip(("quats", "scales", "means", "coeffs", "viewmats"), g1, g0):
        assert_grad_close(a, b, name)
