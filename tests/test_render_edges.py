"""Edge cases of the Warp rasterizer, each against the float64 reference."""

import pytest
import torch
from test_render_common import ALL_GRADS, SATURATED_FLAGGED, call, compare, hat, random_scene

from motiongs import reference, render
from motiongs.errors import ConfigError


def test_empty_scene(rng, device):
    scene = {k: v[:0] if k not in ("viewmats", "Ks") else v for k, v in random_scene(rng, 5, 2, 9, 7, device).items()}
    bg = torch.rand(2, 3, generator=rng, dtype=torch.float64).to(device)
    leaves = {k: v.clone().requires_grad_(k in ALL_GRADS) for k, v in scene.items()}
    renders, alphas, meta = call(render.rasterization, leaves, 9, 7, backgrounds=bg)
    assert renders.shape == (2, 7, 9, 3) and alphas.shape == (2, 7, 9, 1)
    assert (alphas == 0).all()
    torch.testing.assert_close(renders.double(), bg[:, None, None, :].expand(2, 7, 9, 3))
    assert meta["means2d"].shape == (2, 0, 2) and meta["n_touched"].shape == (2, 0)
    (renders.sum() + alphas.sum()).backward()
    assert leaves["viewmats"].grad is not None and (leaves["viewmats"].grad == 0).all()


def test_all_behind_the_camera(rng, device):
    scene = random_scene(rng, 20, 2, 12, 10, device)
    scene["means"][:, 2] = -scene["means"][:, 2]
    renders, alphas, meta = compare(rng, scene, 12, 10, ALL_GRADS)[0]
    assert (meta["radii"] == 0).all() and (alphas == 0).all() and (renders == 0).all()


def test_near_and_far_planes_cull(rng, device):
    scene = random_scene(rng, 30, 1, 16, 12, device)
    _, _, meta = compare(rng, scene, 16, 12, ALL_GRADS, near_plane=2.5, far_plane=3.5)[0]
    z = meta["depths"][meta["radii"].max(-1).values > 0]
    assert z.numel() > 0 and (z > 2.5).all() and (z < 3.5).all()


def test_zero_opacity(rng, device):
    scene = random_scene(rng, 20, 2, 12, 10, device)
    scene["opacities"] = torch.zeros_like(scene["opacities"])
    renders, alphas, _ = compare(rng, scene, 12, 10, ALL_GRADS)[0]
    assert (alphas == 0).all() and (renders == 0).all()


def test_gaussians_straddling_the_border(rng, device):
    w, h = 20, 14
    scene = random_scene(rng, 40, 2, w, h, device)
    # centres on the four image borders (in camera 0's image plane), partly inside, partly outside
    fx, cx, cy = scene["Ks"][0, 0, 0], scene["Ks"][0, 0, 2], scene["Ks"][0, 1, 2]
    z = scene["means"][:, 2]
    u = torch.rand(40, generator=rng, dtype=torch.float64).to(device)
    side = torch.arange(40, device=device) % 4
    px = torch.where(side == 0, 0.0, torch.where(side == 1, float(w), u * w))
    py = torch.where(side == 2, 0.0, torch.where(side == 3, float(h), u * h))
    scene["means"][:, 0] = (px - cx) * z / fx
    scene["means"][:, 1] = (py - cy) * z / fx
    scene["scales"] *= 3.0
    renders, alphas, meta = compare(rng, scene, w, h, ALL_GRADS)[0]
    assert (meta["radii"][0].max(-1).values > 0).float().mean() > 0.9  # border Gaussians are kept


@pytest.mark.parametrize("size", [(1, 1), (33, 17), (17, 33)])
def test_image_sizes_not_multiples_of_the_tile(rng, device, size):
    w, h = size
    scene = random_scene(rng, 30, 2, w, h, device)
    if w == 1:
        scene["scales"] *= 20.0  # make a 1x1 image see several Gaussians
    compare(rng, scene, w, h, ALL_GRADS)


def test_one_huge_gaussian_covers_the_frame(rng, device):
    w, h = 24, 16
    scene = random_scene(rng, 1, 2, w, h, device)
    scene["means"][:] = torch.tensor([0.01, -0.02, 2.0], dtype=torch.float64)
    scene["scales"][:] = torch.tensor([3.0, 2.5, 1.5], dtype=torch.float64)
    scene["opacities"][:] = 0.9
    renders, alphas, meta = compare(rng, scene, w, h, ALL_GRADS)[0]
    assert (alphas > 0.3).all()
    assert (meta["radii"] > max(w, h)).all()


def test_saturation_stops_before_t_drops_to_1e_4(rng, device):
    # A fixed stack of large, almost opaque layers in front of every pixel saturates by construction. A
    # random one did not always (seeds 21, 41), and one float32 radius ceil flip failed compare's 99 %
    # radii check (seed 377: 96 radii). This stack keeps its margins (3.33 sigma >= 1e-3 px from a ceil
    # step, T >= 3.8e-4 relative from the stop). Random is only what changes neither T nor radii: colours,
    # index order and compare's loss weights.
    w, h, n = 16, 12, 12
    k = torch.arange(n, dtype=torch.float64)
    z = 2.0 + 0.08 * k  # distinct depths
    ang = 2.399963 * k  # golden angle: centres spread over a disc around the axis, footprints turn
    r = 0.45 * z * torch.sqrt((k + 0.5) / n)
    means = torch.stack([r * torch.cos(ang), 0.7 * r * torch.sin(ang), z], -1)
    one = torch.ones_like(k)
    quats = torch.stack([torch.cos(0.5 * ang), 0.1 * one, 0.05 * one, torch.sin(0.5 * ang)], -1)
    scales = torch.stack([0.9 + 0.3 * torch.cos(ang), 0.7 + 0.2 * torch.sin(ang), 0.3 * one], -1)
    # radii of 15-36 px: uneven overlap, so pixels stop after 3 to 11 layers (about a tenth never do)
    scales = scales * (0.5 * z)[:, None]
    opacities = 0.95 + 0.04 * (0.618034 * k % 1.0)
    f = 1.1 * max(w, h)
    Ks = torch.tensor([[f, 0, 0.5 * w + 0.3], [0, f, 0.5 * h - 0.2], [0, 0, 1]], dtype=torch.float64).repeat(2, 1, 1)
    Ks[1, 0, 0] *= 1.03
    twist = torch.tensor([[0.0] * 6, [0.03, -0.04, 0.02, 0.05, -0.03, 0.04]], dtype=torch.float64)
    perm = torch.randperm(n, generator=rng)
    scene = dict(means=means[perm], quats=quats[perm], scales=scales[perm], opacities=opacities[perm],
                 colors=torch.rand(n, 3, generator=rng, dtype=torch.float64),
                 viewmats=torch.linalg.matrix_exp(hat(twist)), Ks=Ks)
    scene = {key: v.to(device) for key, v in scene.items()}
    renders, alphas, meta = compare(rng, scene, w, h, ALL_GRADS, render_mode="RGB+ED", max_flagged=SATURATED_FLAGGED)[0]
    t_final = 1.0 - alphas.double()
    assert (t_final < 1e-3).float().mean() > 0.5  # the saturated branch is exercised
    assert (t_final > 1e-4 - 1e-6).all()  # never blended past the stop


def test_alpha_clamp_at_0999(rng, device):
    # one fully opaque Gaussian centred on a pixel centre: alpha there is min(0.999, 1) = 0.999
    w, h = 9, 9
    scene = random_scene(rng, 1, 1, w, h, device)
    scene["viewmats"] = torch.eye(4, dtype=torch.float64, device=device)[None]
    fx, cx, cy = (scene["Ks"][0, i, j].item() for i, j in ((0, 0), (0, 2), (1, 2)))
    scene["means"][:] = torch.tensor([(4.5 - cx) * 2.0 / fx, (4.5 - cy) * 2.0 / scene["Ks"][0, 1, 1].item(), 2.0])
    scene["opacities"][:] = 1.0
    scene["scales"][:] = torch.tensor([0.02, 0.03, 0.025], dtype=torch.float64)
    renders, alphas, _ = compare(rng, scene, w, h, ALL_GRADS)[0]
    assert abs(alphas[0, 4, 4, 0].item() - 0.999) < 1e-6


def test_equal_depths_blend_in_index_order(rng, device):
    # two overlapping Gaussians at exactly the same depth: the lower index is in front. 16x16, not 8x8:
    # the pixels on the 1/255 contour (threshold_pixels) are a perimeter's worth, over 3 % of 64 at
    # some rotations (seed 2452819994 flagged 2 of 64, with the code of 2026-12-16 as well)
    w, h = 16, 16
    scene = random_scene(rng, 2, 1, w, h, device)
    scene["viewmats"] = torch.eye(4, dtype=torch.float64, device=device)[None]
    scene["means"][:, 2] = 2.0
    scene["means"][0, :2] = 0.0  # on the optical axis, near pixel (8, 8)
    scene["means"][1, :2] = 0.01
    scene["scales"][:] = torch.tensor([0.2, 0.15, 0.1], dtype=torch.float64)
    scene["opacities"][:] = 0.8
    scene["colors"] = torch.tensor([[1.0, 0, 0], [0, 0, 1.0]], dtype=torch.float64, device=device)
    renders, _, _ = compare(rng, scene, w, h, ALL_GRADS)[0]
    centre = renders[0, 8, 8]
    assert centre[0] > centre[2]


def test_bad_arguments(rng, device):
    scene = random_scene(rng, 4, 1, 8, 8, device)
    with pytest.raises(ConfigError, match="render_mode"):
        call(render.rasterization, scene, 8, 8, render_mode="depth")
    with pytest.raises(ConfigError, match="tile_size"):
        call(render.rasterization, scene, 8, 8, tile_size=0)
    with pytest.raises(ValueError, match="opacities"):
        call(render.rasterization, scene | {"opacities": scene["opacities"][:3]}, 8, 8)
    with pytest.raises(ValueError, match="backgrounds"):
        call(render.rasterization, scene, 8, 8, backgrounds=torch.zeros(2, 3, device=device))


def test_reference_and_warp_agree_on_meta_keys(rng, device):
    scene = random_scene(rng, 4, 1, 8, 8, device)
    assert call(render.rasterization, scene, 8, 8)[2].keys() == call(reference.rasterization, scene, 8, 8)[2].keys()
