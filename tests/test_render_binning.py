"""Tile binning (kernels/binning.py): the written intersections follow the counts even where the two
passes disagreed, so no garbage key can index the tile ranges out of bounds."""

import math

import pytest
import torch
import warp as wp
from motiongs.kernels import binning

from motiongs import render
from motiongs.warp_bridge import scoped, to_warp

TILE = 4


def random_2d(rng, n_cams, n, width, height, device):
    """Projected Gaussians as the projection kernel leaves them: means, conics of SPD covariances,
    3.33-sigma radii (0 for a quarter of them: culled), positive depths, opacities."""
    means = torch.rand(n_cams, n, 2, generator=rng) * torch.tensor([width, height]) * 1.4 - 0.2 * torch.tensor(
        [width, height])
    a = torch.randn(n_cams, n, 2, 2, generator=rng) * 2.0
    cov = a @ a.transpose(-1, -2) + 0.3 * torch.eye(2)
    inv = torch.linalg.inv(cov)
    conics = torch.stack([inv[..., 0, 0], inv[..., 0, 1], inv[..., 1, 1]], -1)
    radii = torch.ceil(3.33 * torch.sqrt(torch.diagonal(cov, dim1=-2, dim2=-1))).int()
    radii[torch.rand(n_cams, n, generator=rng) < 0.25] = 0
    depths = 1.0 + 3.0 * torch.rand(n_cams, n, generator=rng)
    opacities = 0.05 + 0.9 * torch.rand(n_cams, n, generator=rng)
    return [t.contiguous().to(device) for t in (means, conics, opacities, radii, depths)]


def pairs(ranges, ids):
    """{(tile, flat Gaussian id)} of the binned lists."""
    out = set()
    for t, (s, e) in enumerate(ranges.cpu().tolist()):
        assert 0 <= s <= e <= ids.numel(), (t, s, e)
        out.update((t, int(g)) for g in ids[s:e].cpu().tolist())
    return out


@pytest.mark.parametrize("change", ["more", "fewer"])
def test_intersections_follow_the_counts(rng, device, change):
    width, height, n_cams, n = 23, 13, 2, 40
    tiles_x, tiles_y = math.ceil(width / TILE), math.ceil(height / TILE)
    means2d, conics, opacities, radii, depths = random_2d(rng, n_cams, n, width, height, device)
    ranges, ids = render._bin(means2d, conics, opacities, radii, depths, TILE, tiles_x, tiles_y)
    truth = pairs(ranges, ids)
    assert truth  # the scene has intersections

    counts = torch.empty(n_cams * n, dtype=torch.int32, device=device)
    gauss = [to_warp(means2d, wp.vec2), to_warp(radii, wp.vec2i), to_warp(conics, wp.vec3), to_warp(opacities)]
    with scoped(counts) as dev:
        wp.launch(binning.count_tiles_kernel, dim=(n_cams, n), device=dev,
                  inputs=[*gauss, TILE, tiles_x, tiles_y, int(render.TILE_EXACT)], outputs=[to_warp(counts)])
    flip = (torch.rand(n_cams * n, generator=rng) < 0.4).to(device)
    if change == "more":  # the count pass found tiles the write pass does not: sentinel slots
        wrong = counts + 3 * flip.int()
    else:  # the write pass finds more than were counted: it stops at the count
        wrong = torch.where(flip & (counts > 0), counts - 1, counts)
    with scoped(counts):
        ranges_w, ids_w = render._sorted_intersections(gauss, depths, wrong.to(torch.int32), TILE, tiles_x, tiles_y)
    got = pairs(ranges_w, ids_w)
    if change == "more":
        assert got == truth
    else:
        assert got <= truth
        per = torch.zeros(n_cams * n, dtype=torch.int64)
        for _, g in got:
            per[g] += 1
        assert torch.equal(per, wrong.cpu().long())
