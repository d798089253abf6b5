"""Benchmark the Warp tile rasterizer: forward, backward and peak memory on random scenes.

    python tools/bench_raster.py --device cpu                      # tiny CPU size
    python tools/bench_raster.py --device cuda                     # 640x480 / 1200x680, 100k / 500k / 1M
    python tools/bench_raster.py --device cuda --sizes 1200x680:500000 --cameras 9 --append
    python tools/bench_raster.py --device cuda --kernel both     # simple vs tiled blending kernels
    python tools/bench_raster.py --device cuda --kernel tiled --block 32   # tiled, one warp per band

Times are medians over --repeats runs after --warmup runs (CUDA: synchronised wall clock around each
phase). Peak memory is torch's peak allocation during forward + backward (CUDA only; Warp's sort
scratch is allocated by Warp and not included). --append writes the table under the "Rasterizer"
heading of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path

import torch
import warp as wp

from motiongs import render, warp_bridge

DEFAULT_SIZES = {
    "cpu": "64x48:2000",
    "cuda": "640x480:100000,1200x680:100000,1200x680:500000,640x480:1000000,1200x680:1000000",
}
DOCS = Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"
HEADING = "## Rasterizer (`tools/bench_raster.py`)"


def random_scene(n: int, n_cams: int, width: int, height: int, device: torch.device, seed: int = 0):
    """Gaussians spread through the view frustum at depths 2-10, footprints of a few pixels on average."""
    g = torch.Generator().manual_seed(seed)
    f = 0.8 * width
    z = 2.0 + 8.0 * torch.rand(n, generator=g)
    xy = (torch.rand(n, 2, generator=g) * 2 - 1) * torch.tensor([width, height]) / (2 * f) * z[:, None] * 1.1
    means = torch.cat([xy, z[:, None]], 1)
    scales = torch.exp(torch.randn(n, 3, generator=g) * 0.5) * 0.01 * (1e5 / n) ** (1 / 3)
    scene = dict(
        means=means,
        quats=torch.randn(n, 4, generator=g),
        scales=scales,
        opacities=torch.rand(n, generator=g),
        colors=torch.rand(n, 3, generator=g),
        viewmats=torch.eye(4).repeat(n_cams, 1, 1),
        Ks=torch.tensor([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]]).repeat(n_cams, 1, 1),
    )
    scene["viewmats"][:, 0, 3] = torch.linspace(0, 0.05, n_cams)
    return {k: v.to(device) for k, v in scene.items()}


def _sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def bench(width, height, n, n_cams, device, warmup, repeats):
    scene = random_scene(n, n_cams, width, height, device)
    for k in ("means", "quats", "scales", "opacities", "colors", "viewmats"):
        scene[k].requires_grad_()
    v_render = torch.rand(n_cams, height, width, 3, device=device)
    fwd, bwd = [], []
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    for i in range(warmup + repeats):
        _sync(device)
        t0 = time.perf_counter()
        renders, alphas, meta = render.rasterization(
            scene["means"], scene["quats"], scene["scales"], scene["opacities"], scene["colors"],
            scene["viewmats"], scene["Ks"], width, height,
        )
        _sync(device)
        t1 = time.perf_counter()
        (renders * v_render).sum().backward()
        _sync(device)
        t2 = time.perf_counter()
        for v in scene.values():
            v.grad = None
        if i >= warmup:
            fwd.append(t1 - t0)
            bwd.append(t2 - t1)
    peak = torch.cuda.max_memory_allocated(device) / 2**20 if device.type == "cuda" else float("nan")
    visible = int((meta["radii"].max(-1).values > 0).sum())
    return 1e3 * statistics.median(fwd), 1e3 * statistics.median(bwd), peak, visible


def stages(width, height, n, n_cams, device, repeats):
    """Forward broken into stages (synchronised after each): torch prep (covariances, SH/colours,
    world -> camera), Warp projection, binning (count, sync, keys, sort, ranges) and blending."""
    from motiongs import reference

    s = random_scene(n, n_cams, width, height, device)
    args = [s[k] for k in ("means", "quats", "scales", "opacities", "colors", "viewmats", "Ks")]
    times = {k: [] for k in ("prep", "project", "bin", "blend")}
    tiles_x, tiles_y = -(-width // 16), -(-height // 16)
    for _ in range(repeats + 1):
        _sync(device)
        t0 = time.perf_counter()
        prep = reference.prepare(*args, width, height)
        means_c, covars_c = reference.world_to_camera(prep.means, prep.covars, prep.viewmats)
        opac = prep.opacities[None].expand(n_cams, -1).contiguous()
        _sync(device)
        t1 = time.perf_counter()
        m2, _, con, d, radii = render._Project.apply(means_c.contiguous(), covars_c.contiguous(),
                                                     prep.Ks.contiguous(), None, width, height, 0.01, 1e10, 0.3)
        _sync(device)
        t2 = time.perf_counter()
        with warp_bridge.scoped(m2):
            _, ids = render._bin(m2, con, opac, radii, d, 16, tiles_x, tiles_y)
        _sync(device)
        t3 = time.perf_counter()
        render._Rasterize.apply(m2, con, prep.colors.contiguous(), opac, d, radii, width, height, 16)
        _sync(device)
        t4 = time.perf_counter()
        # the blending Function bins again inside: its own binning time is subtracted
        for key, dt in zip(times, (t1 - t0, t2 - t1, t3 - t2, (t4 - t3) - (t3 - t2))):
            times[key].append(dt)
    med = {k: 1e3 * statistics.median(v[1:]) for k, v in times.items()}  # first run: warm-up
    return med, ids.numel()


def machine(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    import os

    return f"CPU ({os.cpu_count()} cores, {platform.processor() or platform.machine()}), Warp CPU single-threaded"


def table(rows, device, n_cams) -> str:
    lines = [
        f"Machine: {machine(device)}; torch {torch.__version__}; Warp {wp.config.version}; C = {n_cams} "
        "camera(s); RGB; medians.",
        "",
        "| kernels | image | Gaussians | visible | forward ms | backward ms | peak MiB |",
        "|---|---|---|---|---|---|---|",
    ]
    for (kernel, w, h, n), (f, b, peak, vis) in rows:
        mem = "n/a" if peak != peak else f"{peak:.0f}"
        lines.append(f"| {kernel} | {w}x{h} | {n:,} | {vis:,} | {f:.2f} | {b:.2f} | {mem} |")
    return "\n".join(lines) + "\n"


def append_to_docs(text: str) -> None:
    doc = DOCS.read_text()
    start = doc.index(HEADING) + len(HEADING)
    nxt = doc.find("\n## ", start)
    nxt = len(doc) if nxt < 0 else nxt
    section = doc[start:nxt].rstrip("\n")
    DOCS.write_text(doc[:start] + section + "\n\n" + text + doc[nxt:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu", help="cpu | cuda | cuda:N")
    ap.add_argument("--sizes", default=None, help="comma-separated WxH:N, e.g. 640x480:100000")
    ap.add_argument("--cameras", type=int, default=1)
    ap.add_argument("--warmup", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--kernel", default="simple", choices=["simple", "tiled", "both"],
                    help="blending kernels (render.set_kernel_variant); both = side by side")
    ap.add_argument("--block", type=int, default=0,
                    help="lanes per block of the tiled kernels (0: tile_size^2; e.g. 32 = one warp per tile band)")
    ap.add_argument("--stages", action="store_true", help="also break the forward into stages")
    ap.add_argument("--append", action="store_true", help="append the table to docs/benchmarks.md")
    args = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING  # no module-load chatter in the printed table (Warp >= 1.19)
    device = warp_bridge.resolve_device(args.device)
    sizes = args.sizes or DEFAULT_SIZES[device.type]
    warmup = args.warmup if args.warmup is not None else (3 if device.type == "cuda" else 1)
    repeats = args.repeats if args.repeats is not None else (20 if device.type == "cuda" else 3)
    variants = ["simple", "tiled"] if args.kernel == "both" else [args.kernel]
    if "tiled" in variants and device.type == "cpu":
        wp.config.enable_cpu_blocks = True  # cooperative block code on the CPU
    rows = []
    for item in sizes.split(","):
        res, n = item.split(":")
        w, h = (int(v) for v in res.lower().split("x"))
        for variant in variants:
            render.set_kernel_variant(variant, args.block)
            label = f"{variant} (block {args.block})" if variant == "tiled" and args.block else variant
            rows.append(((label, w, h, int(n)), bench(w, h, int(n), args.cameras, device, warmup, repeats)))
    text = table(rows, device, args.cameras)
    if args.stages:
        text += f"\nForward stages (ms, medians; {variants[-1]} blending kernels):\n\n"
        text += "| image | Gaussians | intersections | torch prep | projection | binning + sort | blending |\n"
        text += "|---|---|---|---|---|---|---|\n"
        for item in sizes.split(","):
            res, n = item.split(":")
            w, h = (int(v) for v in res.lower().split("x"))
            med, count = stages(w, h, int(n), args.cameras, device, repeats)
            text += (f"| {w}x{h} | {int(n):,} | {count:,} | {med['prep']:.2f} | {med['project']:.2f} | "
                     f"{med['bin']:.2f} | {med['blend']:.2f} |\n")
    print(text)
    if args.append:
        append_to_docs(text)


if __name__ == "__main__":
    main()
