"""Real spherical harmonics up to degree 3 (the 3DGS basis and sign convention), in torch.

Colours are evaluated once per camera from the view direction (Gaussian centre minus camera centre);
as in gsplat, the result is offset by 0.5 and clamped at 0 by the caller (`colors_from_sh`).
"""

from __future__ import annotations

import torch

# Normalisation constants of the real SH basis (degree l, order m), as used by 3DGS.
C0 = 0.28209479177387814
C1 = 0.4886025119029199
C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)


def num_sh_bases(degree: int) -> int:
    return (degree + 1) ** 2


def sh_basis(degree: int, dirs: torch.Tensor) -> torch.Tensor:
    """Basis values for unit directions.

    dirs: [..., 3] unit vectors.  Returns [..., (degree + 1)^2].
    """
    x, y, z = dirs.unbind(-1)
    out = [torch.full_like(x, C0)]
    if degree >= 1:
        out += [-C1 * y, C1 * z, -C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        out += [
            C2[0] * x * y,
            C2[1] * y * z,
            C2[2] * (2.0 * zz - xx - yy),
            C2[3] * x * z,
            C2[4] * (xx - yy),
        ]
    if degree >= 3:
        out += [
            C3[0] * y * (3.0 * xx - yy),
            C3[1] * x * y * z,
            C3[2] * y * (4.0 * zz - xx - yy),
            C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy),
            C3[4] * x * (4.0 * zz - xx - yy),
            C3[5] * z * (xx - yy),
            C3[6] * x * (xx - 3.0 * yy),
        ]
    return torch.stack(out, dim=-1)


def eval_sh(degree: int, dirs: torch.Tensor, coeffs: torch.Tensor) -> torch.Tensor:
    """Evaluate SH colours.

    dirs:   [..., 3] view directions (need not be normalised)
    coeffs: [..., K, 3] with K >= (degree + 1)^2; extra coefficients are ignored
    Returns [..., 3] (no offset, no clamp).
    """
    k = num_sh_bases(degree)
    unit = dirs / dirs.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    basis = sh_basis(degree, unit)  # [..., k]
    return (basis.unsqueeze(-1) * coeffs[..., :k, :]).sum(dim=-2)


def colors_from_sh(
    degree: int,
    means: torch.Tensor,  # [N, 3]
    coeffs: torch.Tensor,  # [N, K, 3]
    viewmats: torch.Tensor,  # [C, 4, 4]
) -> torch.Tensor:
    """Per-camera RGB of every Gaussian: clamp_min(SH(dir) + 0.5, 0).  Returns [C, N, 3]."""
    rot = viewmats[:, :3, :3]
    trans = viewmats[:, :3, 3]
    campos = -torch.einsum("cji,cj->ci", rot, trans)  # [C, 3], camera centre in the world
    dirs = means[None, :, :] - campos[:, None, :]  # [C, N, 3]
    return torch.clamp_min(eval_sh(degree, dirs, coeffs[None].expand(dirs.shape[0], -1, -1, -1)) + 0.5, 0.0)
