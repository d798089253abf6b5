"""The rasterizer's torch API: `rasterization(...)` with the contract of DESIGN section 3.

Pipeline (float32 on the device of the inputs; grads come back in the inputs' dtype):
  Warp     3D covariances from quats/scales, once for all C cameras (`_CovarFromQuatScale`);
           SH colours per camera (`_ShColors`); both with generated adjoints
  torch    view directions and world -> camera, so v_viewmats is a plain torch reduction (no
           atomics of N Gaussians on 16 floats)
  Warp     projection (`_Project`, generated adjoint) -> binning + blending (`_Rasterize`,
           hand-written backward; "simple" or "tiled" kernels, `set_kernel_variant`)
  torch    backgrounds, ED = D / alpha (shared with the reference, `motiongs.reference.finish`)
The only host synchronisation is reading the number of tile intersections before the sort.
"""

from __future__ import annotations

import math
import os

import torch
import warp as wp

from motiongs import reference, warp_bridge
from motiongs.errors import ConfigError
from motiongs.kernels import binning, project, rasterize

_F32 = torch.float32
VARIANTS = ("auto", "simple", "tiled")
# "simple" (thread per pixel) or "tiled" (block per tile, shared-memory batches, block-reduced
# backward); "auto" = tiled on CUDA, simple on the CPU. Overridable by MOTIONGS_RASTER_KERNEL.
_variant = os.environ.get("MOTIONGS_RASTER_KERNEL", "simple")
# Lanes per block of the tiled kernels: 0 = tile_size^2 (one block per tile); a divisor such as 32
# (one GPU warp per band of a tile) trades more list loads for barrier-free reductions.
_block = int(os.environ.get("MOTIONGS_RASTER_BLOCK", "0"))
# Tile-exact binning (kernels/binning.py): drop box tiles the Gaussian reaches nowhere with
# alpha >= 1/255. Results are identical either way; False restores gsplat's box intersection.
TILE_EXACT = True


def set_kernel_variant(name: str, block: int = 0) -> None:
    """Choose the blending kernels: "simple", "tiled" or "auto" (see `kernel_variant`), and for the
    tiled ones the lanes per block (0: tile_size^2, i.e. one block per tile)."""
    global _variant, _block
    if name not in VARIANTS:
        raise ConfigError(f"rasterizer kernel must be one of {', '.join(VARIANTS)}, got {name!r}")
    if not (isinstance(block, int) and block >= 0):
        raise ConfigError(f"rasterizer block must be a non-negative integer, got {block!r}")
    _variant, _block = name, block


def _block_lanes(tile_size: int) -> int:
    lanes = min(_block, tile_size * tile_size) if _block else tile_size * tile_size  # never above one tile
    if (tile_size * tile_size) % lanes:
        raise ConfigError(f"rasterizer block ({lanes}) must divide tile_size^2 ({tile_size * tile_size})")
    return lanes


def kernel_variant(device: torch.device, tile_size: int) -> str:
    """The kernel layout used on `device`. The tiled kernels need tile_size^2 <= 1024 lanes, and on
    the CPU ``wp.config.enable_cpu_blocks`` (block code runs with one lane otherwise)."""
    name = _variant
    if name == "auto":
        name = "tiled" if device.type == "cuda" and tile_size <= 32 else "simple"
    if name == "tiled":
        if tile_size > 32:
            raise ConfigError(f"tiled rasterizer kernels need tile_size <= 32, got {tile_size}")
        if device.type == "cpu" and not wp.config.enable_cpu_blocks:
            raise ConfigError("tiled rasterizer kernels on the CPU need wp.config.enable_cpu_blocks = True")
    return name


_SCALAR_TYPES = {torch.float32: wp.float32, torch.int32: wp.int32, torch.int64: wp.int64}
_devices: dict[torch.device, wp.Device] = {}


def to_warp(t: torch.Tensor, dtype=None) -> wp.array:
    """Zero-copy Warp view of a contiguous tensor, like `warp_bridge.to_warp` but about twice as cheap
    (no stride or grad handling); the rasterizer converts ~70 tensors per forward + backward."""
    if t.numel() == 0 or not t.is_contiguous():
        return warp_bridge.to_warp(t, dtype)
    dtype = dtype or _SCALAR_TYPES[t.dtype]
    inner = 2 if wp.types.type_is_matrix(dtype) else (1 if wp.types.type_is_vector(dtype) else 0)
    dev = _devices.get(t.device)
    if dev is None:
        dev = _devices[t.device] = wp.device_from_torch(t.device)
    arr = wp.array(ptr=t.data_ptr(), dtype=dtype, shape=tuple(t.shape[: t.dim() - inner]), device=dev, copy=False)
    arr._torch_owner = t  # keep the storage alive as long as the view
    return arr


def _zeros_like_or(t: torch.Tensor | None, like: torch.Tensor) -> torch.Tensor:
    return torch.zeros_like(like) if t is None else t.contiguous()


class _CovarFromQuatScale(torch.autograd.Function):
    """quats [N, 4] wxyz, scales [N, 3] -> covars [N, 3, 3] (pose independent: once for all C)."""

    @staticmethod
    def forward(ctx, quats, scales):
        covars = torch.zeros(quats.shape[0], 3, 3, dtype=_F32, device=quats.device)
        ctx.save_for_backward(quats, scales)
        if quats.shape[0]:
            with warp_bridge.scoped(quats):
                wp.launch(project.covar_from_quat_scale_kernel, dim=quats.shape[0],
                          inputs=[to_warp(quats, wp.vec4), to_warp(scales, wp.vec3)],
                          outputs=[to_warp(covars, wp.mat33)])
        return covars

    @staticmethod
    def backward(ctx, v_covars):
        quats, scales = ctx.saved_tensors
        v_quats, v_scales = torch.zeros_like(quats), torch.zeros_like(scales)
        if quats.shape[0]:
            with warp_bridge.scoped(quats):
                wp.launch(project.covar_from_quat_scale_kernel, dim=quats.shape[0],
                          inputs=[to_warp(quats, wp.vec4), to_warp(scales, wp.vec3)],
                          outputs=[to_warp(torch.empty_like(v_covars), wp.mat33)],
                          adj_inputs=[to_warp(v_quats, wp.vec4), to_warp(v_scales, wp.vec3)],
                          adj_outputs=[to_warp(v_covars.contiguous(), wp.mat33)], adjoint=True)
        return v_quats, v_scales


class _ShColors(torch.autograd.Function):
    """dirs [C, N, 3], coeffs [N, K, 3] -> colors [C, N, 3] = clamp_min(SH(dir) + 0.5, 0)."""

    @staticmethod
    def forward(ctx, dirs, coeffs, degree):
        colors = torch.zeros_like(dirs)
        ctx.degree = degree
        ctx.save_for_backward(dirs, coeffs)
        if dirs.numel():
            with warp_bridge.scoped(dirs):
                wp.launch(project.sh_colors_kernel, dim=dirs.shape[:2],
                          inputs=[to_warp(dirs, wp.vec3), to_warp(coeffs, wp.vec3), degree],
                          outputs=[to_warp(colors, wp.vec3)])
        return colors

    @staticmethod
    def backward(ctx, v_colors):
        dirs, coeffs = ctx.saved_tensors
        v_dirs, v_coeffs = torch.zeros_like(dirs), torch.zeros_like(coeffs)
        if dirs.numel():
            with warp_bridge.scoped(dirs):
                wp.launch(project.sh_colors_kernel, dim=dirs.shape[:2],
                          inputs=[to_warp(dirs, wp.vec3), to_warp(coeffs, wp.vec3), ctx.degree],
                          outputs=[to_warp(torch.empty_like(dirs), wp.vec3)],
                          adj_inputs=[to_warp(v_dirs, wp.vec3), to_warp(v_coeffs, wp.vec3), 0],
                          adj_outputs=[to_warp(v_colors.contiguous(), wp.vec3)], adjoint=True)
        return v_dirs, v_coeffs, None


def _covariance(quats, scales):
    return _CovarFromQuatScale.apply(quats.to(_F32).contiguous(), scales.to(_F32).contiguous())


def _sh_colors(degree, means, coeffs, viewmats):
    """As `sh.colors_from_sh`; the per-(camera, Gaussian) work runs in Warp, the view directions (whose
    gradient reaches the camera centres, i.e. the pose) in torch."""
    campos = -torch.einsum("cji,cj->ci", viewmats[:, :3, :3], viewmats[:, :3, 3])  # [C, 3]
    dirs = means[None, :, :] - campos[:, None, :]  # [C, N, 3]
    return _ShColors.apply(dirs.to(_F32).contiguous(), coeffs.to(_F32).contiguous(), degree)


class _Project(torch.autograd.Function):
    """means_c [C, N, 3], covars_c [C, N, 3, 3], Ks [C, 3, 3], covars2d_add [C, N, 2, 2] or None
    -> means2d [C, N, 2], covars2d [C, N, 2, 2], conics [C, N, 3], depths [C, N], radii [C, N, 2]."""

    @staticmethod
    def forward(ctx, means_c, covars_c, Ks, covars2d_add, width, height, near, far, eps2d):
        n_cams, n = means_c.shape[:2]
        new = lambda *s, dtype=_F32: torch.zeros(*s, dtype=dtype, device=means_c.device)
        out = (new(n_cams, n, 2), new(n_cams, n, 2, 2), new(n_cams, n, 3), new(n_cams, n),
               new(n_cams, n, 2, dtype=torch.int32))
        has_add = covars2d_add is not None
        add = covars2d_add if has_add else new(1, 1, 2, 2)
        ctx.scalars = (has_add, float(width), float(height), float(near), float(far), float(eps2d))
        ctx.save_for_backward(means_c, covars_c, Ks, add)
        if n_cams * n > 0:
            with warp_bridge.scoped(means_c):
                wp.launch(project.project_kernel, dim=(n_cams, n),
                          inputs=_project_inputs(means_c, covars_c, Ks, add, ctx.scalars),
                          outputs=_project_outputs(*out))
        ctx.mark_non_differentiable(out[4])
        return out

    @staticmethod
    def backward(ctx, v_means2d, v_covars2d, v_conics, v_depths, _v_radii):
        means_c, covars_c, Ks, add = ctx.saved_tensors
        n_cams, n = means_c.shape[:2]
        v_means_c, v_covars_c, v_add = torch.zeros_like(means_c), torch.zeros_like(covars_c), torch.zeros_like(add)
        if n_cams * n > 0:
            outs = _project_outputs(
                torch.zeros(n_cams, n, 2, dtype=_F32, device=means_c.device),
                torch.zeros(n_cams, n, 2, 2, dtype=_F32, device=means_c.device),
                torch.zeros(n_cams, n, 3, dtype=_F32, device=means_c.device),
                torch.zeros(n_cams, n, dtype=_F32, device=means_c.device),
                torch.zeros(n_cams, n, 2, dtype=torch.int32, device=means_c.device),
            )
            adj_out = _project_outputs(
                _zeros_like_or(v_means2d, means_c[..., :2]), _zeros_like_or(v_covars2d, covars_c[..., :2, :2]),
                _zeros_like_or(v_conics, means_c), _zeros_like_or(v_depths, means_c[..., 0]), None,
            )
            with warp_bridge.scoped(means_c):
                wp.launch(project.project_kernel, dim=(n_cams, n),
                          inputs=_project_inputs(means_c, covars_c, Ks, add, ctx.scalars), outputs=outs,
                          adj_inputs=_project_inputs(v_means_c, v_covars_c, None, v_add, ctx.scalars, adjoint=True),
                          adj_outputs=adj_out, adjoint=True)
        return v_means_c, v_covars_c, None, (v_add if ctx.scalars[0] else None), None, None, None, None, None


def _project_inputs(means_c, covars_c, Ks, add, scalars, adjoint=False):
    has_add, width, height, near, far, eps2d = scalars
    arrs = [to_warp(means_c, wp.vec3), to_warp(covars_c, wp.mat33), None if Ks is None else to_warp(Ks, wp.mat33),
            to_warp(add, wp.mat22)]
    if adjoint:
        return arrs + [0, 0.0, 0.0, 0.0, 0.0, 0.0]
    return arrs + [int(has_add), width, height, near, far, eps2d]


def _project_outputs(means2d, covars2d, conics, depths, radii):
    return [to_warp(means2d, wp.vec2), to_warp(covars2d, wp.mat22), to_warp(conics, wp.vec3), to_warp(depths),
            None if radii is None else to_warp(radii, wp.vec2i)]


MAX_INTERSECTIONS_X2 = 2**31 - 1  # the sort's buffers hold 2x the intersections, indexed by int32


def _bin(means2d, conics, opacities, radii, depths, tile_size, tiles_x, tiles_y):
    """Sorted tile intersections: (ranges [C * tiles, 2] int32, ids [M] int32 flat Gaussian index)."""
    n_cams, n = depths.shape
    dev = depths.device
    if n_cams * n == 0:
        return torch.zeros(n_cams * tiles_x * tiles_y, 2, dtype=torch.int32, device=dev), \
            torch.zeros(1, dtype=torch.int32, device=dev)
    counts = torch.empty(n_cams * n, dtype=torch.int32, device=dev)
    gauss = [to_warp(means2d, wp.vec2), to_warp(radii, wp.vec2i), to_warp(conics, wp.vec3), to_warp(opacities)]
    wp.launch(binning.count_tiles_kernel, dim=(n_cams, n),
              inputs=[*gauss, tile_size, tiles_x, tiles_y, int(TILE_EXACT)], outputs=[to_warp(counts)])
    return _sorted_intersections(gauss, depths, counts, tile_size, tiles_x, tiles_y)


def _sorted_intersections(gauss: list, depths, counts, tile_size, tiles_x, tiles_y):
    """_bin's second half: keys for ``counts`` [C * N] intersections per Gaussian, sorted, then ranges."""
    n_cams, n = depths.shape
    dev = depths.device
    ranges = torch.zeros(n_cams * tiles_x * tiles_y, 2, dtype=torch.int32, device=dev)
    offsets = torch.cumsum(counts, 0, dtype=torch.int64)
    total = int(offsets[-1])  # the one host sync: the sort needs the number of intersections
    if total == 0:
        return ranges, torch.zeros(1, dtype=torch.int32, device=dev)
    if 2 * total > MAX_INTERSECTIONS_X2:  # int32 offsets and ids would wrap and index out of bounds
        raise RuntimeError(f"{total} tile intersections in one rasterizer call (at most {MAX_INTERSECTIONS_X2 // 2}): "
                           "render fewer cameras at once, fewer Gaussians or a smaller image")
    offsets = (offsets - counts).to(torch.int32)  # exclusive
    keys = torch.empty(2 * total, dtype=torch.int64, device=dev)  # radix sort needs 2x capacity
    ids = torch.empty(2 * total, dtype=torch.int32, device=dev)
    w_keys, w_ids = to_warp(keys), to_warp(ids)
    wp.launch(binning.write_keys_kernel, dim=(n_cams, n),
              inputs=[*gauss, to_warp(depths), to_warp(counts), to_warp(offsets), tile_size, tiles_x, tiles_y,
                      int(TILE_EXACT)],
              outputs=[w_keys, w_ids])
    # only the bits in use: 32 depth bits + enough for the largest global tile id (and the sentinel)
    end_bit = 32 + max(1, (n_cams * tiles_x * tiles_y).bit_length())
    wp.utils.radix_sort_pairs(w_keys, w_ids, total, end_bit=end_bit)
    wp.launch(binning.tile_ranges_kernel, dim=total, inputs=[w_keys, total], outputs=[to_warp(ranges)])
    return ranges, ids[:total]


class _Rasterize(torch.autograd.Function):
    """means2d [C, N, 2], conics [C, N, 3], colors [C, N, X], opacities [C, N], depths [C, N] (sort keys
    only), radii [C, N, 2] -> renders [C, H, W, X], alphas [C, H, W, 1], n_touched [C, N]."""

    @staticmethod
    def forward(ctx, means2d, conics, colors, opacities, depths, radii, width, height, tile_size):
        n_cams, n, x = colors.shape
        dev = colors.device
        tiles_x, tiles_y = math.ceil(width / tile_size), math.ceil(height / tile_size)
        renders = torch.zeros(n_cams, height, width, x, dtype=_F32, device=dev)
        alphas = torch.zeros(n_cams, height, width, 1, dtype=_F32, device=dev)
        t_final = torch.ones(n_cams, height, width, dtype=_F32, device=dev)
        last = torch.zeros(n_cams, height, width, dtype=torch.int32, device=dev)
        n_touched = torch.zeros(n_cams, n, dtype=torch.int32, device=dev)
        variant = kernel_variant(dev, tile_size)
        block = _block_lanes(tile_size) if variant == "tiled" else 0
        with warp_bridge.scoped(colors):
            ranges, ids = _bin(means2d, conics.detach(), opacities, radii, depths, tile_size, tiles_x, tiles_y)
            if n_cams * n > 0:
                fwd, _, vec = rasterize.kernels(x, variant, tile_size, block)
                _launch(fwd, variant, n_cams * tiles_x * tiles_y, tile_size, block,
                        inputs=[to_warp(ranges), to_warp(ids), *_flat(means2d, conics, opacities, colors, vec),
                                tile_size, tiles_x, tiles_y],
                        outputs=[to_warp(renders, vec), to_warp(alphas.view(n_cams, height, width)),
                                 to_warp(t_final), to_warp(last), to_warp(n_touched.view(-1))])
        ctx.geometry = (width, height, tile_size, tiles_x, tiles_y, variant, block)
        ctx.save_for_backward(means2d, conics, colors, opacities, ranges, ids, t_final, last)
        ctx.mark_non_differentiable(n_touched)
        return renders, alphas, n_touched

    @staticmethod
    def backward(ctx, v_renders, v_alphas, _v_touched):
        means2d, conics, colors, opacities, ranges, ids, t_final, last = ctx.saved_tensors
        width, height, tile_size, tiles_x, tiles_y, variant, block = ctx.geometry
        n_cams, n, x = colors.shape
        v_means2d, v_conics = torch.zeros_like(means2d), torch.zeros_like(conics)
        v_colors, v_opacities = torch.zeros_like(colors), torch.zeros_like(opacities)
        if n_cams * n > 0:
            v_renders = _zeros_like_or(v_renders, torch.empty(n_cams, height, width, x, dtype=_F32,
                                                              device=colors.device))
            v_alphas = _zeros_like_or(v_alphas, t_final[..., None])
            _, bwd, vec = rasterize.kernels(x, variant, tile_size, block)
            with warp_bridge.scoped(colors):
                _launch(bwd, variant, n_cams * tiles_x * tiles_y, tile_size, block,
                        inputs=[to_warp(ranges), to_warp(ids), *_flat(means2d, conics, opacities, colors, vec),
                                tile_size, tiles_x, tiles_y, to_warp(t_final), to_warp(last),
                                to_warp(v_renders, vec), to_warp(v_alphas.reshape(n_cams, height, width))],
                        outputs=_flat(v_means2d, v_conics, v_opacities, v_colors, vec))
        return v_means2d, v_conics, v_colors, v_opacities, None, None, None, None, None


def _launch(kernel, variant, n_tiles, tile_size, block, inputs, outputs):
    if variant == "tiled":  # tile_size^2 / block blocks per tile, one lane per pixel
        wp.launch_tiled(kernel, dim=[n_tiles * (tile_size * tile_size // block)], inputs=inputs, outputs=outputs,
                        block_dim=block)
    else:  # one thread per pixel of every (padded) tile
        wp.launch(kernel, dim=n_tiles * tile_size * tile_size, inputs=inputs, outputs=outputs)


def _flat(means2d, conics, opacities, colors, vec):
    """Flat [C * N] Warp views (flat index g = camera * N + i), in the kernels' argument order."""
    return [to_warp(means2d.view(-1, 2), wp.vec2), to_warp(conics.view(-1, 3), wp.vec3), to_warp(opacities.view(-1)),
            to_warp(colors.view(-1, colors.shape[-1]), vec)]


def rasterization(
    means, quats, scales, opacities, colors, viewmats, Ks, width, height, *,
    near_plane=0.01, far_plane=1e10, eps2d=0.3, sh_degree=None, backgrounds=None, render_mode="RGB",
    covars=None, covars2d_add=None, tile_size=16, conserve_add_energy=False,
):
    """Render C cameras through the Warp tile rasterizer. Shapes as DESIGN section 3:

    means [N, 3], quats [N, 4] wxyz, scales [N, 3], opacities [N], colors [N, D], [C, N, D] or SH
    [N, K, 3] (with sh_degree), viewmats [C, 4, 4] world-to-camera, Ks [C, 3, 3], backgrounds [C, D],
    covars [N, 3, 3] (replaces quats/scales), covars2d_add [C, N, 2, 2] (with conserve_add_energy, each
    widened footprint keeps its integral: `reference.add_compensation`).
    Returns renders [C, H, W, X], alphas [C, H, W, 1] and meta (means2d, covars2d, conics, depths,
    radii, n_touched, ...). Gradients reach means, quats, scales/covars, opacities, colors/SH,
    viewmats and covars2d_add (in their own dtype; the kernels compute in float32).
    """
    width, height = int(width), int(height)
    prep = reference.prepare(
        means, quats, scales, opacities, colors, viewmats, Ks, width, height, sh_degree=sh_degree,
        backgrounds=backgrounds, render_mode=render_mode, covars=covars, covars2d_add=covars2d_add,
        tile_size=tile_size, covariance=_covariance, sh_colors=_sh_colors,
    )
    means_c, covars_c = reference.world_to_camera(prep.means.to(_F32), prep.covars.to(_F32), prep.viewmats.to(_F32))
    add = None if prep.covars2d_add is None else prep.covars2d_add.to(_F32).contiguous()
    means2d, covars2d, conics, depths, radii = _Project.apply(
        means_c.to(_F32).contiguous(), covars_c.to(_F32).contiguous(), prep.Ks.to(_F32).contiguous(), add,
        width, height, near_plane, far_plane, eps2d,
    )
    channels = reference.channel_colors(prep, depths).to(_F32).contiguous()
    opacities = reference.camera_opacities(prep.opacities.to(_F32), covars2d, add, radii, eps2d, conserve_add_energy)
    renders, alphas, n_touched = _Rasterize.apply(
        means2d, conics, channels, opacities.contiguous(), depths.detach(), radii,
        width, height, tile_size,
    )
    renders = reference.finish(prep, renders, alphas)
    meta = reference.make_meta(means2d, covars2d, conics, depths, radii, n_touched, prep.opacities, width, height,
                               tile_size, viewmats.shape[0])
    return renders, alphas, meta
