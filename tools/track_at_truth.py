"""Which tracker is more accurate when the map is right? On a sequence made by `motiongs simulate`, one
map is built at the true exposure poses (`tools/map_at_truth.py`; by default from the sharp ground-truth
frames with A0, seeded from the true depth: the best map the scene allows), frozen, and each variant's
tracker then localises every frame against it as `motiongs track` does (constant-velocity prediction from
its own estimates, per-frame brightness), from frame 0's true exposure poses. The map is metric and in
the world frame, so the poses are compared with the truth as they are (no alignment): the mid-exposure
pose's error per frame, and the motion inside the exposures (`motiongs.eval.exposure_motion`). No
mapping, so a difference between variants is their trackers' alone.

    python tools/track_at_truth.py data/suite/office_severe --variants a0,a1,a5 --frames 15 \\
        --set system.downscale=2
    python tools/track_at_truth.py data/harsh/living_shaky --variants a1,a1:blur.motion_model=quadratic ...

``--save-map PLY`` keeps the map built; a later run's ``--map PLY`` tracks against it without building
it again (on a 2-core CPU the map of 15 frames at 160x120 takes about ten minutes).

docs/results-log.md section 1 (twentieth session) reports it; the eighteenth and nineteenth sessions'
tables were made before map_at_truth built an A0 map at the true mid poses (it used the exposure starts).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from motiongs.data.sequence import read_sequence
from motiongs.data.tum import Trajectory
from motiongs.errors import MotionGSError
from motiongs.eval.exposure_motion import exposure_motion
from motiongs.gaussians import GaussianMap
from motiongs.slam.config import load_config
from motiongs.slam.system import track_only
from motiongs.warp_bridge import resolve_device

sys.path.insert(0, str(Path(__file__).parent))  # tools/ is no package: a sibling script imports so
import map_at_truth as MAP_AT_TRUTH  # noqa: E402


def track_at_truth(seq, cfg, gmap, device: torch.device, n_frames: int) -> dict:
    """Track frames 0..n_frames-1 against the frozen ``gmap`` with ``cfg``'s tracker, frame 0 from its true
    exposure poses (both at the true mid pose without the blur model). Returns {"trans_cm": [per frame],
    "rot_deg": [...] (mid pose against the true mid pose), "motion": exposure_motion of the estimates,
    "bend_rot_deg": [per frame] the rotation of the estimated path's bend against the truth's own (camera
    frame, so no alignment enters; with no bend the truth's whole bend: what eq. 2 leaves out),
    "true_bend_rot_deg": [per frame] the truth's bend, "failures": frames flagged, "seconds"}."""
    if not 1 <= n_frames <= len(seq.frames):
        raise MotionGSError(f"{seq.root}: --frames must lie in 1..{len(seq.frames)}, not {n_frames}")
    cfg.system.max_frames = n_frames
    t0 = time.perf_counter()
    vs, ve = MAP_AT_TRUTH.as_rendered(cfg, seq, 0, *MAP_AT_TRUTH.true_viewmats(seq, 0))
    state = track_only(seq, cfg, gmap, device, first_pose=(vs, ve))
    seconds = time.perf_counter() - t0
    trans, rot, starts, ends, bend_err, bend_true = [], [], [], [], [], []
    for i in range(n_frames):
        r = state.records[i]
        pair = [v.detach().double().cpu() for v in (r.viewmat_start, r.viewmat_end)]
        cm, deg = MAP_AT_TRUTH.mid_pose_error(seq, i, pair, None if r.bend is None else r.bend.double().cpu())
        trans.append(cm)
        rot.append(deg)
        truth = MAP_AT_TRUTH.true_bend(seq, i, *MAP_AT_TRUTH.true_viewmats(seq, i)).double()[3:]
        est = torch.zeros(3, dtype=torch.float64) if r.bend is None else r.bend.double().cpu()[3:]
        bend_err.append(float((est - truth).norm()) * 180.0 / np.pi)
        bend_true.append(float(truth.norm()) * 180.0 / np.pi)
        starts.append(torch.linalg.inv(pair[0]).numpy())
        ends.append(torch.linalg.inv(pair[1]).numpy())
    times = [(seq.frames[i].t_start, seq.frames[i].t_end) for i in range(n_frames)]
    motion = exposure_motion(Trajectory(np.array([t for t, _ in times]), np.stack(starts)),
                             Trajectory(np.array([t for _, t in times]), np.stack(ends)), seq.groundtruth, 1.0)
    failures = [i for i, r in sorted(state.records.items()) if r.failed]
    return {"trans_cm": trans, "rot_deg": rot, "motion": motion, "bend_rot_deg": bend_err,
            "true_bend_rot_deg": bend_true, "failures": failures, "seconds": seconds}


def rmse(values: list[float]) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values else float("nan")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sequence", help="a sequence folder written by `motiongs simulate` (sharp images, depth)")
    p.add_argument("--variants", default="a0,a1,a5",
                   help="comma list of configs/ablation/ names whose trackers run, each with optional overrides "
                        "of its own after colons (a1:blur.motion_model=quadratic)")
    p.add_argument("--frames", type=int, default=15, help="frames tracked, from frame 0")
    p.add_argument("--map-config", default="ablation/a0.yaml", help="the config the map is built with")
    p.add_argument("--map-set", action="append", default=None, metavar="KEY=VALUE",
                   help="override of the map's config (default: system.input=sharp)")
    p.add_argument("--keyframes", default=None, help="the map's keyframes (default: every third tracked frame)")
    p.add_argument("--iters", type=int, default=100, help="BA iterations after each of the map's keyframes")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override for the map and every tracker (e.g. system.downscale=2)")
    p.add_argument("--save-map", default=None, metavar="PLY",
                   help="also write the map built (a 3DGS PLY) for later runs' --map")
    p.add_argument("--map", default=None, metavar="PLY",
                   help="track against this map (a --save-map file) instead of building one")
    p.add_argument("--device", default="auto")
    args = p.parse_args(argv)
    try:
        device = resolve_device(args.device)
        seq = read_sequence(args.sequence)
        map_set = ["system.input=sharp"] if args.map_set is None else args.map_set
        map_cfg = load_config(args.map_config,
                              [*MAP_AT_TRUTH.AT_TRUTH, *args.set, *map_set])
        variants = []  # every tracker's config read before the map is built: a bad override fails at once
        for v in args.variants.split(","):
            name, *overrides = v.strip().split(":")
            variants.append((v.strip(), load_config(f"ablation/{name}.yaml", [*args.set, *overrides])))
        keyframes = ([int(v) for v in args.keyframes.split(",")] if args.keyframes
                     else list(range(0, min(args.frames, len(seq.frames)), 3)))
        if args.map:
            gmap = GaussianMap.load_ply(args.map, device)
            print(f"map: {args.map}, {len(gmap)} Gaussians", flush=True)
        else:
            built = MAP_AT_TRUTH.map_at_truth(seq, map_cfg, device, keyframes, [], args.iters, log=lambda m: None)
            gmap = built["map"]
            print(f"map: {args.map_config} {map_set + args.set}, keyframes {keyframes}, {built['gaussians']} "
                  f"Gaussians, {built['seconds']:.0f} s", flush=True)
            if args.save_map:
                gmap.save_ply(args.save_map)
        for v, cfg in variants:
            r = track_at_truth(seq, cfg, gmap, device, args.frames)
            mo = r["motion"]
            num = lambda key, digits, mo=mo: "–" if mo.get(key) is None else f"{mo[key]:.{digits}f}"
            inside = (f"rotation inside an exposure {num('rot_err_deg_median', 3)} deg off of "
                      f"{num('rot_gt_deg_median', 3)}, translation ratio {num('trans_ratio_median', 2)}, "
                      f"cos {num('trans_cos_median', 2)}")
            print(f"{v}: mid pose RMSE {rmse(r['trans_cm']):.2f} cm / {rmse(r['rot_deg']):.3f} deg over "
                  f"{args.frames} frames (last {r['trans_cm'][-1]:.2f} cm); {inside}; failures {r['failures']}; "
                  f"{r['seconds']:.0f} s", flush=True)
            print(f"  bend rotation {np.median(r['bend_rot_deg']):.3f} deg off the truth's (median; the truth's own "
                  f"{np.median(r['true_bend_rot_deg']):.3f})", flush=True)
            for label, key, digits in (("cm", "trans_cm", 2), ("deg", "rot_deg", 3),
                                       ("bend deg off", "bend_rot_deg", 3)):
                print(f"  per frame {label}: " + " ".join(f"{e:.{digits}f}" for e in r[key]), flush=True)
    except (MotionGSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
