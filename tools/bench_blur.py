"""Cost of an N-sample blurred render (one rasterization call, C = N cameras) against N single renders.

Both paths build the same N geodesic poses from two exposure poses and render the same scene; the
backward pass reaches the Gaussians and both exposure poses (through zero 6-vector deltas). It measures
whatever `motiongs.render.rasterization` currently is (dense torch reference or Warp kernels).

    python tools/bench_blur.py --device cpu                    # the small CPU size of docs/benchmarks.md
    python tools/bench_blur.py --device cuda --width 640 --height 480 --gaussians 20000
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import torch

from motiongs import blur, lie, render, warp_bridge


def make_scene(n: int, width: int, height: int, device, gen: torch.Generator):
    """Random Gaussians filling the frustum of a pinhole camera at the origin (a few pixels each)."""
    f = 0.8 * width
    z = 2.0 + 4.0 * torch.rand(n, 1, generator=gen)
    xy = (torch.rand(n, 2, generator=gen) - 0.5) * torch.tensor([width / f, height / f]) * z
    g = dict(
        means=torch.cat([xy, z], -1),
        quats=torch.randn(n, 4, generator=gen),
        scales=(0.005 + 0.02 * torch.rand(n, 3, generator=gen)) * (640 / width),
        opacities=0.2 + 0.7 * torch.rand(n, generator=gen),
        colors=torch.rand(n, 3, generator=gen),
    )
    K = torch.tensor([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]])
    return {k: v.to(device) for k, v in g.items()}, K.to(device)


def exposure(device):
    """Start pose at the origin; the end pose turned 1 degree and moved 2 cm, a typical blurred frame."""
    T0 = torch.eye(4, device=device)
    T1 = lie.se3_exp(torch.tensor([0.02, 0.0, 0.005, 0.0, 0.0175, 0.003], device=device))
    return T0, T1


def blurred_one_call(g, K, T0, T1, n, width, height):  # -> [H, W, 3]
    return blur.render_blurred(**g, viewmat_start=T0, viewmat_end=T1, K=K, width=width, height=height,
                               n_samples=n).image


def blurred_n_calls(g, K, T0, T1, n, width, height):  # -> [H, W, 3], the same image by N rasterizations
    poses = blur.subframe_viewmats(T0, T1, blur.sample_times(n, dtype=T0.dtype, device=T0.device))
    total = 0
    for k in range(n):
        total = total + render.rasterization(g["means"], g["quats"], g["scales"], g["opacities"], g["colors"],
                                             poses[k:k + 1], K[None], width, height)[0][0]
    return total / n


def timed_pair(fn_a, fn_b, device, repeats: int, warmup: int) -> tuple[float, float]:
    """Median wall times (ms) of fn_a() and fn_b(), run alternately so load drift on a shared machine
    affects both alike (CUDA synchronised)."""
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    for _ in range(warmup):
        fn_a()
        fn_b()
    sync()
    times = ([], [])
    for _ in range(repeats):
        for fn, out in ((fn_a, times[0]), (fn_b, times[1])):
            t = time.perf_counter()
            fn()
            sync()
            out.append(1e3 * (time.perf_counter() - t))
    return statistics.median(times[0]), statistics.median(times[1])


def make_run(path, g, K, T0, T1, n, width, height, device, backward: bool):
    """A closure rendering one blurred frame by `path` (and back-propagating to Gaussians and both poses)."""
    params = {k: v.clone().requires_grad_(backward) for k, v in g.items()}
    xi0 = torch.zeros(6, device=device, requires_grad=backward)
    xi1 = torch.zeros(6, device=device, requires_grad=backward)

    def run():
        with torch.set_grad_enabled(backward):
            img = path(params, K, lie.apply_delta(T0, xi0), lie.apply_delta(T1, xi1), n, width, height)
            if backward:
                img.sum().backward()

    return run


def bench_pose_math(device, n: int, repeats: int, warmup: int) -> tuple[float, float]:
    """Both exposure poses from zero deltas, then the n geodesic poses, forward+backward: the pure-torch
    autograd path (`lie.interpolate`, `se3_exp`) on `device` vs the host float64 path blur uses."""
    T0, T1 = exposure(device)
    t = blur.sample_times(n, dtype=T0.dtype, device=device)
    xi0 = torch.zeros(6, device=device, requires_grad=True)
    xi1 = torch.zeros(6, device=device, requires_grad=True)

    def torch_path():
        lie.interpolate(lie.se3_exp(xi0) @ T0, lie.se3_exp(xi1) @ T1, t).sum().backward()

    def host_path():
        lie.geodesic(lie.apply_delta(T0, xi0), lie.apply_delta(T1, xi1), t).sum().backward()

    return timed_pair(torch_path, host_path, device, repeats, warmup)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu", help="cpu | cuda | cuda:N")
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--height", type=int, default=48)
    ap.add_argument("--gaussians", type=int, default=100)
    ap.add_argument("--samples", type=int, nargs="+", default=[5, 9, 17])
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    args = ap.parse_args(argv)
    if args.threads is not None:
        torch.set_num_threads(args.threads)

    device = warp_bridge.resolve_device(args.device)
    warp_bridge.init()
    gen = torch.Generator().manual_seed(args.seed)
    g, K = make_scene(args.gaussians, args.width, args.height, device, gen)
    T0, T1 = exposure(device)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else platform.processor() or "cpu"
    print(f"# bench_blur: {args.gaussians} Gaussians, {args.width}x{args.height}, float32, device {device} "
          f"({name}), torch {torch.__version__}, {torch.get_num_threads()} CPU threads, "
          f"median of {args.repeats} alternating runs after {args.warmup} warm-up")
    print("| N | pass | one call, C = N (ms) | N single calls (ms) | ratio |")
    print("|---|---|---|---|---|")
    for n in args.samples:
        # the two paths must agree before their timings mean anything
        with torch.no_grad():
            a = blurred_one_call(g, K, T0, T1, n, args.width, args.height)
            b = blurred_n_calls(g, K, T0, T1, n, args.width, args.height)
        diff = (a - b).abs().max().item()
        if diff > 1e-4:
            raise SystemExit(f"one-call and N-call blurred renders differ by {diff:.3g} at N = {n}")
        for backward, label in [(False, "forward"), (True, "forward+backward")]:
            one, many = timed_pair(
                make_run(blurred_one_call, g, K, T0, T1, n, args.width, args.height, device, backward),
                make_run(blurred_n_calls, g, K, T0, T1, n, args.width, args.height, device, backward),
                device, args.repeats, args.warmup,
            )
            print(f"| {n} | {label} | {one:.2f} | {many:.2f} | {one / many:.2f} |", flush=True)
    print("\n| N | pose math, forward+backward | torch autograd on device (ms) | host float64 path (ms) |")
    print("|---|---|---|---|")
    for n in args.samples:
        a, b = bench_pose_math(device, n, args.repeats, args.warmup)
        print(f"| {n} | 2 deltas + geodesic | {a:.2f} | {b:.2f} |", flush=True)


if __name__ == "__main__":
    main()
