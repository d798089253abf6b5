"""The tiny built-in sequence of the demo and the tests, generated on first use and then cached.

Cache folder: $MOTIONGS_CACHE, else ~/.cache/motiongs. The folder name encodes every parameter
(and a version that changes with the generator), so a cached sequence is never stale.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

from motiongs.errors import DataError
from motiongs.sim.generate import generate
from motiongs.sim.params import SimParams, params_to_dict, validate

DEMO_VERSION = 2  # bump when the generator's output changes


def cache_dir() -> Path:
    return Path(os.environ.get("MOTIONGS_CACHE") or Path.home() / ".cache" / "motiongs")


def demo_params(*, frames: int = 40, size: tuple[int, int] = (128, 96), seed: int = 0,
                scene: str = "office") -> SimParams:
    """Gentle handheld motion with a long exposure: clearly blurred, yet easy to track; small
    enough to generate in well under a minute on a 2-core CPU."""
    p = SimParams(seed=seed, frames=frames)
    p.scene.name = scene
    p.scene.texture_size = 128
    p.scene.shadows = False  # a third of the rays: the demo must be quick on a CPU
    p.camera.width, p.camera.height = size
    p.camera.exposure_s = 0.04  # about 3-4 px of blur at 128 x 96
    p.trajectory.speed = 0.6
    p.trajectory.yaw_step_deg = 35.0
    p.trajectory.aggressive_segments = 0
    p.gt_rate_hz = 100.0
    return validate(p)


def demo_sequence(root: str | Path | None = None, *, frames: int = 40, size: tuple[int, int] = (128, 96),
                  seed: int = 0, scene: str = "office", device: str = "cpu", progress=None) -> Path:
    """Path of the demo sequence, generating it first if ``root`` (default: in the cache) has none."""
    params = demo_params(frames=frames, size=size, seed=seed, scene=scene)
    if root is None:
        key = hashlib.sha1(json.dumps([DEMO_VERSION, params_to_dict(params)], sort_keys=True).encode()).hexdigest()
        root = cache_dir() / f"demo-{scene}-{size[0]}x{size[1]}-{frames}f-s{seed}-{key[:10]}"
    root = Path(root)
    if (root / "meta.yaml").is_file():
        return root
    if root.is_dir() and any(root.iterdir()):
        raise DataError(root, "folder exists and holds no sequence (no meta.yaml); not overwriting it")
    # generate beside the target and rename at the end: an interrupted run leaves no half sequence
    tmp = root.with_name(f"{root.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    generate(params, tmp, device=device, progress=progress, name=f"demo-{scene}")
    root.parent.mkdir(parents=True, exist_ok=True)
    if (root / "meta.yaml").is_file():  # a concurrent run finished first
        shutil.rmtree(tmp)
        return root
    try:
        if root.is_dir():
            root.rmdir()  # empty, checked above
        tmp.rename(root)
    except OSError:
        if not (root / "meta.yaml").is_file():  # not a concurrent run finishing first: a real error
            raise
        shutil.rmtree(tmp, ignore_errors=True)
    return root
