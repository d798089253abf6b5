"""Does eq. 8 raise the sub-frame count on a run's frames? For each frame of a finished `motiongs map` run,
at the run's final map and its own exposure poses, the event-Gaussian association of the run's events
(eqs. 3-4) and the scene's mean motion nu_bar dt (eq. 7, pixels over the exposure), then eq. 8's count
N = clamp(round(n0 (1 + alpha nu_bar dt)), N_min, N_max) for each base count asked for.

Temporal modulation (A4, A5) differs from A2/A3 only where N rises above n0: N > n0 needs
nu_bar dt >= 1 / (2 alpha n0) px (Python's round sends x.5 to even), i.e. 2 px at n0 = 5 and 1.1 px at
n0 = 9 with the paper's alpha = 0.05. `--set system.downscale=1` measures at the sensor's resolution with
the same map (nu in full-resolution pixels).

Eq. 3 gates each Gaussian's events to its footprint's sqrt(tau)-sigma ellipse, so eq. 4's |v| can never
exceed that ellipse's semi-major axis ("gate", printed as its mean over the visible Gaussians): on a map
of small Gaussians nu stays a pixel or two however long the blur is.

    python tools/subframe_counts.py RUN --n0 5,9 [--frames 0,3,6] [--set system.downscale=1]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import torch

from motiongs import blur
from motiongs.data.sequence import read_sequence
from motiongs.data.tum import read_tum
from motiongs.errors import MotionGSError
from motiongs.eval.exposure_motion import END_NAME, START_NAME
from motiongs.gaussians import GaussianMap
from motiongs.slam import exposure
from motiongs.slam.config import load_config
from motiongs.slam.system import SLAM

sys.path.insert(0, str(Path(__file__).parent))  # tools/ is no package: a sibling script imports so
from span_scan import viewmat  # noqa: E402


def counts(run: Path, n0s: list[int], frames: list[int] | None = None, device: str = "cpu",
           overrides: tuple[str, ...] = ()) -> list[dict]:
    """Per frame {"frame", "visible" (Gaussians), "associated" (visible ones with events), "nu_dt" (mean
    nu over the visible Gaussians, px over the exposure: eq. 7's nu_bar times dt), "nu_p95" (its 95th
    percentile), "gate_px" (the mean semi-major axis of eq. 3's ellipse, the bound of each nu), "travel_px"
    (the median length of the Gaussians' image paths over the exposure at the run's poses: the blur),
    "n": {n0: eq. 8's N}}.
    The association runs as the run's config sets it, with temporal modulation switched on."""
    cfg = load_config(str(run / "config.yaml"), [*overrides, "method.temporal_modulation=true"])
    if not cfg.method.uses_events:
        raise MotionGSError(f"{run / 'config.yaml'}: a run without events (A0, A1) has no motion statistics")
    seq = read_sequence(Path(cfg.system.sequence), load_events=True)
    dev = torch.device(device)
    slam = SLAM(seq, cfg, dev)  # the inputs at the working resolution the overrides set
    gmap = GaussianMap.load_ply(run / "map.ply", dev).detached()
    starts, ends = read_tum(run / START_NAME), read_tum(run / END_NAME)
    frames = list(range(len(starts.t))) if frames is None else frames
    rows = []
    for i in frames:
        if not 0 <= i < len(starts.t):
            raise MotionGSError(f"{run / START_NAME}: no frame {i} (the run has {len(starts.t)})")
        f = seq.frames[i]
        vs, ve = viewmat(starts.c2w[i]), viewmat(ends.c2w[i])
        events = slam.events(i)
        row = {"frame": i, "visible": 0, "associated": 0, "nu_dt": 0.0, "nu_p95": 0.0, "gate_px": 0.0,
               "travel_px": blur.image_motion_px(gmap.means, vs, ve, slam.K, slam.width, slam.height, quantile=0.5,
                                                 near_plane=cfg.render.near_plane)}
        # the association and its statistics do not depend on n0: once, then eq. 8's count for each n0
        ctx = exposure.prepare_exposure(gmap, vs, ve, slam.K, slam.width, slam.height, events, f.t_start, f.t_end, cfg)
        seen = ctx.visible is not None and bool(ctx.visible.any())
        nu_mean = float(ctx.stats.nu[ctx.visible].mean()) if seen else None
        motion = exposure.motion_floor_px(gmap, vs, ve, slam.K, slam.width, slam.height, cfg)
        dt = f.t_end - f.t_start
        row["n"] = {n0: exposure.subframe_count(dataclasses.replace(cfg.blur, n0=n0, n_min=min(cfg.blur.n_min, n0),
                                                                    n_max=max(cfg.blur.n_max, n0)), dt, motion, nu_mean)
                    for n0 in n0s}
        if seen:
            vis, nu = ctx.visible, ctx.stats.nu[ctx.visible]
            _, _, meta = exposure.render_sharp(gmap, vs, slam.K, slam.width, slam.height, cfg)
            covars = meta["covars2d"][0][vis] + cfg.render.eps2d * torch.eye(2, device=dev)  # as associated
            major = torch.linalg.eigvalsh(covars)[:, -1]
            row.update(visible=int(vis.sum()), associated=int((ctx.stats.count[vis] > 0).sum()),
                       nu_dt=float(nu.mean()), nu_p95=float(torch.quantile(nu, 0.95)),
                       gate_px=float((cfg.events.tau * major).sqrt().mean()))
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a finished `motiongs map` run folder of an event variant (A2-A5)")
    p.add_argument("--n0", default="5,9", help="base sub-frame counts, comma-separated")
    p.add_argument("--frames", default=None, help="frame indices, comma-separated (default: all the run's)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="config overrides (repeatable), e.g. system.downscale=1")
    args = p.parse_args(argv)
    try:
        n0s = [int(x) for x in args.n0.split(",")]
        frames = None if args.frames is None else [int(x) for x in args.frames.split(",")]
        rows = counts(args.run, n0s, frames, args.device, tuple(args.overrides))
    except (MotionGSError, OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print("frame  visible  with events  nu_bar dt [px]  nu p95 [px]  gate [px]  travel [px]  "
          + "  ".join(f"N(n0={n})" for n in n0s))
    for r in rows:
        print(f"{r['frame']:5d}  {r['visible']:7d}  {r['associated']:11d}  {r['nu_dt']:14.3f}  {r['nu_p95']:11.3f}  "
              f"{r['gate_px']:9.3f}  {r['travel_px']:11.3f}  "
              + "  ".join(f"{r['n'][n]:8d}" for n in n0s))
    for n in n0s:
        raised = sum(r["n"][n] > n for r in rows)
        print(f"n0 = {n}: eq. 8 raises N on {raised} of {len(rows)} frames "
              f"(mean N {sum(r['n'][n] for r in rows) / max(len(rows), 1):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
