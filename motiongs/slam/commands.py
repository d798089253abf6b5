"""`motiongs map` runs SLAM on a sequence (or the built-in demo); `motiongs track` localises against a map.

A run folder holds config.yaml (resolved), trajectory.txt, keyframes.txt, map.ply, renders/,
metrics.json, trajectory.png and side_by_side.png (DESIGN section 6).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import torch

from motiongs import warp_bridge
from motiongs.data.sequence import read_sequence
from motiongs.errors import ConfigError, DataError
from motiongs.gaussians import GaussianMap
from motiongs.slam import outputs
from motiongs.slam.config import Config, load_config
from motiongs.slam.progress import Progress
from motiongs.slam.system import CHECKPOINT, SLAM, track_only

DEMO_CONFIG = "demo.yaml"  # CPU-sized iteration counts for the built-in demo (inherits motiongs.yaml)


def _config(path: str | None, overrides: list[str], device_arg: str | None, default: str) -> Config:
    cfg = load_config(path or default, overrides)
    if device_arg is not None:
        cfg.system.device = device_arg
    return cfg


def _device(cfg: Config):
    try:
        device = warp_bridge.resolve_device(cfg.system.device)
    except RuntimeError as e:
        raise ConfigError(f"--device {cfg.system.device}: {e}") from None
    if device.type == "cpu" and "OMP_NUM_THREADS" not in os.environ:
        # the tensors of one frame are small: on CPU, torch's intra-op threads cost more than they give
        # (measured 17 s vs 23 s for the same run on the 2-core dev machine)
        torch.set_num_threads(1)
    return device


def _fresh_dir(base: Path) -> Path:
    """``base``, or base-2, base-3, ... if it already holds a finished run."""
    out, k = base, 2
    while (out / "trajectory.txt").exists():
        out, k = base.with_name(f"{base.name}-{k}"), k + 1
    return out


def _report(metrics: dict, run_dir: Path) -> None:
    fmt = lambda v, spec: "n/a" if v is None else format(v, spec)
    print(f"run folder: {run_dir}")
    print(f"  frames {metrics.get('n_tracked_frames', '?')}, keyframes {metrics.get('n_keyframes', '?')}, "
          f"Gaussians {metrics.get('n_gaussians')}, {metrics.get('fps', 0):.2f} frames/s on {metrics.get('device')}, "
          f"tracking failures {metrics.get('n_tracking_failures')}")
    allf = (metrics.get("ate_all_frames") or {}).get("rmse_cm")
    if metrics.get("n_keyframes"):  # a map run: the keyframes' ATE is the headline (as MonoGS reports it)
        ate_text = f"{fmt(metrics.get('ate_rmse_cm'), '.2f')} cm keyframes, {fmt(allf, '.2f')} cm all frames"
    else:  # a track run has no keyframes
        ate_text = f"{fmt(allf, '.2f')} cm all frames"
    print(f"  ATE RMSE {ate_text} (Sim(3))  "
          f"PSNR {fmt(metrics.get('psnr'), '.2f')} dB  SSIM {fmt(metrics.get('ssim'), '.3f')}  "
          f"LPIPS {fmt(metrics.get('lpips'), '.3f')}")
    for m in metrics.get("messages", []):
        print(f"  note: {m}")


def run_map(args: argparse.Namespace) -> int:
    if args.sequence is None:
        from motiongs.sim.demo import demo_sequence

        print("no sequence given: running the built-in demo (generated once into the cache)")
        from motiongs.warp_bridge import resolve_device

        seq_dir = demo_sequence(device=str(resolve_device(args.device or "auto")))
        default_cfg = DEMO_CONFIG
    else:
        seq_dir, default_cfg = Path(args.sequence), "motiongs.yaml"
    run_dir = Path(args.out) if args.out else None
    resumed_cfg = run_dir / "config.yaml" if (args.resume and run_dir and (run_dir / "config.yaml").is_file()) else None
    if args.resume and run_dir is None:
        raise ConfigError("--resume needs --out RUN (the folder of the interrupted run)")
    cfg = _config(args.config or (str(resumed_cfg) if resumed_cfg else None), args.set, args.device, default_cfg)
    seq = read_sequence(seq_dir, load_events=cfg.method.uses_events)
    if run_dir is None:
        run_dir = _fresh_dir(Path("runs") / seq_dir.name)
    cfg.system.sequence = str(Path(seq_dir).resolve())
    device = _device(cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    from motiongs.slam.config import save_config

    save_config(cfg, run_dir / "config.yaml")  # resolved, before the run: --resume continues with it
    if args.resume and (run_dir / CHECKPOINT).is_file():
        print(f"resuming from {run_dir / CHECKPOINT}")
    slam = SLAM(seq, cfg, device)
    with Progress(f"motiongs map {seq_dir.name}", slam.n_frames, cfg.system.progress) as progress:
        slam.progress = progress
        slam.run(checkpoint_dir=run_dir, resume=args.resume)
        progress.message("writing outputs and evaluating")
    metrics = outputs.write_run(run_dir, slam, cfg)
    (run_dir / CHECKPOINT).unlink(missing_ok=True)  # the run is complete
    _report(metrics, run_dir)
    return 0


def run_track(args: argparse.Namespace) -> int:
    map_dir = Path(args.map)
    if not (map_dir / "map.ply").is_file():
        raise DataError(map_dir, "no map.ply here: pass the folder of a finished `motiongs map` run")
    cfg = _config(args.config or (str(map_dir / "config.yaml") if (map_dir / "config.yaml").is_file() else None),
                  args.set, args.device, "motiongs.yaml")
    seq_dir = Path(args.sequence)
    seq = read_sequence(seq_dir, load_events=cfg.method.uses_events)
    cfg.system.sequence = str(seq_dir.resolve())
    device = _device(cfg)
    gmap = GaussianMap.load_ply(map_dir / "map.ply", device)
    run_dir = Path(args.out) if args.out else _fresh_dir(map_dir.with_name(f"{map_dir.name}-track-{seq_dir.name}"))
    t0 = time.perf_counter()
    slam = SLAM(seq, cfg, device)
    with Progress(f"motiongs track {seq_dir.name}", slam.n_frames, cfg.system.progress) as progress:
        slam.state = track_only(seq, cfg, gmap, device, progress)
    slam.mapper.gmap = gmap
    slam.state.seconds = time.perf_counter() - t0
    metrics = outputs.write_run(run_dir, slam, cfg)
    _report(metrics, run_dir)
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="YAML", help="config file or shipped name (motiongs, a0..a5, ...)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a config value, e.g. --set tracking.iters=50 (repeatable)")
    p.add_argument("--device", choices=None, metavar="auto|cpu|cuda", help="device (default: config, auto)")
    p.add_argument("--out", metavar="RUN", help="run folder (default: runs/<sequence>)")


def register(subparsers) -> None:
    p = subparsers.add_parser("map", help="run MotionGS SLAM on a sequence (no SEQ: the built-in demo)",
                              description=__doc__.splitlines()[0])
    p.add_argument("sequence", metavar="SEQ", nargs="?", help="sequence folder (DESIGN section 5)")
    _common(p)
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in --out from its checkpoint")
    p.set_defaults(func=run_map)

    t = subparsers.add_parser("track", help="localise a sequence against a saved map (map frozen)")
    t.add_argument("sequence", metavar="SEQ", help="sequence folder")
    t.add_argument("--map", required=True, metavar="RUN", help="folder of a finished `motiongs map` run")
    _common(t)
    t.set_defaults(func=run_track)
