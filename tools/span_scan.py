"""Which blur does the tracker's loss prefer at a run's final map? For a few frames of a finished
`motiongs map` run, the mid-exposure pose is held at the estimate and the motion inside the exposure
is scaled: along the run's own span (T_start -> T_end) by alpha, and along the true span (the true
motion from exposure start to end, in the camera's frame, its translation divided by the ATE's Sim(3)
scale) by alpha. Printed per frame: the photometric term (brightness fitted by least squares at each
alpha) and L_LI (runs with events).

A loss whose minimum along the true span lies near alpha = 1 can tell the blur; one that keeps falling
past it prefers a longer blur than the camera's (a map sharper than the scene explains a blurred image
as well as the right map does: docs/results.md section 5).

The third scan ("path") holds the run's span and shifts the whole exposure along the camera's path by
beta frame steps (a step: half the motion from the previous frame's mid pose to the next's; so frames
need neighbours on both sides): a loss with no minimum near beta = 0 at a good map would misplace the
exposure in the tracker.

    python tools/span_scan.py RUN --frames 3,7,10,14
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import torch

from motiongs import lie
from motiongs.data.sequence import read_sequence
from motiongs.data.tum import read_tum
from motiongs.errors import MotionGSError
from motiongs.eval.ate import ate
from motiongs.eval.exposure_motion import END_NAME, START_NAME, true_exposure_c2w
from motiongs.gaussians import GaussianMap
from motiongs.slam import exposure, losses
from motiongs.slam.config import load_config
from motiongs.slam.system import SLAM

ALPHAS = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)
BETAS = (-0.6, -0.4, -0.2, -0.1, 0.0, 0.1, 0.2, 0.4, 0.6)


def viewmat(c2w: np.ndarray) -> torch.Tensor:  # [4, 4] camera-to-world -> world-to-camera float32
    return torch.linalg.inv(torch.from_numpy(c2w)).float()


def true_span_twist(c2w_start: np.ndarray, c2w_end: np.ndarray, scale: float) -> torch.Tensor:
    """[6] left twist of the true motion from exposure start to end, V_end V_start^-1 (camera frames:
    needs no world alignment, only the translation in the estimate's units, divided by the Sim(3) scale;
    the Sim(3) rotation, fitted to camera centres alone, leaves orientation free on a straight path)."""
    M = np.linalg.inv(c2w_end) @ c2w_start  # start-camera coordinates -> end-camera coordinates
    M[:3, 3] /= scale
    return lie.se3_log(torch.from_numpy(M))


def losses_at(slam: SLAM, gmap, mid: torch.Tensor, twist: torch.Tensor, a: float, image: torch.Tensor,
              mask: torch.Tensor, ctx) -> tuple[float, float | None]:
    """(photometric, L_LI or None) of the exposure on the geodesic through ``mid`` [4, 4] with the left
    twist ``twist`` [6] scaled by ``a``: Exp(-a twist / 2) mid .. Exp(a twist / 2) mid."""
    cfg = slam.cfg
    h = (0.5 * a * twist).float()
    with torch.no_grad():
        res = exposure.render_exposure(gmap, lie.se3_exp(-h) @ mid, lie.se3_exp(h) @ mid, slam.K, slam.width,
                                       slam.height, ctx, cfg)
        C, w = res.image[..., :3], mask * res.alpha[..., 0]  # [H, W, 3], [H, W]
        sw = w[..., None].expand_as(C).reshape(-1).sqrt()
        A = torch.stack([C.reshape(-1), torch.ones_like(C.reshape(-1))], 1) * sw[:, None]
        gain, bias = torch.linalg.lstsq(A.double(), (image.reshape(-1) * sw).double()).solution  # brightness
        ab = torch.stack([torch.log(gain.clamp_min(1e-3)), bias]).float()
        photo = losses.photometric_loss(losses.apply_brightness(C, ab), image, w, cfg.loss.charbonnier_eps)
        terms = exposure.event_terms(res, ctx, cfg, image, shape=False)  # {} without events
    return float(photo), (float(terms["event"]) if "event" in terms else None)


def scan(run: Path, frames: list[int], alphas=ALPHAS, device: str = "cpu", betas=BETAS) -> list[dict]:
    """Per frame {"frame", "est"/"gt": [(alpha, photo, event or None)], "path": [(beta, photo, event or
    None)], "rot_deg", "rot_gt_deg"}."""
    cfg = load_config(str(run / "config.yaml"))
    seq = read_sequence(Path(cfg.system.sequence), load_events=cfg.method.uses_events)
    if seq.groundtruth is None:
        raise MotionGSError(f"{cfg.system.sequence}: no groundtruth.txt, no true span to scan")
    dev = torch.device(device)
    slam = SLAM(seq, cfg, dev)  # the inputs exactly as the run saw them (resolution, events)
    gmap = exposure.CachedArgs(GaussianMap.load_ply(run / "map.ply", dev).detached())
    starts, ends = read_tum(run / START_NAME), read_tum(run / END_NAME)
    align = ate(read_tum(run / "trajectory.txt"), seq.groundtruth)
    mids = [exposure.mid_pose(viewmat(a), viewmat(b)) for a, b in zip(starts.c2w, ends.c2w)]
    tc, out = cfg.tracking, []
    for i in frames:
        if not 1 <= i < len(starts.t) - 1:
            raise MotionGSError(f"{run / START_NAME}: frame {i} needs a frame on each side "
                                f"(1..{len(starts.t) - 2} of the run's {len(starts.t)})")
        f = seq.frames[i]
        vs, ve = viewmat(starts.c2w[i]), viewmat(ends.c2w[i])
        mid = exposure.mid_pose(vs, ve)
        gt = true_exposure_c2w(seq, i)
        image, events = slam.image(i), slam.events(i)
        mask = losses.information_mask(image, tc.rgb_boundary, tc.grad_mask_factor, tc.grad_block,
                                       tc.grad_min).float()
        ctx = exposure.prepare_exposure(gmap, vs, ve, slam.K, slam.width, slam.height, events, f.t_start,
                                        f.t_end, cfg)

        twist_est = lie.se3_log(ve.double() @ lie.se3_inverse(vs.double()))  # [6] (rho, omega)
        twist_gt = true_span_twist(gt[0], gt[1], align.scale)
        step = 0.5 * lie.se3_log(mids[i + 1].double() @ lie.se3_inverse(mids[i - 1].double()))  # [6]
        path = [(b, *losses_at(slam, gmap, lie.se3_exp((b * step).float()) @ mid, twist_est, 1.0, image, mask,
                               ctx)) for b in betas]
        out.append({"frame": i, "rot_deg": math.degrees(float(twist_est[3:].norm())),
                    "rot_gt_deg": math.degrees(float(twist_gt[3:].norm())), "path": path,
                    **{k: [(a, *losses_at(slam, gmap, mid, t, a, image, mask, ctx)) for a in alphas]
                       for k, t in (("est", twist_est), ("gt", twist_gt))}})
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a finished `motiongs map` run folder (with exposure_start/end.txt)")
    p.add_argument("--frames", default="3,7,10,14", help="frame indices, comma-separated")
    p.add_argument("--device", default="cpu")
    args = p.parse_args(argv)
    try:
        rows = scan(args.run, [int(x) for x in args.frames.split(",")], device=args.device)
    except (MotionGSError, OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    for r in rows:
        print(f"frame {r['frame']}: the run's span rotates {r['rot_deg']:.3f} deg, "
              f"the truth's {r['rot_gt_deg']:.3f} deg")
        for k, label in (("est", "run span x alpha"), ("gt", "true span x alpha"), ("path", "shift x beta")):
            cells = "  ".join(f"{a:g}: {ph:.5f}" + (f" / {ev:.4f}" if ev is not None else "") for a, ph, ev in r[k])
            best = f"photo lowest at {min(r[k], key=lambda c: c[1])[0]:g}"
            if r[k][0][2] is not None:
                best += f", L_LI at {min(r[k], key=lambda c: c[2])[0]:g}"
            print(f"  {label}, photo [/ L_LI]: {cells}   ({best})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
