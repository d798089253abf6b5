"""Textured-mesh ray casting for the simulator: an image model independent of Gaussian splatting.

One thread per (camera, pixel). Each pixel casts ``supersample``^2 stratified rays through a
``wp.Mesh`` BVH; a hit is shaded as Lambertian albedo under point lights plus ambient light (view
independent, so brightness constancy holds for the SLAM system). Albedo comes from a mip-mapped
texture atlas, sampled trilinearly: bilinear within a level, the level chosen from the ray's footprint
in texels, so distant high-frequency textures do not alias into spurious events.

Conventions: OpenCV pinhole (x right, y down, z forward), pixel centres at +0.5, camera-to-world
poses. Texture coordinates are in texture repeats (wrap addressing); row = v, column = u.
"""

from __future__ import annotations

import warp as wp


@wp.func
def bilinear(texels: wp.array(dtype=wp.vec3), level_offset: wp.array(dtype=wp.int32), tex: int, level: int,
             size0: int, uv: wp.vec2):
    size = wp.max(size0 >> level, 1)
    mask = size - 1  # wrap addressing; size is a power of two (also right for negative indices)
    base = level_offset[level] + tex * size * size
    # texel centres sit at (i + 0.5) / size
    x = uv[0] * float(size) - 0.5
    y = uv[1] * float(size) - 0.5
    x0 = wp.floor(x)
    y0 = wp.floor(y)
    fx = x - x0
    fy = y - y0
    c0 = int(x0) & mask
    c1 = (int(x0) + 1) & mask
    r0 = (int(y0) & mask) * size
    r1 = ((int(y0) + 1) & mask) * size
    top = texels[base + r0 + c0] * (1.0 - fx) + texels[base + r0 + c1] * fx
    bottom = texels[base + r1 + c0] * (1.0 - fx) + texels[base + r1 + c1] * fx
    return top * (1.0 - fy) + bottom * fy


@wp.func
def trilinear(texels: wp.array(dtype=wp.vec3), level_offset: wp.array(dtype=wp.int32), tex: int, n_levels: int,
              size0: int, uv: wp.vec2, footprint: float):
    """``footprint``: the ray's footprint in level-0 texels; level = log2(footprint), clamped."""
    lod = wp.clamp(wp.log2(wp.max(footprint, 1.0)), 0.0, float(n_levels - 1))
    l0 = int(wp.floor(lod))
    w = lod - float(l0)
    a = bilinear(texels, level_offset, tex, l0, size0, uv)
    if w > 0.0:
        a = a * (1.0 - w) + bilinear(texels, level_offset, tex, wp.min(l0 + 1, n_levels - 1), size0, uv) * w
    return a


@wp.func
def shade(mesh: wp.uint64, p: wp.vec3, n: wp.vec3, albedo: wp.vec3, light_pos: wp.array(dtype=wp.vec3),
          light_power: wp.array(dtype=wp.float32), ambient: float, shadows: int):
    radiance = ambient
    for li in range(light_pos.shape[0]):
        to_light = light_pos[li] - p
        dist = wp.length(to_light)
        l = to_light / dist
        cos = wp.dot(n, l)
        if cos > 0.0:
            lit = 1.0
            if shadows != 0:
                # start a little off the surface so the ray does not hit its own triangle
                occ = wp.mesh_query_ray(mesh, p + n * 1.0e-3, l, dist - 2.0e-3)
                if occ.result:
                    lit = 0.0
            # inverse-square falloff, softened near the lamp (power is the irradiance at 1 m)
            radiance += lit * light_power[li] * cos / (dist * dist + 0.25)
    return albedo * radiance


@wp.kernel
def raycast_kernel(
    mesh: wp.uint64,
    c2w: wp.array(dtype=wp.mat44),  # [C] camera-to-world
    fx: float, fy: float, cx: float, cy: float,
    supersample: int,
    max_dist: float,
    face_tex: wp.array(dtype=wp.int32),  # [F] texture index of each face
    face_uv: wp.array(dtype=wp.vec2),  # [F * 3] texture coordinates of each face corner
    face_density: wp.array(dtype=wp.float32),  # [F] level-0 texels per metre on the face
    texels: wp.array(dtype=wp.vec3),  # [sum_l T * S_l * S_l] all mip levels, level-major
    level_offset: wp.array(dtype=wp.int32),  # [L] first texel of each level
    tex_size: int,  # S_0, a power of two
    light_pos: wp.array(dtype=wp.vec3),  # [NL]
    light_power: wp.array(dtype=wp.float32),  # [NL]
    ambient: float,
    shadows: int,
    background: wp.vec3,
    rgb: wp.array3d(dtype=wp.vec3),  # [C, H, W] out: linear radiance
    depth: wp.array3d(dtype=wp.float32),  # [C, H, W] out: z-depth of the pixel-centre ray, 0 on a miss
    want_uv: int,
    uv_out: wp.array3d(dtype=wp.vec3),  # [C, H, W] out if want_uv: (u, v, face) of the centre ray
):
    c, y, x = wp.tid()
    m = c2w[c]
    origin = wp.vec3(m[0, 3], m[1, 3], m[2, 3])
    # a pixel subtends about 1/f radians; a sub-ray 1/(f s)
    pix_angle = 1.0 / (wp.min(fx, fy) * float(supersample))
    n_levels = level_offset.shape[0]
    n_sub = supersample * supersample
    centre = -1  # with an odd supersample the middle sub-ray is the pixel centre: it gives the depth
    if supersample % 2 == 1:
        centre = n_sub // 2
    acc = wp.vec3(0.0)
    for s in range(n_sub + 1):
        # s < n_sub: stratified colour rays; s == n_sub: the pixel-centre depth ray, if still needed
        ox = 0.5
        oy = 0.5
        if s < n_sub:
            ox = (float(s % supersample) + 0.5) / float(supersample)
            oy = (float(s // supersample) + 0.5) / float(supersample)
        if s < n_sub or centre < 0:
            d_cam = wp.vec3((float(x) + ox - cx) / fx, (float(y) + oy - cy) / fy, 1.0)
            inv_norm = 1.0 / wp.length(d_cam)
            d_world = wp.vec3(
                m[0, 0] * d_cam[0] + m[0, 1] * d_cam[1] + m[0, 2] * d_cam[2],
                m[1, 0] * d_cam[0] + m[1, 1] * d_cam[1] + m[1, 2] * d_cam[2],
                m[2, 0] * d_cam[0] + m[2, 1] * d_cam[1] + m[2, 2] * d_cam[2],
            ) * inv_norm
            q = wp.mesh_query_ray(mesh, origin, d_world, max_dist)
            if s == centre or s == n_sub:
                if q.result:
                    depth[c, y, x] = q.t * inv_norm
                    if want_uv != 0:
                        uv = face_uv[q.face * 3] * q.u + face_uv[q.face * 3 + 1] * q.v + \
                            face_uv[q.face * 3 + 2] * (1.0 - q.u - q.v)
                        uv_out[c, y, x] = wp.vec3(uv[0], uv[1], float(q.face))
                else:
                    depth[c, y, x] = 0.0
                    if want_uv != 0:
                        uv_out[c, y, x] = wp.vec3(0.0, 0.0, -1.0)
            if s < n_sub:
                if q.result:
                    f = q.face
                    uv = face_uv[f * 3] * q.u + face_uv[f * 3 + 1] * q.v + face_uv[f * 3 + 2] * (1.0 - q.u - q.v)
                    n = wp.normalize(q.normal)
                    if wp.dot(n, d_world) > 0.0:
                        n = -n  # two-sided surfaces: shade the side the ray sees
                    cos_view = wp.max(-wp.dot(n, d_world), 0.05)
                    footprint = q.t * pix_angle / cos_view * face_density[f]
                    albedo = trilinear(texels, level_offset, face_tex[f], n_levels, tex_size, uv, footprint)
                    acc += shade(mesh, origin + d_world * q.t, n, albedo, light_pos, light_power, ambient, shadows)
                else:
                    acc += background
    rgb[c, y, x] = acc / float(supersample * supersample)
