"""Dense pure-torch reference of the rasterizer's image model (DESIGN section 3).

Every Gaussian is evaluated against every pixel, sorted by depth, with the same numerics as the Warp
tile rasterizer: eps2d, per-axis radii ceil(3.33 sigma), the Jacobian clamp of gsplat's classic
projection, pixel centres at +0.5, alpha = min(0.999, o exp(-q/2)), q < 0 or alpha < 1/255 skipped, a
pixel stops before the Gaussian that would take T to 1e-4 or below, ties in depth by index.

It works in float64 and float32 with plain torch autograd and is the oracle of the kernel tests (and
of other modules' tests). Memory is O(C H W N): keep it to small images and scenes.
The shared input handling (`prepare`) and the pose-independent 3D covariance also live here, so the
Warp path in `motiongs.render` parses its arguments exactly like the oracle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from motiongs.errors import ConfigError
from motiongs.sh import colors_from_sh, num_sh_bases

RENDER_MODES = ("RGB", "D", "ED", "RGB+D", "RGB+ED")
RADIUS_SIGMAS = 3.33  # exp(-3.33^2 / 2) < 1/255: outside this box alpha is below the skip threshold
ALPHA_MAX = 0.999
ALPHA_MIN = 1.0 / 255.0
T_MIN = 1e-4
FOV_CLAMP = 0.3  # the Jacobian is evaluated within the image plus 0.3 tan(fov/2) on each side
ED_MIN_ALPHA = 1e-10


@dataclass
class Prepared:
    """Validated, broadcast inputs shared by the reference and the Warp path."""

    means: torch.Tensor  # [N, 3]
    covars: torch.Tensor  # [N, 3, 3] world-space 3D covariances (pose independent, computed once)
    opacities: torch.Tensor  # [N]
    colors: torch.Tensor | None  # [C, N, D] per-camera colour channels (None in depth-only modes)
    viewmats: torch.Tensor  # [C, 4, 4]
    Ks: torch.Tensor  # [C, 3, 3]
    backgrounds: torch.Tensor | None  # [C, D]
    covars2d_add: torch.Tensor | None  # [C, N, 2, 2]
    render_mode: str


def quat_scale_to_covar(quats: torch.Tensor, scales: torch.Tensor) -> torch.Tensor:
    """Sigma = R S S^T R^T from wxyz quaternions (normalised here) and scales.

    quats: [N, 4], scales: [N, 3].  Returns [N, 3, 3].
    """
    q = quats / quats.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    rot = torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(-1, 3, 3)
    m = rot * scales[:, None, :]  # R S
    return m @ m.transpose(-1, -2)


def _check(cond: bool, what: str, t: torch.Tensor | None = None) -> None:
    if not cond:
        raise ValueError(f"rasterization: {what}" + ("" if t is None else f", got {tuple(t.shape)}"))


def prepare(
    means, quats, scales, opacities, colors, viewmats, Ks, width, height, *,
    sh_degree=None, backgrounds=None, render_mode="RGB", covars=None, covars2d_add=None, tile_size=16,
    covariance=quat_scale_to_covar, sh_colors=colors_from_sh,
) -> Prepared:
    """Validate shapes and options, build 3D covariances and per-camera colours (through `covariance`
    and `sh_colors`, which the Warp path replaces by its kernels; same signatures as the defaults)."""
    if render_mode not in RENDER_MODES:
        raise ConfigError(f"render_mode must be one of {', '.join(RENDER_MODES)}, got {render_mode!r}")
    if not (isinstance(tile_size, int) and tile_size > 0):
        raise ConfigError(f"tile_size must be a positive integer, got {tile_size!r}")
    if not (int(width) > 0 and int(height) > 0):
        raise ConfigError(f"image size must be positive, got {width}x{height}")
    _check(means.dim() == 2 and means.shape[1] == 3, f"means must be [N, 3], got {tuple(means.shape)}")
    n = means.shape[0]
    _check(viewmats.dim() == 3 and viewmats.shape[1:] == (4, 4), "viewmats must be [C, 4, 4]", viewmats)
    c = viewmats.shape[0]
    _check(Ks.shape == (c, 3, 3), f"Ks must be [C, 3, 3] = [{c}, 3, 3], got {tuple(Ks.shape)}")
    _check(opacities.shape == (n,), f"opacities must be [N] = [{n}], got {tuple(opacities.shape)}")
    if covars is None:
        _check(quats is not None and scales is not None, "quats and scales are required when covars is None")
        _check(quats.shape == (n, 4), f"quats must be [N, 4] wxyz, got {tuple(quats.shape)}")
        _check(scales.shape == (n, 3), f"scales must be [N, 3], got {tuple(scales.shape)}")
        covars3d = covariance(quats, scales)
    else:
        _check(covars.shape == (n, 3, 3), f"covars must be [N, 3, 3], got {tuple(covars.shape)}")
        covars3d = covars
    if covars2d_add is not None:
        _check(covars2d_add.shape == (c, n, 2, 2), "covars2d_add must be [C, N, 2, 2]", covars2d_add)

    cols = None
    if render_mode not in ("D", "ED"):
        if sh_degree is not None:
            if not (isinstance(sh_degree, int) and 0 <= sh_degree <= 3):
                raise ConfigError(f"sh_degree must be 0..3 or None, got {sh_degree!r}")
            _check(
                colors.dim() == 3 and colors.shape[0] == n and colors.shape[2] == 3
                and colors.shape[1] >= num_sh_bases(sh_degree),
                f"SH colors must be [N, K >= {num_sh_bases(sh_degree)}, 3], got {tuple(colors.shape)}",
            )
            cols = sh_colors(sh_degree, means, colors, viewmats)
        elif colors.dim() == 2:
            _check(colors.shape[0] == n, f"colors must be [N, D] or [C, N, D], got {tuple(colors.shape)}")
            cols = colors[None].expand(c, -1, -1)
        else:
            _check(colors.dim() == 3 and colors.shape[:2] == (c, n), "colors must be [N, D] or [C, N, D]", colors)
            cols = colors
    if backgrounds is not None and cols is not None:
        _check(backgrounds.shape == (c, cols.shape[-1]), f"backgrounds must be [C, {cols.shape[-1]}]", backgrounds)
    return Prepared(means, covars3d, opacities, cols, viewmats, Ks, backgrounds if cols is not None else None,
                    covars2d_add, render_mode)


def world_to_camera(means, covars, viewmats):
    """means [N, 3], covars [N, 3, 3], viewmats [C, 4, 4] -> means_c [C, N, 3], covars_c [C, N, 3, 3]."""
    rot = viewmats[:, :3, :3]
    trans = viewmats[:, :3, 3]
    means_c = torch.einsum("cij,nj->cni", rot, means) + trans[:, None, :]
    covars_c = torch.einsum("cij,njk,clk->cnil", rot, covars, rot)
    return means_c, covars_c


def project(means_c, covars_c, Ks, width, height, near_plane, far_plane, eps2d, covars2d_add=None):
    """EWA perspective projection with gsplat's classic culling.

    means_c [C, N, 3], covars_c [C, N, 3, 3], Ks [C, 3, 3], covars2d_add [C, N, 2, 2] or None.
    Returns means2d [C, N, 2], covars2d [C, N, 2, 2] (with covars2d_add, before eps2d),
    conics [C, N, 3] (a, b, c of the inverse of covars2d + eps2d I), depths [C, N], radii [C, N, 2] int32.
    Culled Gaussians have radii 0 and zeros elsewhere.
    """
    x, y, z = means_c.unbind(-1)
    fx, fy = Ks[:, 0, 0, None], Ks[:, 1, 1, None]
    cx, cy = Ks[:, 0, 2, None], Ks[:, 1, 2, None]
    in_range = (z > near_plane) & (z < far_plane)
    zs = torch.where(in_range, z, torch.ones_like(z))  # safe depth: culled entries get no NaN gradients
    tan_x, tan_y = 0.5 * width / fx, 0.5 * height / fy
    lim_xp, lim_xn = (width - cx) / fx + FOV_CLAMP * tan_x, cx / fx + FOV_CLAMP * tan_x
    lim_yp, lim_yn = (height - cy) / fy + FOV_CLAMP * tan_y, cy / fy + FOV_CLAMP * tan_y
    tx = zs * torch.minimum(lim_xp, torch.maximum(-lim_xn, x / zs))
    ty = zs * torch.minimum(lim_yp, torch.maximum(-lim_yn, y / zs))
    zero = torch.zeros_like(zs)
    jac = torch.stack(
        [fx / zs, zero, -fx * tx / (zs * zs), zero, fy / zs, -fy * ty / (zs * zs)], dim=-1
    ).reshape(*zs.shape, 2, 3)
    cov2d = jac @ covars_c @ jac.transpose(-1, -2)
    if covars2d_add is not None:
        cov2d = cov2d + covars2d_add
    a = cov2d[..., 0, 0] + eps2d
    b = 0.5 * (cov2d[..., 0, 1] + cov2d[..., 1, 0])
    c = cov2d[..., 1, 1] + eps2d
    det = a * c - b * b
    det_ok = det > 0
    dets = torch.where(det_ok, det, torch.ones_like(det))
    conics = torch.stack([c / dets, -b / dets, a / dets], dim=-1)
    means2d = torch.stack([fx * x / zs + cx, fy * y / zs + cy], dim=-1)
    rx = torch.ceil(RADIUS_SIGMAS * torch.sqrt(a.clamp_min(0).detach()))
    ry = torch.ceil(RADIUS_SIGMAS * torch.sqrt(c.clamp_min(0).detach()))
    mx, my = means2d[..., 0].detach(), means2d[..., 1].detach()
    inside = (mx + rx > 0) & (mx - rx < width) & (my + ry > 0) & (my - ry < height)
    valid = in_range & det_ok & ((rx > 0) | (ry > 0)) & inside
    radii = torch.where(valid[..., None], torch.stack([rx, ry], dim=-1), torch.zeros_like(means2d)).to(torch.int32)
    keep = valid[..., None]
    return (
        torch.where(keep, means2d, 0.0),
        torch.where(keep[..., None], cov2d, 0.0),
        torch.where(keep, conics, 0.0),
        torch.where(valid, z, 0.0),
        radii,
    )


def add_compensation(covars2d, covars2d_add, radii, eps2d):
    """The factor that keeps each footprint's integral when covars2d_add widens it: the ratio of the
    Gaussian's 2D normalisers, sqrt(det(S - A + eps I) / det(S + eps I)), where S is the projected
    covariance with the addend A in it (as `project` returns it). Widening a kernel at the same peak adds
    light that motion blur never adds (a convolution keeps the integral); this rescales the opacity the
    way a convolution with A scales the peak. 1 for culled Gaussians, and at most 1 (an addend that
    narrows a footprint, which blur never does, is not compensated).

    covars2d [C, N, 2, 2], covars2d_add [C, N, 2, 2], radii [C, N, 2] -> [C, N]."""
    def det(m):  # of m + eps I, symmetrised as the projection's conic is
        b = 0.5 * (m[..., 0, 1] + m[..., 1, 0])
        return (m[..., 0, 0] + eps2d) * (m[..., 1, 1] + eps2d) - b * b

    after, before = det(covars2d), det(covars2d - covars2d_add)
    valid = (radii > 0).any(-1) & (after > 0) & (before > 0)
    ratio = before / torch.where(valid, after, torch.ones_like(after))
    return torch.where(valid, ratio.clamp(0.0, 1.0).sqrt(), torch.ones_like(ratio))


def camera_opacities(opacities, covars2d, covars2d_add, radii, eps2d, conserve_add_energy):
    """Opacities [N] -> [C, N] as each camera blends them: times `add_compensation` when the addend is
    to keep each footprint's integral (events.add_energy = "conserve"), else the same for every camera."""
    n_cams = radii.shape[0]
    if conserve_add_energy and covars2d_add is not None:
        return opacities[None] * add_compensation(covars2d, covars2d_add.to(covars2d.dtype), radii, eps2d)
    return opacities[None].expand(n_cams, -1)


def blend(means2d, conics, opacities, colors, depths, radii, width, height):
    """Dense front-to-back blending of every Gaussian at every pixel centre.

    means2d [C, N, 2], conics [C, N, 3], opacities [C, N], colors [C, N, X], depths [C, N], radii [C, N, 2].
    Returns renders [C, H, W, X], alphas [C, H, W, 1], n_touched [C, N] int32.
    """
    n_cams, n = depths.shape
    dt = means2d.dtype
    ys, xs = torch.meshgrid(
        torch.arange(height, dtype=dt, device=means2d.device) + 0.5,
        torch.arange(width, dtype=dt, device=means2d.device) + 0.5,
        indexing="ij",
    )
    pix = torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=-1)  # [P, 2]
    renders, alphas, touched = [], [], []
    for ci in range(n_cams):  # the oracle may loop over cameras; the kernels do not
        order = torch.sort(depths[ci], stable=True).indices
        valid = (radii[ci, order] > 0).any(-1)  # [N]
        mu, con = means2d[ci, order], conics[ci, order]
        d = pix[:, None, :] - mu[None, :, :]  # [P, N, 2]
        # half the Mahalanobis distance q / 2
        half_q = 0.5 * (con[:, 0] * d[..., 0] ** 2 + con[:, 2] * d[..., 1] ** 2) + con[:, 1] * d[..., 0] * d[..., 1]
        alpha = torch.clamp_max(opacities[ci, order] * torch.exp(-half_q), ALPHA_MAX)
        use = valid[None, :] & (half_q >= 0) & (alpha >= ALPHA_MIN)
        alpha = torch.where(use, alpha, torch.zeros_like(alpha))
        t_after = torch.cumprod(1.0 - alpha, dim=-1)
        t_before = torch.cat([torch.ones_like(t_after[:, :1]), t_after[:, :-1]], dim=-1)
        # T never increases, so "T after stays above T_MIN" selects exactly the prefix a pixel blends.
        blended = use & (t_after > T_MIN)
        w = torch.where(blended, alpha * t_before, torch.zeros_like(alpha))  # [P, N]
        renders.append((w @ colors[ci, order]).reshape(height, width, -1))
        alphas.append(w.sum(-1).reshape(height, width, 1))  # = 1 - T_final, without cancellation
        cnt = (blended & (t_before > 0.5)).sum(0).to(torch.int32)
        touched.append(torch.zeros(n, dtype=torch.int32, device=cnt.device).scatter(0, order, cnt))
    if n_cams == 0:
        x = colors.shape[-1]
        return (means2d.new_zeros(0, height, width, x), means2d.new_zeros(0, height, width, 1),
                torch.zeros(0, n, dtype=torch.int32, device=means2d.device))
    return torch.stack(renders), torch.stack(alphas), torch.stack(touched)


def channel_colors(prep: Prepared, depths: torch.Tensor) -> torch.Tensor:
    """The channels the blending accumulates: colours, depth or both.  Returns [C, N, X]."""
    if prep.render_mode in ("D", "ED"):
        return depths[..., None]
    if prep.render_mode in ("RGB+D", "RGB+ED"):
        return torch.cat([prep.colors, depths[..., None]], dim=-1)
    return prep.colors


def finish(prep: Prepared, renders: torch.Tensor, alphas: torch.Tensor) -> torch.Tensor:
    """Background on the colour channels (C + T bg), then expected depth ED = D / alpha."""
    if prep.backgrounds is not None:
        d = prep.backgrounds.shape[-1]
        bg = prep.backgrounds[:, None, None, :] * (1.0 - alphas)
        renders = torch.cat([renders[..., :d] + bg, renders[..., d:]], dim=-1)
    if prep.render_mode in ("ED", "RGB+ED"):
        renders = torch.cat([renders[..., :-1], renders[..., -1:] / alphas.clamp_min(ED_MIN_ALPHA)], dim=-1)
    return renders


def make_meta(means2d, covars2d, conics, depths, radii, n_touched, opacities, width: int, height: int,
              tile_size: int, n_cameras: int) -> dict:
    """The ``meta`` dict of DESIGN section 3, shared by this reference and the Warp path."""
    return {
        "means2d": means2d, "covars2d": covars2d, "conics": conics, "depths": depths, "radii": radii,
        "n_touched": n_touched, "opacities": opacities, "width": width, "height": height,
        "tile_size": tile_size, "n_cameras": n_cameras,
        "tile_width": math.ceil(width / tile_size), "tile_height": math.ceil(height / tile_size),
    }


def rasterization(
    means, quats, scales, opacities, colors, viewmats, Ks, width, height, *,
    near_plane=0.01, far_plane=1e10, eps2d=0.3, sh_degree=None, backgrounds=None, render_mode="RGB",
    covars=None, covars2d_add=None, tile_size=16, conserve_add_energy=False,
):
    """Same signature and return as `motiongs.render.rasterization`, evaluated densely in torch."""
    width, height = int(width), int(height)
    prep = prepare(
        means, quats, scales, opacities, colors, viewmats, Ks, width, height, sh_degree=sh_degree,
        backgrounds=backgrounds, render_mode=render_mode, covars=covars, covars2d_add=covars2d_add,
        tile_size=tile_size,
    )
    means_c, covars_c = world_to_camera(prep.means, prep.covars, prep.viewmats)
    means2d, covars2d, conics, depths, radii = project(
        means_c, covars_c, prep.Ks, width, height, near_plane, far_plane, eps2d, prep.covars2d_add
    )
    opacities = camera_opacities(prep.opacities, covars2d, prep.covars2d_add, radii, eps2d, conserve_add_energy)
    renders, alphas, n_touched = blend(
        means2d, conics, opacities, channel_colors(prep, depths), depths, radii, width, height
    )
    renders = finish(prep, renders, alphas)
    meta = make_meta(means2d, covars2d, conics, depths, radii, n_touched, prep.opacities, width, height,
                     tile_size, viewmats.shape[0])
    return renders, alphas, meta
