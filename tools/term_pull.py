"""Which loss term moves the tracker? For frames of a finished `motiongs map` run, at the run's final map,
each frame is tracked again from the constant-velocity prediction out of the run's own two previous
frames: by the run's tracker and by the same tracker without L_LI. Printed per frame: how far each moved
the camera centre from the prediction, the cosine of that move with the move the truth needs (the true
mid-exposure centre mapped into the run's frame by the ATE's Sim(3) alignment), the centre's error
before and after; how far each turned from the run's previous frame (against the truth's turn) and its
orientation error relative to frame 0; and, at the prediction, the gradient norms of L_photo and of
lambda_evt L_LI on the translation and rotation parameters, with the cosine between the two
translation gradients.

Adam scales each parameter's step by its gradient's running size, so a term whose gradient is tens of
times the other's decides the direction alone: a large event gradient at a cosine near -1 means L_LI
holds the exposure where L_photo would move it (docs/results-log.md section 1, twenty-third session).

    python tools/term_pull.py RUN --frames 8,14,20 [--set loss.event_tracking_scale=0.1]
"""

from __future__ import annotations

import argparse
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
from motiongs.slam import exposure
from motiongs.slam.config import load_config
from motiongs.slam.system import SLAM
from motiongs.slam.tracker import Tracker, predict

sys.path.insert(0, str(Path(__file__).parent))  # tools/ is no package: a sibling script imports so
from span_scan import viewmat  # noqa: E402


def centre(V: torch.Tensor) -> torch.Tensor:  # [4, 4] world-to-camera -> [3] camera centre
    return -V[:3, :3].T @ V[:3, 3]


def into_run_frame(c2w: np.ndarray, align) -> np.ndarray:
    """[4, 4] ground-truth camera-to-world -> the run's frame, inverting p_gt = s R p_run + t."""
    out = np.eye(4)
    out[:3, :3] = align.rotation.T @ c2w[:3, :3]
    out[:3, 3] = align.rotation.T @ (c2w[:3, 3] - align.translation) / align.scale
    return out


def turn_deg(Va: torch.Tensor, Vb: torch.Tensor) -> float:
    """The rotation angle (degrees) between two world-to-camera poses [4, 4]."""
    return float(lie.so3_log(Vb[:3, :3].double() @ Va[:3, :3].double().T).norm().rad2deg())


def _cos(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a * b).sum() / (a.norm() * b.norm()).clamp_min(1e-20))


def gradients_at(tracker: Tracker, gmap, vs: torch.Tensor, ve: torch.Tensor, image: torch.Tensor, events,
                 t_start: float, t_end: float) -> dict:
    """Gradient norms of L_photo and lambda_evt L_LI on the pose parameters (translation rho, rotation
    omega, as the tracker parametrises them) at the exposure poses vs, ve [4, 4]; the event entries are
    None when the tracker has no event term."""
    cfg = tracker.cfg
    ctx, mask = tracker.frame_inputs(gmap, vs, ve, image, events, t_start, t_end)
    rho = torch.zeros(2, 3, requires_grad=True)
    omega = torch.zeros(2, 3, requires_grad=True)
    T = lie.apply_delta(torch.stack([vs, ve]), exposure.exposure_deltas(torch.cat([rho, omega], -1), cfg))
    photo, event, _, _ = tracker._terms(gmap, (T[0], T[1], None), torch.zeros(2, device=image.device), image, mask, ctx)
    g_photo = torch.autograd.grad(photo, [rho, omega], retain_graph=event is not None)
    out = {"photo_rho": float(g_photo[0].norm()), "photo_omega": float(g_photo[1].norm()),
           "event_rho": None, "event_omega": None, "rho_cos": None}
    if event is not None:
        g_event = torch.autograd.grad(tracker._event_weight() * event, [rho, omega])
        out.update(event_rho=float(g_event[0].norm()), event_omega=float(g_event[1].norm()),
                   rho_cos=_cos(g_photo[0], g_event[0]))
    return out


def true_mid_viewmat(seq, i: int) -> torch.Tensor:
    """World-to-camera [4, 4] at frame i's true mid-exposure pose."""
    return exposure.mid_pose(*(viewmat(c) for c in true_exposure_c2w(seq, i)))


def pull(run: Path, frames: list[int], device: str = "cpu", overrides: tuple[str, ...] = ()) -> list[dict]:
    """Per frame {"frame", "need" (the centre move the truth needs), "rot_need" (degrees between the
    prediction's mid orientation and the truth's), "turn_gt" (degrees the truth turns from frame i - 1 to i),
    "turn_pred" (degrees the prediction turns from the run's frame i - 1), "trackers": {name: {"moved",
    "cos", "err_before", "err_after", "rot_after" (the result's, likewise), "turn" (degrees
    from the run's frame i - 1 to the result), "iters"}}, "grad": gradients_at(...)}; ``overrides`` apply
    to both trackers. Orientations are compared relative to frame 0 (the run's estimate and the truth
    each), which needs no world alignment: the Sim(3) of the ATE, fitted to the centres of a nearly
    straight path, leaves the rotation about it free."""
    cfg = load_config(str(run / "config.yaml"), list(overrides))
    plain = load_config(str(run / "config.yaml"), [*overrides, "loss.event_in_tracking=false"])
    if not cfg.method.blur_model:
        raise MotionGSError(f"{run / 'config.yaml'}: a run without the blur model has no exposure to pull")
    seq = read_sequence(Path(cfg.system.sequence), load_events=cfg.method.uses_events)
    if seq.groundtruth is None:
        raise MotionGSError(f"{cfg.system.sequence}: no groundtruth.txt, no true move to compare with")
    dev = torch.device(device)
    slam = SLAM(seq, cfg, dev)  # the inputs exactly as the run saw them (resolution, events)
    gmap = GaussianMap.load_ply(run / "map.ply", dev).detached()
    starts, ends = read_tum(run / START_NAME), read_tum(run / END_NAME)
    align = ate(read_tum(run / "trajectory.txt"), seq.groundtruth)
    inv_first = torch.linalg.inv(exposure.mid_pose(viewmat(starts.c2w[0]), viewmat(ends.c2w[0])))
    inv_first_gt = torch.linalg.inv(true_mid_viewmat(seq, 0))
    trackers = {"run's": Tracker(cfg, slam.K, slam.width, slam.height),
                "no L_LI": Tracker(plain, slam.K, slam.width, slam.height)}
    rows = []
    for i in frames:
        if not 2 <= i < len(starts.t):
            raise MotionGSError(f"{run / START_NAME}: frame {i} needs two frames before it "
                                f"(2..{len(starts.t) - 1} of the run's {len(starts.t)})")
        f = seq.frames[i]
        prev = [(viewmat(starts.c2w[j]), viewmat(ends.c2w[j]), seq.frames[j].t_start, seq.frames[j].t_end, None)
                for j in (i - 2, i - 1)]
        ps, pe = predict(prev, f.t_start, f.t_end, True)
        pred_mid = exposure.mid_pose(ps, pe)
        start_gt, end_gt = true_exposure_c2w(seq, i)
        true_mid = exposure.mid_pose(viewmat(into_run_frame(start_gt, align)), viewmat(into_run_frame(end_gt, align)))
        need = centre(true_mid) - centre(pred_mid)
        gt_mid = exposure.mid_pose(viewmat(start_gt), viewmat(end_gt))
        run_prev = exposure.mid_pose(prev[-1][0], prev[-1][1])
        gt_rel = gt_mid @ inv_first_gt  # frame 0's camera -> frame i's, truth
        image, events = slam.image(i), slam.events(i)
        row = {"frame": i, "need": float(need.norm()), "rot_need": turn_deg(pred_mid @ inv_first, gt_rel),
               "turn_gt": turn_deg(true_mid_viewmat(seq, i - 1), gt_mid), "turn_pred": turn_deg(run_prev, pred_mid),
               "trackers": {},
               "grad": gradients_at(trackers["run's"], exposure.CachedArgs(gmap), ps, pe, image, events, f.t_start,
                                    f.t_end)}
        for name, tracker in trackers.items():
            res = tracker.track(gmap, image, ps, pe, events, f.t_start, f.t_end, torch.zeros(2, device=dev))
            mid = exposure.mid_pose(res.viewmat_start, res.viewmat_end)
            moved = centre(mid) - centre(pred_mid)
            row["trackers"][name] = {"moved": float(moved.norm()), "cos": _cos(moved, need),
                                     "err_before": float(need.norm()), "err_after": float((need - moved).norm()),
                                     "rot_after": turn_deg(mid @ inv_first, gt_rel), "turn": turn_deg(run_prev, mid),
                                     "iters": res.iters}
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a finished `motiongs map` run folder of a blur-model variant (A1-A5)")
    p.add_argument("--frames", default="8,14,20", help="frame indices (each >= 2), comma-separated")
    p.add_argument("--device", default="cpu")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="config overrides for both trackers (repeatable)")
    args = p.parse_args(argv)
    try:
        rows = pull(args.run, [int(x) for x in args.frames.split(",")], args.device, tuple(args.overrides))
    except (MotionGSError, OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    for r in rows:
        g = r["grad"]
        print(f"frame {r['frame']}: the truth's centre is {r['need']:.4f} from the prediction, its orientation "
              f"{r['rot_need']:.2f} deg (relative to frame 0); from the frame before the truth turns "
              f"{r['turn_gt']:.2f} deg, the prediction {r['turn_pred']:.2f}")
        for name, t in r["trackers"].items():
            print(f"  {name:8s} tracker moved {t['moved']:.4f} (cos with the truth's move {t['cos']:+.2f}), "
                  f"centre error {t['err_before']:.4f} -> {t['err_after']:.4f}, orientation off "
                  f"{t['rot_after']:.2f} deg, turned {t['turn']:.2f} deg from the run's frame before, "
                  f"{t['iters']} iterations")
        line = f"  gradient at the prediction: L_photo rho {g['photo_rho']:.3e} omega {g['photo_omega']:.3e}"
        if g["event_rho"] is not None:
            line += (f"; lambda L_LI rho {g['event_rho']:.3e} omega {g['event_omega']:.3e}; "
                     f"cos(rho) {g['rho_cos']:+.2f}")
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
