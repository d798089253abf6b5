"""Front-to-back alpha blending of the binned Gaussians for C cameras in one launch, and its backward.

One thread per pixel (tile-major launch) walks its tile's depth-sorted list (the simple layout; a
block-per-tile version with cooperative loads can replace it behind the same arguments). The forward
keeps what the backward needs: the final transmittance and the end of the blended prefix per pixel.
The backward is written by hand (wp.Tape is wrong for run-time-length loops with carried state): it
walks the same list in reverse, recovering T_i = T_{i+1} / (1 - alpha_i).

Channels: any count X; the kernels are generated per X with a length-X vector type and cached.
Gaussians are addressed by their flat index g = camera * N + i (opacity by g % N).
"""

import warp as wp

ALPHA_MAX = wp.constant(0.999)
ALPHA_MIN = wp.constant(1.0 / 255.0)
T_MIN = wp.constant(1e-4)
T_TOUCHED = wp.constant(0.5)  # n_touched counts pixels where the Gaussian is blended with T above this

_kernels: dict[int, tuple] = {}


@wp.func
def half_mahalanobis(pix: wp.vec2, mean: wp.vec2, conic: wp.vec3):
    d = pix - mean
    return 0.5 * (conic[0] * d[0] * d[0] + conic[2] * d[1] * d[1]) + conic[1] * d[0] * d[1]


@wp.func
def tile_pixel(tid: int, tile_size: int, tiles_x: int, tiles_y: int):
    """Thread -> (camera, global tile, px, py), tile-major so that a GPU warp stays inside one tile
    (one sorted list, no divergence between tiles)."""
    per_tile = tile_size * tile_size
    tile = tid // per_tile
    local = tid - tile * per_tile
    in_cam = tile % (tiles_x * tiles_y)
    px = (in_cam % tiles_x) * tile_size + local % tile_size
    py = (in_cam // tiles_x) * tile_size + local // tile_size
    return tile // (tiles_x * tiles_y), tile, px, py


def kernels(channels: int) -> tuple:
    """(forward kernel, backward kernel, colour vector type) for `channels` colour channels."""
    if channels not in _kernels:
        _kernels[channels] = _make(channels)
    return _kernels[channels]


def _make(channels: int):
    vec = wp.types.vector(length=channels, dtype=wp.float32)

    @wp.kernel(module="unique")
    def rasterize_forward(
        ranges: wp.array2d(dtype=wp.int32),  # [C * tiles, 2] sorted-list range of every tile
        ids: wp.array(dtype=wp.int32),  # [M] flat Gaussian index per sorted intersection
        means2d: wp.array(dtype=wp.vec2),  # [C * N]
        conics: wp.array(dtype=wp.vec3),  # [C * N]
        opacities: wp.array(dtype=float),  # [N]
        colors: wp.array(dtype=vec),  # [C * N]
        tile_size: int,
        tiles_x: int,
        tiles_y: int,
        renders: wp.array3d(dtype=vec),  # [C, H, W] out
        alphas: wp.array3d(dtype=float),  # [C, H, W] out, sum of the blending weights (= 1 - t_final)
        t_final: wp.array3d(dtype=float),  # [C, H, W] out, transmittance after the last blended Gaussian
        last: wp.array3d(dtype=wp.int32),  # [C, H, W] out, end (exclusive) of the blended prefix
        n_touched: wp.array(dtype=wp.int32),  # [C * N] out, zero-initialised
    ):
        c, tile, px, py = tile_pixel(wp.tid(), tile_size, tiles_x, tiles_y)
        if px >= renders.shape[2] or py >= renders.shape[1]:
            return
        n = opacities.shape[0]
        start = ranges[tile, 0]
        end = ranges[tile, 1]
        pix = wp.vec2(float(px) + 0.5, float(py) + 0.5)
        T = wp.float32(1.0)  # typed: a loop-carried variable
        acc = vec()
        # 1 - T summed from the weights: as exact as the colour channels where alpha is small, so
        # ED = D / alpha keeps float32 precision there (1 - T would lose it to cancellation)
        weight_sum = wp.float32(0.0)
        stop = start
        for k in range(start, end):
            g = ids[k]
            sigma = half_mahalanobis(pix, means2d[g], conics[g])
            if sigma < 0.0:
                continue
            alpha = wp.min(ALPHA_MAX, opacities[g % n] * wp.exp(-sigma))
            if alpha < ALPHA_MIN:
                continue
            next_t = T * (1.0 - alpha)
            if next_t <= T_MIN:
                break
            if T > T_TOUCHED:
                wp.atomic_add(n_touched, g, 1)
            acc += colors[g] * (alpha * T)
            weight_sum += alpha * T
            T = next_t
            stop = k + 1
        renders[c, py, px] = acc
        alphas[c, py, px] = weight_sum
        t_final[c, py, px] = T
        last[c, py, px] = stop

    @wp.kernel(module="unique")
    def rasterize_backward(
        ranges: wp.array2d(dtype=wp.int32),  # [C * tiles, 2]
        ids: wp.array(dtype=wp.int32),  # [M]
        means2d: wp.array(dtype=wp.vec2),  # [C * N]
        conics: wp.array(dtype=wp.vec3),  # [C * N]
        opacities: wp.array(dtype=float),  # [N]
        colors: wp.array(dtype=vec),  # [C * N]
        tile_size: int,
        tiles_x: int,
        tiles_y: int,
        t_final: wp.array3d(dtype=float),  # [C, H, W]
        last: wp.array3d(dtype=wp.int32),  # [C, H, W]
        v_renders: wp.array3d(dtype=vec),  # [C, H, W]
        v_alphas: wp.array3d(dtype=float),  # [C, H, W] (alpha = 1 - t_final)
        v_means2d: wp.array(dtype=wp.vec2),  # [C * N] out, accumulated
        v_conics: wp.array(dtype=wp.vec3),  # [C * N] out, accumulated
        v_opacities: wp.array(dtype=float),  # [N] out, accumulated
        v_colors: wp.array(dtype=vec),  # [C * N] out, accumulated
    ):
        c, tile, px, py = tile_pixel(wp.tid(), tile_size, tiles_x, tiles_y)
        if px >= last.shape[2] or py >= last.shape[1]:
            return
        n = opacities.shape[0]
        start = ranges[tile, 0]
        pix = wp.vec2(float(px) + 0.5, float(py) + 0.5)
        t_end = t_final[c, py, px]
        v_rgb = v_renders[c, py, px]
        v_alpha_out = v_alphas[c, py, px]
        T = t_end
        behind = vec()  # sum over blended j > i of c_j alpha_j T_j
        k = last[c, py, px] - 1
        while k >= start:
            g = ids[k]
            mean = means2d[g]
            conic = conics[g]
            sigma = half_mahalanobis(pix, mean, conic)
            if sigma >= 0.0:
                o = opacities[g % n]
                vis = wp.exp(-sigma)
                raw = o * vis
                alpha = wp.min(ALPHA_MAX, raw)
                if alpha >= ALPHA_MIN:
                    inv = 1.0 / (1.0 - alpha)
                    T = T * inv  # transmittance in front of this Gaussian
                    col = colors[g]
                    wp.atomic_add(v_colors, g, v_rgb * (alpha * T))
                    # d render / d alpha_i = c_i T_i - behind / (1 - alpha_i)
                    # d alpha_out / d alpha_i = T_end / (1 - alpha_i)
                    v_a = wp.dot(col * T - behind * inv, v_rgb) + v_alpha_out * t_end * inv
                    behind += col * (alpha * T)
                    if raw <= ALPHA_MAX:
                        v_sigma = -raw * v_a
                        d = pix - mean
                        wp.atomic_add(v_opacities, g % n, vis * v_a)
                        wp.atomic_add(
                            v_conics, g, wp.vec3(0.5 * d[0] * d[0], d[0] * d[1], 0.5 * d[1] * d[1]) * v_sigma
                        )
                        wp.atomic_add(
                            v_means2d,
                            g,
                            wp.vec2(conic[0] * d[0] + conic[1] * d[1], conic[1] * d[0] + conic[2] * d[1]) * (-v_sigma),
                        )
            k -= 1

    return rasterize_forward, rasterize_backward, vec
