"""Exposure integral: sample count and times (eqs. 8-9), the blurred render (eqs. 1-2) and its gradients.

The rasterizer is whatever `motiongs.render.rasterization` is; sharp renders from it are the oracle.
"""

import pytest
import torch

from motiongs import blur, lie, reference, render
from motiongs.errors import ConfigError
from motiongs.slam.config import BlurConfig

W, H = 16, 12

# The float64 dense oracle, and the production rasterizer (whatever `render.rasterization` is; its
# kernels compute in float32, so it is held to float32 rounding).
RASTERIZERS = {
    "reference": (reference.rasterization, torch.float64, 1e-12),
    "render": (render.rasterization, torch.float32, 1e-5),
}


@pytest.fixture(params=list(RASTERIZERS))
def raster(request):
    """(rasterization function, dtype of the test inputs, absolute image tolerance)."""
    return RASTERIZERS[request.param]


def scene(rng, n=12, dtype=torch.float64, device="cpu"):
    """Random Gaussians 3-5 m in front of a camera at the origin, and its intrinsics."""
    g = dict(
        means=torch.cat([2 * torch.rand(n, 2, generator=rng) - 1, 3 + 2 * torch.rand(n, 1, generator=rng)], -1),
        quats=torch.randn(n, 4, generator=rng),
        scales=0.1 + 0.25 * torch.rand(n, 3, generator=rng),
        opacities=0.3 + 0.6 * torch.rand(n, generator=rng),
        colors=torch.rand(n, 3, generator=rng),
    )
    g = {k: v.to(dtype=dtype, device=device) for k, v in g.items()}
    K = torch.tensor([[14.0, 0, W / 2], [0, 14.0, H / 2], [0, 0, 1]], dtype=dtype, device=device)
    return g, K


def exposure_poses(rng, dtype=torch.float64, device="cpu", rot=0.08, trans=0.2):
    """A start pose near identity and an end pose moved by a random twist of the given size."""
    xi0 = torch.cat([0.05 * torch.randn(3, generator=rng), 0.02 * torch.randn(3, generator=rng)])
    d = torch.cat([trans * torch.randn(3, generator=rng), rot * torch.randn(3, generator=rng)])
    T0 = lie.se3_exp(xi0.double())
    T1 = lie.apply_delta(T0, d.double())
    return T0.to(dtype=dtype, device=device), T1.to(dtype=dtype, device=device)


def sharp(g, K, viewmats, rasterize=reference.rasterization, **kw):  # [C, 4, 4] -> [C, H, W, 3], one call each
    return torch.cat([rasterize(g["means"], g["quats"], g["scales"], g["opacities"], g["colors"],
                                vm[None], K[None], W, H, **kw)[0] for vm in viewmats])


# -- eq. 8 and 9 -----------------------------------------------------------------------------------------

def test_num_samples_eq8():
    cfg = BlurConfig(n0=9, alpha=0.05, n_min=3, n_max=33)
    assert blur.num_samples(0.0, 0.03, cfg) == 9
    # 400 px/s over 50 ms = 20 px of blur -> 9 (1 + 0.05 * 20) = 18
    assert blur.num_samples(400.0, 0.05, cfg) == 18
    assert blur.num_samples(torch.tensor(400.0), 0.05, cfg) == 18
    assert blur.num_samples(1e6, 0.05, cfg) == 33  # clamped above
    assert blur.num_samples(0.0, 0.05, BlurConfig(n0=2, n_min=3)) == 3  # clamped below
    assert blur.num_samples(1e3, 0.0, cfg) == 9  # no exposure, no extra samples


def test_num_samples_bad_input():
    with pytest.raises(ConfigError, match="n_min"):
        blur.num_samples(1.0, 0.01, BlurConfig(n_min=5, n_max=4))
    with pytest.raises(ValueError, match="mean_speed"):
        blur.num_samples(float("nan"), 0.01, BlurConfig())
    with pytest.raises(ValueError, match="exposure"):
        blur.num_samples(1.0, -0.01, BlurConfig())


# -- the image-motion floor (blur.max_subframe_px, not in the paper) --------------------------------------

def _dense_path_px(means, T0, T1, K, steps=257):
    """Oracle: projected path length of each point along the geodesic, sampled densely, float64. [N]"""
    poses = lie.interpolate(T0, T1, torch.linspace(0, 1, steps, dtype=torch.float64))  # [S, 4, 4]
    cam = torch.einsum("sij,nj->sni", poses[:, :3, :3], means) + poses[:, None, :3, 3]
    uv = cam[..., :2] / cam[..., 2:] * K[[0, 1], [0, 1]] + K[[0, 1], [2, 2]]
    return (uv[1:] - uv[:-1]).norm(dim=-1).sum(0)


def test_image_motion_px_sideways_translation(rng, device):
    """A sideways move dx with every point at depth z: each point travels fx dx / z pixels."""
    z, dx, fx = 2.0 + 2.0 * float(torch.rand(1, generator=rng)), 0.05 + 0.1 * float(torch.rand(1, generator=rng)), 14.0
    n = 40
    means = torch.stack([z * (torch.rand(n, generator=rng) - 0.5) * W / fx,
                         z * (torch.rand(n, generator=rng) - 0.5) * H / fx, torch.full((n,), z)], -1)
    _, K = scene(rng)
    T0 = torch.eye(4, dtype=torch.float64)
    T1 = T0.clone()
    T1[0, 3] = -dx  # world-to-camera: the camera moves +dx
    px = blur.image_motion_px(means.to(device), T0, T1, K, W, H, quantile=0.5, near_plane=0.01)
    assert px == pytest.approx(fx * dx / z, rel=1e-5)


def test_image_motion_px_general_motion_against_dense_path(rng, device):
    """Rotation and translation: the two chords hold the dense path's quantile to a percent."""
    g, K = scene(rng, n=30)
    T0, T1 = exposure_poses(rng, rot=0.03, trans=0.05)
    oracle = _dense_path_px(g["means"], T0, T1, K)
    q = 0.8
    px = blur.image_motion_px(g["means"].float().to(device), T0, T1, K, W, H, quantile=q, near_plane=0.01)
    assert px == pytest.approx(float(torch.quantile(oracle, q)), rel=0.01)
    assert px > 0


def test_image_motion_px_counts_only_points_in_view(device):
    K = torch.tensor([[14.0, 0, W / 2], [0, 14.0, H / 2], [0, 0, 1]], dtype=torch.float64)
    T0 = torch.eye(4, dtype=torch.float64)
    T1 = T0.clone()
    T1[0, 3] = -0.1
    empty = torch.zeros(0, 3, device=device)
    assert blur.image_motion_px(empty, T0, T1, K, W, H, quantile=0.95, near_plane=0.01) == 0.0
    # behind the camera, and far outside the image: no motion is measured from them
    away = torch.tensor([[0.0, 0.0, -2.0], [50.0, 0.0, 2.0]], device=device)
    assert blur.image_motion_px(away, T0, T1, K, W, H, quantile=0.95, near_plane=0.01) == 0.0
    # one point in view (at 2 m: 14 * 0.1 / 2 = 0.7 px) among them sets it
    pts = torch.cat([away, torch.tensor([[0.0, 0.0, 2.0]], device=device)])
    assert blur.image_motion_px(pts, T0, T1, K, W, H, quantile=0.95, near_plane=0.01) == pytest.approx(0.7, rel=1e-5)


def test_motion_samples_spacing():
    cfg = BlurConfig(n0=9, n_min=3, n_max=33, max_subframe_px=0.5)
    assert blur.motion_samples(4.0, cfg) == 9  # 8 intervals of exactly 0.5 px
    assert blur.motion_samples(4.1, cfg) == 10
    assert blur.motion_samples(0.0, cfg) == 3  # clamped below
    assert blur.motion_samples(100.0, cfg) == 33  # clamped above
    assert blur.motion_samples(4.0, BlurConfig(max_subframe_px=0.0)) == 3  # off


@pytest.mark.parametrize("n", [2, 5, 9, 17])
def test_sample_weights_and_the_blur_width_they_model(n):
    """Docstring of `sample_weights`: the variance of eq. 9's times under each rule, against the
    continuous exposure's 1/12."""
    t = blur.sample_times(n)
    for rule, ratio in (("equal", (n + 1) / (n - 1)), ("trapezoid", 1 + 2 / (n - 1) ** 2)):
        w = blur.sample_weights(n, rule, dtype=torch.float64)
        assert float(w.sum()) == pytest.approx(1.0)
        mean = float((w * t).sum())
        assert mean == pytest.approx(0.5)
        assert float((w * (t - mean) ** 2).sum()) * 12 == pytest.approx(ratio)
    assert torch.equal(blur.sample_weights(1, "trapezoid"), torch.ones(1))
    with pytest.raises(ValueError, match="rule"):
        blur.sample_weights(3, "simpson")


def test_weighted_image_and_alpha_are_the_weighted_sub_frames(rng, device):
    g, K = scene(rng, device=device, dtype=torch.float32)
    T0, T1 = exposure_poses(rng, device=device, dtype=torch.float32)
    out = blur.render_blurred(**g, viewmat_start=T0, viewmat_end=T1, K=K, width=W, height=H, n_samples=5,
                              weights="trapezoid")
    w = torch.tensor([0.5, 1, 1, 1, 0.5], device=device) / 4
    torch.testing.assert_close(out.image, (w[:, None, None, None] * out.subframes).sum(0))
    torch.testing.assert_close(out.alpha, (w[:, None, None, None] * out.alphas).sum(0))


def test_sample_times_eq9():
    assert torch.equal(blur.sample_times(1), torch.tensor([0.5], dtype=torch.float64))
    assert torch.equal(blur.sample_times(2), torch.tensor([0.0, 1.0], dtype=torch.float64))
    t = blur.sample_times(9, dtype=torch.float32)
    assert t.dtype == torch.float32 and t[0] == 0 and t[-1] == 1
    assert torch.allclose(t.diff(), torch.full((8,), 1 / 8))
    with pytest.raises(ValueError):
        blur.sample_times(0)


# -- eq. 1 and 2 -----------------------------------------------------------------------------------------

def test_no_motion_gives_sharp_render(rng, device, raster):
    rasterize, dtype, tol = raster
    g, K = scene(rng, dtype=dtype, device=device)
    T0, _ = exposure_poses(rng, dtype, device)
    out = blur.render_blurred(**g, viewmat_start=T0, viewmat_end=T0.clone(), K=K, width=W, height=H, n_samples=5,
                              rasterizer=rasterize)
    ref = sharp(g, K, T0[None], rasterize)[0]
    # T0^-1 T0 is the identity up to rounding only, so the sub-frame poses equal T0 to pose precision
    pose_tol = 1e-6 if dtype == torch.float32 else 1e-14
    assert (out.viewmats - T0).abs().max() < pose_tol
    assert (out.image - ref).abs().max() < max(tol, 10 * pose_tol)
    assert ref.abs().max() > 0.1  # the scene is in view


@pytest.mark.parametrize("n", [1, 2, 5])
def test_blurred_is_mean_of_sharp_renders(rng, device, raster, n):
    rasterize, dtype, tol = raster
    g, K = scene(rng, dtype=dtype, device=device)
    T0, T1 = exposure_poses(rng, dtype=dtype, device=device)
    out = blur.render_blurred(**g, viewmat_start=T0, viewmat_end=T1, K=K, width=W, height=H, n_samples=n,
                              rasterizer=rasterize)
    assert out.image.shape == (H, W, 3) and out.subframes.shape == (n, H, W, 3)
    assert out.alphas.shape == (n, H, W, 1) and out.meta["means2d"].shape == (n, 12, 2)
    poses = lie.interpolate(T0, T1, blur.sample_times(n, dtype=dtype, device=device))
    pose_tol = 1e-6 if dtype == torch.float32 else 1e-12
    assert torch.allclose(out.viewmats, poses, atol=pose_tol)
    if n > 1:
        assert torch.allclose(out.viewmats[0], T0, atol=pose_tol)
        assert torch.allclose(out.viewmats[-1], T1, atol=pose_tol)
    sub = sharp(g, K, poses, rasterize)
    assert torch.allclose(out.subframes, sub, atol=tol)
    assert torch.allclose(out.image, sub.mean(0), atol=tol)
    if n > 1:  # the motion really blurs: sub-frames differ
        assert (sub[0] - sub[-1]).abs().max() > 0.05


def test_covars2d_add_shared_and_per_subframe(rng, device, raster):
    rasterize, dtype, tol = raster
    g, K = scene(rng, dtype=dtype, device=device)
    T0, T1 = exposure_poses(rng, dtype=dtype, device=device)
    n, N = 3, g["means"].shape[0]
    a = torch.randn(n, N, 2, 2, generator=rng, dtype=torch.float64).to(dtype=dtype, device=device)
    per = 0.5 * a @ a.transpose(-1, -2)  # [n, N, 2, 2] PSD
    kw = dict(viewmat_start=T0, viewmat_end=T1, K=K, width=W, height=H, n_samples=n, rasterizer=rasterize)
    out = blur.render_blurred(**g, covars2d_add=per, **kw)
    poses = lie.interpolate(T0, T1, blur.sample_times(n, dtype=dtype, device=device))
    sub = torch.cat([rasterize(g["means"], g["quats"], g["scales"], g["opacities"], g["colors"],
                               poses[k:k + 1], K[None], W, H, covars2d_add=per[k:k + 1])[0]
                     for k in range(n)])
    assert torch.allclose(out.image, sub.mean(0), atol=tol)
    shared = blur.render_blurred(**g, covars2d_add=per[0], **kw)
    expanded = blur.render_blurred(**g, covars2d_add=per[:1].expand(n, N, 2, 2), **kw)
    assert torch.allclose(shared.image, expanded.image, atol=tol)
    assert not torch.allclose(shared.image, blur.render_blurred(**g, **kw).image, atol=1e-3)
    with pytest.raises(ValueError, match="covars2d_add"):
        blur.render_blurred(**g, covars2d_add=per[:2], **kw)


def test_converges_to_dense_exposure_integral(rng, device, raster):
    """Error against a 129-pose trapezoidal integral falls as N grows (the equal-weight rule is O(1/N))."""
    rasterize, dtype, _ = raster
    g, K = scene(rng, dtype=dtype, device=device)
    T0, T1 = exposure_poses(rng, dtype=dtype, device=device, rot=0.15, trans=0.4)
    poses = lie.interpolate(T0, T1, blur.sample_times(129, dtype=dtype, device=device))
    dense = torch.cat([rasterize(g["means"], g["quats"], g["scales"], g["opacities"], g["colors"],
                                 poses[i:i + 43], K[None].expand(43, 3, 3), W, H)[0]
                       for i in range(0, 129, 43)])
    wts = torch.ones(129, dtype=dtype, device=device)
    wts[0] = wts[-1] = 0.5
    reference = (wts[:, None, None, None] * dense).sum(0) / wts.sum()
    errs = {}
    for rule in ("equal", "trapezoid"):
        errs[rule] = []
        for n in [2, 3, 5, 9, 17, 33]:
            out = blur.render_blurred(**g, viewmat_start=T0, viewmat_end=T1, K=K, width=W, height=H, n_samples=n,
                                      weights=rule, rasterizer=rasterize)
            errs[rule].append((out.image - reference).abs().mean().item())
        print(f"{rule}: mean abs error vs dense integral, N = 2..33:", [f"{e:.2e}" for e in errs[rule]])
    e = errs["equal"]
    assert all(b < a for a, b in zip(e, e[1:]))
    assert e[-1] < 0.2 * e[1]
    # the trapezoid rule (blur.weights: trapezoid) is the better quadrature from a few sub-frames on
    assert all(t < q for t, q in zip(errs["trapezoid"][2:], e[2:]))


# -- gradients -------------------------------------------------------------------------------------------

def near_discontinuity(g, K, viewmats, margin=1e-4):
    """True when some pixel of some sub-frame sits within `margin` (relative) of one of the image model's
    jumps: alpha = 1/255 (skip threshold) or transmittance = 1e-4 (early stop). Finite differences across
    a jump measure the jump, not the gradient, so such draws are not used for them."""
    covars = reference.quat_scale_to_covar(g["quats"], g["scales"])
    means_c, covars_c = reference.world_to_camera(g["means"], covars, viewmats)
    n = viewmats.shape[0]
    means2d, _, conics, depths, radii = reference.project(means_c, covars_c, K[None].expand(n, 3, 3), W, H,
                                                          0.01, 1e10, 0.3)
    ys, xs = torch.meshgrid(torch.arange(H, dtype=K.dtype) + 0.5, torch.arange(W, dtype=K.dtype) + 0.5,
                            indexing="ij")
    d = torch.stack([xs, ys], -1).reshape(1, -1, 1, 2).to(K.device) - means2d[:, None]  # [C, P, N, 2]
    a, b, c = conics.unbind(-1)
    half_q = 0.5 * (a[:, None] * d[..., 0] ** 2 + c[:, None] * d[..., 1] ** 2) + b[:, None] * d[..., 0] * d[..., 1]
    alpha = torch.clamp_max(g["opacities"] * torch.exp(-half_q), reference.ALPHA_MAX)
    alpha = torch.where((radii > 0).any(-1)[:, None], alpha, 0.0)
    if ((alpha / reference.ALPHA_MIN - 1).abs() < margin).any():
        return True
    order = depths.argsort(dim=-1, stable=True)  # [C, N]
    used = torch.where(alpha >= reference.ALPHA_MIN, alpha, 0.0).gather(-1, order[:, None].expand_as(alpha))
    t_after = torch.cumprod(1 - used, -1)
    return bool(((t_after / reference.T_MIN - 1).abs() < margin).any())


def fd_safe_draw(rng, n_gauss, n_samples, device):
    """A scene and exposure whose sub-frames keep clear of the image model's jumps (see above)."""
    for _ in range(50):
        g, K = scene(rng, n=n_gauss, device=device)
        T0, T1 = exposure_poses(rng, device=device)
        if not near_discontinuity(g, K, lie.interpolate(T0, T1, blur.sample_times(n_samples, device=device))):
            return g, K, T0, T1
    raise AssertionError("no draw clear of the alpha / transmittance thresholds in 50 tries")


def test_gradients_to_both_exposure_poses(rng, device):
    """Through the 6-vector deltas of both poses, against central finite differences in float64."""
    g, K, T0, T1 = fd_safe_draw(rng, 8, 4, device)
    weights = torch.rand(H, W, 3, generator=rng, dtype=torch.float64).to(device)

    def loss(xi0, xi1):
        out = blur.render_blurred(**g, viewmat_start=lie.apply_delta(T0, xi0), viewmat_end=lie.apply_delta(T1, xi1),
                                  K=K, width=W, height=H, n_samples=4, rasterizer=reference.rasterization)
        return (weights * out.image).sum()

    xi0 = torch.zeros(6, dtype=torch.float64, device=device, requires_grad=True)
    xi1 = torch.zeros(6, dtype=torch.float64, device=device, requires_grad=True)
    g0, g1 = torch.autograd.grad(loss(xi0, xi1), (xi0, xi1))
    assert g0.abs().max() > 1e-3 and g1.abs().max() > 1e-3  # both ends of the exposure matter
    eps = 1e-6
    for grad, which in [(g0, 0), (g1, 1)]:
        fd = torch.zeros(6, dtype=torch.float64)
        for i in range(6):
            e = torch.zeros(6, dtype=torch.float64, device=device)
            e[i] = eps
            args_p = (e, xi1.detach()) if which == 0 else (xi0.detach(), e)
            args_m = (-e, xi1.detach()) if which == 0 else (xi0.detach(), -e)
            fd[i] = (loss(*args_p) - loss(*args_m)).item() / (2 * eps)
        assert torch.allclose(grad.cpu(), fd, rtol=1e-4, atol=1e-6), (which, grad, fd)


def test_gradients_to_gaussians(rng, device):
    g, K, T0, T1 = fd_safe_draw(rng, 5, 3, device)

    def image(means, opacities, colors):
        return blur.render_blurred(means, g["quats"], g["scales"], opacities, colors, T0, T1, K, W, H, 3,
                                   rasterizer=reference.rasterization).image

    args = tuple(g[k].clone().requires_grad_() for k in ("means", "opacities", "colors"))
    assert torch.autograd.gradcheck(image, args, eps=1e-6, atol=1e-5)


def test_production_gradients_match_oracle(rng, device):
    """`render.rasterization` (float32 kernels) gives the oracle's gradients to both poses and the Gaussians."""
    g64, K64, T0, T1 = fd_safe_draw(rng, 10, 5, device)  # float32 and float64 agree on every threshold
    weights = torch.rand(H, W, 3, generator=rng, dtype=torch.float64).to(device)
    grads = {}
    for name, dtype in [("reference", torch.float64), ("render", torch.float32)]:
        rasterize = RASTERIZERS[name][0]
        g = {k: v.detach().to(dtype).clone().requires_grad_() for k, v in g64.items()}
        xi0 = torch.zeros(6, dtype=dtype, device=device, requires_grad=True)
        xi1 = torch.zeros(6, dtype=dtype, device=device, requires_grad=True)
        out = blur.render_blurred(**g, viewmat_start=lie.apply_delta(T0.to(dtype), xi0),
                                  viewmat_end=lie.apply_delta(T1.to(dtype), xi1), K=K64.to(dtype), width=W, height=H,
                                  n_samples=5, rasterizer=rasterize)
        (weights.to(dtype) * out.image).sum().backward()
        grads[name] = [xi0.grad, xi1.grad] + [g[k].grad for k in ("means", "scales", "opacities", "colors")]
    for a, b in zip(grads["reference"], grads["render"]):
        scale = a.abs().max().item()
        assert scale > 0
        assert (a - b.double()).abs().max() < 1e-3 * scale


def test_sh_colours_backgrounds_and_depth(rng, device, raster):
    """Options pass through: SH colours (view-dependent per sub-frame), a shared background, RGB+ED."""
    rasterize, dtype, tol = raster
    g, K = scene(rng, dtype=dtype, device=device)
    g["colors"] = (0.3 * torch.randn(g["means"].shape[0], 4, 3, generator=rng)).to(dtype=dtype, device=device)
    T0, T1 = exposure_poses(rng, dtype=dtype, device=device)
    bg = torch.tensor([0.2, 0.5, 0.9], dtype=dtype, device=device)
    n = 3
    out = blur.render_blurred(**g, viewmat_start=T0, viewmat_end=T1, K=K, width=W, height=H, n_samples=n,
                              sh_degree=1, backgrounds=bg, render_mode="RGB+ED", rasterizer=rasterize)
    assert out.image.shape == (H, W, 4)
    sub = sharp(g, K, out.viewmats, rasterize, sh_degree=1, backgrounds=bg[None], render_mode="RGB+ED")
    assert torch.allclose(out.subframes, sub, atol=tol * 10)  # ED divides by alpha
    assert torch.allclose(out.image, sub.mean(0), atol=tol * 10)
    assert (out.subframes[0, ..., :3] - out.subframes[-1, ..., :3]).abs().max() > 0.01


def test_poses_on_host_gaussians_on_device(rng, device):
    """The geodesic may be computed on the CPU for Gaussians on a GPU; gradients come back to the host."""
    if device.type != "cuda":
        pytest.skip("needs MOTIONGS_TEST_DEVICE=cuda:N")
    g, K = scene(rng, dtype=torch.float32, device=device)
    T0, T1 = exposure_poses(rng, dtype=torch.float32)
    xi = torch.zeros(6, requires_grad=True)
    out = blur.render_blurred(**g, viewmat_start=lie.apply_delta(T0, xi), viewmat_end=T1, K=K.cpu(), width=W,
                              height=H, n_samples=5)
    ref = blur.render_blurred(**g, viewmat_start=T0.to(device), viewmat_end=T1.to(device), K=K, width=W,
                              height=H, n_samples=5)
    assert out.image.device == g["means"].device
    assert torch.allclose(out.image, ref.image, atol=1e-5)
    out.image.sum().backward()
    assert xi.grad is not None and xi.grad.abs().max() > 0


@pytest.mark.parametrize("own_K", [False, True], ids=["shared K", "K per exposure"])
def test_several_exposures_in_one_call_equal_separate_renders(rng, device, raster, own_K):
    """`render_exposures` (the window BA's batched call): each exposure's render, its meta slice and the
    gradients to the Gaussians, the poses and the addend equal those of one `render_blurred` per exposure,
    with sub-frame counts that differ and an addend on only one of them; with one K for all or one each
    (the event view of events.pixel_alignment = render moves the principal point)."""
    rasterize, dtype, tol = raster
    g, K = scene(rng, dtype=dtype, device=device)
    N = g["means"].shape[0]
    counts = (3, 1, 5)
    Ks = [K.clone() for _ in counts]
    if own_K:
        for k in Ks[1:]:
            k[:2, 2] += torch.rand(2, generator=rng, dtype=torch.float64).to(dtype=dtype, device=device)
    K_arg = torch.stack(Ks) if own_K else K
    poses = [exposure_poses(rng, dtype=dtype, device=device) for _ in counts]
    a = torch.randn(N, 2, 2, generator=rng, dtype=torch.float64).to(dtype=dtype, device=device)
    adds = [None, None, (0.5 * a @ a.transpose(-1, -2)).requires_grad_()]  # [N, 2, 2] PSD on the last
    weights = torch.rand(len(counts), H, W, 3, generator=rng, dtype=torch.float64).to(dtype=dtype, device=device)

    def run(batched: bool):
        gg = {k: v.detach().clone().requires_grad_() for k, v in g.items()}
        xis = [torch.zeros(6, dtype=dtype, device=device, requires_grad=True) for _ in counts]
        starts = [lie.apply_delta(T0, xi) for (T0, _), xi in zip(poses, xis)]
        times = [blur.sample_times(n, dtype=dtype, device=device) for n in counts]
        if batched:
            parts = [(blur.subframe_viewmats(s, T1, t), t, add)
                     for s, (_, T1), t, add in zip(starts, poses, times, adds)]
            renders, meta = blur.render_exposures(**gg, exposures=parts, K=K_arg, width=W, height=H,
                                                  rasterizer=rasterize)
            assert meta["means2d"].shape[0] == sum(counts)
        else:
            renders = [blur.render_blurred(**gg, viewmat_start=s, viewmat_end=T1, K=k, width=W, height=H, n_samples=n,
                                           covars2d_add=add, rasterizer=rasterize)
                       for s, (_, T1), n, add, k in zip(starts, poses, counts, adds, Ks)]
        loss = sum((w * r.image).sum() for w, r in zip(weights, renders))
        if adds[2].grad is not None:
            adds[2].grad = None
        loss.backward()
        grads = [gg[k].grad.clone() for k in ("means", "scales", "opacities", "colors")]
        return renders, grads + [xi.grad.clone() for xi in xis] + [adds[2].grad.clone()]

    batched, grads_b = run(True)
    separate, grads_s = run(False)
    for b, s, n in zip(batched, separate, counts):
        assert b.subframes.shape[0] == n and b.meta["n_cameras"] == n
        assert torch.allclose(b.image, s.image, atol=tol) and torch.allclose(b.alphas, s.alphas, atol=tol)
        assert torch.allclose(b.meta["means2d"], s.meta["means2d"], atol=tol)
        assert torch.equal(b.meta["radii"], s.meta["radii"])
    for gb, gs in zip(grads_b, grads_s):
        scale = gs.abs().max().item()
        assert scale > 0 and (gb - gs).abs().max().item() <= 1e-4 * scale + tol
    parts = [(blur.subframe_viewmats(T0, T1, blur.sample_times(n, dtype=dtype, device=device)),
              blur.sample_times(n, dtype=dtype, device=device), None) for (T0, T1), n in zip(poses, counts)]
    with pytest.raises(ValueError, match="K must be"):  # neither shared nor one per exposure
        blur.render_exposures(**g, exposures=parts, K=torch.stack(Ks[:2]), width=W, height=H, rasterizer=rasterize)
