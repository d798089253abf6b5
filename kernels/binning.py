"""Tile intersection: one int64 key per (Gaussian, tile it touches), sorted, then per-tile ranges.

Key layout: the upper 32 bits hold the global tile id (camera * tiles per image + tile), the lower 32
bits the float32 bit pattern of the depth (positive floats order like their bit patterns). One sort
therefore groups by camera, then tile, then depth; the sort is stable and intersections are written
in Gaussian order, so equal depths stay in index order.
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


@wp.kernel
def count_tiles_kernel(
    means2d: wp.array2d(dtype=wp.vec2),  # [C, N]
    radii: wp.array2d(dtype=wp.vec2i),  # [C, N]
    tile_size: int,
    tiles_x: int,
    tiles_y: int,
    counts: wp.array(dtype=wp.int32),  # [C * N] out
):
    c, i = wp.tid()
    n = radii.shape[1]
    r = radii[c, i]
    count = wp.int32(0)
    if r[0] > 0 or r[1] > 0:
        box = tile_box(means2d[c, i], r, tile_size, tiles_x, tiles_y)
        count = (box[1] - box[0]) * (box[3] - box[2])
    counts[c * n + i] = count


@wp.kernel
def write_keys_kernel(
    means2d: wp.array2d(dtype=wp.vec2),  # [C, N]
    radii: wp.array2d(dtype=wp.vec2i),  # [C, N]
    depths: wp.array2d(dtype=float),  # [C, N]
    offsets: wp.array(dtype=wp.int32),  # [C * N] exclusive prefix sum of the counts
    tile_size: int,
    tiles_x: int,
    tiles_y: int,
    keys: wp.array(dtype=wp.int64),  # [>= 2 M] out
    ids: wp.array(dtype=wp.int32),  # [>= 2 M] out, flat index c * N + i
):
    c, i = wp.tid()
    n = radii.shape[1]
    r = radii[c, i]
    if r[0] > 0 or r[1] > 0:
        box = tile_box(means2d[c, i], r, tile_size, tiles_x, tiles_y)
        k = offsets[c * n + i]
        depth_bits = wp.int64(float_bits(depths[c, i]))
        cam_base = c * tiles_x * tiles_y
        for ty in range(box[2], box[3]):
            for tx in range(box[0], box[1]):
                tile = wp.int64(cam_base + ty * tiles_x + tx)
                keys[k] = (tile << wp.int64(32)) | depth_bits
                ids[k] = c * n + i
                k += 1


@wp.kernel
def tile_ranges_kernel(
    keys: wp.array(dtype=wp.int64),  # [>= M] sorted
    count: int,  # M
    ranges: wp.array2d(dtype=wp.int32),  # [C * tiles, 2] out, zero-initialised: [start, end) per tile
):
    k = wp.tid()
    tile = int(keys[k] >> wp.int64(32))
    if k == 0:
        ranges[tile, 0] = 0
    else:
        prev = int(keys[k - 1] >> wp.int64(32))
        if prev != tile:
            ranges[prev, 1] = k
            ranges[tile, 0] = k
    if k == count - 1:
        ranges[tile, 1] = count
