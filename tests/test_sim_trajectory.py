"""Camera paths: valid rotations, inside the free space, smooth, at the asked speed; scenes by name."""

import numpy as np
import pytest

from motiongs.errors import ConfigError
from motiongs.sim.params import SceneParams, SimParams, TrajectoryParams, validate
from motiongs.sim.scenes import SCENES, build_scene
from motiongs.sim.trajectory import CameraPath


def _seed(rng) -> int:
    import torch

    return int(torch.randint(0, 2**31, (), generator=rng))


@pytest.mark.parametrize("name", list(SCENES))
def test_path_in_free_space_and_valid(name, rng):
    seed = _seed(rng)
    scene = build_scene(SceneParams(name=name, texture_size=8), seed)
    params = TrajectoryParams(aggressive_segments=0, shake_m=0.0)
    path = CameraPath(scene, params, 6.0, np.random.default_rng(seed))
    t = np.linspace(0.0, 6.0, 3001)
    T = path.c2w(t)
    R, pos = T[:, :3, :3], T[:, :3, 3]
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.all(pos >= path.free_lo - 1e-9) and np.all(pos <= path.free_hi + 1e-9), f"seed {seed}"
    for lo, hi in path.tall:
        assert not np.any(np.all((pos > lo) & (pos < hi), axis=1)), f"seed {seed}: path crosses furniture"
    # at the asked speed (arc length of the spline; no shake, no bursts)
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) / np.diff(t)
    assert speed.mean() == pytest.approx(params.speed, rel=0.02)
    # smooth: no jumps in velocity or in rotation rate between 2 ms samples
    assert np.abs(np.diff(speed)).max() < 0.05
    rot_rate = _rotation_rate(path, t)
    assert rot_rate.max() < np.deg2rad(360) and np.abs(np.diff(rot_rate)).max() < np.deg2rad(10)
    # OpenCV camera: y (down) points roughly to -z of the world (z up)
    assert np.all(R[:, 2, 1] < 0)


def _rotation_rate(path, t):  # [T] -> [T-1] rad/s between samples
    R = path.c2w(t)[:, :3, :3]
    return np.arccos(np.clip((np.einsum("tij,tij->t", R[1:], R[:-1]) - 1) / 2, -1, 1)) / np.diff(t)


def test_heading_has_no_cusp_where_control_points_bunch():
    # kitchen, seed 12: where its position spline's control points bunch up the
    # heading (then driven by the position spline's parameter) swept 2.8 rad/s with a 0.28 rad/s jump
    # between 2 ms samples; the heading now runs along the arc length
    scene = build_scene(SceneParams(name="kitchen", texture_size=8), 12)
    path = CameraPath(scene, TrajectoryParams(aggressive_segments=0, shake_m=0.0), 6.0, np.random.default_rng(12))
    rate = _rotation_rate(path, np.linspace(0.0, 6.0, 3001))
    assert np.abs(np.diff(rate)).max() < np.deg2rad(2) and rate.max() < 1.0


def test_aggressive_segments_speed_up(rng):
    scene = build_scene(SceneParams(name="office", texture_size=8), 0)
    params = TrajectoryParams(aggressive_segments=1, aggressive_gain=3.0, shake_m=0.0)
    path = CameraPath(scene, params, 8.0, np.random.default_rng(_seed(rng)))
    t = np.linspace(0.0, 8.0, 4001)
    speed = np.linalg.norm(np.diff(path.c2w(t)[:, :3, 3], axis=0), axis=1) / np.diff(t)
    assert speed.max() == pytest.approx(3.0 * params.speed, rel=0.05)
    assert np.percentile(speed, 20) == pytest.approx(params.speed, rel=0.05)


def test_speed_changes_from_the_first_frame_when_asked(rng):
    """trajectory.speed_change: the speed varies within (1 -/+ a) x from t = 0 (no burst waits 2 s), so a
    constant-velocity prediction is wrong by the acceleration; 0 leaves the path as it was, draw for draw."""
    scene = build_scene(SceneParams(name="office", texture_size=8), 0)
    seed = _seed(rng)
    t = np.linspace(0.0, 2.0, 2001)

    def speed(**kw):
        path = CameraPath(scene, TrajectoryParams(aggressive_segments=0, shake_m=0.0, **kw), 4.0,
                          np.random.default_rng(seed))
        return path, np.linalg.norm(np.diff(path.c2w(t)[:, :3, 3], axis=0), axis=1) / np.diff(t)

    plain, v0 = speed()
    _, v_off = speed(speed_change=0.0)
    assert np.array_equal(v0, v_off) and np.ptp(v0) < 0.02 * v0.mean()  # constant speed before a burst
    changed, v = speed(speed_change=0.5)
    base = plain.params.speed
    assert v.max() <= 1.5 * base * 1.02 and v.min() >= 0.5 * base * 0.98
    # within the first 0.6 s (12 frames at 20 fps) a sine of at most 1.04 Hz spans at least 1 - cos(0.34 pi)
    assert np.ptp(v[:600]) > 0.5 * 0.5 * base
    with pytest.raises(ConfigError, match="speed_change"):
        validate(SimParams(trajectory=TrajectoryParams(speed_change=1.0)))


def test_scenes_are_distinct_and_deterministic():
    meshes = {name: build_scene(SceneParams(name=name, texture_size=8), 7).mesh for name in SCENES}
    assert len(meshes) >= 5
    counts = {len(m.faces) for m in meshes.values()}
    assert len(counts) == len(meshes)  # different layouts
    again = build_scene(SceneParams(name="library", texture_size=8), 7).mesh
    assert np.array_equal(again.vertices, meshes["library"].vertices)
    assert np.array_equal(np.stack(again.textures), np.stack(meshes["library"].textures))
    other = build_scene(SceneParams(name="library", texture_size=8), 8).mesh
    assert other.vertices.shape != again.vertices.shape or not np.array_equal(other.vertices, again.vertices)
