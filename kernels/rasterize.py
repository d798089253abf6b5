"""Front-to-back alpha blending of the binned Gaussians for C cameras in one launch, and its backward.

Two layouts behind the same arguments, both generated per channel count X (length-X vector type):
- "simple": one thread per pixel (tile-major launch) walks its tile's depth-sorted list, reading
  Gaussians from global memory. Any device; the reference layout.
- "tiled": one block per tile (block_dim = tile_size^2, `wp.launch_tiled`; or per band of a tile, see
  `kernels`). Batches of block_dim Gaussians are gathered cooperatively into shared memory; the block
  stops when all its pixels are saturated; the backward sums each Gaussian's gradient over the
  block's pixels (`wp.tile_sum`) and issues one atomic per Gaussian and block instead of one per
  pixel. On the CPU this needs ``wp.config.enable_cpu_blocks = True`` (otherwise block code silently
  runs with one lane).
The forward keeps what the backward needs: the final transmittance and the end of the blended prefix
per pixel. The backward is written by hand (wp.Tape is wrong for run-time-length loops with carried
state): it walks the same list in reverse, recovering T_i = T_{i+1} / (1 - alpha_i).

Gaussians are addressed by their flat index g = camera * N + i; opacities come per (camera, Gaussian).
"""

import warp as wp

ALPHA_MAX = wp.constant(0.999)
ALPHA_MIN = wp.constant(1.0 / 255.0)
T_MIN = wp.constant(1e-4)
T_TOUCHED = wp.constant(0.5)  # n_touched counts pixels where the Gaussian is blended with T above this

_kernels: dict[tuple, tuple] = {}
# The kernels below are built with enable_backward=False: their backward is written by hand.


@wp.func
def gaussian_alpha(pix: wp.vec2, mean: wp.vec2, conic: wp.vec3, opacity: float):
    """(alpha, o exp(-q/2), exp(-q/2)); alpha is 0 where the pixel skips the Gaussian (q < 0 or
    alpha < 1/255)."""
    d = pix - mean
    sigma = 0.5 * (conic[0] * d[0] * d[0] + conic[2] * d[1] * d[1]) + conic[1] * d[0] * d[1]
    vis = wp.exp(-sigma)
    raw = opacity * vis
    alpha = wp.min(ALPHA_MAX, raw)
    if sigma < 0.0 or alpha < ALPHA_MIN:
        alpha = 0.0
    return alpha, raw, vis


@wp.func
def alpha_vjp(pix: wp.vec2, mean: wp.vec2, conic: wp.vec3, raw: float, vis: float, v_alpha: float):
    """Gradient of alpha = min(0.999, o exp(-q/2)) -> (v_mean, v_conic, v_opacity); zero where clamped."""
    v_sigma = wp.where(raw <= ALPHA_MAX, -raw * v_alpha, 0.0)
    d = pix - mean
    v_conic = wp.vec3(0.5 * d[0] * d[0], d[0] * d[1], 0.5 * d[1] * d[1]) * v_sigma
    v_mean = wp.vec2(conic[0] * d[0] + conic[1] * d[1], conic[1] * d[0] + conic[2] * d[1]) * (-v_sigma)
    return v_mean, v_conic, wp.where(raw <= ALPHA_MAX, vis * v_alpha, 0.0)


@wp.func
def tile_pixel(tile: int, lane: int, tile_size: int, tiles_x: int, tiles_y: int):
    """(camera, px, py) of lane `lane` of global tile `tile`."""
    in_cam = tile % (tiles_x * tiles_y)
    px = (in_cam % tiles_x) * tile_size + lane % tile_size
    py = (in_cam // tiles_x) * tile_size + lane // tile_size
    return tile // (tiles_x * tiles_y), px, py


def kernels(channels: int, variant: str = "simple", tile_size: int = 16, block: int = 0) -> tuple:
    """(forward kernel, backward kernel, colour vector type) for `channels` colour channels.

    "tiled" kernels are specialised to tile_size and to `block` lanes (a divisor of tile_size^2, default
    tile_size^2: one block per tile; smaller blocks split a tile into row bands that walk the same list,
    e.g. 32 = one GPU warp, whose reductions need no block-wide barrier). Launch them with
    `wp.launch_tiled(dim=[tiles * tile_size^2 // block], block_dim=block)`."""
    block = block or tile_size * tile_size
    key = (channels, variant, tile_size if variant == "tiled" else 0, block if variant == "tiled" else 0)
    if key not in _kernels:
        _kernels[key] = _make_simple(channels) if variant == "simple" else _make_tiled(channels, tile_size, block)
    return _kernels[key]


def _make_simple(channels: int):
    vec = wp.types.vector(length=channels, dtype=wp.float32)

    @wp.kernel(module="unique", enable_backward=False)
    def rasterize_forward(
        ranges: wp.array2d(dtype=wp.int32),  # [C * tiles, 2] sorted-list range [start, end) of every tile
        ids: wp.array(dtype=wp.int32),  # [M] flat Gaussian index per sorted intersection
        means2d: wp.array(dtype=wp.vec2),  # [C * N]
        conics: wp.array(dtype=wp.vec3),  # [C * N]
        opacities: wp.array(dtype=float),  # [C * N]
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
        # tile-major threads, so that a GPU warp stays inside one tile (one list, no divergence)
        tid = wp.tid()
        per_tile = tile_size * tile_size
        tile = tid // per_tile
        c, px, py = tile_pixel(tile, tid - tile * per_tile, tile_size, tiles_x, tiles_y)
        if px >= renders.shape[2] or py >= renders.shape[1]:
            return
        pix = wp.vec2(float(px) + 0.5, float(py) + 0.5)
        T = wp.float32(1.0)  # typed: a loop-carried variable
        acc = vec()
        # 1 - T summed from the weights: as exact as the colour channels where alpha is small, so
        # ED = D / alpha keeps float32 precision there (1 - T would lose it to cancellation)
        weight_sum = wp.float32(0.0)
        start = ranges[tile, 0]
        stop = start
        for k in range(start, ranges[tile, 1]):
            g = ids[k]
            alpha, raw, vis = gaussian_alpha(pix, means2d[g], conics[g], opacities[g])
            if alpha == 0.0:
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

    @wp.kernel(module="unique", enable_backward=False)
    def rasterize_backward(
        ranges: wp.array2d(dtype=wp.int32),  # [C * tiles, 2]
        ids: wp.array(dtype=wp.int32),  # [M]
        means2d: wp.array(dtype=wp.vec2),  # [C * N]
        conics: wp.array(dtype=wp.vec3),  # [C * N]
        opacities: wp.array(dtype=float),  # [C * N]
        colors: wp.array(dtype=vec),  # [C * N]
        tile_size: int,
        tiles_x: int,
        tiles_y: int,
        t_final: wp.array3d(dtype=float),  # [C, H, W]
        last: wp.array3d(dtype=wp.int32),  # [C, H, W]
        v_renders: wp.array3d(dtype=vec),  # [C, H, W]
        v_alphas: wp.array3d(dtype=float),  # [C, H, W]
        v_means2d: wp.array(dtype=wp.vec2),  # [C * N] out, accumulated
        v_conics: wp.array(dtype=wp.vec3),  # [C * N] out, accumulated
        v_opacities: wp.array(dtype=float),  # [C * N] out, accumulated
        v_colors: wp.array(dtype=vec),  # [C * N] out, accumulated
    ):
        tid = wp.tid()
        per_tile = tile_size * tile_size
        tile = tid // per_tile
        c, px, py = tile_pixel(tile, tid - tile * per_tile, tile_size, tiles_x, tiles_y)
        if px >= last.shape[2] or py >= last.shape[1]:
            return
        pix = wp.vec2(float(px) + 0.5, float(py) + 0.5)
        t_end = t_final[c, py, px]
        v_rgb = v_renders[c, py, px]
        v_alpha_out = v_alphas[c, py, px]
        T = t_end
        behind = vec()  # sum over blended j > i of c_j alpha_j T_j
        start = ranges[tile, 0]
        k = last[c, py, px] - 1
        while k >= start:
            g = ids[k]
            mean = means2d[g]
            conic = conics[g]
            alpha, raw, vis = gaussian_alpha(pix, mean, conic, opacities[g])
            if alpha > 0.0:
                inv = 1.0 / (1.0 - alpha)
                T = T * inv  # transmittance in front of this Gaussian
                col = colors[g]
                wp.atomic_add(v_colors, g, v_rgb * (alpha * T))
                # d render / d alpha_i = c_i T_i - behind / (1 - alpha_i)
                # d alpha_out / d alpha_i = T_end / (1 - alpha_i)
                v_a = wp.dot(col * T - behind * inv, v_rgb) + v_alpha_out * t_end * inv
                behind += col * (alpha * T)
                v_mean, v_conic, v_o = alpha_vjp(pix, mean, conic, raw, vis, v_a)
                wp.atomic_add(v_opacities, g, v_o)
                wp.atomic_add(v_conics, g, v_conic)
                wp.atomic_add(v_means2d, g, v_mean)
            k -= 1

    return rasterize_forward, rasterize_backward, vec


def _make_tiled(channels: int, tile_size: int, block: int):
    if (tile_size * tile_size) % block:
        raise ValueError(f"block ({block}) must divide tile_size^2 ({tile_size * tile_size})")
    vec = wp.types.vector(length=channels, dtype=wp.float32)
    # one Gaussian's gradient from one pixel, packed for a single block reduction:
    # [v_color (X), v_conic (3), v_mean (2), v_opacity, 1 if the pixel blended it]
    packed = wp.types.vector(length=channels + 7, dtype=wp.float32)
    bands = tile_size * tile_size // block  # blocks per tile
    n_ch = channels

    @wp.kernel(module="unique", enable_backward=False)
    def rasterize_forward_tiled(
        ranges: wp.array2d(dtype=wp.int32),  # [C * tiles, 2]
        ids: wp.array(dtype=wp.int32),  # [M]
        means2d: wp.array(dtype=wp.vec2),  # [C * N]
        conics: wp.array(dtype=wp.vec3),  # [C * N]
        opacities: wp.array(dtype=float),  # [C * N]
        colors: wp.array(dtype=vec),  # [C * N]
        tile_size: int,
        tiles_x: int,
        tiles_y: int,
        renders: wp.array3d(dtype=vec),  # [C, H, W] out
        alphas: wp.array3d(dtype=float),  # [C, H, W] out
        t_final: wp.array3d(dtype=float),  # [C, H, W] out
        last: wp.array3d(dtype=wp.int32),  # [C, H, W] out
        n_touched: wp.array(dtype=wp.int32),  # [C * N] out, zero-initialised
    ):
        blk, lane = wp.tid()
        tile = blk // bands
        c, px, py = tile_pixel(tile, (blk - tile * bands) * block + lane, tile_size, tiles_x, tiles_y)
        inside = px < renders.shape[2] and py < renders.shape[1]
        pix = wp.vec2(float(px) + 0.5, float(py) + 0.5)
        T = wp.float32(1.0)
        acc = vec()
        weight_sum = wp.float32(0.0)
        start = ranges[tile, 0]
        end = ranges[tile, 1]
        stop = start
        done = wp.where(inside, 0, 1)
        batch = start
        while batch < end:  # block-uniform: every lane runs the collective calls below together
            if wp.tile_extract(wp.tile_sum(wp.tile(done)), 0) == block:
                break
            t_ids = wp.tile_load(ids, shape=(block,), offset=(batch,), storage="shared")
            t_mean = wp.tile_load_indexed(means2d, indices=t_ids, shape=(block,), axis=0, storage="shared")
            t_conic = wp.tile_load_indexed(conics, indices=t_ids, shape=(block,), axis=0, storage="shared")
            t_opac = wp.tile_load_indexed(opacities, indices=t_ids, shape=(block,), axis=0, storage="shared")
            t_col = wp.tile_load_indexed(colors, indices=t_ids, shape=(block,), axis=0, storage="shared")
            count = wp.min(block, end - batch)
            for j in range(count):
                if done != 0:
                    break
                alpha, raw, vis = gaussian_alpha(
                    pix, wp.tile_extract(t_mean, j), wp.tile_extract(t_conic, j), wp.tile_extract(t_opac, j)
                )
                if alpha == 0.0:
                    continue
                next_t = T * (1.0 - alpha)
                if next_t <= T_MIN:
                    done = 1
                    break
                if T > T_TOUCHED:
                    wp.atomic_add(n_touched, wp.tile_extract(t_ids, j), 1)
                acc += wp.tile_extract(t_col, j) * (alpha * T)
                weight_sum += alpha * T
                T = next_t
                stop = batch + j + 1
            batch += block
        if inside:
            renders[c, py, px] = acc
            alphas[c, py, px] = weight_sum
            t_final[c, py, px] = T
            last[c, py, px] = stop

    @wp.kernel(module="unique", enable_backward=False)
    def rasterize_backward_tiled(
        ranges: wp.array2d(dtype=wp.int32),  # [C * tiles, 2]
        ids: wp.array(dtype=wp.int32),  # [M]
        means2d: wp.array(dtype=wp.vec2),  # [C * N]
        conics: wp.array(dtype=wp.vec3),  # [C * N]
        opacities: wp.array(dtype=float),  # [C * N]
        colors: wp.array(dtype=vec),  # [C * N]
        tile_size: int,
        tiles_x: int,
        tiles_y: int,
        t_final: wp.array3d(dtype=float),  # [C, H, W]
        last: wp.array3d(dtype=wp.int32),  # [C, H, W]
        v_renders: wp.array3d(dtype=vec),  # [C, H, W]
        v_alphas: wp.array3d(dtype=float),  # [C, H, W]
        v_means2d: wp.array(dtype=wp.vec2),  # [C * N] out, accumulated
        v_conics: wp.array(dtype=wp.vec3),  # [C * N] out, accumulated
        v_opacities: wp.array(dtype=float),  # [C * N] out, accumulated
        v_colors: wp.array(dtype=vec),  # [C * N] out, accumulated
    ):
        blk, lane = wp.tid()
        tile = blk // bands
        c, px, py = tile_pixel(tile, (blk - tile * bands) * block + lane, tile_size, tiles_x, tiles_y)
        inside = px < last.shape[2] and py < last.shape[1]
        pix = wp.vec2(float(px) + 0.5, float(py) + 0.5)
        start = ranges[tile, 0]
        my_last = start
        t_end = wp.float32(1.0)
        v_rgb = vec()
        v_alpha_out = wp.float32(0.0)
        if inside:
            my_last = last[c, py, px]
            t_end = t_final[c, py, px]
            v_rgb = v_renders[c, py, px]
            v_alpha_out = v_alphas[c, py, px]
        T = t_end
        behind = vec()
        batch_end = wp.tile_extract(wp.tile_max(wp.tile(my_last)), 0)
        while batch_end > start:  # block-uniform, batches from the back
            batch_start = wp.max(start, batch_end - block)
            t_ids = wp.tile_load(ids, shape=(block,), offset=(batch_start,), storage="shared")
            t_mean = wp.tile_load_indexed(means2d, indices=t_ids, shape=(block,), axis=0, storage="shared")
            t_conic = wp.tile_load_indexed(conics, indices=t_ids, shape=(block,), axis=0, storage="shared")
            t_opac = wp.tile_load_indexed(opacities, indices=t_ids, shape=(block,), axis=0, storage="shared")
            t_col = wp.tile_load_indexed(colors, indices=t_ids, shape=(block,), axis=0, storage="shared")
            count = batch_end - batch_start
            for jj in range(count):
                j = count - 1 - jj
                grad = packed()
                if batch_start + j < my_last:
                    mean = wp.tile_extract(t_mean, j)
                    conic = wp.tile_extract(t_conic, j)
                    alpha, raw, vis = gaussian_alpha(pix, mean, conic, wp.tile_extract(t_opac, j))
                    if alpha > 0.0:
                        inv = 1.0 / (1.0 - alpha)
                        T = T * inv
                        col = wp.tile_extract(t_col, j)
                        v_a = wp.dot(col * T - behind * inv, v_rgb) + v_alpha_out * t_end * inv
                        behind += col * (alpha * T)
                        v_mean, v_conic, v_o = alpha_vjp(pix, mean, conic, raw, vis, v_a)
                        v_col = v_rgb * (alpha * T)
                        for q in range(n_ch):
                            grad[q] = v_col[q]
                        grad[n_ch] = v_conic[0]
                        grad[n_ch + 1] = v_conic[1]
                        grad[n_ch + 2] = v_conic[2]
                        grad[n_ch + 3] = v_mean[0]
                        grad[n_ch + 4] = v_mean[1]
                        grad[n_ch + 5] = v_o
                        grad[n_ch + 6] = 1.0
                total = wp.tile_extract(wp.tile_sum(wp.tile(grad, preserve_type=True)), 0)
                if lane == 0 and total[n_ch + 6] > 0.0:
                    g = wp.tile_extract(t_ids, j)
                    v_col_sum = vec()
                    for q in range(n_ch):
                        v_col_sum[q] = total[q]
                    wp.atomic_add(v_colors, g, v_col_sum)
                    wp.atomic_add(v_conics, g, wp.vec3(total[n_ch], total[n_ch + 1], total[n_ch + 2]))
                    wp.atomic_add(v_means2d, g, wp.vec2(total[n_ch + 3], total[n_ch + 4]))
                    wp.atomic_add(v_opacities, g, total[n_ch + 5])
            batch_end = batch_start

    return rasterize_forward_tiled, rasterize_backward_tiled, vec
