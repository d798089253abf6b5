"""The block-per-tile ("tiled") blending kernels against the float64 reference and the simple kernels.

On the CPU the cooperative block code needs wp.config.enable_cpu_blocks (set for these tests only);
small tile sizes make the tile lists longer than one shared-memory batch.
"""

import pytest
import torch
import warp as wp
from test_render_common import ALL_GRADS, SATURATED_FLAGGED, call, compare, random_scene

from motiongs import render
from motiongs.errors import ConfigError


@pytest.fixture
def tiled():
    old_blocks, old_variant, old_block = wp.config.enable_cpu_blocks, render._variant, render._block
    wp.config.enable_cpu_blocks = True
    render.set_kernel_variant("tiled")
    yield
    wp.config.enable_cpu_blocks = old_blocks
    render.set_kernel_variant(old_variant, old_block)


@pytest.mark.parametrize("tile_size,block,render_mode", [(4, 0, "RGB"), (8, 0, "RGB+ED"), (16, 0, "RGB"),
                                                         (8, 16, "RGB+D"), (16, 32, "RGB")])
def test_tiled_matches_reference(rng, device, tiled, tile_size, block, render_mode):
    render.set_kernel_variant("tiled", block)  # block 16 / 32: a tile split into 4 / 8 bands
    w, h = 33, 17
    scene = random_scene(rng, 60, 2, w, h, device)
    scene["covars2d_add"] = 0.5 * torch.rand(2, 60, 1, 1, generator=rng, dtype=torch.float64).to(device) * torch.eye(
        2, dtype=torch.float64, device=device
    )
    bg = torch.rand(2, 3, generator=rng, dtype=torch.float64).to(device)
    compare(rng, scene, w, h, ALL_GRADS + ("covars2d_add",), tile_size=tile_size, render_mode=render_mode,
            backgrounds=bg)


def test_tiled_equals_simple(rng, device, tiled):
    w, h = 20, 12
    scene = random_scene(rng, 50, 3, w, h, device, sh_degree=2)
    out_tiled = call(render.rasterization, scene, w, h, sh_degree=2, tile_size=4)
    render.set_kernel_variant("simple")
    out_simple = call(render.rasterization, scene, w, h, sh_degree=2, tile_size=4)
    torch.testing.assert_close(out_tiled[0], out_simple[0], atol=1e-6, rtol=0)
    torch.testing.assert_close(out_tiled[1], out_simple[1], atol=1e-6, rtol=0)
    assert (out_tiled[2]["n_touched"] == out_simple[2]["n_touched"]).all()


def test_tiled_saturation(rng, device, tiled):
    w, h = 16, 12
    scene = random_scene(rng, 40, 1, w, h, device)
    scene["means"][:, :2] *= 0.2
    scene["scales"] *= 8.0
    scene["opacities"] = 0.95 + 0.04 * torch.rand(40, generator=rng, dtype=torch.float64).to(device)
    _, alphas, _ = compare(rng, scene, w, h, ALL_GRADS, tile_size=4, max_flagged=SATURATED_FLAGGED)[0]
    assert (alphas > 1 - 1e-3).float().mean() > 0.5


@pytest.mark.parametrize("size", [(1, 1), (9, 7)])
def test_tiled_small_and_empty(rng, device, tiled, size):
    w, h = size
    scene = random_scene(rng, 20, 2, w, h, device)
    scene["scales"] *= 10.0
    compare(rng, scene, w, h, ALL_GRADS, tile_size=4)
    empty = {k: (v if k in ("viewmats", "Ks") else v[:0]) for k, v in scene.items()}
    renders, alphas, _ = call(render.rasterization, empty, w, h, tile_size=4)
    assert (renders == 0).all() and (alphas == 0).all()


def test_kernel_variant_choice(rng, device):
    with pytest.raises(ConfigError, match="kernel"):
        render.set_kernel_variant("fast")
    old_blocks, old_variant, old_block = wp.config.enable_cpu_blocks, render._variant, render._block
    try:
        render.set_kernel_variant("auto")
        assert render.kernel_variant(torch.device("cpu"), 16) == "simple"
        assert render.kernel_variant(torch.device("cuda", 0), 16) == "tiled"
        assert render.kernel_variant(torch.device("cuda", 0), 64) == "simple"  # 4096 lanes: too many
        render.set_kernel_variant("tiled", 48)
        with pytest.raises(ConfigError, match="block"):
            render._block_lanes(16)  # 48 does not divide 256
        wp.config.enable_cpu_blocks = False
        with pytest.raises(ConfigError, match="enable_cpu_blocks"):
            render.kernel_variant(torch.device("cpu"), 16)
    finally:
        wp.config.enable_cpu_blocks = old_blocks
        render.set_kernel_variant(old_variant, old_block)
