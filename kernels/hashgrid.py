"""Multi-resolution spatio-temporal event grid over (x, y, t): build and Mahalanobis query.

Layout. One exposure window [t0, t1] is cut into ``n_bins`` temporal bins. Spatially, level l has
square cells of ``cell << l`` whole pixels. Every event gets ONE 64-bit key,
``bin << 32 | morton(x // cell, y // cell)``, and the events are sorted by it once. Because a Morton
code keeps the quadtree order, the events of a level-l cell (same bin, same ``key >> 2l``) are a
contiguous run of the sorted array at every level, so one sort serves all levels. Each level has a
dense table (bin, cell_y, cell_x) -> [start, end) into the sorted events: the tables are small
(image / cell^2 x bins entries), so no hashing is needed.

Query: one thread per Gaussian picks the level whose cell side is at least half the diameter of the
bounding box of its Mahalanobis gate (so it visits at most 3 x 3 cells per bin), then scans only those
cells in the bins of [q0, q1] and keeps events with t in [q0, q1] (both ends) and
(x - mu)^T Sigma^-1 (x - mu) <= tau. Events sit at pixel centres (x + 0.5, y + 0.5).
"""

import warp as wp

SENTINEL = wp.constant(wp.int64(1 << 62))  # key of events outside the window or the sensor; sorts last
BOX_MARGIN = wp.constant(1.0e-3)  # pixels; widens the candidate box so float rounding never drops an event


@wp.func
def part1by1(v: int) -> wp.int64:
    """Spread the low 16 bits of v to the even bit positions (Morton interleave)."""
    x = v & 0x0000FFFF
    x = (x | (x << 8)) & 0x00FF00FF
    x = (x | (x << 4)) & 0x0F0F0F0F
    x = (x | (x << 2)) & 0x33333333
    x = (x | (x << 1)) & 0x55555555
    return wp.int64(x)


@wp.func
def time_bin(t: float, t0: float, inv_bin: float, n_bins: int) -> int:
    """Temporal bin of time t; monotone in t, so events and query windows always agree."""
    f = wp.clamp((t - t0) * inv_bin, 0.0, float(n_bins - 1))
    return int(wp.floor(f))


@wp.kernel
def cell_keys(
    xs: wp.array(dtype=wp.int32),  # [M]
    ys: wp.array(dtype=wp.int32),  # [M]
    ts: wp.array(dtype=wp.float32),  # [M]
    t0: float,
    t1: float,
    inv_bin: float,
    n_bins: int,
    cell: int,
    width: int,
    height: int,
    keys: wp.array(dtype=wp.int64),  # [2 M] (radix sort scratch)
    order: wp.array(dtype=wp.int32),  # [2 M]
):
    i = wp.tid()
    x = xs[i]
    y = ys[i]
    t = ts[i]
    key = SENTINEL
    if t >= t0 and t <= t1 and x >= 0 and x < width and y >= 0 and y < height:
        b = time_bin(t, t0, inv_bin, n_bins)
        key = (wp.int64(b) << wp.int64(32)) | part1by1(x / cell) | (part1by1(y / cell) << wp.int64(1))
    keys[i] = key
    order[i] = i


@wp.kernel
def gather_sorted(
    order: wp.array(dtype=wp.int32),  # [M] sorted event indices
    xs: wp.array(dtype=wp.int32),  # [M]
    ys: wp.array(dtype=wp.int32),  # [M]
    ts: wp.array(dtype=wp.float32),  # [M]
    ps: wp.array(dtype=wp.float32),  # [M]
    events: wp.array(dtype=wp.vec4),  # [M] out: (x + 0.5, y + 0.5, t, p), sorted
):
    i = wp.tid()
    k = order[i]
    events[i] = wp.vec4(float(xs[k]) + 0.5, float(ys[k]) + 0.5, ts[k], ps[k])


@wp.kernel
def cell_ranges(
    keys: wp.array(dtype=wp.int64),  # [M] sorted
    order: wp.array(dtype=wp.int32),  # [M]
    xs: wp.array(dtype=wp.int32),  # [M]
    ys: wp.array(dtype=wp.int32),  # [M]
    n_events: int,
    n_levels: int,
    cell: int,
    level_nx: wp.array(dtype=wp.int32),  # [L]
    level_ny: wp.array(dtype=wp.int32),  # [L]
    level_off: wp.array(dtype=wp.int32),  # [L] offset of each level's table
    cell_start: wp.array(dtype=wp.int32),  # [sum cells] zero-initialised
    cell_end: wp.array(dtype=wp.int32),  # [sum cells] zero-initialised
):
    i = wp.tid()
    key = keys[i]
    if key == SENTINEL:
        return
    k = order[i]
    b = int(key >> wp.int64(32))
    cx0 = xs[k] / cell
    cy0 = ys[k] / cell
    for lv in range(n_levels):
        shift = wp.int64(2 * lv)
        run = key >> shift
        cidx = level_off[lv] + (b * level_ny[lv] + (cy0 >> lv)) * level_nx[lv] + (cx0 >> lv)
        if i == 0:
            cell_start[cidx] = i
        elif (keys[i - 1] >> shift) != run:
            cell_start[cidx] = i
        if i == n_events - 1:
            cell_end[cidx] = i + 1
        elif (keys[i + 1] >> shift) != run:
            cell_end[cidx] = i + 1


@wp.func
def cell_span(lo: float, hi: float, size: int, side: int) -> wp.vec2i:
    """Cells [first, last] of side ``side`` holding integer pixels in [lo, hi] within [0, size)."""
    a = int(wp.ceil(wp.clamp(lo, -1.0, float(size))))
    z = int(wp.floor(wp.clamp(hi, -1.0, float(size))))
    a = wp.max(a, 0)
    z = wp.min(z, size - 1)
    if a > z:
        return wp.vec2i(0, -1)
    return wp.vec2i(a / side, z / side)


@wp.func
def principal_axes(a: float, b: float, c: float) -> wp.vec4:
    """(e_x, e_y, 1/lambda_1, 1/lambda_2) of [[a, b], [b, c]], e the major axis; in float64 so that
    q = (e.d)^2 / lambda_1 + (e x d)^2 / lambda_2 (a sum of squares) stays accurate in float32 even for
    very elongated Gaussians, where the expanded conic a' dx^2 + 2 b' dx dy + c' dy^2 cancels."""
    a64 = wp.float64(a)
    b64 = wp.float64(b)
    c64 = wp.float64(c)
    det = a64 * c64 - b64 * b64  # exact: products of float32 fit a float64
    half = wp.float64(0.5) * (a64 + c64)
    d = a64 - c64
    l1 = half + wp.sqrt(wp.float64(0.25) * d * d + b64 * b64)
    l2 = det / l1
    ex = l1 - c64
    ey = b64
    if a64 < c64:
        ex = b64
        ey = l1 - a64
    norm = wp.sqrt(ex * ex + ey * ey)
    if norm > wp.float64(0.0):
        ex = ex / norm
        ey = ey / norm
    else:
        ex = wp.float64(1.0)
        ey = wp.float64(0.0)
    return wp.vec4(float(ex), float(ey), float(wp.float64(1.0) / l1), float(wp.float64(1.0) / l2))


@wp.kernel
def query_stats(
    events: wp.array(dtype=wp.vec4),  # [M] sorted (x + 0.5, y + 0.5, t, p)
    cell_start: wp.array(dtype=wp.int32),  # [sum cells]
    cell_end: wp.array(dtype=wp.int32),  # [sum cells]
    level_nx: wp.array(dtype=wp.int32),  # [L]
    level_ny: wp.array(dtype=wp.int32),  # [L]
    level_off: wp.array(dtype=wp.int32),  # [L]
    n_levels: int,
    cell: int,
    width: int,
    height: int,
    t0: float,
    inv_bin: float,
    n_bins: int,
    means: wp.array(dtype=wp.vec2),  # [N]
    covs: wp.array(dtype=wp.mat22),  # [N]
    valid: wp.array(dtype=wp.uint8),  # [N]
    q0: float,
    q1: float,
    tau: float,
    eps: float,
    out_v: wp.array(dtype=wp.vec2),  # [N]
    out_nu: wp.array(dtype=wp.float32),  # [N]
    out_phi: wp.array(dtype=wp.float32),  # [N]
    out_count: wp.array(dtype=wp.int32),  # [N]
):
    j = wp.tid()
    acc = wp.vec2(0.0, 0.0)
    s_abs = float(0.0)  # noqa: UP018 (Warp: loop-carried variables need a typed constructor)
    n = int(0)  # noqa: UP018
    mu = means[j]
    cov = covs[j]
    a = cov[0, 0]
    b = 0.5 * (cov[0, 1] + cov[1, 0])
    c = cov[1, 1]
    det = wp.float64(a) * wp.float64(c) - wp.float64(b) * wp.float64(b)
    finite = not (wp.isnan(mu[0]) or wp.isnan(mu[1]) or wp.isinf(mu[0]) or wp.isinf(mu[1]))
    finite = finite and not (wp.isnan(a) or wp.isnan(b) or wp.isnan(c) or wp.isinf(a) or wp.isinf(b) or wp.isinf(c))
    if valid[j] != wp.uint8(0) and finite and det > wp.float64(0.0) and a > 0.0 and q1 >= q0:
        axes = principal_axes(a, b, c)
        ex = axes[0]
        ey = axes[1]
        w1 = axes[2]
        w2 = axes[3]
        # bounding box of the ellipse (x - mu)^T Sigma^-1 (x - mu) <= tau; tau = 9 -> the 3-sigma box
        rx = wp.sqrt(tau * a)
        ry = wp.sqrt(tau * c)
        lv = int(0)  # noqa: UP018
        diameter = 2.0 * wp.max(rx, ry)
        while lv < n_levels - 1 and 2.0 * float(cell << lv) < diameter:
            lv += 1
        side = cell << lv
        # event pixel x sits at x + 0.5: candidates are integer x in [mu - r - 0.5, mu + r - 0.5]
        sx = cell_span(mu[0] - rx - 0.5 - BOX_MARGIN, mu[0] + rx - 0.5 + BOX_MARGIN, width, side)
        sy = cell_span(mu[1] - ry - 0.5 - BOX_MARGIN, mu[1] + ry - 0.5 + BOX_MARGIN, height, side)
        b0 = time_bin(q0, t0, inv_bin, n_bins)
        b1 = time_bin(q1, t0, inv_bin, n_bins)
        nx = level_nx[lv]
        ny = level_ny[lv]
        off = level_off[lv]
        for tb in range(b0, b1 + 1):
            for cy in range(sy[0], sy[1] + 1):
                row = off + (tb * ny + cy) * nx
                for cx in range(sx[0], sx[1] + 1):
                    for i in range(cell_start[row + cx], cell_end[row + cx]):
                        e = events[i]
                        if e[2] >= q0 and e[2] <= q1:
                            dx = e[0] - mu[0]
                            dy = e[1] - mu[1]
                            u1 = ex * dx + ey * dy
                            u2 = ex * dy - ey * dx
                            q = u1 * u1 * w1 + u2 * u2 * w2
                            if q <= tau:
                                acc += e[3] * wp.vec2(dx, dy)
                                s_abs += wp.abs(e[3])
                                n += 1
    v = acc / (s_abs + eps)
    out_v[j] = v
    out_nu[j] = wp.length(v)
    out_phi[j] = wp.atan2(v[1], v[0])
    out_count[j] = n
