"""Every knob of the simulator, as typed dataclasses; YAML files of configs/benchmark/ fill them.

Defaults follow the paper's EventReplica where it states a value (ESIM, balanced contrast threshold
0.2, monochrome events, long exposures with Poisson-Gaussian low-light noise) and ESIM / v2e
elsewhere. All of it goes into each sequence's meta.yaml, with the seed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import yaml

from motiongs.errors import ConfigError
from motiongs.slam.config import apply_mapping, apply_yaml


@dataclass
class SceneParams:
    name: str = "office"  # one of motiongs.sim.scenes.SCENES
    texture_size: int = 256  # texels per texture side (power of two)
    shadows: bool = True  # cast shadow rays to the lights
    ambient: float = 0.25  # ambient irradiance relative to a lamp's at 1 m


@dataclass
class TrajectoryParams:
    speed: float = 0.4  # mean translational speed, m/s
    waypoint_spacing: float = 0.8  # metres between spline control points
    yaw_step_deg: float = 25.0  # max change of heading between control points (rotation rate knob)
    pitch_range_deg: float = 20.0  # look up/down at most this much
    look_distance: float = 2.0  # metres to the look-at control points
    wall_margin: float = 0.9  # keep the camera this far inside the walls, metres
    height_range: tuple[float, float] = (1.1, 1.7)  # camera heights, metres
    shake_deg: float = 0.3  # handheld rotational shake, amplitude in degrees
    shake_m: float = 0.003  # handheld translational shake, metres
    shake_hz: float = 4.0  # typical shake frequency
    aggressive_segments: int = 1  # bursts of fast motion
    aggressive_gain: float = 2.5  # speed multiplier at the peak of a burst
    aggressive_duration_s: float = 1.0
    # a smooth change of speed from the first frame on, as a fraction of the speed: a sine of random phase
    # and a frequency within 30 % of speed_change_hz, so speed in [1 - a, 1 + a] x. 0: none, the speed only
    # changes in the bursts (none in the severe and harsh configs), and a constant speed is what a
    # constant-velocity prediction holds exactly (docs/results-log.md section 1, twenty-third session)
    speed_change: float = 0.0
    speed_change_hz: float = 0.8


@dataclass
class CameraParams:
    width: int = 320
    height: int = 240
    hfov_deg: float = 70.0  # horizontal field of view; fx = fy, principal point at the centre
    fps: float = 20.0
    exposure_s: float = 0.04  # exposure window per frame, centred on the frame timestamp
    min_subframes: int = 32  # sharp renders averaged per blurred frame, at least
    max_subframes: int = 400
    max_subframe_motion_px: float = 1.0  # more sub-frames until no pixel moves more than this
    supersample: int = 1  # n x n rays per pixel (anti-aliasing of geometry edges)
    target_mean: float = 0.35  # fixed exposure scale, set once from the first sharp frame's mean
    noise: bool = False  # Poisson-Gaussian sensor noise on the blurred frames
    full_well_e: float = 8000.0  # electrons at full scale, gain 1
    gain: float = 1.0  # analogue gain: low light = fewer photons, amplified
    read_noise_e: float = 3.0  # Gaussian read noise, electrons
    bit_depth: int = 16  # PNG bit depth (linear intensity)


@dataclass
class EventParams:
    threshold_pos: float = 0.2  # paper: balanced threshold 0.2
    threshold_neg: float = 0.2
    threshold_sigma: float = 0.02  # per-pixel threshold mismatch (std), fixed for the sequence
    threshold_min: float = 0.01  # ESIM's clamp
    refractory_s: float = 1e-4
    log_eps: float = 1e-3  # L = log(eps + Y)
    max_step_motion_px: float = 1.0  # renders between exposures so no pixel moves more than this
    noise_rate_hz: float = 0.0  # per-pixel rate of shot-noise events (v2e: about 5 Hz in the dark)
    format: str = "h5"  # events file: h5 | npz | txt


@dataclass
class SimParams:
    scene: SceneParams = field(default_factory=SceneParams)
    trajectory: TrajectoryParams = field(default_factory=TrajectoryParams)
    camera: CameraParams = field(default_factory=CameraParams)
    events: EventParams = field(default_factory=EventParams)
    seed: int = 0
    frames: int = 200
    gt_rate_hz: float = 200.0  # ground-truth poses on this grid, plus every frame's t, t_start, t_end


def validate(p: SimParams) -> SimParams:
    """Reject values the generator cannot honour, naming the key."""
    from motiongs.sim.scenes import SCENES

    checks = [
        (p.scene.name in SCENES, f"scene.name: unknown scene {p.scene.name!r} (known: {', '.join(SCENES)})"),
        (p.scene.texture_size >= 4 and p.scene.texture_size & (p.scene.texture_size - 1) == 0,
         "scene.texture_size: must be a power of two >= 4"),
        (p.frames >= 1, "frames: must be >= 1"),
        (p.camera.width >= 8 and p.camera.height >= 8, "camera.width/height: must be >= 8 pixels"),
        (0 < p.camera.hfov_deg < 170, "camera.hfov_deg: must be in (0, 170)"),
        (p.camera.fps > 0, "camera.fps: must be > 0"),
        (0 < p.camera.exposure_s <= 1.0 / p.camera.fps, "camera.exposure_s: must be in (0, 1/fps]"),
        (2 <= p.camera.min_subframes <= p.camera.max_subframes, "camera.min_subframes: must be in [2, max_subframes]"),
        (p.camera.max_subframe_motion_px > 0, "camera.max_subframe_motion_px: must be > 0"),
        (p.camera.supersample >= 1, "camera.supersample: must be >= 1"),
        (p.camera.bit_depth in (8, 16), "camera.bit_depth: must be 8 or 16"),
        (p.camera.gain > 0 and p.camera.full_well_e > 0, "camera.gain/full_well_e: must be > 0"),
        (p.events.threshold_pos > 0 and p.events.threshold_neg > 0, "events.threshold_pos/neg: must be > 0"),
        (p.events.threshold_min > 0, "events.threshold_min: must be > 0"),
        (p.events.refractory_s >= 0 and p.events.noise_rate_hz >= 0, "events.refractory_s/noise_rate_hz: must be >= 0"),
        (p.events.max_step_motion_px > 0, "events.max_step_motion_px: must be > 0"),
        (p.events.format in ("h5", "npz", "txt"), "events.format: must be h5, npz or txt"),
        (p.trajectory.speed > 0, "trajectory.speed: must be > 0"),
        (0 <= p.trajectory.speed_change < 1, "trajectory.speed_change: must be in [0, 1)"),
        (p.trajectory.speed_change_hz > 0, "trajectory.speed_change_hz: must be > 0"),
        (p.trajectory.waypoint_spacing > 0.05, "trajectory.waypoint_spacing: must be > 0.05 m"),
        (p.trajectory.height_range[0] < p.trajectory.height_range[1], "trajectory.height_range: must be increasing"),
        (p.gt_rate_hz > 0, "gt_rate_hz: must be > 0"),
    ]
    for ok, message in checks:
        if not ok:
            raise ConfigError(message)
    return p


def load_params(path: str | Path | None = None, overrides: dict | None = None) -> SimParams:
    """Defaults <- YAML chain (``inherit_from``, as the SLAM configs) <- overrides (nested dict)."""
    p = SimParams()
    if path is not None:
        apply_yaml(p, path)
    if overrides:
        apply_mapping(p, overrides, "command line")
    return validate(p)


def suite_sequences(suite: str | Path = "suite") -> list[tuple[str, Path]]:
    """(name, YAML) of each sequence of a suite list: a shipped one (``suite``, ``suite_severe``: files
    of configs/benchmark/) or a YAML file of one's own, whose sequences are YAMLs beside it."""
    own = Path(suite)
    shipped = Path(str(resources.files("motiongs.configs").joinpath("benchmark")))
    path = own if own.is_file() else shipped / f"{suite}.yaml"
    if not path.is_file():
        known = sorted(f.stem for f in shipped.glob("suite*.yaml"))
        raise ConfigError(f"suite {suite!r}: no such file, nor a shipped suite (known: {', '.join(known)})")
    try:
        names = (yaml.safe_load(path.read_text()) or {}).get("sequences", [])
    except (yaml.YAMLError, AttributeError):
        raise ConfigError(f"{path}: expected a mapping with a list 'sequences'") from None
    if not names or not isinstance(names, list):
        raise ConfigError(f"{path}: lists no sequences")
    out = []
    for n in map(str, names):
        cfg = next((c for c in (path.parent / f"{n}.yaml", shipped / f"{n}.yaml") if c.is_file()), None)
        if cfg is None:
            raise ConfigError(f"{path}: sequence {n!r} has no {n}.yaml beside the list or in configs/benchmark/")
        out.append((n, cfg))
    return out


def params_to_dict(p: SimParams) -> dict:
    def plain(v):
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return list(v) if isinstance(v, tuple) else v

    return plain(dataclasses.asdict(p))
