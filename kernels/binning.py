"""Tile intersection: one int64 key per (Gaussian, tile it touches), sorted, then per-tile ranges.

Key layout: the upper 32 bits hold the global tile id (camera * tiles per image + tile), the lower 32
bits the float32 bit pattern of the depth (positive floats order like their bit patterns). One sort
therefore groups by camera, then tile, then depth; the sort is stable and intersections are written
in Gaussian order, so equal depths stay in index order.

Tile-exact intersection (on by default): a tile of the 3-sigma box is kept only when some pixel centre
in it sees the Gaussian with alpha >= 1/255 (minimum of the quadratic form over the tile's rectangle).
Dropped tiles would have skipped the Gaussian at every pixel anyway, so images and gradients are
unchanged; lists get shorter for elongated and faint Gaussians (less sorting, blending and backward).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})  # integer bookkeeping: nothing to differentiate

_FLOAT_BITS = """
    union { float f; int i; } u;
    u.f = x;
    return u.i;
"""


@wp.func_native(_FLOAT_BITS)
def float_bits(x: float) -> wp.int32: ...


@wp.func
def tile_box(mean: wp.vec2, radius: wp.vec2i, tile_size: int, tiles_x: int, tiles_y: int):
    """Tiles [x0, x1) x [y0, y1) overlapped by the box mean +- radius (pixel centres at +0.5)."""
    ts = float(tile_size)
    x0 = wp.clamp(int(wp.floor((mean[0] - float(radius[0])) / ts)), 0, tiles_x)
    x1 = wp.clamp(int(wp.ceil((mean[0] + float(radius[0])) / ts)), 0, tiles_x)
    y0 = wp.clamp(int(wp.floor((mean[1] - float(radius[1])) / ts)), 0, tiles_y)
    y1 = wp.clamp(int(wp.ceil((mean[1] + float(radius[1])) / ts)), 0, tiles_y)
    return wp.vec4i(x0, x1, y0, y1)


ALPHA_MIN_LOG = wp.constant(5.541263545158426)  # ln(255): alpha >= 1/255  <=>  q/2 <= ln(255 o)
TOUCH_MARGIN = wp.constant(0.01)  # keep tiles within 1 % of the threshold: float32 must not lose any


@wp.func
def edge_min(d_fixed: float, lo: float, hi: float, a: float, b: float, c: float):
    """min over t in [lo, hi] of a f^2 + 2 b f t + c t^2 with f = d_fixed (c > 0)."""
    t = wp.clamp(-b * d_fixed / c, lo, hi)
    return a * d_fixed * d_fixed + 2.0 * b * d_fixed * t + c * t * t


@wp.func
def tile_touched(mean: wp.vec2, conic: wp.vec3, opacity: float, tx: int, ty: int, tile_size: int):
    """Whether any pixel centre of tile (tx, ty) sees the Gaussian with alpha >= 1/255, i.e. whether the
    minimum of q/2 over the tile's rectangle of pixel centres is <= ln(255 o) (with a small margin).
    Exact for a positive-definite conic; other conics keep every tile of the box."""
    a = conic[0]
    b = conic[1]
    c = conic[2]
    if a <= 0.0 or c <= 0.0 or a * c - b * b <= 0.0:
        return True
    if opacity <= 0.0:
        return False
    x0 = float(tx * tile_size) + 0.5 - mean[0]
    x1 = float((tx + 1) * tile_size) - 0.5 - mean[0]
    y0 = float(ty * tile_size) + 0.5 - mean[1]
    y1 = float((ty + 1) * tile_size) - 0.5 - mean[1]
    q = wp.float32(0.0)
    if x0 > 0.0 or x1 < 0.0 or y0 > 0.0 or y1 < 0.0:  # the centre is outside: the minimum is on an edge
        q = wp.min(
            wp.min(edge_min(x0, y0, y1, a, b, c), edge_min(x1, y0, y1, a, b, c)),
            wp.min(edge_min(y0, x0, x1, c, b, a), edge_min(y1, x0, x1, c, b, a)),
        )
    return 0.5 * q <= ALPHA_MIN_LOG + wp.log(opacity) + TOUCH_MARGIN


@wp.kernel
def count_tiles_kernel(
    means2d: wp.array2d(dtype=wp.vec2),  # [C, N]
    radii: wp.array2d(dtype=wp.vec2i),  # [C, N]
    conics: wp.array2d(dtype=wp.vec3),  # [C, N]
    opacities: wp.array2d(dtype=float),  # [C, N]
    tile_size: int,
    tiles_x: int,
    tiles_y: int,
    exact: int,  # 1: only tiles the Gaussian reaches with alpha >= 1/255; 0: every tile of its box
    counts: wp.array(dtype=wp.int32),  # [C * N] out
):
    c, i = wp.tid()
    n = radii.shape[1]
    r = radii[c, i]
    count = wp.int32(0)
    if r[0] > 0 or r[1] > 0:
        mean = means2d[c, i]
        box = tile_box(mean, r, tile_size, tiles_x, tiles_y)
        if exact == 0:
            count = (box[1] - box[0]) * (box[3] - box[2])
        else:
            conic = conics[c, i]
            o = opacities[c, i]
            for ty in range(box[2], box[3]):
                for tx in range(box[0], box[1]):
                    if tile_touched(mean, conic, o, tx, ty, tile_size):
                        count += 1
    counts[c * n + i] = count


@wp.kernel
def write_keys_kernel(
    means2d: wp.array2d(dtype=wp.vec2),  # [C, N]
    radii: wp.array2d(dtype=wp.vec2i),  # [C, N]
    conics: wp.array2d(dtype=wp.vec3),  # [C, N]
    opacities: wp.array2d(dtype=float),  # [C, N]
    depths: wp.array2d(dtype=float),  # [C, N]
    counts: wp.array(dtype=wp.int32),  # [C * N] from count_tiles_kernel
    offsets: wp.array(dtype=wp.int32),  # [C * N] exclusive prefix sum of the counts
    tile_size: int,
    tiles_x: int,
    tiles_y: int,
    exact: int,  # as in count_tiles_kernel (must match)
    keys: wp.array(dtype=wp.int64),  # [>= 2 M] out
    ids: wp.array(dtype=wp.int32),  # [>= 2 M] out, flat index c * N + i
):
    c, i = wp.tid()
    n = radii.shape[1]
    r = radii[c, i]
    k = offsets[c * n + i]
    end = k + counts[c * n + i]
    if r[0] > 0 or r[1] > 0:
        mean = means2d[c, i]
        conic = conics[c, i]
        o = opacities[c, i]
        box = tile_box(mean, r, tile_size, tiles_x, tiles_y)
        depth_bits = wp.int64(float_bits(depths[c, i]))
        cam_base = c * tiles_x * tiles_y
        for ty in range(box[2], box[3]):
            for tx in range(box[0], box[1]):
                if k < end and (exact == 0 or tile_touched(mean, conic, o, tx, ty, tile_size)):
                    tile = wp.int64(cam_base + ty * tiles_x + tx)
                    keys[k] = (tile << wp.int64(32)) | depth_bits
                    ids[k] = c * n + i
                    k += 1
    # This pass must find the tiles the count found; should float evaluation ever differ between the
    # two kernels, a slot left unwritten would hold garbage whose tile id indexes `ranges` out of
    # bounds. It gets the sentinel tile C * tiles instead, which sorts last and owns no range.
    sentinel = wp.int64(radii.shape[0] * tiles_x * tiles_y) << wp.int64(32)
    while k < end:
        keys[k] = sentinel
        ids[k] = c * n + i
        k += 1


@wp.kernel
def tile_ranges_kernel(
    keys: wp.array(dtype=wp.int64),  # [>= M] sorted
    count: int,  # M
    ranges: wp.array2d(dtype=wp.int32),  # [C * tiles, 2] out, zero-initialised: [start, end) per tile
):
    k = wp.tid()
    n_tiles = ranges.shape[0]  # keys of tile n_tiles are write_keys_kernel's sentinels: no range
    tile = int(keys[k] >> wp.int64(32))
    if k == 0:
        if tile < n_tiles:
            ranges[tile, 0] = 0
    else:
        prev = int(keys[k - 1] >> wp.int64(32))
        if prev != tile:
            if prev < n_tiles:
                ranges[prev, 1] = k
            if tile < n_tiles:
                ranges[tile, 0] = k
    if k == count - 1 and tile < n_tiles:
        ranges[tile, 1] = count
