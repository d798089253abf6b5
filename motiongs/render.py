"""The rasterizer's torch API: `rasterization(...)` with the contract of DESIGN section 3.

For now this calls the dense torch reference (`motiongs.reference`); the Warp tile path replaces it
behind the same signature.
"""

from __future__ import annotations

from motiongs import reference


def rasterization(
    means, quats, scales, opacities, colors, viewmats, Ks, width, height, *,
    near_plane=0.01, far_plane=1e10, eps2d=0.3, sh_degree=None, backgrounds=None, render_mode="RGB",
    covars=None, covars2d_add=None, tile_size=16,
):
    """Render C cameras. See DESIGN section 3 for shapes; returns (renders, alphas, meta)."""
    return reference.rasterization(
        means, quats, scales, opacities, colors, viewmats, Ks, width, height, near_plane=near_plane,
        far_plane=far_plane, eps2d=eps2d, sh_degree=sh_degree, backgrounds=backgrounds,
        render_mode=render_mode, covars=covars, covars2d_add=covars2d_add, tile_size=tile_size,
    )
