"""The tiny built-in sequence of the demo and the tests, generated on first use and then cached.

Cache folder: $MOTIONGS_CACHE, else ~/.cache/motiongs. The folder name encodes every parameter and a
fingerprint of the generator's source, so a cached sequence is never stale (an earlier hand-bumped
version number was once forgotten: a changed simulator kept the old key and a stale cache was read).
Each change of the generator therefore leaves the earlier folder behind; delete old ones freely.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
import os
import shutil
from pathlib import Path

from motiongs.errors import DataError
from motiongs.sim.generate import generate
from motiongs.sim.params import SimParams, params_to_dict, validate

# the code that decides what a generated sequence holds: the simulator package and what it calls to
# write it (the data package: sequence writer, images, trajectories; the event stream, the sub-frame
# rule, the ray caster). A change anywhere here names a new cache folder, harmless where it was inert.
GENERATOR_MODULES = ("motiongs.sim", "motiongs.data", "motiongs.blur", "motiongs.events.stream",
                     "motiongs.kernels.raycast")


@functools.cache
def generator_fingerprint() -> str:
    """sha1 over the source of GENERATOR_MODULES (a package: each of its .py files)."""
    h = hashlib.sha1()
    for name in GENERATOR_MODULES:
        origin = Path(importlib.util.find_spec(name).origin)
        files = sorted(origin.parent.glob("*.py")) if origin.name == "__init__.py" else [origin]
        for f in files:
            h.update(f"{name}/{f.name}\n".encode())
            h.update(f.read_bytes())
    return h.hexdigest()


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
        key = hashlib.sha1(json.dumps([generator_fingerprint(), params_to_dict(params)],
                                     sort_keys=True).encode()).hexdigest()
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
