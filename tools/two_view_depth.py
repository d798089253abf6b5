"""Could two-view geometry start a monocular map better than a flat random plane?

The monocular start (`Mapper.initialise`) seeds frame 0's Gaussians at depths drawn around
mapping.init_depth_mean: a flat plane. Seeded at the true depth instead (`system.init_depth_input`), A0's
keyframe ATE halved on living_shaky (docs/results-log.md section 1, fifty-first session), so the start's
wrong structure matters. The classical alternative (ORB-SLAM's) is two-view geometry: match features between
frame 0 and frame k, the essential matrix, the relative pose, and triangulated depths. This measures, for each
frame k, how well those depths agree with frame 0's true depth map, up to the one scale monocular depth
lacks (the median ratio), against the best flat plane (the median true depth):

    python tools/two_view_depth.py SEQUENCE [--frames 2,3,4,6] [--sharp]

Per pair: ORB keypoints and matches, RANSAC inliers, the correlation of the triangulated depths with the
true ones, and the median relative depth error of the scaled triangulation and of the flat plane at the
same pixels. ``--sharp`` uses the sequence's sharp ground-truth frames (the blur's share).

``--sweep`` asks the same of a dense plane sweep (`motiongs.slam.sweep.plane_sweep`, with the config's
start.* settings, ``--set start.KEY=VALUE`` as for `motiongs map`) at the TRUE mid-exposure poses, at
1/``--downscale`` of the resolution: frame 0 against each frame k alone, then against all of them together,
scored on the pixels the sweep marks reliable (their share printed), and over the whole image for the depth a
start would take (`sweep.depth_from_sweep`: filled, median-filtered, or the plane; the plane's inlier share).
Known poses are what a monocular system has after tracking a few frames, so this is the structure a start
could build from them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from motiongs.data.sequence import load_frame_depth, load_frame_image, load_sharp_image, read_sequence
from motiongs.errors import DataError, MotionGSError
from motiongs.eval.exposure_motion import true_c2w
from motiongs.eval.protocol import to_working_resolution
from motiongs.slam.config import StartConfig, load_config
from motiongs.slam.sweep import depth_from_sweep, start_sweep
from motiongs.slam.sweep import grey as luma

ORB_FEATURES = 2000  # keypoints per image: the images are small, so take what there is
ORB_FAST_THRESHOLD = 5  # low: blurred frames have weak corners
RANSAC_PX = 1.0  # the essential matrix's inlier threshold, pixels


def match_orb(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ORB matches (cross-checked Hamming) between grey images a, b [H, W] uint8: points [n, 2] in each."""
    orb = cv2.ORB_create(ORB_FEATURES, fastThreshold=ORB_FAST_THRESHOLD, edgeThreshold=15)
    ka, da = orb.detectAndCompute(a, None)
    kb, db = orb.detectAndCompute(b, None)
    if da is None or db is None:
        return np.zeros((0, 2), np.float32), np.zeros((0, 2), np.float32)
    matches = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(da, db)
    pa = np.float32([ka[m.queryIdx].pt for m in matches]).reshape(-1, 2)
    pb = np.float32([kb[m.trainIdx].pt for m in matches]).reshape(-1, 2)
    return pa, pb


def triangulate(pa: np.ndarray, pb: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depths in view a of the matches pa, pb [n, 2] (pixels) that fit one essential matrix (RANSAC) and lie
    in front of both cameras, up to the baseline's unknown scale: (their points in a [m, 2], depths [m])."""
    if len(pa) < 8:
        return np.zeros((0, 2)), np.zeros(0)
    E, inliers = cv2.findEssentialMat(pa, pb, K, cv2.RANSAC, 0.999, RANSAC_PX)
    if E is None or E.shape != (3, 3):  # degenerate: no motion, or several solutions stacked
        return np.zeros((0, 2)), np.zeros(0)
    _, R, t, inliers = cv2.recoverPose(E, pa, pb, K, mask=inliers)
    keep = inliers.ravel() > 0
    P_a = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P_b = K @ np.hstack([R, t])
    X = cv2.triangulatePoints(P_a, P_b, pa[keep].T.astype(np.float64), pb[keep].T.astype(np.float64))
    z = X[2] / X[3]
    front = z > 0
    return pa[keep][front].astype(np.float64), z[front]


def agreement(z_est: np.ndarray, z_true: np.ndarray) -> dict:
    """How the scaled estimate [n] agrees with the truth [n]: the correlation, and the median relative error
    after the median-ratio scale, with the best flat plane's (the median true depth) beside it."""
    scale = np.median(z_true / z_est)
    return {"n": len(z_est), "corr": float(np.corrcoef(z_est, z_true)[0, 1]) if len(z_est) > 2 else float("nan"),
            "rel_err": float(np.median(np.abs(z_est * scale - z_true) / z_true)),
            "flat_rel_err": float(np.median(np.abs(np.median(z_true) - z_true) / z_true))}


def pair_rows(seq, frames: list[int], sharp: bool = False) -> list[dict]:
    """One row per frame k of ``frames``: two-view depths of (0, k) against frame 0's depth map."""
    load = load_sharp_image if sharp else load_frame_image
    truth = load_frame_depth(seq, seq.frames[0])
    if truth is None:
        raise DataError(seq.root, "frame 0 has no depth map (depth/<image>.npy|png): nothing to compare with")
    K = seq.calib.K.astype(np.float64)

    def grey(i):
        return cv2.cvtColor((np.clip(load(seq, seq.frames[i]), 0, 1) * 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)

    rows, a = [], grey(0)
    for k in frames:
        pa, pb = match_orb(a, grey(k))
        pts, z = triangulate(pa, pb, K)
        row = {"frame": k, "matches": len(pa)}
        if len(z) > 2:
            u = np.clip(pts[:, 0].astype(int), 0, truth.shape[1] - 1)
            v = np.clip(pts[:, 1].astype(int), 0, truth.shape[0] - 1)
            row |= agreement(z, truth[v, u].astype(np.float64))
        rows.append(row)
    return rows


def sweep_rows(seq, frames: list[int], st: StartConfig, depth_scale: float, sharp: bool = False,
               downscale: int = 2) -> list[dict]:
    """One row per frame k of ``frames`` (the sweep of frame 0 against k alone) and a last one against all of
    them, at the true mid-exposure poses and 1/downscale of the resolution, with `StartConfig` ``st``'s
    sweep (depths over st.sweep_near..sweep_far x ``depth_scale``): its reliable pixels' agreement with the
    truth, and the whole image's for the depth a start would take (`sweep.depth_from_sweep`: filled,
    median-filtered, or the plane), with the plane's inlier share."""
    import torch

    load = load_sharp_image if sharp else load_frame_image
    truth = load_frame_depth(seq, seq.frames[0])
    if truth is None:
        raise DataError(seq.root, "frame 0 has no depth map (depth/<image>.npy|png): nothing to compare with")
    truth = truth[downscale // 2::downscale, downscale // 2::downscale] if downscale > 1 else truth
    K = torch.from_numpy(seq.calib.K.astype(np.float64)).clone()
    K[:2] /= downscale

    def view(i):
        img = torch.from_numpy(to_working_resolution(load(seq, seq.frames[i]), downscale).astype(np.float64))
        w2c = np.linalg.inv(true_c2w(seq, i, [seq.frames[i].t_mid])[0])
        return luma(img), torch.from_numpy(w2c)

    ref, ref_w2c = view(0)
    truth = truth[:ref.shape[0], :ref.shape[1]].astype(np.float64)
    srcs = {k: view(k) for k in frames}
    rows = []
    for name, ks in [*((str(k), [k]) for k in frames), ("all", frames)]:
        sources = [(srcs[k][0], srcs[k][1] @ torch.linalg.inv(ref_w2c)) for k in ks]
        res = start_sweep(st, depth_scale, ref, sources, K)
        ok = res.reliable.numpy() & (truth > 0)
        row = {"frame": name, "reliable": float(ok.mean())}
        if ok.sum() > 2:
            row |= agreement(res.depth.numpy()[ok], truth[ok])
        depth, found = depth_from_sweep(st, res, K)  # the same sweep, not run again
        if depth is not None:
            valid = truth > 0
            whole = agreement(depth.numpy()[valid], truth[valid])
            row |= {"start_rel_err": whole["rel_err"], "start_flat_rel_err": whole["flat_rel_err"],
                    "plane_inliers": found["plane_inliers"], "plane": found["plane"]}
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sequence", type=Path)
    ap.add_argument("--frames", default="2,3,4,6", help="the second views, comma-separated")
    ap.add_argument("--sharp", action="store_true", help="the sharp ground-truth frames instead of the blurred")
    ap.add_argument("--sweep", action="store_true", help="a dense plane sweep at the true poses instead of ORB")
    ap.add_argument("--downscale", type=int, default=2, help="--sweep's resolution divisor (default 2)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="--sweep's config overrides (start.*, mapping.init_depth_mean), as motiongs map's")
    args = ap.parse_args(argv)
    try:
        frames = [int(x) for x in args.frames.split(",")]
        seq = read_sequence(args.sequence, load_events=False)
        if any(not 0 < k < len(seq.frames) for k in frames):
            raise DataError(args.sequence, f"--frames must lie in 1..{len(seq.frames) - 1}")
        if args.sweep:
            cfg = load_config("motiongs", args.set)
            rows = sweep_rows(seq, frames, cfg.start, cfg.mapping.init_depth_mean, args.sharp, args.downscale)
        else:
            rows = pair_rows(seq, frames, args.sharp)
    except (MotionGSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.sweep:
        print("views  reliable  corr   rel.err  flat rel.err | start rel.err  flat rel.err  plane inliers")
        for r in rows:
            tail = (f"{r['corr']:5.2f}  {r['rel_err']:7.3f}  {r['flat_rel_err']:12.3f}" if "n" in r
                    else "too few reliable pixels")
            if "start_rel_err" in r:
                tail += (f" | {r['start_rel_err']:13.3f}  {r['start_flat_rel_err']:12.3f}  {r['plane_inliers']:13.2f}"
                         + (" (taken)" if r["plane"] else ""))
            print(f"0-{r['frame']:<4} {r['reliable']:8.2f}  {tail}")
        return 0
    print("pair   matches  inliers  corr   rel.err  flat rel.err")
    for r in rows:
        if "n" not in r:
            print(f"0-{r['frame']:<4} {r['matches']:7d}  too few inliers")
            continue
        print(f"0-{r['frame']:<4} {r['matches']:7d}  {r['n']:7d}  {r['corr']:5.2f}  {r['rel_err']:7.3f}  "
              f"{r['flat_rel_err']:12.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
