"""Render a finished run's eval frames again from its map.ply and trajectory.txt (`motiongs eval
--rerender`), with the rendering rules of this code and the run's config.yaml: to score runs written
before a rendering change (render.scale_eps2d, forty-sixth session), or a run that saved no renders."""

from __future__ import annotations

from pathlib import Path

import torch

from motiongs.data.images import save_image
from motiongs.data.tum import read_tum
from motiongs.errors import DataError
from motiongs.eval.pose_refine import viewmat_at
from motiongs.eval.protocol import RENDER_NAME, frame_rows, read_keyframes, run_config, run_eval_every, run_eval_frames
from motiongs.gaussians import GaussianMap
from motiongs.slam import exposure


def rerender_run(run_dir: str | Path, seq, device: torch.device | str = "cpu") -> list[int]:
    """Write RUN/renders/ anew for the protocol's eval frames: the map at each frame's estimated pose, at
    the sequence's full resolution (as `motiongs map` writes them). Returns the frames rendered."""
    run_dir = Path(run_dir)
    for name in ("map.ply", "config.yaml"):
        if not (run_dir / name).is_file():
            raise DataError(run_dir / name, "missing: --rerender needs the run's map and config")
    cfg = run_config(run_dir)
    gmap = GaussianMap.load_ply(run_dir / "map.ply", device=device)
    est = read_tum(run_dir / "trajectory.txt")
    rows = frame_rows(est, seq)
    if not (rows >= 0).any():
        raise DataError(run_dir / "trajectory.txt", f"no timestamp matches a frame of {seq.root}")
    frames = run_eval_frames(rows, read_keyframes(run_dir / "keyframes.txt"), run_eval_every(run_dir))
    c = seq.calib
    K = torch.tensor(c.K, dtype=torch.float32, device=gmap.device)  # [3, 3] at full size
    scale = exposure.full_size_scale(cfg, c.width)
    for i in frames:
        viewmat = viewmat_at(est, rows[i]).float().to(gmap.device)
        with torch.no_grad():
            img, _, _ = exposure.render_sharp(gmap, viewmat, K, c.width, c.height, cfg, scale=scale)
        save_image(run_dir / RENDER_NAME.format(i), img[..., :3].clamp(0, 1).cpu().numpy())
    return frames
