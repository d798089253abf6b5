"""Handheld-like 6-DoF camera paths through a scene's free space, as smooth functions of time.

Positions follow a uniform cubic B-spline (C2, and inside the convex hull of its control points, so
inside the free box) through random control points about ``waypoint_spacing`` apart; the view
direction follows a second B-spline of look-at points, so rotation is as smooth as translation. Time
maps to arc length through a speed profile with smooth bursts ("aggressive segments"), and a
handheld shake (sums of sinusoids) is added on top. Poses are camera-to-world, OpenCV camera axes
(x right, y down, z forward), world z up.
"""

from __future__ import annotations

import numpy as np

from motiongs.errors import ConfigError
from motiongs.sim.params import TrajectoryParams
from motiongs.sim.scenes import Scene


def bspline(ctrl: np.ndarray, u: np.ndarray) -> np.ndarray:  # ctrl [n, 3], u [T] in [0, n-3] -> [T, 3]
    n = len(ctrl)
    i = np.clip(np.floor(u).astype(int), 0, n - 4)
    w = (u - i)[:, None]
    b0 = (1 - w) ** 3 / 6
    b1 = (3 * w**3 - 6 * w**2 + 4) / 6
    b2 = (-3 * w**3 + 3 * w**2 + 3 * w + 1) / 6
    b3 = w**3 / 6
    return b0 * ctrl[i] + b1 * ctrl[i + 1] + b2 * ctrl[i + 2] + b3 * ctrl[i + 3]


def so3_exp(w: np.ndarray) -> np.ndarray:  # [T, 3] axis-angle -> [T, 3, 3] (Rodrigues)
    theta = np.linalg.norm(w, axis=1)[:, None, None]
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    small = theta < 1e-8
    a = np.where(small, 1.0, np.sin(theta) / np.where(small, 1.0, theta))
    b = np.where(small, 0.5, (1 - np.cos(theta)) / np.where(small, 1.0, theta**2))
    return np.eye(3) + a * K + b * (K @ K)


def look_rotation(forward: np.ndarray) -> np.ndarray:  # [T, 3] -> [T, 3, 3] columns (x right, y down, z fwd)
    f = forward / np.linalg.norm(forward, axis=1, keepdims=True)
    r = np.cross(f, np.array([0.0, 0.0, 1.0]))
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    d = np.cross(f, r)
    return np.stack([r, d, f], axis=2)


class CameraPath:
    """``c2w(t)``: smooth camera-to-world poses for t in [0, duration] seconds."""

    def __init__(self, scene: Scene, params: TrajectoryParams, duration: float, rng: np.random.Generator):
        self.params = params
        self.duration = duration
        p = params
        margin = np.array([p.wall_margin, p.wall_margin])
        z_hi = min(p.height_range[1], float(scene.room_hi[2]) - 0.4)
        self.free_lo = np.array([*(scene.room_lo[:2] + margin), p.height_range[0]])
        self.free_hi = np.array([*(scene.room_hi[:2] - margin), max(z_hi, p.height_range[0] + 0.05)])
        if np.any(self.free_hi[:2] <= self.free_lo[:2]):
            size = " x ".join(f"{v:.1f}" for v in scene.room_hi[:2])
            raise ConfigError(f"trajectory.wall_margin {p.wall_margin} m leaves no free space in a {size} m room")
        # furniture reaching camera height is kept 0.35 m away from the path
        self.tall = [(lo - 0.35, hi + 0.35) for lo, hi in scene.obstacles if hi[2] > p.height_range[0] - 0.3]
        self.room_lo, self.room_hi = scene.room_lo, scene.room_hi

        self.t_grid = np.linspace(0.0, duration, max(int(duration * 1000), 2) + 1)
        self.speed = self._speed_profile(self.t_grid, rng)
        ds = 0.5 * (self.speed[1:] + self.speed[:-1]) * np.diff(self.t_grid)
        self.s_grid = np.concatenate([[0.0], np.cumsum(ds)])
        for _ in range(30):  # control points that keep clear of tall furniture
            ctrl = self._control_points(self.s_grid[-1], rng)
            u = np.linspace(0.0, len(ctrl) - 3, 200 * len(ctrl))
            pts = bspline(ctrl, u)
            if self._clear(pts):
                break
        self.ctrl = ctrl
        self.u_dense = u
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        self.s_dense = np.concatenate([[0.0], np.cumsum(seg)])
        self.look = self._look_directions(ctrl, rng)
        self.shake = [(rng.uniform(0.5, 1.5, (3, 3)) * p.shake_hz, rng.uniform(0, 2 * np.pi, (3, 3)),
                       rng.uniform(0.5, 1.0, (3, 3))) for _ in range(2)]  # rotation, translation

    def _speed_profile(self, t, rng) -> np.ndarray:
        p = self.params
        boost = np.zeros_like(t)
        # SLAM systems initialise on the first frames: bursts start after the first 2 s when they can
        lo = min(2.0 + 0.5 * p.aggressive_duration_s, 0.5 * self.duration)
        for _ in range(p.aggressive_segments):
            c = rng.uniform(lo, max(lo, 0.9 * self.duration))
            x = np.clip((t - c) / p.aggressive_duration_s, -0.5, 0.5)
            boost = np.maximum(boost, np.cos(np.pi * x) ** 2)
        speed = p.speed * (1 + (p.aggressive_gain - 1) * boost)
        if p.speed_change > 0:  # (drawn only when on: sequences without it keep their random draws)
            # one sine (two could cancel), its frequency within +-30 % of speed_change_hz, random phase
            freq, phase = rng.uniform(0.7, 1.3) * p.speed_change_hz, rng.uniform(0.0, 2 * np.pi)
            speed = speed * (1 + p.speed_change * np.sin(2 * np.pi * freq * t + phase))
        return speed

    def _clear(self, pts: np.ndarray) -> bool:
        return not any(np.any(np.all((pts > lo) & (pts < hi), axis=1)) for lo, hi in self.tall)

    def _control_points(self, length: float, rng) -> np.ndarray:
        p = self.params
        span = self.free_hi - self.free_lo
        pts = [self.free_lo + rng.random(3) * span]
        step = None
        # a B-spline is shorter than its control polygon: add points until its arc length suffices
        while len(pts) < 4 or self._arc_length(np.array(pts)) < length + 2 * p.waypoint_spacing:
            if len(pts) > 20 * (4 + length / p.waypoint_spacing):  # the walk cannot get anywhere
                raise ConfigError(f"trajectory: no path of {length:.1f} m fits the free space of this room")
            for tries in range(100):
                d = rng.normal(size=3)
                d[2] *= 0.3  # mostly horizontal, like a person walking
                d /= np.linalg.norm(d)
                cand = np.clip(pts[-1] + d * p.waypoint_spacing * rng.uniform(0.7, 1.3), self.free_lo, self.free_hi)
                turning_back = step is not None and np.dot(cand - pts[-1], step) < -0.2 * np.linalg.norm(step) ** 2
                moved = np.linalg.norm(cand - pts[-1]) > 0.2
                if (not turning_back or tries > 50) and moved and self._clear(cand[None]):
                    break
            step = cand - pts[-1]
            pts.append(cand)
        return np.array(pts)

    @staticmethod
    def _arc_length(ctrl: np.ndarray) -> float:
        if len(ctrl) < 4:
            return 0.0
        pts = bspline(ctrl, np.linspace(0.0, len(ctrl) - 3, 50 * len(ctrl)))
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())

    def _look_directions(self, ctrl: np.ndarray, rng) -> np.ndarray:  # [n, 3] -> [n, 3]
        """Headings as a random walk (yaw_step_deg per control point), preferring views with depth."""
        p = self.params
        yaw = rng.uniform(0, 2 * np.pi)
        out = []
        for c in ctrl:
            best, best_room = yaw, -1.0
            for _ in range(6):
                cand = yaw + np.deg2rad(rng.uniform(-p.yaw_step_deg, p.yaw_step_deg))
                room = self._distance_to_walls(c, cand)
                if room > best_room:
                    best, best_room = cand, room
                if room > 1.5:
                    break
            yaw = best
            pitch = np.deg2rad(rng.uniform(-p.pitch_range_deg, 0.5 * p.pitch_range_deg))
            d = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), np.sin(pitch)])
            out.append(p.look_distance * d)
        return np.array(out)

    def _distance_to_walls(self, c, yaw) -> float:
        d = np.array([np.cos(yaw), np.sin(yaw)])
        with np.errstate(divide="ignore"):
            t = np.where(d > 0, (self.room_hi[:2] - c[:2]) / d, (self.room_lo[:2] - c[:2]) / d)
        return float(np.min(np.where(np.abs(d) > 1e-9, t, np.inf)))

    def _sines(self, which: int, t: np.ndarray) -> np.ndarray:  # [T, 3] in [-1, 1]-ish
        freq, phase, amp = self.shake[which]
        arg = 2 * np.pi * freq[None] * t[:, None, None] + phase[None]  # [T, 3 axes, 3 sines]
        return (amp[None] * np.sin(arg)).sum(-1) / amp.sum(-1)[None]

    def c2w(self, t) -> np.ndarray:  # [T] seconds -> [T, 4, 4] float64
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        s = np.interp(t, self.t_grid, self.s_grid)
        u = np.interp(s, self.s_dense, self.u_dense)
        pos = bspline(self.ctrl, u)
        # the heading spline runs uniformly along the arc length, not at the position spline's u: u
        # races where control points bunch up (|dp/du| dips) and the heading swept with it (a cusp in
        # the rotation rate)
        v = s / self.s_dense[-1] * (len(self.look) - 3)
        R = look_rotation(bspline(self.look, v))
        R = R @ so3_exp(np.deg2rad(self.params.shake_deg) * self._sines(0, t))
        out = np.zeros((len(t), 4, 4))
        out[:, :3, :3] = R
        out[:, :3, 3] = pos + self.params.shake_m * self._sines(1, t)
        out[:, 3, 3] = 1.0
        return out
