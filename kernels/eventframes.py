"""Per-pixel polarity sums over the temporal bins of one exposure (the event frames of L_LI).

Bin k (k = 0 .. n-2) holds the events with times[k] < t <= times[k + 1]: the brightness change
between two consecutive sub-frame renders. Events at or before times[0], after times[n-1], or outside
the sensor fall in no bin. Sums of +-1 in float32 are exact, so the atomics are order-independent.
"""

import warp as wp


@wp.kernel
def polarity_frames(
    xs: wp.array(dtype=wp.int32),  # [M]
    ys: wp.array(dtype=wp.int32),  # [M]
    ts: wp.array(dtype=wp.float32),  # [M]
    ps: wp.array(dtype=wp.float32),  # [M]
    times: wp.array(dtype=wp.float32),  # [n] sub-frame times, non-decreasing, in the events' time base
    n_times: int,
    sums: wp.array3d(dtype=wp.float32),  # [n - 1, H, W] out: sum of polarities
    counts: wp.array3d(dtype=wp.float32),  # [n - 1, H, W] out: number of events
):
    i = wp.tid()
    t = ts[i]
    x = xs[i]
    y = ys[i]
    if t <= times[0] or t > times[n_times - 1]:
        return
    if x < 0 or x >= sums.shape[2] or y < 0 or y >= sums.shape[1]:
        return
    # smallest k >= 1 with times[k] >= t
    lo = int(1)  # noqa: UP018 (Warp: loop-carried variables need a typed constructor)
    hi = int(n_times - 1)
    while lo < hi:
        mid = (lo + hi) / 2
        if times[mid] >= t:
            hi = mid
        else:
            lo = mid + 1
    wp.atomic_add(sums, lo - 1, y, x, ps[i])
    wp.atomic_add(counts, lo - 1, y, x, 1.0)
