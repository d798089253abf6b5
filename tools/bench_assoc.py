"""Event-Gaussian association: the hash grid (build + query) against brute force in torch.

    python tools/bench_assoc.py --device cpu                        # 100k events x 10k Gaussians
    python tools/bench_assoc.py --device cuda --events 1000000 --gaussians 100000

Scene: events uniform over a W x H sensor and the exposure window, polarity +-1; Gaussians with means
uniform over the image, per-axis std log-uniform in [--sigma-min, --sigma-max] px, random rotation;
tau = 9. Brute force (all pairs, chunked over Gaussians) runs on --bf-gaussians of them (default all
on the CPU, 2000 on a GPU) and is scaled linearly to the full count (its cost is exactly linear in N);
its counts are checked against the grid's on that subset. Times: medians over --repeats after warm-up.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import torch

from motiongs import warp_bridge
from motiongs.events import EventGrid
from motiongs.slam.config import EventConfig


def scene(n_events, n_gauss, width, height, sigma_min, sigma_max, device, seed):
    g = torch.Generator().manual_seed(seed)
    ev = {"x": torch.randint(0, width, (n_events,), generator=g, dtype=torch.int32),
          "y": torch.randint(0, height, (n_events,), generator=g, dtype=torch.int32),
          "t": torch.sort(torch.rand(n_events, generator=g)).values,
          "p": (torch.randint(0, 2, (n_events,), generator=g) * 2 - 1).float()}
    means = torch.rand(n_gauss, 2, generator=g) * torch.tensor([float(width), float(height)])
    s = torch.exp(torch.empty(n_gauss, 2).uniform_(math.log(sigma_min), math.log(sigma_max), generator=g))
    th = torch.rand(n_gauss, generator=g) * math.pi
    R = torch.stack([torch.cos(th), -torch.sin(th), torch.sin(th), torch.cos(th)], 1).view(-1, 2, 2)
    covs = R @ torch.diag_embed(s * s) @ R.transpose(1, 2)
    return {k: v.to(device) for k, v in ev.items()}, means.to(device), covs.to(device)


def brute_force(ev, means, covs, tau, eps, chunk_elems=None):
    """All pairs, chunked over Gaussians: counts and v of eq. 4 (float32). Chunks of 4M pairs on the
    CPU (faster there than larger ones), 64M on a GPU."""
    if chunk_elems is None:
        chunk_elems = 1 << (26 if means.is_cuda else 22)
    ex = ev["x"].float() + 0.5
    ey = ev["y"].float() + 0.5
    p = ev["p"]
    a, b, c = covs[:, 0, 0], covs[:, 0, 1], covs[:, 1, 1]
    det = a * c - b * b
    ia, ib, ic = c / det, -b / det, a / det
    chunk = max(1, chunk_elems // max(ex.numel(), 1))
    counts, vs = [], []
    for i in range(0, means.shape[0], chunk):
        sl = slice(i, i + chunk)
        dx = ex[None, :] - means[sl, :1]
        dy = ey[None, :] - means[sl, 1:]
        q = ia[sl, None] * dx * dx + 2 * ib[sl, None] * dx * dy + ic[sl, None] * dy * dy
        m = q <= tau
        wp_ = m * p[None, :]
        s_abs = m.sum(1)
        counts.append(s_abs)
        vs.append(torch.stack([(wp_ * dx).sum(1), (wp_ * dy).sum(1)], 1) / (s_abs[:, None] + eps))
    return torch.cat(counts), torch.cat(vs)


def timed(fn, device, repeats):
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    fn()
    sync()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        sync()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu", help="cpu | cuda | cuda:N")
    ap.add_argument("--events", type=int, default=100_000)
    ap.add_argument("--gaussians", type=int, default=10_000)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--sigma-min", type=float, default=0.5)
    ap.add_argument("--sigma-max", type=float, default=4.0)
    ap.add_argument("--bf-gaussians", type=int, default=None, help="brute-force subset (default: all on cpu)")
    ap.add_argument("--repeats", type=int, default=None, help="timed runs (default 5 on cpu, 50 on a GPU)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    device = warp_bridge.resolve_device(args.device)
    warp_bridge.init()
    cfg = EventConfig()
    repeats = args.repeats or (50 if device.type == "cuda" else 5)
    ev, means, covs = scene(args.events, args.gaussians, args.width, args.height, args.sigma_min, args.sigma_max,
                            device, args.seed)

    build = lambda: EventGrid(ev, 0.0, 1.0, cfg=cfg, width=args.width, height=args.height)
    t_build, grid = timed(build, device, repeats)
    t_query, stats = timed(lambda: grid.query(means, covs, cfg.tau, eps=cfg.eps), device, repeats)
    t_total, _ = timed(lambda: build().query(means, covs, cfg.tau, eps=cfg.eps), device, repeats)

    n_bf = args.bf_gaussians or (args.gaussians if device.type == "cpu" else min(args.gaussians, 2000))
    t_bf, (bf_count, bf_v) = timed(lambda: brute_force(ev, means[:n_bf], covs[:n_bf], cfg.tau, cfg.eps), device,
                                   1 if device.type == "cpu" else 3)
    t_bf_full = t_bf * args.gaussians / n_bf
    mismatched = int((bf_count.int() != stats.count[:n_bf]).sum())
    v_err = float((bf_v - stats.v[:n_bf]).abs().max()) if n_bf else 0.0
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu (Warp single-threaded)"
    result = {
        "device": name, "events": args.events, "gaussians": args.gaussians, "image": f"{args.width}x{args.height}",
        "sigma_px": [args.sigma_min, args.sigma_max], "mean_events_per_gaussian": float(stats.count.float().mean()),
        "build_ms": 1e3 * t_build, "query_ms": 1e3 * t_query, "total_ms": 1e3 * t_total,
        "brute_force_ms": 1e3 * t_bf_full, "brute_force_measured_on": n_bf, "speedup": t_bf_full / t_total,
        "count_mismatches": mismatched, "max_abs_v_diff_px": v_err,
    }
    print(json.dumps(result, indent=1))
    print(f"| {name} | {args.events:,} x {args.gaussians:,} | {result['mean_events_per_gaussian']:.1f} | "
          f"{result['build_ms']:.2f} | {result['query_ms']:.2f} | {result['total_ms']:.2f} | "
          f"{result['brute_force_ms']:.0f} (on {n_bf:,}) | {result['speedup']:.0f}x | {mismatched} |")


if __name__ == "__main__":
    main()
