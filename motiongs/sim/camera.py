"""The simulated frame camera: intrinsics, the adaptive exposure schedule, and sensor noise."""

from __future__ import annotations

import math

import numpy as np

from motiongs.data.types import Calibration
from motiongs.sim.params import CameraParams


def make_calibration(cam: CameraParams) -> Calibration:
    """Square pixels, principal point at the image centre, no distortion."""
    f = 0.5 * cam.width / math.tan(math.radians(cam.hfov_deg) / 2)
    return Calibration(fx=f, fy=f, cx=cam.width / 2, cy=cam.height / 2, width=cam.width, height=cam.height)


def pixel_motion(c2w: np.ndarray, calib: Calibration, depth: np.ndarray, ref_c2w: np.ndarray,
                 stride: int = 6) -> np.ndarray:
    """Largest image displacement of the scene seen in ``depth`` between consecutive poses.

    depth [H, W] z-depth at pose ref_c2w [4, 4]; c2w [T, 4, 4] -> [T-1] pixels: the maximum over a grid
    of back-projected points of |pi(T_{k+1}^-1 X) - pi(T_k^-1 X)|.
    """
    H, W = depth.shape
    ys, xs = np.mgrid[stride // 2:H:stride, stride // 2:W:stride]
    z = depth[ys, xs].reshape(-1).astype(np.float64)
    keep = z > 0
    u, v, z = xs.reshape(-1)[keep] + 0.5, ys.reshape(-1)[keep] + 0.5, z[keep]
    if len(z) == 0 or len(c2w) < 2:
        return np.zeros(max(len(c2w) - 1, 0))
    cam = np.stack([(u - calib.cx) / calib.fx * z, (v - calib.cy) / calib.fy * z, z], 1)  # [N, 3]
    world = cam @ ref_c2w[:3, :3].T + ref_c2w[:3, 3]
    # into every camera: R^T (X - t)
    local = np.einsum("tji,tnj->tni", c2w[:, :3, :3], world[None] - c2w[:, None, :3, 3])  # [T, N, 3]
    front = np.all(local[..., 2] > 0.05, axis=0)
    if not front.any():
        return np.zeros(len(c2w) - 1)
    local = local[:, front]
    uv = np.stack([calib.fx * local[..., 0] / local[..., 2], calib.fy * local[..., 1] / local[..., 2]], -1)
    return np.linalg.norm(np.diff(uv, axis=0), axis=-1).max(axis=1)


def sensor_noise(image: np.ndarray, cam: CameraParams, rng: np.random.Generator) -> np.ndarray:
    """Poisson-Gaussian noise at gain g: electrons ~ Poisson(I Q / g) + N(0, read^2), I' = e g / Q.

    image [H, W, 3] linear in [0, 1] (after gain); Q = full-well electrons at gain 1. High gain (low
    light) means few photons, hence strong shot noise. Output clipped to [0, 1].
    """
    scale = cam.full_well_e / cam.gain  # electrons per unit intensity
    electrons = rng.poisson(np.clip(image, 0.0, 1.0).astype(np.float64) * scale)
    electrons = electrons + cam.read_noise_e * rng.standard_normal(image.shape)
    return np.clip(electrons / scale, 0.0, 1.0).astype(np.float32)
