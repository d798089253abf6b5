"""Image metrics with the map held fixed and each eval frame's pose refined on its ground truth.

The protocol's PSNR (protocol.py) renders the final map at each eval frame's *estimated* pose, so it
mixes two errors: the map's and the pose's. At our working resolutions a pose error of 1-2 cm at 2 m
shifts the image by about a pixel, which on a textured scene costs several dB by itself. Refining
each eval pose on the sharp ground truth (test-time pose optimisation, as deblurring NeRF/GS papers
evaluate when poses are not exact) leaves the map's own error: `psnr_pose_refined` and
`ssim_pose_refined`, at the working resolution (the map rendered there, the ground truth area-averaged
to 1/s as the SLAM input was), beside `psnr_working` (the protocol's full-size render area-averaged).
Compare the two only with render.scale_eps2d on: without it the full-size render shrank the footprints
and scored 0.3-2 dB under the working-resolution one, which earlier sessions read as a pose error
(docs/results-log.md section 1, forty-sixth session). It is a diagnostic, not the headline number: the
optimiser picks the best-fitting view, so it is an upper bound on what the map shows.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from motiongs import lie
from motiongs.data.sequence import load_sharp_image
from motiongs.data.tum import read_tum
from motiongs.errors import DataError
from motiongs.eval.image_metrics import psnr_per_image, ssim_per_image
from motiongs.eval.protocol import frame_rows, run_config, to_working_resolution
from motiongs.slam.config import RenderConfig


@dataclass
class PoseRefineConfig:
    iters: int = 100
    lr_rot: float = 0.003  # the tracker's learning rates (MonoGS)
    lr_trans: float = 0.001


def refine_pose(render_fn, viewmat: torch.Tensor, target: torch.Tensor, cfg: PoseRefineConfig) -> torch.Tensor:
    """World-to-camera ``viewmat`` [4, 4] (host) refined so that ``render_fn(viewmat) -> [H, W, 3]``
    matches ``target`` [H, W, 3] in L1; returns the refined viewmat (detached)."""
    rho = torch.zeros(3, dtype=viewmat.dtype, requires_grad=True)
    omega = torch.zeros(3, dtype=viewmat.dtype, requires_grad=True)
    opt = torch.optim.Adam([{"params": [rho], "lr": cfg.lr_trans}, {"params": [omega], "lr": cfg.lr_rot}])
    for _ in range(cfg.iters):
        opt.zero_grad(set_to_none=True)
        loss = (render_fn(lie.apply_delta(viewmat, torch.cat([rho, omega]))) - target).abs().mean()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return lie.apply_delta(viewmat, torch.cat([rho, omega]))


class MapRenderer:
    """A map rendered at a world-to-camera viewmat [4, 4] (host or device) at 1/``downscale`` of ``calib``'s
    resolution, with the rasterizer's low-pass ``eps2d`` px^2: (image [H, W, 3], alpha [H, W]) on the map's
    device. `of_run` takes a run's rasterizer settings instead, its low-pass scaled to this resolution."""

    def __init__(self, gmap, calib, downscale: int = 1, eps2d: float = RenderConfig.eps2d):
        s = max(1, int(downscale))
        self.width, self.height = max(1, calib.width // s), max(1, calib.height // s)
        K = torch.from_numpy(calib.K).float().clone()
        K[0] *= self.width / calib.width
        K[1] *= self.height / calib.height
        self.K = K.to(gmap.device)[None]  # [1, 3, 3]
        self.args = [a.detach() for a in gmap.render_args()]
        self.raster = {"eps2d": eps2d}  # keyword arguments of the rasterizer

    @classmethod
    def of_run(cls, gmap, calib, downscale: int, cfg) -> MapRenderer:
        """The map of a run made under ``cfg``, rendered at 1/``downscale`` of ``calib``'s resolution with the
        run's rasterizer settings (`exposure.raster_kwargs`) at this size's scale over the run's working
        resolution (1/cfg.system.downscale): the one home of that scale for the eval-side renders."""
        from motiongs.slam.exposure import full_size_scale, raster_kwargs

        r = cls(gmap, calib, downscale)
        r.raster = raster_kwargs(cfg, full_size_scale(cfg, calib.width, r.width))
        return r

    def __call__(self, viewmat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        from motiongs.render import rasterization

        v = viewmat.to(device=self.K.device, dtype=torch.float32)[None]
        img, alpha, _ = rasterization(*self.args, v, self.K, self.width, self.height, **self.raster)
        return img[0, ..., :3], alpha[0, ..., 0]


def psnr_of(img: torch.Tensor, gt: torch.Tensor) -> float:
    """PSNR of a render [H, W, 3] (clamped to [0, 1]) against ``gt`` [H, W, 3], in float64 on the host."""
    return float(psnr_per_image(img.clamp(0, 1).double().cpu(), gt.double().cpu())[0])


def viewmat_at(traj, row: int) -> torch.Tensor:
    """World-to-camera [4, 4] float64 of a camera-to-world trajectory's row."""
    return torch.linalg.inv(torch.from_numpy(traj.c2w[row]).double())


def pose_refined_metrics(run_dir: str | Path, seq, frames: list[int], downscale: int, device: torch.device,
                         cfg: PoseRefineConfig | None = None) -> dict:
    """{psnr_pose_refined, ssim_pose_refined, pose_refine_iters} over ``frames`` (those with a sharp ground
    truth and a pose in RUN/trajectory.txt), at 1/``downscale`` of the sequence's resolution."""
    from motiongs.gaussians import GaussianMap

    cfg = cfg or PoseRefineConfig()
    run_dir = Path(run_dir)
    gmap = GaussianMap.load_ply(run_dir / "map.ply", device=device)
    if len(gmap) == 0:
        raise DataError(run_dir / "map.ply", "map has no Gaussians")
    est = read_tum(run_dir / "trajectory.txt")
    s = max(1, int(downscale))
    renderer = MapRenderer.of_run(gmap, seq.calib, s, run_config(run_dir))

    def render_fn(viewmat):  # [4, 4] host -> [H, W, 3] on device
        return renderer(viewmat)[0]

    traj_rows = frame_rows(est, seq)
    rows = []
    for i in frames:
        f = seq.frames[i]
        if f.sharp_path is None or traj_rows[i] < 0:
            continue
        gt = to_working_resolution(load_sharp_image(seq, f), s)
        gt = torch.from_numpy(np.ascontiguousarray(gt)).float().to(device)
        refined = refine_pose(render_fn, viewmat_at(est, traj_rows[i]), gt, cfg)
        with torch.no_grad():
            img = render_fn(refined).clamp(0, 1).double().cpu()
        gt64 = gt.double().cpu()
        rows.append((float(psnr_per_image(img, gt64)[0]), float(ssim_per_image(img, gt64)[0])))
    if not rows:
        return {}
    psnr, ssim = (float(v) for v in np.mean(rows, axis=0))
    return {"psnr_pose_refined": psnr, "ssim_pose_refined": ssim, "pose_refine_iters": cfg.iters}
