"""The Warp tile rasterizer against the dense float64 reference: forward, meta and every gradient."""

import pytest
import torch
from test_render_common import call, compare, random_scene

from motiongs import reference, render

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


def test_backgrounds_and_covars2d_add(rng, device):
    w, h = 30, 18
    scene = random_scene(rng, 40, 3, w, h, device)
    a = torch.randn(3, 40, 2, 2, generator=rng, dtype=torch.float64)
    scene["covars2d_add"] = (a @ a.transpose(-1, -2)).to(device)  # positive semi-definite stretch
    bg = torch.rand(3, 3, generator=rng, dtype=torch.float64).to(device)
    s = scene
    add = s.pop("covars2d_add").requires_grad_()
    results = []
    for fn in (render.rasterization, reference.rasterization):
        add.grad = None
        renders, alphas, meta = call(fn, s, w, h, backgrounds=bg, covars2d_add=add, render_mode="RGB+ED")
        wgt = torch.rand(renders.shape, generator=torch.Generator().manual_seed(1), dtype=torch.float64).to(device)
        (renders.double() * wgt).sum().backward()
        results.append((renders.detach(), add.grad.clone()))
    (r1, g1), (r0, g0) = results
    assert (r1.double() - r0).abs().mean() <= 1e-6
    assert (g1 - g0).norm() <= 1e-3 * g0.norm()
    compare(rng, scene | {"covars2d_add": add.detach()}, w, h, ALL + ("covars2d_add",), backgrounds=bg)


def test_covars_replace_quats_and_scales(rng, device):
    w, h = 21, 21
    scene = random_scene(rng, 30, 2, w, h, device)
    scene["covars"] = reference.quat_scale_to_covar(scene.pop("quats"), scene.pop("scales"))
    compare(rng, scene, w, h, ("means", "covars", "opacities", "colors", "viewmats"), covars=scene["covars"])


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
