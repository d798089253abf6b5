"""How fast does the mapper fit one view? The map-quality check behind the seeding and densification
defaults (docs/benchmarks.md, "Map quality").

    python tools/bench_map_fit.py SEQ [--downscale 2] [--iters 50,100,200,400] [--set mapping.sample_stride=16]

Seeds the map from frame 0's sharp ground truth exactly as the monocular initialisation does (random
depths, identity pose), runs the window BA on that one keyframe (A0 switches: one sharp pose, no
events) and prints the Gaussian count and the PSNR of the render against the image after each number
of iterations. No pose is optimised that matters (keyframe 0 is the gauge), so this isolates the map.
"""

from __future__ import annotations

import argparse
import time

import torch

from motiongs.data.sequence import read_sequence
from motiongs.eval.image_metrics import psnr_per_image
from motiongs.slam import exposure
from motiongs.slam.config import load_config
from motiongs.slam.system import SLAM
from motiongs.warp_bridge import resolve_device


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("seq", help="sequence folder with sharp ground truth (motiongs simulate)")
    p.add_argument("--downscale", type=int, default=1)
    p.add_argument("--iters", default="50,100,200,400", help="comma list of cumulative iteration counts")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    p.add_argument("--device", default="auto")
    args = p.parse_args(argv)
    cfg = load_config("ablation/a0.yaml", [f"system.downscale={args.downscale}", "system.input=sharp", *args.set])
    # the SLAM system's own working resolution, intrinsics, input image and mapper (seeded as in a run)
    slam = SLAM(read_sequence(args.seq, load_events=False), cfg, resolve_device(args.device))
    mapper, width, height = slam.mapper, slam.width, slam.height
    image = slam.image(0)
    eye = torch.eye(4, device=image.device)
    mapper.initialise(0, image, None, 0.0, 0.0, eye, iters=0)
    print(f"{args.seq}: {width}x{height}, overrides {args.set or 'none'}")
    print("iters  gaussians  PSNR [dB]  seconds")
    done, t0 = 0, time.perf_counter()
    for target in sorted(int(x) for x in args.iters.split(",")):
        mapper.optimise(target - done)
        done = target
        with torch.no_grad():
            render, _, _ = exposure.render_sharp(mapper.gmap, eye, mapper.K, width, height, cfg)
        psnr = float(psnr_per_image(render.clamp(0, 1).double()[None], image.double()[None])[0])
        print(f"{done:5d}  {len(mapper.gmap):9d}  {psnr:9.2f}  {time.perf_counter() - t0:7.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
