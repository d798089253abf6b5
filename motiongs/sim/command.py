"""``motiongs simulate``: write synthetic blur + event sequences (one, or the benchmark suite)."""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import torch
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from motiongs import warp_bridge
from motiongs.errors import MotionGSError
from motiongs.slam.config import parse_override


def register(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="write synthetic blurred frames + events + ground truth",
                              description="Write synthetic blur + event sequences (one, or the benchmark suite).")
    p.add_argument("out", nargs="?", help="sequence folder (with --suite: the parent of one folder per sequence)")
    p.add_argument("--scene", help="scene name (see --list-scenes)")
    p.add_argument("--seed", type=int, help="seed of scene, trajectory and sensor noise")
    p.add_argument("--frames", type=int, help="number of frames")
    p.add_argument("--size", help="image size WxH, e.g. 320x240")
    p.add_argument("--exposure", type=float, help="exposure time in milliseconds")
    p.add_argument("--fps", type=float, help="frame rate")
    p.add_argument("--difficulty", choices=("easy", "hard"), help="knob preset (configs/benchmark/<d>.yaml)")
    p.add_argument("--config", help="a YAML of SimParams: a file, or a shipped one such as benchmark/office_hard.yaml")
    p.add_argument("--noise", action=argparse.BooleanOptionalAction, default=None,
                   help="Poisson-Gaussian sensor noise on the frames")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any parameter, e.g. --set trajectory.speed=0.8 (repeatable)")
    p.add_argument("--suite", action="store_true", help="write every sequence of a suite list (see --suite-list)")
    p.add_argument("--suite-list", default="suite", metavar="NAME",
                   help="the list --suite writes: suite (configs/benchmark/suite.yaml, default), suite_severe "
                        "(persistent severe blur), or a YAML file of one's own")
    p.add_argument("--device", default="auto", help="auto | cpu | cuda | cuda:N")
    p.add_argument("--overwrite", action="store_true", help="replace an existing sequence")
    p.add_argument("--list-scenes", action="store_true", help="print the scene names and exit")
    p.add_argument("--time", action="store_true", help="print the generation time of each sequence")
    p.set_defaults(func=run)


def _size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise MotionGSError(f"--size: expected WxH such as 320x240, got {text!r}")
    return int(m.group(1)), int(m.group(2))


def _overrides(args) -> dict:
    """The command-line knobs as a nested dict of SimParams fields."""
    out: dict = {}

    def put(keys, value):
        d = out
        for k in keys[:-1]:
            d = d.setdefault(k, {})
        d[keys[-1]] = value

    if args.scene is not None:
        put(["scene", "name"], args.scene)
    if args.seed is not None:
        put(["seed"], args.seed)
    if args.frames is not None:
        put(["frames"], args.frames)
    if args.size is not None:
        w, h = _size(args.size)
        put(["camera", "width"], w)
        put(["camera", "height"], h)
    if args.exposure is not None:
        put(["camera", "exposure_s"], args.exposure / 1000.0)
    if args.fps is not None:
        put(["camera", "fps"], args.fps)
    if args.noise is not None:
        put(["camera", "noise"], args.noise)
    for text in args.set:
        keys, value = parse_override(text)
        put(keys, value)
    return out


def _device(name: str) -> torch.device:
    if not re.fullmatch(r"auto|cpu|cuda(:\d+)?", name):
        raise MotionGSError(f"--device: expected auto, cpu, cuda or cuda:N, got {name!r}")
    dev = warp_bridge.resolve_device(name)
    if dev.type == "cuda":
        import warp as wp

        if not (torch.cuda.is_available() and wp.is_cuda_available()):
            raise MotionGSError(f"--device {name}: no CUDA device visible to torch and Warp (use --device cpu)")
    return dev


def run(args) -> int:
    from motiongs.sim.generate import generate
    from motiongs.sim.params import load_params, suite_sequences
    from motiongs.sim.scenes import SCENES

    if args.list_scenes:
        for name in SCENES:
            print(name)
        return 0
    if not args.out:
        raise MotionGSError("the output folder OUT is required (or --list-scenes)")
    overrides = _overrides(args)
    device = _device(args.device)
    out = Path(args.out)
    if args.suite:
        if args.scene is not None or args.seed is not None or args.config or args.difficulty:
            raise MotionGSError("--suite fixes scene, seed and knobs per sequence: drop --scene/--seed/--config/"
                                "--difficulty (--frames, --size, --set still apply to all)")
        jobs = [(out / n, load_params(cfg, overrides), n) for n, cfg in suite_sequences(args.suite_list)]
    else:
        base = args.config or (f"benchmark/{args.difficulty}.yaml" if args.difficulty else None)
        params = load_params(base, overrides)
        jobs = [(out, params, out.name)]

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  TimeRemainingColumn()) as bar:
        for root, params, name in jobs:
            if (root / "meta.yaml").is_file() and not args.overwrite:
                if args.suite:
                    bar.console.print(f"{root}: exists, kept (--overwrite to regenerate)")
                    continue
                raise MotionGSError(f"{root}: a sequence is already there (--overwrite to replace it)")
            if root.is_dir() and any(root.iterdir()) and not (root / "meta.yaml").is_file():
                raise MotionGSError(f"{root}: folder exists and is not a sequence; not writing into it")
            if root.is_dir() and args.overwrite:
                _clear_sequence(root)
            task = bar.add_task(f"{name} ({params.scene.name}, {params.camera.width}x{params.camera.height})",
                                total=params.frames)
            started = time.perf_counter()
            generate(params, root, device=device, name=name,
                     progress=lambda done, total, task=task: bar.update(task, completed=done))
            seconds = time.perf_counter() - started
            if args.time:
                bar.console.print(f"{name}: {params.frames} frames {params.camera.width}x{params.camera.height} "
                                  f"in {seconds:.1f} s on {device} ({params.frames / seconds:.2f} frames/s)")
            bar.console.print(f"wrote {root} (preview: {root / 'preview.png'})")
    return 0


def _clear_sequence(root: Path) -> None:
    """Remove what a previous generation wrote (only those files and folders)."""
    import shutil

    for sub in ("images", "sharp", "depth"):
        shutil.rmtree(root / sub, ignore_errors=True)
    for f in root.iterdir():
        if f.is_file() and (f.name.startswith("events.") or f.suffix in (".txt", ".yaml", ".png")):
            f.unlink()
