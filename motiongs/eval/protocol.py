"""The evaluation protocol (DESIGN section 6, as MonoGS, so numbers compare) and rendering-FPS timing.

- ATE: RMSE in cm of camera positions after Umeyama Sim(3) alignment (monocular; SE(3) on request),
  estimated poses matched to ground truth by nearest timestamp within `MAX_DT` seconds. Reported on
  keyframes (`ate_rmse_cm`, the headline number, as MonoGS reports it) and on all frames.
- RPE (`rpe`, motiongs/eval/rpe.py): the TUM benchmark's relative pose error between consecutive
  frames, translation (cm) and rotation (deg) RMSE, the estimate scaled as the ATE on all frames: how
  well each step is tracked, apart from the drift before it.
- Exposure motion (`exposure_motion`, motiongs/eval/exposure_motion.py): the estimated motion inside
  each exposure (the blur the model renders) against the truth, scaled as the ATE on all frames.
- Images: PSNR / SSIM / LPIPS of the final map's render at each eval frame's estimated mid-exposure
  pose against the sharp ground-truth image, on frames 0, 5, 10, ... that are not keyframes (MonoGS's
  `range(0, n, 5)` minus the keyframes), averaged per image. PSNR over all pixels (`psnr`) and over
  values with gt > 0 as MonoGS computes it (`psnr_gt_positive`). Images compared as stored (linear),
  renders clipped to [0, 1], all metrics in float64.
- Working resolution: a run that tracked and mapped at 1/s of the resolution (`system.downscale` in
  RUN/config.yaml) also gets `psnr_working` / `ssim_working` (render and ground truth both area-averaged
  to 1/s, as the SLAM input was) and `psnr_resolution_ceiling` (the ground truth taken to 1/s and back,
  bilinear, against itself): what any map made at 1/s could reach at full size, roughly.

A run folder (written by `motiongs map`): trajectory.txt (TUM, camera-to-world, one pose per frame at
its timestamp), keyframes.txt (frame indices, one a line), renders/frame_%06d.png (linear PNG).
"""

from __future__ import annotations

import itertools
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np
import torch
import yaml

from motiongs.data.images import load_image
from motiongs.data.sequence import load_frame_image, load_sharp_image, read_sequence
from motiongs.data.tum import Trajectory, read_tum
from motiongs.errors import DataError
from motiongs.eval import exposure_motion, rpe
from motiongs.eval import lpips as lpips_mod
from motiongs.eval.ate import ALIGNMENTS, AlignmentError, associate, ate
from motiongs.eval.image_metrics import psnr_per_image, ssim_per_image
from motiongs.slam.config import Config, SystemConfig, load_config

EVAL_EVERY = SystemConfig.eval_every  # MonoGS: every 5th frame, keyframes excluded
MAX_DT = 0.01  # s, pose association tolerance (evo's default)
RPE_DELTA = 1  # frames between the poses of an RPE pair (consecutive frames)
TIME_TOL = 1e-6  # s, a trajectory row belongs to a frame when their timestamps agree this well
RENDER_NAME = "renders/frame_{:06d}.png"
WORKING_KEYS = ("working_downscale", "psnr_working", "ssim_working", "psnr_resolution_ceiling")


def eval_frame_indices(n_frames: int, keyframe_indices: Sequence[int], every: int = EVAL_EVERY) -> list[int]:
    """Frames 0, every, 2 every, ... below n_frames that are not keyframes."""
    kf = set(int(k) for k in keyframe_indices)
    return [i for i in range(0, n_frames, every) if i not in kf]


def run_eval_frames(rows: np.ndarray, keyframes: Sequence[int], every: int) -> list[int]:
    """The protocol's eval frames of a run whose trajectory rows per frame are ``rows`` [n] (-1: no pose):
    up to its last tracked frame (a run may stop early, system.max_frames), keyframes left out."""
    return eval_frame_indices(int(np.nonzero(rows >= 0)[0].max()) + 1, keyframes, every)


def read_keyframes(path: Path) -> list[int]:
    if not path.is_file():
        raise DataError(path, "keyframe list not found")
    out = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        try:
            out.append(int(line.split()[0]))
        except ValueError:
            raise DataError(path, f"line {lineno}: expected a frame index, got {line!r}") from None
    return out


def rows_at(traj: Trajectory, times: np.ndarray) -> np.ndarray:
    """[T] index of the trajectory row at each time, -1 where none lies within TIME_TOL."""
    rows = np.full(len(times), -1, dtype=np.int64)
    at, row = associate(times, traj.t, TIME_TOL)
    rows[at] = row
    return rows


def frame_rows(traj: Trajectory, seq) -> np.ndarray:
    """[n] trajectory row of each frame of ``seq``, matched at its timestamp or else at its mid-exposure
    time (a run may stamp either); -1 where neither matches."""
    rows = rows_at(traj, np.array([f.t for f in seq.frames]))
    return np.where(rows >= 0, rows, rows_at(traj, np.array([f.t_mid for f in seq.frames])))


def _subset(traj: Trajectory, rows: np.ndarray) -> Trajectory:
    return Trajectory(t=traj.t[rows].copy(), c2w=traj.c2w[rows].copy())


def _ate_entry(est: Trajectory, gt: Trajectory, alignment: str, association: str, messages: list[str],
               what: str) -> dict | None:
    try:
        res = ate(est, gt, alignment=alignment, association=association, max_dt=MAX_DT)
        return {**res.summary(), "alignment": alignment, "association": association}
    except AlignmentError as e:
        messages.append(f"ATE on {what} skipped: {e}")
        return None


def _exposure_entry(run_dir: Path, gt: Trajectory, ate_all_frames: dict | None, messages: list[str]) -> dict | None:
    """The intra-exposure motion against the truth (motiongs/eval/exposure_motion.py), scaled as the ATE
    on all frames (its entry); None for runs without the exposure files (older runs, other systems)."""
    start, end = run_dir / exposure_motion.START_NAME, run_dir / exposure_motion.END_NAME
    if not (start.is_file() and end.is_file()):
        return None
    if ate_all_frames is None:  # its reason is in the messages already
        messages.append("exposure motion skipped: no alignment of the trajectory")
        return None
    try:
        return exposure_motion.exposure_motion(read_tum(start), read_tum(end), gt, ate_all_frames["scale"])
    except AlignmentError as e:
        messages.append(f"exposure motion skipped: {e}")
        return None


def _rpe_entry(est: Trajectory, gt: Trajectory, ate_all_frames: dict | None, messages: list[str]) -> dict | None:
    """RPE between consecutive frames (motiongs/eval/rpe.py), scaled as the ATE on all frames."""
    if ate_all_frames is None:
        return None
    try:
        return rpe.rpe(est, gt, delta=RPE_DELTA, scale=ate_all_frames["scale"], max_dt=MAX_DT).summary()
    except AlignmentError as e:
        messages.append(f"RPE skipped: {e}")
        return None


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def score_images(pairs, device: torch.device, use_lpips: bool, messages: list[str]) -> dict:
    """Per-frame and mean PSNR/SSIM/LPIPS of (frame, image path, image [H, W, 3], gt [H, W, 3]) pairs."""
    if use_lpips and not lpips_mod.available():
        messages.append(f"LPIPS skipped: {lpips_mod.WEIGHTS} not found (build it with tools/convert_lpips.py)")
        use_lpips = False
    pairs = list(pairs)
    small = [p for _, p, image, _ in pairs if min(image.shape[:2]) < lpips_mod.MIN_SIZE]
    if use_lpips and small:
        messages.append(f"LPIPS skipped: images smaller than {lpips_mod.MIN_SIZE} px ({small[0]})")
        use_lpips = False
    per_frame = []
    for i, path, image, gt in pairs:
        if image.shape != gt.shape:
            raise DataError(path, f"image is {image.shape[1]}x{image.shape[0]}, its ground truth is "
                                  f"{gt.shape[1]}x{gt.shape[0]}")
        # float64: exact on any card (float32 convolutions may run as TF32 on recent GPUs)
        r = torch.from_numpy(np.clip(image, 0.0, 1.0)).to(device=device, dtype=torch.float64)
        g = torch.from_numpy(np.clip(gt, 0.0, 1.0)).to(device=device, dtype=torch.float64)
        row = {
            "frame": i, "psnr": float(psnr_per_image(r, g)[0]),
            "psnr_gt_positive": float(psnr_per_image(r, g, gt_positive_only=True)[0]),
            "ssim": float(ssim_per_image(r, g)[0]),
        }
        if use_lpips:
            with torch.no_grad():
                row["lpips"] = float(lpips_mod.lpips_per_image(r, g)[0])
        per_frame.append(row)
    out = {k: _mean([f[k] for f in per_frame]) for k in ("psnr", "psnr_gt_positive", "ssim")}
    out["lpips"] = _mean([f["lpips"] for f in per_frame]) if use_lpips else None
    out["n_eval_frames"] = len(per_frame)
    out["per_frame"] = per_frame
    return out


def _frames_with_gt(seq, frames: list[int], messages: list[str]) -> list[int]:
    with_gt = [i for i in frames if seq.frames[i].sharp_path is not None]
    if not with_gt:
        messages.append("image metrics skipped: the sequence has no sharp ground-truth images for the eval frames")
    elif len(with_gt) < len(frames):
        messages.append(f"{len(frames) - len(with_gt)} eval frames have no sharp ground truth and are skipped")
    return with_gt


def image_metrics(run_dir: Path, seq, frames: list[int], device: torch.device, use_lpips: bool,
                  messages: list[str], downscale: int = 1, every: int = EVAL_EVERY) -> dict:
    """PSNR/SSIM/LPIPS of the run's renders against the sequence's sharp images on the given frames,
    plus the working-resolution metrics when the run mapped at 1/``downscale`` (module docstring)."""
    if not frames:  # fast motion: the run made a keyframe of every frame 0, 5, 10, ...
        messages.append(f"image metrics skipped: no eval frame (frames 0, {every}, {2 * every}, ... are keyframes)")
        return {}
    if not (run_dir / "renders").is_dir():
        messages.append(f"image metrics skipped: {run_dir / 'renders'} not found (the run saved no renders)")
        return {}
    with_gt = _frames_with_gt(seq, frames, messages)
    if not with_gt:
        return {}
    pairs = [(i, run_dir / RENDER_NAME.format(i), load_image(run_dir / RENDER_NAME.format(i)),
              load_sharp_image(seq, seq.frames[i])) for i in with_gt]
    out = score_images(pairs, device, use_lpips, messages)
    if downscale > 1:
        out.update(working_resolution_metrics([(image, gt) for _, _, image, gt in pairs], downscale))
    return out


def _run_system_int(run_dir: Path, key: str, default: int) -> int:
    """A positive integer ``system.<key>`` of RUN/config.yaml (``default`` when the file or key is absent)."""
    path = run_dir / "config.yaml"
    if not path.is_file():
        return default
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise DataError(path, f"not valid YAML ({e})") from None
    value = (data.get("system") or {}).get(key, default) if isinstance(data, dict) else default
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
        raise DataError(path, f"system.{key} must be a positive integer, got {value!r}")
    return value


def run_downscale(run_dir: Path) -> int:
    """The run's working-resolution divisor, ``system.downscale`` of RUN/config.yaml (1 when unstated)."""
    return _run_system_int(run_dir, "downscale", 1)


def run_config(run_dir: str | Path) -> Config:
    """The config RUN/config.yaml resolves to (the defaults for a run folder that saved none)."""
    path = Path(run_dir) / "config.yaml"
    return load_config(str(path)) if path.is_file() else Config()


def run_eval_every(run_dir: Path) -> int:
    """The run's eval-frame stride, ``system.eval_every`` of RUN/config.yaml (the protocol's 5 when unstated)."""
    return _run_system_int(run_dir, "eval_every", EVAL_EVERY)


def to_working_resolution(img: np.ndarray, s: int) -> np.ndarray:
    """[H, W, C] area-averaged to 1/s, as SLAM.image reduces the input frames."""
    h, w = img.shape[:2]
    return cv2.resize(img, (max(1, w // s), max(1, h // s)), interpolation=cv2.INTER_AREA) if s > 1 else img


def working_resolution_metrics(pairs: list[tuple[np.ndarray, np.ndarray]], s: int) -> dict:
    """PSNR/SSIM at 1/s of the resolution and the resolution ceiling (module docstring), mean per image,
    of (render [H, W, 3], ground truth [H, W, 3]) pairs (at least one)."""
    rows = []
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a))
    for render, gt in pairs:
        render, gt = (np.clip(x, 0.0, 1.0).astype(np.float64) for x in (render, gt))
        h, w = gt.shape[:2]
        r_s, g_s = (to_working_resolution(x, s) for x in (render, gt))
        back = cv2.resize(g_s, (w, h), interpolation=cv2.INTER_LINEAR)
        rows.append((float(psnr_per_image(t(r_s), t(g_s))[0]), float(ssim_per_image(t(r_s), t(g_s))[0]),
                     float(psnr_per_image(t(back), t(gt))[0])))
    psnr, ssim, ceiling = (float(v) for v in np.mean(rows, axis=0))
    return dict(zip(WORKING_KEYS, (s, psnr, ssim, ceiling)))


def blurred_input_baseline(sequence_dir: str | Path, keyframe_indices: Sequence[int] = (), *,
                           device: torch.device | str = "cpu", use_lpips: bool = True,
                           every: int = EVAL_EVERY, downscale: int = 1) -> dict:
    """The "do nothing" reference row: the sequence's (blurred) input frames scored against the sharp
    ground truth on the eval frames (pass a run's keyframes to use exactly that run's eval frames).
    ``downscale`` s > 1 adds the working-resolution metrics of runs mapped at 1/s (input and ground
    truth both taken to 1/s), so that the row compares with theirs at the resolution they saw."""
    seq = read_sequence(sequence_dir, load_events=False)
    messages: list[str] = []
    frames = _frames_with_gt(seq, eval_frame_indices(len(seq.frames), keyframe_indices, every), messages)
    pairs = [(i, seq.frames[i].image_path, load_frame_image(seq, seq.frames[i]),
              load_sharp_image(seq, seq.frames[i])) for i in frames]
    out = score_images(pairs, torch.device(device), use_lpips, messages) if frames else {}
    if frames and downscale > 1:
        out.update(working_resolution_metrics([(image, gt) for _, _, image, gt in pairs], downscale))
    return {**out, "eval_frames": frames, "messages": messages}


def evaluate_run(run_dir: str | Path, sequence_dir: str | Path, *, alignment: str = "sim3",
                 association: str = "nearest", device: torch.device | str = "cpu", use_lpips: bool = True,
                 write: bool = True) -> dict:
    """Score a run folder against its sequence; writes (merges into) RUN/metrics.json when write.

    association "interpolate" reads the ground truth at each estimated stamp (slerp + linear) instead
    of taking the nearest ground-truth pose: better when the ground truth is sparse or off the clock.
    """
    run_dir, sequence_dir = Path(run_dir), Path(sequence_dir)
    if alignment not in ALIGNMENTS:
        raise ValueError(f"alignment must be one of {ALIGNMENTS}, got {alignment!r}")
    if not run_dir.is_dir():
        raise DataError(run_dir, "run folder not found")
    seq = read_sequence(sequence_dir, load_events=False)
    est = read_tum(run_dir / "trajectory.txt")
    keyframes = read_keyframes(run_dir / "keyframes.txt")
    n = len(seq.frames)
    bad = [k for k in keyframes if not 0 <= k < n]
    if bad:
        raise DataError(run_dir / "keyframes.txt", f"frame index {bad[0]} outside the sequence's 0..{n - 1}")
    messages: list[str] = []
    metrics: dict = {"run": str(run_dir), "sequence": str(sequence_dir), "n_frames": n,
                     "n_keyframes": len(keyframes)}

    rows = frame_rows(est, seq)  # [n] trajectory row of each frame
    if not (rows >= 0).any():
        raise DataError(run_dir / "trajectory.txt", f"no timestamp matches a frame of {sequence_dir} "
                                                    "(a run of another sequence?)")
    metrics["n_tracked_frames"] = int((rows >= 0).sum())
    if seq.groundtruth is None:
        messages.append(f"ATE skipped: {sequence_dir / 'groundtruth.txt'} not found")
        metrics["ate_rmse_cm"] = metrics["ate_keyframes"] = metrics["ate_all_frames"] = None
    else:
        metrics["ate_all_frames"] = _ate_entry(est, seq.groundtruth, alignment, association, messages,
                                               "all frames")
        kf_rows = rows[keyframes] if keyframes else np.zeros(0, dtype=np.int64)
        missing = [k for k, r in zip(keyframes, kf_rows) if r < 0]
        if missing:
            messages.append(f"{len(missing)} keyframes (first: frame {missing[0]}) have no pose in trajectory.txt")
        # a track run (`motiongs track`) has no keyframes: its ATE is the all-frames one
        metrics["ate_keyframes"] = (_ate_entry(_subset(est, kf_rows[kf_rows >= 0]), seq.groundtruth, alignment,
                                               association, messages, "keyframes") if keyframes else None)
        metrics["ate_rmse_cm"] = (metrics["ate_keyframes"] or {}).get("rmse_cm")
        metrics["exposure_motion"] = _exposure_entry(run_dir, seq.groundtruth, metrics["ate_all_frames"], messages)
        metrics["rpe"] = _rpe_entry(est, seq.groundtruth, metrics["ate_all_frames"], messages)

    every = run_eval_every(run_dir)
    frames = run_eval_frames(rows, keyframes, every)
    metrics["eval_every"], metrics["eval_frames"] = every, frames
    img = image_metrics(run_dir, seq, frames, torch.device(device), use_lpips, messages, run_downscale(run_dir),
                        every)
    metrics.update({k: img.get(k) for k in ("psnr", "psnr_gt_positive", "ssim", "lpips", "n_eval_frames")})
    metrics.update({k: img[k] for k in WORKING_KEYS if k in img})  # downscaled runs only
    metrics["per_frame"] = img.get("per_frame", [])
    metrics["messages"] = messages
    if write:
        path = run_dir / "metrics.json"
        write_metrics(path, metrics if use_lpips else _with_earlier_lpips(path, metrics))
    return metrics


def _with_earlier_lpips(path: Path, metrics: dict) -> dict:
    """An evaluation without LPIPS (--no-lpips) keeps the LPIPS an earlier one wrote for the same
    frames, so that a quick re-score does not lose it; scored on other frames, it is dropped."""
    try:
        old = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return metrics  # write_metrics names a broken file
    if not isinstance(old, dict) or old.get("lpips") is None or old.get("eval_frames") != metrics["eval_frames"]:
        return metrics
    earlier = {r.get("frame"): r.get("lpips") for r in old.get("per_frame", []) if isinstance(r, dict)}
    per_frame = [{**r, "lpips": earlier[r["frame"]]} if earlier.get(r["frame"]) is not None else r
                 for r in metrics["per_frame"]]
    return {**metrics, "lpips": old["lpips"], "per_frame": per_frame}


def write_metrics(path: Path, metrics: dict) -> None:
    """Merge metrics into the JSON file (keys the run wrote itself, e.g. timings, are kept)."""
    old = {}
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except json.JSONDecodeError:
            raise DataError(path, "existing metrics file is not valid JSON") from None
        if not isinstance(old, dict):
            raise DataError(path, "existing metrics file is not a JSON object")
    path.write_text(json.dumps({**old, **metrics}, indent=2, allow_nan=False, default=_jsonable) + "\n")


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


def _synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)  # waits for every stream, Warp's launches on torch's included


def measure_fps(render_fn: Callable[[], object], warmup: int = 5, iters: int = 50,
                device: torch.device | str = "cpu") -> float:
    """Frames per second of render_fn (a closure rendering one frame), after warm-up, GPU synchronised.

    The clock starts and stops on an idle device, so queued GPU work is counted, not just launches.
    """
    if iters < 1 or warmup < 0:
        raise ValueError(f"need iters >= 1 and warmup >= 0, got {iters}, {warmup}")
    device = torch.device(device)
    for _ in range(warmup):
        render_fn()
    _synchronize(device)
    start = time.perf_counter()
    for _ in range(iters):
        render_fn()
    _synchronize(device)
    elapsed = time.perf_counter() - start
    return iters / elapsed if elapsed > 0 else math.inf


def final_map_fps(run_dir: str | Path, seq, device: torch.device | str = "cpu", warmup: int = 5,
                  iters: int = 50) -> float:
    """Rendering FPS of RUN/map.ply (RGB, one camera, no gradients), cycling through the run's poses, at
    the sequence's full resolution with the rasterizer settings of the scored renders (RUN/config.yaml)."""
    from motiongs.eval.pose_refine import MapRenderer
    from motiongs.gaussians import GaussianMap

    run_dir, device = Path(run_dir), torch.device(device)
    gmap = GaussianMap.load_ply(run_dir / "map.ply", device=device)
    if len(gmap) == 0:
        raise DataError(run_dir / "map.ply", "map has no Gaussians")
    est = read_tum(run_dir / "trajectory.txt")
    viewmats = torch.linalg.inv(torch.from_numpy(est.c2w)).float().to(device)  # [T, 4, 4] world-to-camera
    render = MapRenderer.of_run(gmap, seq.calib, 1, run_config(run_dir))  # full size, as the scored renders
    step = itertools.count()

    def render_one():
        return render(viewmats[next(step) % len(viewmats)])

    with torch.no_grad():
        return measure_fps(render_one, warmup, iters, device)
