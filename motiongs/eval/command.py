"""Score a run folder (`motiongs eval RUN [--gt SEQ]`): ATE, PSNR, SSIM, LPIPS on the protocol of DESIGN §6."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

import yaml

from motiongs.errors import DataError
from motiongs.eval.ate import ALIGNMENTS, ASSOCIATIONS


def recorded_sequence(run_dir: Path) -> Path | None:
    """The sequence a run was made on, from RUN/config.yaml (`system.sequence`, as `motiongs map` fills
    it) or RUN/run.yaml (`sequence`); relative paths are tried from the working directory, then RUN."""
    for name in ("config.yaml", "run.yaml"):
        path = run_dir / name
        if not path.is_file():
            continue
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as e:
            raise DataError(path, f"not valid YAML ({e})") from None
        if not isinstance(data, dict):
            continue
        system = data.get("system")
        value = (system.get("sequence") if isinstance(system, dict) else None) or data.get("sequence")
        if value:
            seq = Path(str(value))
            if not seq.is_absolute() and not seq.exists() and (run_dir / seq).exists():
                seq = run_dir / seq
            return seq
    return None


def _fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def print_table(m: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"motiongs eval {m['run']}", show_header=True)
    table.add_column("metric")
    table.add_column("value", justify="right")
    table.add_column("over")
    kf, allf = m.get("ate_keyframes") or {}, m.get("ate_all_frames") or {}
    align = (kf or allf).get("alignment", "")
    table.add_row(f"ATE RMSE, cm ({align})", _fmt(kf.get("rmse_cm"), ".3f"), f"{kf.get('n_pairs', 0)} keyframes")
    table.add_row(f"ATE RMSE, cm ({align})", _fmt(allf.get("rmse_cm"), ".3f"), f"{allf.get('n_pairs', 0)} frames")
    table.add_row("ATE mean / median / max, cm",
                  " / ".join(_fmt(allf.get(k), ".3f") for k in ("mean_cm", "median_cm", "max_cm")), "frames")
    table.add_row("alignment scale", _fmt(allf.get("scale"), ".4f"), "frames")
    rp = m.get("rpe")
    if rp:  # the error of each step, without the drift before it
        table.add_row("RPE RMSE: translation cm, rotation deg",
                      f"{_fmt(rp.get('trans_rmse_cm'), '.3f')}, {_fmt(rp.get('rot_rmse_deg'), '.3f')}",
                      f"{rp['n_pairs']} pairs {rp['delta_frames']} frame apart")
        if rp.get("trans_ratio_median") is not None or rp.get("rot_ratio_median") is not None:
            # 1 = right; a rotation above 1 with a translation at or below 1: translation explained by rotation
            table.add_row("step length / truth: rotation, translation",
                          f"{_fmt(rp.get('rot_ratio_median'), '.2f')}, {_fmt(rp.get('trans_ratio_median'), '.2f')}",
                          "median over pairs")
    em = m.get("exposure_motion")
    if em:  # the blur the run estimated: 1 = right, > 1 = longer than it was
        table.add_row("exposure motion / truth: rotation, translation",
                      f"{_fmt(em.get('rot_ratio_median'), '.2f')}, {_fmt(em.get('trans_ratio_median'), '.2f')}",
                      f"median of {em['n_frames']} frames")
        table.add_row("true exposure motion: rotation deg, translation cm",
                      f"{_fmt(em.get('rot_gt_deg_median'), '.3f')}, {_fmt(em.get('trans_gt_cm_median'), '.3f')}",
                      "median")
    n_img = f"{m.get('n_eval_frames') or 0} eval frames"
    table.add_row("PSNR, dB", _fmt(m.get("psnr"), ".2f"), n_img)
    table.add_row("PSNR over gt > 0, dB", _fmt(m.get("psnr_gt_positive"), ".2f"), n_img)
    table.add_row("SSIM", _fmt(m.get("ssim"), ".4f"), n_img)
    table.add_row("LPIPS (alex)", _fmt(m.get("lpips"), ".4f"), n_img)
    if m.get("psnr_pose_refined") is not None:
        table.add_row("PSNR / SSIM, poses refined on the gt",
                      f"{_fmt(m['psnr_pose_refined'], '.2f')} / {_fmt(m.get('ssim_pose_refined'), '.4f')}",
                      f"working resolution, {m.get('pose_refine_iters')} steps")
        if m.get("psnr_working") is not None:
            table.add_row("PSNR at the estimated poses", _fmt(m["psnr_working"], ".2f"), "working resolution")
    if m.get("render_fps") is not None:
        table.add_row("render FPS", _fmt(m["render_fps"], ".1f"), "map.ply, one camera")
    console = Console()
    console.print(table)
    for msg in m.get("messages", []):
        console.print(f"[yellow]note:[/yellow] {msg}", highlight=False)


def run(args: argparse.Namespace) -> int:
    import torch

    from motiongs.data.sequence import read_sequence
    from motiongs.eval.protocol import evaluate_run, final_map_fps, write_metrics
    from motiongs.warp_bridge import resolve_device

    run_dir = Path(args.run)
    if not run_dir.is_dir():
        raise DataError(run_dir, "run folder not found")
    seq_dir = Path(args.gt) if args.gt else recorded_sequence(run_dir)
    if seq_dir is None:
        raise DataError(run_dir / "config.yaml", "records no sequence (system.sequence); pass --gt SEQ")
    with contextlib.redirect_stdout(sys.stderr):  # Warp's start-up banner must not mix into --json output
        device = resolve_device(args.device)
        if args.rerender:
            from motiongs.eval.rerender import rerender_run

            frames = rerender_run(run_dir, read_sequence(seq_dir, load_events=False), device)
            print(f"re-rendered {len(frames)} eval frames into {run_dir / 'renders'}")
        metrics = evaluate_run(run_dir, seq_dir, alignment=args.align, association=args.association,
                               device=device, use_lpips=not args.no_lpips)
        if args.fps:
            fps = {"render_fps": final_map_fps(run_dir, read_sequence(seq_dir, load_events=False), device),
                   "render_fps_device": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"}
            metrics.update(fps)
            # only the new keys: evaluate_run wrote the rest, with the earlier LPIPS kept under --no-lpips
            write_metrics(run_dir / "metrics.json", fps)
        if args.refine_poses > 0:
            from motiongs.eval.pose_refine import PoseRefineConfig, pose_refined_metrics
            from motiongs.eval.protocol import run_downscale

            refined = pose_refined_metrics(run_dir, read_sequence(seq_dir, load_events=False), metrics["eval_frames"],
                                           run_downscale(run_dir), device, PoseRefineConfig(iters=args.refine_poses))
            if not refined:
                metrics["messages"].append("pose-refined metrics skipped: no eval frame with a sharp ground truth "
                                           "and a pose")
            metrics.update(refined)
            write_metrics(run_dir / "metrics.json", {**refined, "messages": metrics["messages"]})
    if args.json:
        json.dump(metrics, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print_table(metrics)
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("eval", help="score a run: ATE, PSNR, SSIM, LPIPS (writes RUN/metrics.json)",
                              description=__doc__.splitlines()[0])
    p.add_argument("run", metavar="RUN", help="run folder written by `motiongs map`")
    p.add_argument("--gt", metavar="SEQ", help="sequence with the ground truth (default: the one RUN records)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON instead of a table")
    p.add_argument("--align", choices=ALIGNMENTS, default="sim3",
                   help="trajectory alignment before ATE (default sim3: monocular scale is unknown)")
    p.add_argument("--association", choices=ASSOCIATIONS, default="nearest",
                   help="pose matching: nearest ground-truth stamp within 10 ms (default, as evo) or interpolate")
    p.add_argument("--device", default="auto", help="auto|cpu|cuda for the image metrics (default auto)")
    p.add_argument("--no-lpips", action="store_true", help="skip LPIPS")
    p.add_argument("--fps", action="store_true", help="also time rendering of RUN/map.ply (use a GPU)")
    p.add_argument("--rerender", action="store_true",
                   help="first render the eval frames again from RUN/map.ply and trajectory.txt (replaces "
                        "RUN/renders): runs written before a rendering change, or without renders")
    p.add_argument("--refine-poses", type=int, default=0, metavar="N",
                   help="also PSNR/SSIM at the working resolution with each eval pose refined for N steps on "
                        "its ground truth, the map fixed: the map's error without the pose's (a diagnostic)")
    p.set_defaults(func=run)
