"""Random scenes and comparison helpers shared by the rasterizer tests, plus checks of the helpers."""

from __future__ import annotations

import inspect

import torch

from motiongs import reference, render

FWD_MEAN_TOL = 1e-6  # done-when: forward mean abs error
FWD_MAX_TOL = 5e-3  # isolated pixels where float32 and float64 fall on different sides of a threshold
CALM_MAX_TOL = 1e-4  # max abs error away from threshold pixels
GRAD_REL_TOL = 1e-3  # done-when: ||diff|| / ||ref|| per gradient
EPS2D = inspect.signature(reference.rasterization).parameters["eps2d"].default
ALPHA_BAND = 2e-5  # float32 alphas are within ~1e-6 of float64 ones: 20x margin around 1/255
T_BAND = 1e-4  # relative band around the 1e-4 transmittance stop (float32 T: ~1e-5 relative)
# Threshold pixels may be at most 3 % of an image (observed <= 0.9 % over 300 random scenes). In
# saturated stacks every pixel crosses the T stop, so more of them sit near it: observed <= 4.2 % over
# 300 scenes, bounded at 8 %.
SATURATED_FLAGGED = 0.08
ALL_GRADS = ("means", "quats", "scales", "opacities", "colors", "viewmats")


def random_scene(rng, n, n_cams, width, height, device, *, sh_degree=None, channels=3, dtype=torch.float64):
    """Gaussians 2-4 units in front of C cameras that look roughly the same way; footprints of a few pixels."""
    f = 1.1 * max(width, height)
    means = torch.rand(n, 3, generator=rng, dtype=dtype) * 2 - 1
    means[:, :2] *= 0.55 * torch.tensor([width, height], dtype=dtype) / f * 3.0  # spill over the border
    means[:, 2] = 2.0 + 2.0 * torch.rand(n, generator=rng, dtype=dtype)
    quats = torch.randn(n, 4, generator=rng, dtype=dtype)
    scales = (0.01 + 0.05 * torch.rand(n, 3, generator=rng, dtype=dtype)) * (40.0 / f)
    opacities = 0.05 + 0.9 * torch.rand(n, generator=rng, dtype=dtype)
    if sh_degree is None:
        colors = torch.rand(n, channels, generator=rng, dtype=dtype)
    else:
        colors = 0.3 * torch.randn(n, (sh_degree + 1) ** 2, 3, generator=rng, dtype=dtype)
    viewmats = small_poses(rng, n_cams, dtype)
    Ks = torch.tensor([[f, 0, 0.5 * width + 0.3], [0, f, 0.5 * height - 0.2], [0, 0, 1]], dtype=dtype)
    Ks = Ks.repeat(n_cams, 1, 1)
    Ks[:, 0, 0] *= 1.0 + 0.05 * torch.rand(n_cams, generator=rng, dtype=dtype)
    out = dict(means=means, quats=quats, scales=scales, opacities=opacities, colors=colors, viewmats=viewmats, Ks=Ks)
    return {k: v.to(device) for k, v in out.items()}


def small_poses(rng, n_cams, dtype=torch.float64):
    """World-to-camera matrices: small random rotations and translations around the identity."""
    twist = 0.05 * torch.randn(n_cams, 6, generator=rng, dtype=dtype)
    return torch.linalg.matrix_exp(hat(twist))


def hat(xi):
    """se(3) twists [C, 6] (rotation, translation) -> 4x4 matrices [C, 4, 4]."""
    w, v = xi[:, :3], xi[:, 3:]
    m = torch.zeros(xi.shape[0], 4, 4, dtype=xi.dtype, device=xi.device)
    m[:, 0, 1], m[:, 0, 2], m[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    m[:, 1, 0], m[:, 2, 0], m[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    m[:, :3, 3] = v
    return m


def call(fn, scene, width, height, **kw):
    """Render a scene dict; optional entries covars and covars2d_add are passed as keywords."""
    s = scene
    extra = {k: s[k] for k in ("covars", "covars2d_add") if k in s}
    return fn(s["means"], s.get("quats"), s.get("scales"), s["opacities"], s["colors"], s["viewmats"], s["Ks"],
              width, height, **extra, **kw)


def threshold_pixels(meta, opacities, width, height):
    """opacities [N] or [C, N] (as each camera blends them) -> [C, H, W] bool, from the float64
    reference's meta: pixels where some Gaussian's alpha lies within
    ALPHA_BAND of the 1/255 skip threshold, or its T after blending within T_BAND (relative) of the 1e-4
    stop. There float32 may decide differently from float64 and the image model itself jumps."""
    out = []
    if opacities.dim() == 1:
        opacities = opacities[None].expand(meta["depths"].shape[0], -1)
    for c in range(meta["depths"].shape[0]):
        order = torch.sort(meta["depths"][c], stable=True).indices
        valid = (meta["radii"][c, order] > 0).any(-1)
        ys, xs = torch.meshgrid(torch.arange(height, dtype=torch.float64) + 0.5,
                                torch.arange(width, dtype=torch.float64) + 0.5, indexing="ij")
        pix = torch.stack([xs.reshape(-1), ys.reshape(-1)], -1).to(meta["depths"].device)
        d = pix[:, None] - meta["means2d"][c, order].detach()[None]
        con = meta["conics"][c, order].detach()
        half_q = 0.5 * (con[:, 0] * d[..., 0] ** 2 + con[:, 2] * d[..., 1] ** 2) + con[:, 1] * d[..., 0] * d[..., 1]
        alpha = torch.clamp_max(opacities[c].detach()[order] * torch.exp(-half_q), reference.ALPHA_MAX)
        use = valid & (half_q >= 0) & (alpha >= reference.ALPHA_MIN)
        near_alpha = valid & ((alpha - reference.ALPHA_MIN).abs() < ALPHA_BAND)
        t_after = torch.cumprod(1 - torch.where(use, alpha, 0.0), -1)
        near_t = use & ((t_after / reference.T_MIN - 1).abs() < T_BAND)
        out.append((near_alpha | near_t).any(-1).reshape(height, width))
    return torch.stack(out) if out else torch.zeros(0, height, width, dtype=torch.bool)


def assert_forward_close(got, want, flagged, what="render", depth_channels=0, depth_scale=1.0, ed=False,
                         max_flagged=0.03):
    """Done-when forward check. Off threshold pixels: mean abs error <= 1e-6 and max <= 1e-4 on every
    channel. On threshold pixels (few, see `threshold_pixels`): <= 5e-3 on colour/alpha channels, 5e-3
    times the largest depth on D; ED = D / alpha has no bound there (a flipped Gaussian at low alpha
    moves the ratio arbitrarily), only the number of such pixels is bounded."""
    err = (got.double() - want.double()).abs()  # [C, H, W, X]
    # a fraction of the image, but at least one pixel: on a 1x1 image (two cameras) one Gaussian whose
    # alpha sits on the 1/255 cutoff is already 50 % (seed 861); its value is still checked below
    allowed = max(max_flagged * flagged.numel(), 1.0)
    assert flagged.sum().item() <= allowed, f"{what}: {flagged.double().mean():.1%} threshold pixels"
    calm = err[~flagged]
    if calm.numel():
        assert calm.mean().item() <= FWD_MEAN_TOL, f"{what}: mean abs error {calm.mean().item():.3g}"
        assert calm.max().item() <= CALM_MAX_TOL, f"{what}: max abs error {calm.max().item():.3g} off thresholds"
    edge = err[flagged]
    x = err.shape[-1]
    if edge.numel():
        colour = edge[:, : x - depth_channels]
        assert colour.numel() == 0 or colour.max().item() <= FWD_MAX_TOL, f"{what}: threshold pixel error"
        if depth_channels and not ed:
            assert edge[:, -1].max().item() <= FWD_MAX_TOL * depth_scale, f"{what}: threshold pixel depth error"


def assert_grad_close(got, want, what):
    got, want = got.double(), want.double()
    ref = want.norm().item()
    diff = (got - want).norm().item()
    if ref == 0.0:
        assert diff <= 1e-10, f"{what}: reference gradient is zero, got norm {diff:.3g}"
    else:
        assert diff <= GRAD_REL_TOL * ref, f"{what}: relative error {diff / ref:.3g} (ref norm {ref:.3g})"


def compare(rng, scene, width, height, grad_keys, max_flagged=0.03, **kw):
    """Render with the Warp path and the float64 reference; compare outputs, meta and gradients.

    The loss weights every output (renders, alphas, meta means2d/covars2d/depths) with fresh random
    weights, so each backward path is exercised; threshold pixels (`threshold_pixels`) get weight 0,
    since where float32 and float64 decide a Gaussian's inclusion differently the image model jumps and
    has no gradient to agree on (one such pixel moved means2d's gradient by 1.3e-3 relative, seed
    3663121119; without it 1.0e-6). Returns the two (renders, alphas, meta) triples.
    """
    results, leaves_of = [], []
    for fn in (render.rasterization, reference.rasterization):
        leaves = {k: v.detach().clone().requires_grad_(k in grad_keys) for k, v in scene.items()}
        renders, alphas, meta = call(fn, leaves, width, height, **kw)
        meta["means2d"].retain_grad()
        results.append((renders, alphas, meta))
        leaves_of.append(leaves)
    (r1, a1, m1), (r0, a0, m0) = results
    assert r1.shape == r0.shape and a1.shape == a0.shape
    opacities = reference.camera_opacities(scene["opacities"], m0["covars2d"], scene.get("covars2d_add"), m0["radii"],
                                           kw.get("eps2d", EPS2D), kw.get("conserve_add_energy", False))
    flagged = threshold_pixels(m0, opacities, width, height)  # [C, H, W]
    draw = lambda t: torch.rand(t.shape, generator=rng, dtype=torch.float64).to(t.device)
    weights = [draw(r0), draw(a0), draw(m0["covars2d"]), draw(m0["depths"])]
    for w in weights[:2]:
        w[flagged] = 0.0
    grads = []
    for (renders, alphas, meta), leaves in zip(results, leaves_of):
        loss = (
            (renders.double() * weights[0]).sum() + (alphas.double() * weights[1]).sum()
            + 1e-3 * (meta["covars2d"].double() * weights[2]).sum()
            + 0.1 * (meta["depths"].double() * weights[3]).sum()
        )
        loss.backward()
        grads.append({k: leaves[k].grad for k in grad_keys} | {"means2d": meta["means2d"].grad})
    mode = kw.get("render_mode", "RGB")
    depth_channels = 1 if "D" in mode else 0
    zmax = max(m0["depths"].abs().max().item(), 1.0) if m0["depths"].numel() else 1.0
    assert_forward_close(r1, r0, flagged, "render", depth_channels, zmax, ed="ED" in mode, max_flagged=max_flagged)
    assert_forward_close(a1, a0, flagged, "alphas", max_flagged=max_flagged)
    err2d = (m1["means2d"].double() - m0["means2d"]).abs()
    assert err2d.numel() == 0 or err2d.max() <= 1e-4, "means2d"
    valid = m0["radii"].max(-1).values > 0
    assert ((m1["radii"] - m0["radii"]).abs() <= 1).all()
    # ceil(3.33 sigma) may round the other way in float32 only where 3.33 sigma sits on an integer
    differ = m1["radii"] != m0["radii"]
    if differ.any():
        var = torch.diagonal(m0["covars2d"].double(), dim1=-2, dim2=-1) + kw.get("eps2d", EPS2D)  # [C, N, 2]
        extent = reference.RADIUS_SIGMAS * var.clamp_min(0).sqrt()
        on_integer = (extent - extent.round()).abs() <= 1e-4 * extent.clamp_min(1.0)
        assert on_integer[differ].all(), "radii differ away from a rounding boundary"
    touched = (m1["n_touched"] - m0["n_touched"]).abs()
    assert touched.sum() <= 2 + 0.01 * m0["n_touched"].sum(), "n_touched disagrees"
    if valid.any():
        rel = (m1["covars2d"].double() - m0["covars2d"]).norm() / m0["covars2d"].norm()
        assert rel <= 1e-5
    for k in grads[1]:
        if grads[1][k] is not None:
            assert grads[0][k] is not None, f"no gradient for {k}"
            assert grads[0][k].dtype == grads[1][k].dtype or k == "means2d"
            assert_grad_close(grads[0][k], grads[1][k], k)
    return results


def test_small_poses_are_rigid(rng):
    poses = small_poses(rng, 4)
    rot = poses[:, :3, :3]
    torch.testing.assert_close(rot @ rot.transpose(1, 2), torch.eye(3, dtype=torch.float64).expand(4, 3, 3))
    torch.testing.assert_close(torch.linalg.det(rot), torch.ones(4, dtype=torch.float64))
    torch.testing.assert_close(poses[:, 3], torch.tensor([0, 0, 0, 1.0], dtype=torch.float64).expand(4, 4))
