"""A run folder (DESIGN section 6): config.yaml, trajectory.txt (+ exposure_start.txt, exposure_end.txt:
the poses at each exposure's start and end), keyframes.txt, map.ply, renders/,
metrics.json, trajectory.png (estimate vs ground truth, Sim(3)-aligned) and side_by_side.png
(blurred input | our render | sharp ground truth)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from motiongs import lie
from motiongs.data.images import save_image
from motiongs.data.sequence import load_frame_image, load_sharp_image
from motiongs.data.tum import Trajectory, write_tum
from motiongs.errors import MotionGSError
from motiongs.eval import exposure_motion, protocol
from motiongs.slam import exposure
from motiongs.slam.config import Config, save_config


def frame_c2w(rec, frame) -> np.ndarray:
    """Camera-to-world [4, 4] at the frame's timestamp, on the path of its exposure (eq. 2's geodesic, or
    the bent one: `exposure.subframe_poses`)."""
    span = frame.t_end - frame.t_start
    s = float(np.clip((frame.t - frame.t_start) / span, 0.0, 1.0)) if span > 0 else 0.5
    bend = None if rec.bend is None else rec.bend.double()
    V = exposure.subframe_poses(rec.viewmat_start.double(), rec.viewmat_end.double(),
                                torch.tensor([s], dtype=torch.float64), bend)[0]
    return lie.se3_inverse(V).cpu().numpy()


def trajectory(slam) -> Trajectory:
    idx = sorted(slam.state.records)
    frames = [slam.seq.frames[i] for i in idx]
    c2w = np.stack([frame_c2w(slam.state.records[i], f) for i, f in zip(idx, frames)])
    return Trajectory(t=np.array([f.t for f in frames]), c2w=c2w)


def exposure_trajectories(slam) -> tuple[Trajectory, Trajectory]:
    """The estimated poses at each frame's exposure start and end (camera-to-world), one row per frame."""
    idx = sorted(slam.state.records)
    recs, frames = [slam.state.records[i] for i in idx], [slam.seq.frames[i] for i in idx]
    c2w = lambda V: lie.se3_inverse(V.double()).cpu().numpy()  # noqa: E731
    return (Trajectory(t=np.array([f.t_start for f in frames]), c2w=np.stack([c2w(r.viewmat_start) for r in recs])),
            Trajectory(t=np.array([f.t_end for f in frames]), c2w=np.stack([c2w(r.viewmat_end) for r in recs])))


def render_frame(slam, i: int) -> tuple[np.ndarray, float]:
    """The final map rendered at frame i's estimated mid-exposure pose, [H, W, 3] in [0, 1], at the
    sequence's full resolution (also when the run worked at a lower one), and the share of its pixels
    the map leaves empty (opacity at most tracking.visible_alpha, the tracker's "not covered"): 4-9 %
    of empty border, where a view reaches past what the keyframes saw, held a third to two thirds of a
    frame's squared error (docs/results-log.md section 1, forty-first session)."""
    rec = slam.state.records[i]
    w, h = slam.full_size
    with torch.no_grad():  # at w / slam.width x the working resolution: the low-pass scales with it
        img, alpha, _ = exposure.render_sharp(slam.mapper.gmap, rec.mid, slam.K_full, w, h, slam.cfg,
                                              scale=w / slam.width)
    empty = float((~exposure.covered(alpha, slam.cfg)).float().mean())
    return img[..., :3].clamp(0, 1).cpu().numpy(), empty


def write_run(run_dir: Path, slam, cfg: Config, *, evaluate: bool = True) -> dict:
    """Write every output of a finished run; returns the metrics (also in metrics.json)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    save_config(cfg, run_dir / "config.yaml")
    est = trajectory(slam)
    diverged = [i for i, c2w in zip(sorted(slam.state.records), est.c2w) if not np.isfinite(c2w).all()]
    write_tum(run_dir / "trajectory.txt", est)
    for name, traj in zip((exposure_motion.START_NAME, exposure_motion.END_NAME), exposure_trajectories(slam)):
        write_tum(run_dir / name, traj)
    keyframes = sorted(slam.state.keyframes)
    (run_dir / "keyframes.txt").write_text("".join(f"{k}\n" for k in keyframes))
    slam.mapper.gmap.save_ply(run_dir / "map.ply")
    eval_frames = protocol.eval_frame_indices(slam.n_frames, keyframes, cfg.system.eval_every)
    empty = {}  # eval frame -> share of its render's pixels the map leaves empty
    if cfg.system.save_renders and not diverged:  # no render from a non-finite pose
        for i in eval_frames:
            image, empty[i] = render_frame(slam, i)
            save_image(run_dir / protocol.RENDER_NAME.format(i), image)
    records = slam.state.records
    failures = [i for i, r in records.items() if r.failed]
    run_metrics = {
        "seconds": slam.state.seconds, "fps": len(records) / max(slam.state.seconds, 1e-9),
        "device": str(slam.device), "n_gaussians": len(slam.mapper.gmap),
        "tracking_failures": failures, "n_tracking_failures": len(failures),
        "tracking_iters_mean": float(np.mean([r.iters for r in records.values()])),
        "tracking_inlier_ratio_min": float(min(r.inlier_ratio for r in records.values())),
        "tracking_coverage_min": float(min(r.coverage for r in records.values())),
        "subframes_mean": float(np.mean([r.n_samples for r in records.values()])),
        "non_finite_gradients": slam.non_finite_counts(),  # entries the guards zeroed, by owner (finite.py)
        # what the tracker saw per frame: where a run went wrong, and what a keyframe policy would read
        "tracking_per_frame": [{"frame": i, "loss": r.loss, "inlier_ratio": r.inlier_ratio, "coverage": r.coverage,
                                "iters": r.iters, "keyframe": r.keyframe, "failed": r.failed}
                               for i, r in sorted(records.items())],
    }
    if empty:  # where a frame's PSNR is low, whether the map reaches its whole view
        run_metrics["render_empty_per_frame"] = [{"frame": i, "empty": e} for i, e in sorted(empty.items())]
    if slam.state.retracked is not None:  # tracking.final_retrack
        run_metrics["retracked_frames"] = slam.state.retracked
    if slam.state.start_sweep is not None:  # start.sweep_frame
        run_metrics["start_sweep"] = slam.state.start_sweep
    protocol.write_metrics(run_dir / "metrics.json", run_metrics)
    if diverged:
        raise MotionGSError(f"{run_dir}: the run diverged: the poses of frames {diverged} are not finite "
                            f"(gradient entries zeroed on the way: {run_metrics['non_finite_gradients'] or 'none'}); "
                            "its outputs are written, not evaluated")
    metrics = dict(run_metrics)
    if evaluate:
        metrics.update(protocol.evaluate_run(run_dir, slam.seq.root, device=slam.device))
    if slam.seq.groundtruth is not None:
        plot_trajectory(run_dir / "trajectory.png", est, slam.seq.groundtruth)
    if eval_frames or keyframes:
        side_by_side(run_dir / "side_by_side.png", slam, (eval_frames or keyframes)[len(eval_frames or keyframes) // 2])
    return metrics


def _display(img: np.ndarray) -> np.ndarray:
    """Linear [H, W, 3] RGB in [0, 1] -> 8-bit BGR with a display gamma."""
    return cv2.cvtColor((np.clip(img, 0, 1) ** (1 / 2.2) * 255).astype(np.uint8), cv2.COLOR_RGB2BGR)


def side_by_side(path: Path, slam, i: int) -> None:
    frame = slam.seq.frames[i]
    panels = [("blurred input", load_frame_image(slam.seq, frame)), ("MotionGS render", render_frame(slam, i)[0])]
    sharp = load_sharp_image(slam.seq, frame)
    if sharp is not None:
        panels.append(("ground truth", sharp))
    scale = max(1, 256 // slam.full_size[0])
    tiles = []
    for label, img in panels:
        tile = cv2.resize(_display(img), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        tile = cv2.copyMakeBorder(tile, 22, 0, 0, 4, cv2.BORDER_CONSTANT, value=(255, 255, 255))
        cv2.putText(tile, label, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    cv2.imwrite(str(path), np.concatenate(tiles, axis=1))


def plot_trajectory(path: Path, est: Trajectory, gt: Trajectory, size: int = 600) -> None:
    """Top view on the two axes along which the ground truth moves most, estimate Sim(3)-aligned."""
    from motiongs.eval.ate import apply_alignment, ate

    try:
        result = ate(est, gt, "sim3")
    except MotionGSError:
        return  # too few poses to align: no plot
    aligned = apply_alignment(est, result).positions
    inside = (gt.t >= est.t[0] - 1e-6) & (gt.t <= est.t[-1] + 1e-6)  # the span the run covers
    ref = gt.positions[inside] if inside.sum() >= 2 else gt.positions
    axes = np.argsort(-np.ptp(ref, axis=0))[:2]
    both = np.concatenate([ref[:, axes], aligned[:, axes]])
    lo, hi = both.min(0), both.max(0)
    span = max(float((hi - lo).max()), 1e-6)
    margin = 40
    to_px = lambda p: (margin + (p[:, axes] - lo) / span * (size - 2 * margin)).astype(np.int32)
    canvas = np.full((size, size, 3), 255, np.uint8)
    cv2.polylines(canvas, [to_px(ref)], False, (60, 160, 60), 2, cv2.LINE_AA)
    cv2.polylines(canvas, [to_px(aligned)], False, (40, 40, 220), 2, cv2.LINE_AA)
    names = "xyz"
    cv2.putText(canvas, f"ground truth (green) vs estimate (red), axes {names[axes[0]]}{names[axes[1]]}",
                (10, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(canvas, f"ATE RMSE {result.rmse_cm:.2f} cm (Sim(3), all frames)", (10, size - 12),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), canvas)
