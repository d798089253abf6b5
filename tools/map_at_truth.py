"""Does the window BA's event term help or hurt the MAP when the poses are right? On a sequence made
by `motiongs simulate`, the mapper alone is run at the true exposure poses (keyframe poses frozen:
`mapping.pose_window=0`; seeded from the true depth), keyframe after keyframe, with the variant's
loss (A1: photometric; A2: + lambda_evt L_LI; ...), then scored by PSNR at the true mid-exposure
poses of frames that are not keyframes, against the sharp ground truth at the working resolution.
No tracking, so a PSNR difference between variants is the map's alone. Without a blur model (A0) a
keyframe has one pose, at which it renders one sharp view: the true MID-exposure pose, the view its
frame shows (before the twentieth session it was the exposure start, half an exposure off). "The true
mid-exposure pose" is the ground truth at the exposure's middle in time, where the sharp frame is
rendered; before the thirtieth session it was the geodesic midpoint of the true start and end poses,
0.1-0.3 deg off it on living_harsh (`true_mid_viewmat`).

``--start mid`` asks what the window BA recovers by itself: every keyframe after the first starts with
both exposure poses at the true MID pose (no motion inside the exposure known) and, with
``--set mapping.pose_window=3``, the BA moves them; the motion it finds inside the keyframes' exposures
is scored against the truth (motiongs.eval.exposure_motion) next to the PSNR. At zero span the
photometric term has no gradient to open it (the blurred render is even in the span), so ``--start
velocity`` starts them as a tracker would: at the true mid pose with the span of a constant velocity
through the two frames before (their true poses, `tracker.predict`).

``--motion true`` asks what eq. 2's geodesic costs: the blur model's sub-frames are rendered at the
ground truth's poses at their times (the true, possibly curved, motion inside the exposure) instead of
on the geodesic between the true start and end (`TrueMotionMapper`; poses frozen, ``--start truth``).
``--motion quadratic`` asks how much of that a third pose recovers: blur.motion_model "quadratic", each
keyframe's path bent through the true mid-exposure pose (`true_bend`; with ``--start truth`` and no pose
window, frozen there).

With ``--set start.sweep_frame=N`` (and ``--set system.depth_input=false``, the monocular flat start) the
first keyframe's depth is searched by `StartConfig`'s plane sweep against the frames up to N at their true
mid-exposure poses before the first keyframe at or after N is added (`sweep_at_truth`): what that start
gives the map where the poses are right.

``--span-scale F`` asks what an exposure of the wrong length costs a map: every keyframe's true
exposure is cut to F of its span about its middle (`scaled_span`; the runs' BA leaves the exposures 10-20 %
short in translation) and frozen there, so the map must take up the rest of the blur itself.

    python tools/map_at_truth.py data/suite/living_lowlight --config ablation/a2.yaml \
        --keyframes 0,3,6,9,12,15 --eval-frames 1,4,7,10,13 --iters 100 --set system.downscale=2

docs/results.md section 5 reports it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from motiongs import blur, lie
from motiongs.data.sequence import load_frame_image, load_sharp_image, read_sequence
from motiongs.data.tum import Trajectory
from motiongs.errors import MotionGSError
from motiongs.eval.exposure_motion import exposure_motion, true_c2w
from motiongs.eval.image_metrics import psnr_per_image
from motiongs.eval.protocol import to_working_resolution
from motiongs.slam import exposure, sweep
from motiongs.slam.config import load_config
from motiongs.slam.mapper import Mapper
from motiongs.slam.system import SLAM
from motiongs.slam.tracker import predict
from motiongs.warp_bridge import resolve_device

sys.path.insert(0, str(Path(__file__).parent))  # tools/ is no package: a sibling script imports so
from two_view_depth import agreement  # noqa: E402


def true_viewmats(seq, i: int) -> tuple[torch.Tensor, torch.Tensor]:
    """World-to-camera [4, 4] at frame i's exposure start and end (the ground truth, interpolated)."""
    f = seq.frames[i]
    vs, ve = true_viewmats_at(seq, i, [f.t_start, f.t_end])
    return vs, ve


def true_viewmats_at(seq, i: int, times) -> torch.Tensor:
    """World-to-camera [T, 4, 4] (float32) of frame i at ``times`` [T] (seconds): the ground truth,
    interpolated (`true_c2w`) and inverted in float64."""
    return torch.linalg.inv(torch.from_numpy(true_c2w(seq, i, times))).float()


def true_mid_viewmat(seq, i: int) -> torch.Tensor:
    """World-to-camera [4, 4] at the middle of frame i's exposure in time: the pose its sharp ground truth
    is rendered at. The geodesic midpoint of the true start and end poses is off it wherever the motion
    inside the exposure curves (0.1-0.3 deg on living_harsh, 0.3-1.2 deg under living_shaky's shake)."""
    return true_viewmats_at(seq, i, [seq.frames[i].t_mid])[0]


def _true_mid_c2w(seq, i: int) -> np.ndarray:  # [4, 4] float64 camera-to-world, `true_mid_viewmat`'s pose
    return true_c2w(seq, i, [seq.frames[i].t_mid])[0]


def as_rendered(cfg, seq, i: int, vs: torch.Tensor, ve: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Frame i's exposure poses (start, end) [4, 4] as ``cfg``'s variant uses them: with a blur model (vs,
    ve); without, one sharp render at T_start, so both at the true mid-exposure pose (`true_mid_viewmat`),
    the view the frame (sharp or blurred) shows."""
    if cfg.method.blur_model:
        return vs, ve
    mid = true_mid_viewmat(seq, i)
    return mid, mid


class TrueMotionMapper(Mapper):
    """The mapper with every keyframe's sub-frames rendered at the ground truth's poses at their times, the
    true (curved) motion inside the exposure, instead of on eq. 2's geodesic through its start and end
    (``--motion true``): what the geodesic costs a map. Only at the truth: the BA moves no pose
    (mapping.pose_window = 0), so the sub-frame poses are constants."""

    def __init__(self, seq, *args):
        super().__init__(*args)
        self.seq = seq

    def _exposure(self, kf):
        vs, ve, ctx, bend = super()._exposure(kf)
        if self.cfg.method.blur_model and ctx.subframe_viewmats is None:  # a fresh context (map changed)
            t = kf.t_start + blur.sample_times(ctx.n_samples).numpy() * (kf.t_end - kf.t_start)
            ctx.subframe_viewmats = true_viewmats_at(self.seq, kf.frame_index, t).to(vs)
        return vs, ve, ctx, bend


# what makes a map "at the truth": the BA leaves the keyframes' true poses alone, and Gaussians are
# seeded at the true depth
AT_TRUTH = ("mapping.pose_window=0", "system.depth_input=true")
STARTS = ("truth", "mid", "velocity")
MOTIONS = ("geodesic", "true", "quadratic")


def scaled_span(vs: torch.Tensor, ve: torch.Tensor, factor: float) -> tuple[torch.Tensor, torch.Tensor]:
    """An exposure's (start, end) world-to-camera [4, 4] cut to ``factor`` of its span about its middle: the
    piece of eq. 2's geodesic between times (1 - factor) / 2 and (1 + factor) / 2 (above 1, extended)."""
    t = torch.tensor([(1.0 - factor) / 2, (1.0 + factor) / 2], dtype=torch.float64)
    ends = lie.geodesic(vs.double(), ve.double(), t).to(vs.dtype)
    return ends[0], ends[1]


def true_bend(seq, i: int, vs: torch.Tensor, ve: torch.Tensor) -> torch.Tensor:
    """[6] the bend (`exposure.mid_pose`) that takes the geodesic midpoint of vs, ve [4, 4] to frame i's true
    mid-exposure pose (`true_mid_viewmat`): Exp(bend) mid = true mid."""
    geo = exposure.mid_pose(vs.double(), ve.double())
    return lie.se3_log(true_mid_viewmat(seq, i).double() @ lie.se3_inverse(geo)).float()


def start_poses(seq, i: int, start: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Keyframe i's initial exposure poses: both at its true mid-exposure pose (`true_mid_viewmat`, "mid"),
    or about it with the span that a constant velocity through the true poses of frames i-2, i-1 predicts."""
    mid = true_mid_viewmat(seq, i)
    if start == "mid":
        return mid, mid
    f = seq.frames[i]
    prev = [(*true_viewmats(seq, j), seq.frames[j].t_start, seq.frames[j].t_end, None) for j in (i - 2, i - 1)]
    ps, pe = predict(prev, f.t_start, f.t_end, blur_model=True)
    half = 0.5 * lie.se3_log(pe @ lie.se3_inverse(ps))  # [6] half the predicted span, left twist
    return lie.se3_exp(-half) @ mid, lie.se3_exp(half) @ mid


def map_at_truth(seq, cfg, device: torch.device, keyframes: list[int], eval_frames: list[int], iters: int,
                 log=print, out: Path | None = None, start: str = "truth", score_every: int = 0,
                 motion: str = "geodesic", span_scale: float = 1.0) -> dict:
    """Map at the true poses (module docstring); returns {"psnr": {frame: dB}, "mean": dB, "motion": the
    keyframes' (after the first) exposure motion against the truth, "map": the GaussianMap, "mapper": the
    Mapper, ...}. ``out``: a folder for OUT/frame_<i>.npz (render and gt [H, W, 3] linear float32 of each
    scored frame). ``start``: "truth" or "mid" (keyframes after the first start with both exposure poses at
    the true mid pose), or "velocity" (at the true mid pose, the span of a constant velocity through the
    two frames before).
    ``score_every`` > 0: the last keyframe's BA runs in chunks of that many iterations, the map scored
    after each (before the final refinement) into result["curve"] = [(BA iterations, mean dB)], and the
    final refinement likewise into result["refine_curve"] = [(refinement iterations, mean dB)], so one
    run shows whether a difference between variants closes with more iterations (with the poses frozen,
    the default, the chunked run is the unchunked one exactly; a pose window's optimiser restarts per
    chunk; the refinement never moves poses). ``motion``: "geodesic" (eq. 2), "true" (`TrueMotionMapper`)
    or "quadratic" (the paths bent through the true mid poses, `true_bend`; cfg's blur.motion_model
    "quadratic"), the last two with ``start`` "truth" and no pose window only. ``span_scale``: the true
    exposures cut to that share of their span (`scaled_span`; ``start`` "truth", not ``motion`` "true")."""
    if start not in STARTS:
        raise ValueError(f"start must be one of {', '.join(STARTS)}, not {start!r}")
    if motion not in MOTIONS:
        raise ValueError(f"motion must be one of {', '.join(MOTIONS)}, not {motion!r}")
    if motion in ("true", "quadratic") and (start != "truth" or cfg.mapping.pose_window > 0):
        raise ValueError(f"--motion {motion} renders the sub-frames at fixed true poses: it needs --start truth "
                         "and mapping.pose_window=0")
    if span_scale != 1.0 and (start != "truth" or motion == "true" or not span_scale > 0):
        raise ValueError(f"--span-scale {span_scale}: a positive share of the true exposures, with --start truth "
                         "and not --motion true")
    if (motion == "quadratic") != exposure.bends(cfg):
        raise ValueError("--motion quadratic goes with a blur model and blur.motion_model=quadratic (and only it)")
    if start == "velocity" and min(keyframes[1:], default=2) < 2:
        raise MotionGSError(f"{seq.root}: --start velocity needs two frames before every keyframe after the first")
    bad = [i for i in keyframes + eval_frames if not 0 <= i < len(seq.frames)]
    if bad:
        raise MotionGSError(f"{seq.root}: frames {bad} outside 0..{len(seq.frames) - 1}")
    slam = SLAM(seq, cfg, device)
    if motion == "true":
        slam.mapper = TrueMotionMapper(seq, cfg, slam.K, slam.width, slam.height, slam.mapper.gen)
    mapper, curve = slam.mapper, []
    targets = scoring_targets(seq, eval_frames, cfg.system.downscale)  # read once, scored after every chunk

    def mean_psnr() -> float:
        return float(np.mean(list(score(slam, cfg, targets).values())))

    t0, swept = time.perf_counter(), None
    for n, i in enumerate(keyframes):
        f, (vs, ve) = seq.frames[i], true_viewmats(seq, i)
        if start != "truth" and n > 0:
            vs, ve = start_poses(seq, i, start)
        if span_scale != 1.0:
            vs, ve = scaled_span(vs, ve, span_scale)
        vs, ve = as_rendered(cfg, seq, i, vs, ve)
        if n == 0:
            mapper.initialise(i, slam.image(i), slam.events(i), f.t_start, f.t_end, vs, iters=0, depth=slam.depth(i))
            mapper.keyframes[0].base[1] = ve.to(mapper.keyframes[0].base)  # its true blur, not none
        else:
            if 0 < cfg.start.sweep_frame <= i and swept is None:
                swept = sweep_at_truth(seq, slam, keyframes[0], cfg.start.sweep_frame)
                log(f"start: the sweep against frames {keyframes[0] + 1}..{cfg.start.sweep_frame} at the true "
                    f"poses: {swept}")
            visible = torch.ones(len(mapper.gmap), dtype=torch.bool, device=device)
            mapper.add_keyframe(i, slam.image(i), slam.events(i), f.t_start, f.t_end, vs, ve,
                                torch.zeros(2, device=device), visible, depth=slam.depth(i),
                                bend=true_bend(seq, i, vs, ve) if motion == "quadratic" else None)
        if n == 0 and motion == "quadratic":  # (made with no motion inside its exposure; given its true one)
            mapper.keyframes[0].base_bend = true_bend(seq, i, vs, ve).to(mapper.keyframes[0].base)
        curve += _scored_run(mapper.optimise, iters, score_every if n == len(keyframes) - 1 else 0, mean_psnr,
                             lambda done, mean, i=i: log(f"keyframe {i}, {done} BA iterations: {mean:.2f} dB, "
                                                           f"{len(mapper.gmap)} Gaussians"))
        log(f"keyframe {i}: {len(mapper.gmap)} Gaussians, {time.perf_counter() - t0:.0f} s")
    refine_curve = _scored_run(mapper.final_refine, cfg.mapping.final_refine_iters, score_every, mean_psnr,
                               lambda done, mean: log(f"final refinement, {done} iterations: {mean:.2f} dB, "
                                                      f"{time.perf_counter() - t0:.0f} s"))
    psnr = score(slam, cfg, targets, out)
    mean = float(np.mean(list(psnr.values()))) if psnr else float("nan")  # (no eval frames: a map to use)
    return {"psnr": psnr, "mean": mean, "blurred": blurred_input(seq, targets, cfg.system.downscale),
            "gaussians": len(mapper.gmap), "first_depth": first_depth_agreement(seq, slam, keyframes[0]),
            "seconds": time.perf_counter() - t0, "motion": keyframe_motion(seq, mapper, cfg), "curve": curve,
            "refine_curve": refine_curve, "map": mapper.gmap, "mapper": mapper, "start_sweep": swept}


def sweep_at_truth(seq, slam, first: int, last: int) -> dict:
    """`StartConfig`'s sweep (`sweep.start_depth`) of keyframe ``first`` against frames first+1..last at
    their TRUE mid-exposure poses, and the map's Gaussians moved to it along the first keyframe's rays
    (`Mapper.restructure`), as `SLAM._sweep_start` does at the tracked poses: what the start's structure
    gives the map where the poses are right. Returns what the sweep found (and how many moved)."""
    ref_pose = true_mid_viewmat(seq, first).double()
    sources = [(sweep.grey(slam.image(j)), true_mid_viewmat(seq, j).double() @ torch.linalg.inv(ref_pose))
               for j in range(first + 1, last + 1)]
    depth, found = sweep.start_depth(slam.cfg.start, slam.cfg.mapping.init_depth_mean, sweep.grey(slam.image(first)),
                                     sources, slam.K)
    if depth is None:
        return found
    moved = slam.mapper.restructure(ref_pose.float(), depth.float(), slam.cfg.start.sweep_keep_scale)
    return {**found, "moved": moved}


def _scored_run(step, iters: int, every: int, scorer, report) -> list[tuple[int, float]]:
    """``step(k)`` over `_chunks(iters, every)`; with more than one chunk the map is scored (``scorer()``,
    dB) and reported (``report(done, dB)``) after each: [(iterations done, dB)] (empty for one chunk)."""
    chunks, curve = _chunks(iters, every), []
    for done, k in chunks:
        step(k)
        if len(chunks) > 1:
            curve.append((done, scorer()))
            report(*curve[-1])
    return curve


def _chunks(iters: int, every: int) -> list[tuple[int, int]]:
    """[(iterations done after the chunk, its length)]: one chunk of ``iters``, or chunks of ``every``."""
    if every <= 0 or iters <= every:
        return [(iters, iters)]
    return [(min(k + every, iters), min(every, iters - k)) for k in range(0, iters, every)]


def scoring_targets(seq, eval_frames: list[int], downscale: int) -> dict[int, tuple[torch.Tensor, torch.Tensor]]:
    """{frame: (its true mid-exposure world-to-camera [4, 4] (`true_mid_viewmat`), its sharp ground truth
    [H, W, 3] at the working resolution)}."""
    targets = {}
    for i in eval_frames:
        gt = to_working_resolution(load_sharp_image(seq, seq.frames[i]), downscale)
        targets[i] = true_mid_viewmat(seq, i), torch.from_numpy(np.ascontiguousarray(gt))
    return targets


def score(slam, cfg, targets: dict, out: Path | None = None) -> dict[int, float]:
    """PSNR [dB] of the map's sharp render at each of ``targets``' poses (`scoring_targets`) against its
    ground truth; ``out``: OUT/frame_<i>.npz with render and gt [H, W, 3] (linear float32)."""
    psnr = {}
    with torch.no_grad():
        for i, (mid, gt) in targets.items():
            render, _, _ = exposure.render_sharp(slam.mapper.gmap, mid, slam.K, slam.width, slam.height, cfg)
            psnr[i] = float(psnr_per_image(render.clamp(0, 1).double().cpu()[None], gt.double()[None])[0])
            if out is not None:
                out.mkdir(parents=True, exist_ok=True)
                np.savez(out / f"frame_{i:04d}.npz", render=render[..., :3].float().cpu().numpy(), gt=gt.numpy())
    return psnr


def blurred_input(seq, targets: dict, downscale: int) -> dict[int, float]:
    """PSNR [dB] of each scored frame's (blurred) input against its sharp ground truth, both at the working
    resolution: the "do nothing" reference a map must beat for its blur model to show."""
    psnr = {}
    for i, (_, gt) in targets.items():
        frame = torch.from_numpy(np.ascontiguousarray(to_working_resolution(load_frame_image(seq, seq.frames[i]),
                                                                            downscale)))
        psnr[i] = float(psnr_per_image(frame.double()[None], gt.double()[None])[0])
    return psnr


def first_depth_agreement(seq, slam, i: int) -> dict | None:
    """How the map's depth at the first keyframe i (rendered at its true mid-exposure pose, where the
    sequence's depth map is) agrees with the truth where the map is opaque (mapping.opaque_alpha):
    `two_view_depth.agreement` (correlation, median relative error after the median scale, the flat
    plane's). Seeded at the true depth (the default) it stays near it; with ``--set
    system.depth_input=false`` the start is the monocular flat plane, and this says whether the BA at the
    true poses learns the structure. None without a depth map or an opaque pixel."""
    truth = slam.depth_map(i)
    if truth is None:
        return None
    cfg = slam.cfg
    depth, alpha, _ = exposure.render_sharp(slam.mapper.snapshot(), true_mid_viewmat(seq, i).to(slam.device),
                                            slam.K, slam.width, slam.height, cfg, render_mode="ED")
    depth, alpha, truth = (v.detach().cpu().numpy() for v in (depth[..., 0], alpha[..., 0], truth))
    opaque = (alpha > cfg.mapping.opaque_alpha) & (truth > 0)
    if opaque.sum() < 3:
        return None
    return {**agreement(depth[opaque], truth[opaque]), "covered": float(opaque.mean())}


def keyframe_motion(seq, mapper, cfg) -> dict | None:
    """The motion inside the exposures of the keyframes after the first (the gauge), as the BA left them,
    against the truth (metric: the map is seeded from the true depth, scale 1); None with one keyframe."""
    kfs = mapper.keyframes[1:]
    if not kfs:
        return None
    views = [[v.detach().double().cpu() for v in kf.viewmats(cfg)] for kf in kfs]  # world-to-camera pairs
    bends = [None if kf.bend(cfg) is None else kf.bend(cfg).detach().double().cpu() for kf in kfs]
    c2w = [[torch.linalg.inv(v).numpy() for v in pair] for pair in views]
    starts = Trajectory(np.array([kf.t_start for kf in kfs]), np.stack([c[0] for c in c2w]))
    ends = Trajectory(np.array([kf.t_end for kf in kfs]), np.stack([c[1] for c in c2w]))
    motion = exposure_motion(starts, ends, seq.groundtruth, 1.0)
    # where the exposures lie: the mid pose against the true mid pose (the BA's drift from the truth)
    cm, deg = zip(*(mid_pose_error(seq, kf.frame_index, pair, b) for kf, pair, b in zip(kfs, views, bends)))
    motion["mid_cm_median"], motion["mid_deg_median"] = float(np.median(cm)), float(np.median(deg))
    return motion


def mid_pose_error(seq, i: int, pair, bend: torch.Tensor | None = None) -> tuple[float, float]:
    """Frame i's estimated mid-exposure pose, from its world-to-camera (start, end) [4, 4] float64 (and its
    path's ``bend`` [6]), against the true one (`true_mid_viewmat`, the pose the ATE compares with):
    (translation error in cm, rotation error in degrees). Eq. 2's mid pose is its geodesic's midpoint, so at
    the true start and end poses this is the geodesic's offset from the curved true motion, not zero."""
    est = torch.linalg.inv(exposure.mid_pose(*pair, bend))
    true = torch.from_numpy(_true_mid_c2w(seq, i))
    return (100.0 * float((est[:3, 3] - true[:3, 3]).norm()),
            float(lie.so3_log(est[:3, :3].T @ true[:3, :3]).norm()) * 180.0 / np.pi)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sequence", help="a sequence folder written by `motiongs simulate` (sharp images, depth)")
    p.add_argument("--config", default="ablation/a2.yaml")
    p.add_argument("--keyframes", default="0,3,6,9,12,15", help="comma list of keyframe indices (first: gauge)")
    p.add_argument("--eval-frames", default="1,4,7,10,13", help="comma list of frames scored")
    p.add_argument("--iters", type=int, default=100, help="BA iterations after each keyframe")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    p.add_argument("--device", default="auto")
    p.add_argument("--out", type=Path, default=None, help="folder for the scored frames' render and gt (.npz)")
    p.add_argument("--start", choices=STARTS, default="truth",
                   help="keyframes after the first start at the true exposure poses, both at the true mid pose, "
                        "or at it with a constant-velocity span")
    p.add_argument("--score-every", type=int, default=0, metavar="N",
                   help="score the map every N BA iterations of the last keyframe and every N iterations of the "
                        "final refinement (convergence curves)")
    p.add_argument("--motion", choices=MOTIONS, default="geodesic",
                   help="the blur model's sub-frames on eq. 2's geodesic, at the ground truth's poses at their "
                        "times (the true curved motion), or on a path bent through the true mid pose "
                        "(blur.motion_model=quadratic, set by it); the last two with --start truth")
    p.add_argument("--span-scale", type=float, default=1.0, metavar="F",
                   help="cut every keyframe's true exposure to F of its span about its middle (frozen there)")
    args = p.parse_args(argv)
    try:
        bent = ["blur.motion_model=quadratic"] if args.motion == "quadratic" else []
        cfg = load_config(args.config, [*AT_TRUTH, *bent, *args.set])
        keyframes = [int(v) for v in args.keyframes.split(",")]
        eval_frames = [int(v) for v in args.eval_frames.split(",")]
        result = map_at_truth(read_sequence(args.sequence), cfg, resolve_device(args.device), keyframes,
                              eval_frames, args.iters, log=lambda m: print(m, flush=True), out=args.out,
                              start=args.start, score_every=args.score_every, motion=args.motion,
                              span_scale=args.span_scale)
    except (MotionGSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    per = "  ".join(f"{i}: {v:.2f}" for i, v in result["psnr"].items())
    print(f"{args.config} {args.set or ''}: PSNR at the true poses {result['mean']:.2f} dB ({per}); "
          f"{result['gaussians']} Gaussians, {result['seconds']:.0f} s")
    if result["blurred"]:
        per = "  ".join(f"{i}: {v:.2f}" for i, v in result["blurred"].items())
        print(f"blurred input on those frames: {np.mean(list(result['blurred'].values())):.2f} dB ({per})")
    fd = result["first_depth"]
    if fd is not None:
        print(f"keyframe {keyframes[0]}'s map depth against the truth (opaque {fd['covered']:.0%} of it): "
              f"correlation {fd['corr']:.3f}, median relative error {fd['rel_err']:.3f} (the flat plane's "
              f"{fd['flat_rel_err']:.3f})")
    mo = result["motion"]
    keys = ("rot_err_deg_median", "rot_ratio_median", "trans_ratio_median", "trans_cos_median")
    if mo is not None and all(mo[k] is not None for k in keys):  # None: no measurable true motion
        print(f"keyframes' exposure motion (medians, {mo['n_frames']}): rotation {mo['rot_err_deg_median']:.3f} deg "
              f"off of {mo['rot_gt_deg_median']:.3f} (ratio {mo['rot_ratio_median']:.2f}); translation ratio "
              f"{mo['trans_ratio_median']:.2f}, cos {mo['trans_cos_median']:.2f} of {mo['trans_gt_cm_median']:.2f} cm; "
              f"mid pose {mo['mid_cm_median']:.2f} cm / {mo['mid_deg_median']:.3f} deg off")
    return 0


if __name__ == "__main__":
    sys.exit(main())
