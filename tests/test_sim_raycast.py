"""The ray caster (kernels/raycast.py via motiongs.sim.render) on analytic scenes, against float64 oracles."""

import numpy as np
import pytest
import torch

from motiongs.data.types import Calibration
from motiongs.sim.mesh import MeshData
from motiongs.sim.render import MeshRenderer
from motiongs.sim.scenes import Scene
from motiongs.sim.trajectory import so3_exp

W, H, F = 32, 24, 40.0
CALIB = Calibration(fx=F, fy=F * 1.1, cx=W / 2 - 0.7, cy=H / 2 + 0.4, width=W, height=H)


def _quad_scene(tex, depth, half, repeats, extra=(), light=None, ambient=0.3) -> Scene:
    """A plane z = depth over [-half, half]^2 with uv = (x + half, y + half) / (2 half) * repeats,
    plus ``extra`` triangles (world [3, 3]) using texture 0 with zero uv."""
    a, b = -half, half
    corners = np.array([[a, a, depth], [b, a, depth], [b, b, depth], [a, b, depth]])
    uvc = (corners[:, :2] - a) / (b - a) * repeats
    tris, uvs = [corners[[0, 1, 2]], corners[[0, 2, 3]]], [uvc[[0, 1, 2]], uvc[[0, 2, 3]]]
    for t in extra:
        tris.append(np.asarray(t, dtype=np.float64))
        uvs.append(np.zeros((3, 2)))
    tri = np.stack(tris)
    uv = np.stack(uvs)
    S = tex.shape[0]
    density = np.full(len(tri), S * repeats / (b - a))
    mesh = MeshData(tri.reshape(-1, 3).astype(np.float32), np.arange(3 * len(tri), dtype=np.int32).reshape(-1, 3),
                    uv.astype(np.float32), np.zeros(len(tri), np.int32), density.astype(np.float32), [tex], ["test"])
    lp = np.zeros((1, 3)) if light is None else np.asarray([light[0]], dtype=np.float64)
    power = np.zeros(1) if light is None else np.array([light[1]])
    return Scene("test", 0, mesh, lp, power, ambient, np.full(3, -half), np.full(3, half), [])


def _rays(c2w, calib, offsets=((0.5, 0.5),)):
    """World ray origins [3], unit directions [S, H, W, 3], and 1/|d_cam| [S, H, W], float64."""
    ys, xs = np.mgrid[0:calib.height, 0:calib.width]
    dirs, inv = [], []
    for ox, oy in offsets:
        d = np.stack([(xs + ox - calib.cx) / calib.fx, (ys + oy - calib.cy) / calib.fy, np.ones_like(xs, float)], -1)
        n = np.linalg.norm(d, axis=-1)
        dirs.append((d / n[..., None]) @ c2w[:3, :3].T)
        inv.append(1.0 / n)
    return c2w[:3, 3], np.stack(dirs), np.stack(inv)


def _bilinear(tex, u, v):
    """Wrap-addressed bilinear lookup, texel centres at (i + 0.5) / S, float64."""
    S = tex.shape[0]
    x, y = u * S - 0.5, v * S - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    t = lambda r, c: tex[r % S, c % S].astype(np.float64)
    top = t(y0, x0) * (1 - fx) + t(y0, x0 + 1) * fx
    bottom = t(y0 + 1, x0) * (1 - fx) + t(y0 + 1, x0 + 1) * fx
    return top * (1 - fy) + bottom * fy


def _random_pose(rng, max_deg=20.0, max_shift=0.3):
    axis = torch.randn(3, generator=rng, dtype=torch.float64).numpy()
    angle = np.deg2rad(max_deg) * torch.rand((), generator=rng).item()
    c2w = np.eye(4)
    c2w[:3, :3] = so3_exp((axis / np.linalg.norm(axis) * angle)[None])[0]
    c2w[:3, 3] = max_shift * (2 * torch.rand(3, generator=rng, dtype=torch.float64).numpy() - 1)
    return c2w


def _plane_hits(c2w, d, depth_plane, half, repeats):
    o, dirs, inv = _rays(c2w, CALIB)
    t = (depth_plane - o[2]) / dirs[0, ..., 2]
    P = o + t[..., None] * dirs[0]
    z = ((P - o) @ c2w[:3, :3])[..., 2]
    uv = (P[..., :2] + half) / (2 * half) * repeats
    return P, z, uv, dirs[0]


def test_plane_depth_and_texture_coordinates(device, rng):
    tex = torch.rand(16, 16, 3, generator=rng).numpy()
    depth_plane, half, repeats = 1.5 + torch.rand((), generator=rng).item(), 4.0, 2.0
    scene = _quad_scene(tex, depth_plane, half, repeats)
    poses = np.stack([_random_pose(rng) for _ in range(3)])
    r = MeshRenderer(scene, CALIB, device, shadows=False)
    rgb, depth, uvf = (x.cpu().numpy() for x in r.render(poses, with_uv=True))
    for c in range(len(poses)):
        P, z, uv, _ = _plane_hits(poses[c], None, depth_plane, half, repeats)
        np.testing.assert_allclose(depth[c], z, rtol=2e-5)
        np.testing.assert_allclose(uvf[c, ..., :2], uv, atol=2e-5)
        assert set(np.unique(uvf[c, ..., 2])) <= {0.0, 1.0}
        # ambient only: radiance = ambient * bilinear(texture) (footprints < 1 texel: mip level 0)
        np.testing.assert_allclose(rgb[c], 0.3 * _bilinear(tex, uv[..., 0], uv[..., 1]), atol=2e-5)


def test_point_light_lambertian_shading(device, rng):
    tex = torch.rand(8, 8, 3, generator=rng).numpy()
    depth_plane, half, repeats = 2.0, 4.0, 1.0
    light = (np.array([0.3, -0.2, 0.5]), 2.0)
    scene = _quad_scene(tex, depth_plane, half, repeats, light=light, ambient=0.1)
    c2w = _random_pose(rng, max_deg=10)
    rgb, _ = MeshRenderer(scene, CALIB, device, shadows=True).render(c2w[None])
    P, z, uv, dirs = _plane_hits(c2w, None, depth_plane, half, repeats)
    to_light = light[0] - P
    dist2 = (to_light**2).sum(-1)
    cos = np.clip(-to_light[..., 2] / np.sqrt(dist2), 0, None)  # normal -z faces the camera
    irradiance = 0.1 + light[1] * cos / (dist2 + 0.25)
    want = _bilinear(tex, uv[..., 0], uv[..., 1]) * irradiance[..., None]
    np.testing.assert_allclose(rgb[0].cpu().numpy(), want, atol=5e-5)


def test_shadow_of_an_occluder(device, rng):
    tex = np.full((4, 4, 3), 0.5, np.float32)
    depth_plane, half = 2.0, 4.0
    light = (np.array([-1.5, 0.0, -1.0]), 3.0)  # behind the camera, to its left
    # occluder: a rectangle x in [-3, -0.05], |y| <= 3 at z = 1, between the light and the plane
    a, b, c, d = [-3.0, -3.0, 1.0], [-0.05, -3.0, 1.0], [-0.05, 3.0, 1.0], [-3.0, 3.0, 1.0]
    scene = _quad_scene(tex, depth_plane, half, 1.0, extra=[[a, b, c], [a, c, d]], light=light, ambient=0.2)
    c2w = np.eye(4)
    c2w[:3, 3] = [0.0, 0.0, -0.5]
    rgb, depth, uvf = MeshRenderer(scene, CALIB, device, shadows=True).render(c2w[None], with_uv=True)
    rgb, uvf = rgb[0].cpu().numpy(), uvf[0].cpu().numpy()
    P, _, _, _ = _plane_hits(c2w, None, depth_plane, half, 1.0)
    # where the segment P -> light crosses z = 1: inside the occluder triangle?
    s = (1.0 - P[..., 2]) / (light[0][2] - P[..., 2])
    X = P + s[..., None] * (light[0] - P)
    x, y = X[..., 0], X[..., 1]
    in_occ = (np.abs(y) <= 3.0) & (x <= -0.05) & (x >= -3.0)
    on_plane = uvf[..., 2] < 2  # pixels that see the plane, not the occluder
    margin = np.abs(x + 0.05) > 0.05  # away from the shadow edge
    shadowed = in_occ & on_plane & margin
    lit = ~in_occ & on_plane & margin
    assert shadowed.sum() > 20 and lit.sum() > 20
    np.testing.assert_allclose(rgb[shadowed], 0.2 * 0.5, atol=1e-5)
    assert np.all(rgb[lit].mean(-1) > 0.2 * 0.5 + 0.05)


def test_supersampling_averages_stratified_rays_and_keeps_centre_depth(device, rng):
    tex = torch.rand(16, 16, 3, generator=rng).numpy()
    scene = _quad_scene(tex, 1.7, 4.0, 2.0)
    c2w = _random_pose(rng)
    one = MeshRenderer(scene, CALIB, device, shadows=False).render(c2w[None])
    two = MeshRenderer(scene, CALIB, device, shadows=False, supersample=2).render(c2w[None])
    np.testing.assert_allclose(two[1].cpu().numpy(), one[1].cpu().numpy(), rtol=1e-6)
    o, dirs, _ = _rays(c2w, CALIB, offsets=[(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)])
    t = (1.7 - o[2]) / dirs[..., 2]
    uv = ((o + t[..., None] * dirs)[..., :2] + 4.0) / 8.0 * 2.0
    want = np.mean([_bilinear(tex, uv[k, ..., 0], uv[k, ..., 1]) for k in range(4)], axis=0) * 0.3
    np.testing.assert_allclose(two[0][0].cpu().numpy(), want, atol=2e-5)


def test_distant_texture_is_filtered_by_the_mip_pyramid(device):
    """A 1-texel checker seen from afar averages to grey instead of aliasing."""
    S = 64
    tex = np.zeros((S, S, 3), np.float32)
    tex[(np.add.outer(np.arange(S), np.arange(S)) % 2) == 0] = 0.8
    scene = _quad_scene(tex, 3.0, 4.0, 16.0)  # 16 repeats x 64 texels over 8 m: ~40 texels per pixel
    rgb, _ = MeshRenderer(scene, CALIB, device, shadows=False).render(np.eye(4)[None])
    img = rgb[0].cpu().numpy() / 0.3
    assert img.std() < 0.02 and img.mean() == pytest.approx(0.4, abs=0.02)
