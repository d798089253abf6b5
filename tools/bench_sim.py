"""Time the simulator: the tiny demo sequence and/or a benchmark sequence (default: 200 frames of
office_hard at 320x240), on a chosen device. Prints one JSON line per run (for docs/benchmarks.md).

    python tools/bench_sim.py --demo --device cpu
    python tools/bench_sim.py --config office_hard --frames 200 --device cuda
    python tools/bench_sim.py --config office_hard --frames 200 --device cuda --set camera.supersample=1
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

import torch
import yaml

from motiongs import warp_bridge
from motiongs.sim.demo import demo_params
from motiongs.sim.generate import generate
from motiongs.sim.params import load_params
from motiongs.slam.config import parse_override


def _card(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    model = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        names = [ln.split(":", 1)[1].strip() for ln in cpuinfo.read_text().splitlines() if ln.startswith("model name")]
        model = names[0] if names else model
    return f"{model}, {os.cpu_count()} cores"


def bench(params, device: torch.device, label: str, keep: Path | None) -> dict:
    out = Path(tempfile.mkdtemp(prefix="bench_sim_")) if keep is None else keep
    target = out / label
    if target.exists():
        shutil.rmtree(target)
    # warm-up: compile / load the Warp kernels, so the timing is the generator's own
    warm = dataclasses.replace(params, frames=1)
    generate(warm, out / "warmup", device=device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    started = time.perf_counter()
    generate(params, target, device=device, name=label)
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    seconds = time.perf_counter() - started
    meta = yaml.safe_load((target / "meta.yaml").read_text())
    size_mb = sum(f.stat().st_size for f in target.rglob("*") if f.is_file()) / 2**20
    result = {
        "sequence": label, "device": str(device), "card": _card(device), "frames": params.frames,
        "size": f"{params.camera.width}x{params.camera.height}", "seconds": round(seconds, 2),
        "frames_per_s": round(params.frames / seconds, 2), "renders": meta["renders"],
        "renders_per_s": round(meta["renders"] / seconds, 1), "events": meta["event_count"],
        "blur_px_mean": meta["blur_px_mean"], "output_mb": round(size_mb, 1),
    }
    if keep is None:
        shutil.rmtree(out)
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", action="store_true", help="time the built-in demo sequence")
    ap.add_argument("--config", help="benchmark sequence name (configs/benchmark/<name>.yaml)")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override, as motiongs simulate")
    ap.add_argument("--keep", type=Path, help="write the sequences here instead of a temporary folder")
    args = ap.parse_args()
    device = warp_bridge.resolve_device(args.device)
    runs = []
    if args.demo:
        runs.append((demo_params(), "demo"))
    if args.config or not args.demo:
        name = args.config or "office_hard"
        w, h = (int(v) for v in args.size.lower().split("x"))
        overrides: dict = {"frames": args.frames, "camera": {"width": w, "height": h}}
        for text in args.set:
            keys, value = parse_override(text)
            d = overrides
            for k in keys[:-1]:
                d = d.setdefault(k, {})
            d[keys[-1]] = value
        runs.append((load_params(f"benchmark/{name}.yaml", overrides), name))
    for params, label in runs:
        print(json.dumps(bench(params, device, label, args.keep)), flush=True)


if __name__ == "__main__":
    main()
