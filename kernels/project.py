"""EWA projection of camera-space 3D Gaussians to 2D means, covariances, conics, depths and radii.

One thread per (camera, Gaussian). The kernel is loop-free, so its backward is Warp's generated
adjoint (launch with ``adjoint=True``). Culled Gaussians (outside [near, far], singular 2D covariance,
box outside the image) get radii 0 and zeros everywhere else; every intermediate uses a safe depth so
culled entries produce no inf/NaN in the adjoint either.
"""

import warp as wp

RADIUS_SIGMAS = wp.constant(3.33)  # exp(-3.33^2 / 2) < 1/255: outside the box alpha is always skipped
FOV_CLAMP = wp.constant(0.3)  # Jacobian evaluated within the image plus 0.3 tan(fov / 2) per side

mat23 = wp.types.matrix(shape=(2, 3), dtype=wp.float32)


@wp.kernel
def project_kernel(
    means_c: wp.array2d(dtype=wp.vec3),  # [C, N] camera-space centres
    covars_c: wp.array2d(dtype=wp.mat33),  # [C, N] camera-space 3D covariances
    Ks: wp.array(dtype=wp.mat33),  # [C]
    covars2d_add: wp.array2d(dtype=wp.mat22),  # [C, N], read only when has_add
    has_add: int,
    width: float,
    height: float,
    near_plane: float,
    far_plane: float,
    eps2d: float,
    means2d: wp.array2d(dtype=wp.vec2),  # [C, N] out
    covars2d: wp.array2d(dtype=wp.mat22),  # [C, N] out, before eps2d (covars2d_add included)
    conics: wp.array2d(dtype=wp.vec3),  # [C, N] out, (a, b, c) of the inverse of covars2d + eps2d I
    depths: wp.array2d(dtype=float),  # [C, N] out
    radii: wp.array2d(dtype=wp.vec2i),  # [C, N] out
):
    c, i = wp.tid()
    p = means_c[c, i]
    K = Ks[c]
    fx = K[0, 0]
    fy = K[1, 1]
    cx = K[0, 2]
    cy = K[1, 2]
    z = p[2]
    in_range = z > near_plane and z < far_plane
    zs = wp.where(in_range, z, 1.0)

    tan_x = 0.5 * width / fx
    tan_y = 0.5 * height / fy
    lim_xp = (width - cx) / fx + FOV_CLAMP * tan_x
    lim_xn = cx / fx + FOV_CLAMP * tan_x
    lim_yp = (height - cy) / fy + FOV_CLAMP * tan_y
    lim_yn = cy / fy + FOV_CLAMP * tan_y
    tx = zs * wp.min(lim_xp, wp.max(-lim_xn, p[0] / zs))
    ty = zs * wp.min(lim_yp, wp.max(-lim_yn, p[1] / zs))
    rz = 1.0 / zs
    jac = mat23(fx * rz, 0.0, -fx * tx * rz * rz, 0.0, fy * rz, -fy * ty * rz * rz)
    cov = jac * covars_c[c, i] * wp.transpose(jac)
    if has_add != 0:
        cov = cov + covars2d_add[c, i]

    a = cov[0, 0] + eps2d
    b = 0.5 * (cov[0, 1] + cov[1, 0])
    d = cov[1, 1] + eps2d
    det = a * d - b * b
    det_ok = det > 0.0
    dets = wp.where(det_ok, det, 1.0)
    conic = wp.vec3(d / dets, -b / dets, a / dets)
    mean = wp.vec2(fx * p[0] * rz + cx, fy * p[1] * rz + cy)

    rx = wp.ceil(RADIUS_SIGMAS * wp.sqrt(wp.max(a, 0.0)))
    ry = wp.ceil(RADIUS_SIGMAS * wp.sqrt(wp.max(d, 0.0)))
    inside = mean[0] + rx > 0.0 and mean[0] - rx < width and mean[1] + ry > 0.0 and mean[1] - ry < height
    valid = in_range and det_ok and (rx > 0.0 or ry > 0.0) and inside

    means2d[c, i] = wp.where(valid, mean, wp.vec2(0.0))
    covars2d[c, i] = wp.where(valid, cov, wp.mat22(0.0))
    conics[c, i] = wp.where(valid, conic, wp.vec3(0.0))
    depths[c, i] = wp.where(valid, z, 0.0)
    radii[c, i] = wp.where(valid, wp.vec2i(int(rx), int(ry)), wp.vec2i(0, 0))


# ---------------------------------------------------------------------------------------------------
# Per-Gaussian preprocessing, loop-free (generated adjoints): 3D covariance and SH colour.

SH_C0 = wp.constant(0.28209479177387814)
SH_C1 = wp.constant(0.4886025119029199)
SH_C2 = wp.constant(wp.types.vector(length=5, dtype=wp.float32)(
    1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396))
SH_C3 = wp.constant(wp.types.vector(length=7, dtype=wp.float32)(
    -0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154, -0.4570457994644658,
    1.445305721320277, -0.5900435899266435))


@wp.kernel
def covar_from_quat_scale_kernel(
    quats: wp.array(dtype=wp.vec4),  # [N] wxyz, not necessarily normalised
    scales: wp.array(dtype=wp.vec3),  # [N]
    covars: wp.array(dtype=wp.mat33),  # [N] out, R S S^T R^T
):
    i = wp.tid()
    q = wp.normalize(quats[i])
    w = q[0]
    x = q[1]
    y = q[2]
    z = q[3]
    rot = wp.mat33(
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )
    m = rot * wp.diag(scales[i])
    covars[i] = m * wp.transpose(m)


@wp.kernel
def sh_colors_kernel(
    dirs: wp.array2d(dtype=wp.vec3),  # [C, N] view directions (mean - camera centre), not normalised
    coeffs: wp.array2d(dtype=wp.vec3),  # [N, K] SH coefficients per colour channel
    degree: int,
    colors: wp.array2d(dtype=wp.vec3),  # [C, N] out, clamp_min(SH(dir) + 0.5, 0)
):
    c, i = wp.tid()
    d = dirs[c, i]
    n = wp.length(d)
    u = d / wp.max(n, 1e-12)
    x = u[0]
    y = u[1]
    z = u[2]
    rgb = SH_C0 * coeffs[i, 0]
    if degree >= 1:
        rgb = rgb - SH_C1 * y * coeffs[i, 1] + SH_C1 * z * coeffs[i, 2] - SH_C1 * x * coeffs[i, 3]
    if degree >= 2:
        xx = x * x
        yy = y * y
        zz = z * z
        rgb = (rgb + SH_C2[0] * x * y * coeffs[i, 4] + SH_C2[1] * y * z * coeffs[i, 5]
               + SH_C2[2] * (2.0 * zz - xx - yy) * coeffs[i, 6] + SH_C2[3] * x * z * coeffs[i, 7]
               + SH_C2[4] * (xx - yy) * coeffs[i, 8])
        if degree >= 3:
            rgb = (rgb + SH_C3[0] * y * (3.0 * xx - yy) * coeffs[i, 9] + SH_C3[1] * x * y * z * coeffs[i, 10]
                   + SH_C3[2] * y * (4.0 * zz - xx - yy) * coeffs[i, 11]
                   + SH_C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy) * coeffs[i, 12]
                   + SH_C3[4] * x * (4.0 * zz - xx - yy) * coeffs[i, 13] + SH_C3[5] * z * (xx - yy) * coeffs[i, 14]
                   + SH_C3[6] * x * (xx - 3.0 * yy) * coeffs[i, 15])
    rgb = rgb + wp.vec3(0.5)
    colors[c, i] = wp.vec3(wp.max(rgb[0], 0.0), wp.max(rgb[1], 0.0), wp.max(rgb[2], 0.0))
