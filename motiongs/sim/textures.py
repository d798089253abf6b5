"""Procedural textures for the simulator's rooms, and their mip pyramid for the ray caster.

Every texture is float32 [S, S, 3] linear albedo, tileable (periodic noise, integer periods) so that
world-scale texture coordinates can repeat it without seams, and rich in high-frequency detail so
that direct tracking has gradients to work with. Randomness comes only from the numpy Generator
passed in, so a scene is the same on every machine.
"""

from __future__ import annotations

import colorsys

import numpy as np

ALBEDO_MIN, ALBEDO_MAX = 0.03, 0.85  # keep clear of black (log-intensity events) and of saturation


def palette(rng: np.random.Generator, n: int, sat=(0.1, 0.6), val=(0.4, 0.9)) -> np.ndarray:  # [n, 3]
    """n random colours, drawn in HSV (perceptual) and converted to linear RGB (sRGB curve ~ 2.2)."""
    cols = [colorsys.hsv_to_rgb(rng.random(), rng.uniform(*sat), rng.uniform(*val)) for _ in range(n)]
    return np.asarray(cols, dtype=np.float64) ** 2.2


def value_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:  # [S, S] in [0, 1]
    """Periodic value noise: a random cells x cells lattice, smoothstep-interpolated with wrap."""
    lattice = rng.random((cells, cells))
    x = np.arange(size) * cells / size
    i0 = np.floor(x).astype(int)
    f = x - i0
    f = f * f * (3 - 2 * f)
    i0 %= cells
    i1 = (i0 + 1) % cells
    rows = lattice[i0] * (1 - f)[:, None] + lattice[i1] * f[:, None]  # interpolate along rows
    return rows[:, i0] * (1 - f)[None, :] + rows[:, i1] * f[None, :]


def fbm(rng: np.random.Generator, size: int, cells: int = 4, octaves: int = 5, gain: float = 0.55) -> np.ndarray:
    """Fractal sum of periodic value noise, normalised to [0, 1]."""
    out = np.zeros((size, size))
    amp = 1.0
    for _ in range(octaves):
        if cells > size:
            break
        out += amp * value_noise(rng, size, cells)
        amp *= gain
        cells *= 2
    out -= out.min()
    return out / max(out.max(), 1e-9)


def _grid(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Texel-centre coordinates (u along columns, v along rows) in [0, 1)."""
    c = (np.arange(size) + 0.5) / size
    return np.meshgrid(c, c, indexing="xy")


def _mix(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    return a[None, None, :] * (1 - w[..., None]) + b[None, None, :] * w[..., None]


def _grain(rng, size, img, amount=0.06):
    """Multiplicative fine noise: surfaces are never perfectly flat in colour."""
    return img * (1 - amount + 2 * amount * fbm(rng, size, cells=32, octaves=3)[..., None])


def noise_tex(rng, size):
    c = palette(rng, 2)
    return _grain(rng, size, _mix(c[0], c[1], fbm(rng, size, cells=rng.choice([4, 8]))))


def checker_tex(rng, size):
    n = int(rng.choice([4, 8, 16]))
    u, v = _grid(size)
    w = ((np.floor(u * n) + np.floor(v * n)) % 2).astype(np.float64)
    c = palette(rng, 2)
    return _grain(rng, size, _mix(c[0], c[1], w))


def stripes_tex(rng, size):
    n = int(rng.choice([6, 8, 12, 16]))
    u, v = _grid(size)
    colours = palette(rng, int(rng.integers(2, 5)))
    coord = u if rng.random() < 0.5 else (u + v) % 1.0  # vertical or diagonal, both periodic
    band = np.floor(coord * n).astype(int) % len(colours)
    return _grain(rng, size, colours[band])


def tiles_tex(rng, size):
    n = int(rng.choice([4, 6, 8]))
    u, v = _grid(size)
    base = palette(rng, 1)[0]
    jitter = 0.8 + 0.4 * rng.random((n, n))  # per-tile brightness
    iu, iv = np.floor(u * n).astype(int), np.floor(v * n).astype(int)
    img = base[None, None, :] * jitter[iv, iu][..., None]
    fu, fv = (u * n) % 1.0, (v * n) % 1.0
    grout = (np.minimum(fu, 1 - fu) < 0.05) | (np.minimum(fv, 1 - fv) < 0.05)
    img[grout] = np.minimum(base * 1.7, ALBEDO_MAX)
    return _grain(rng, size, img, 0.1)


def bricks_tex(rng, size):
    rows = int(rng.choice([8, 12]))
    cols = rows // 2
    u, v = _grid(size)
    r = np.floor(v * rows).astype(int)
    uu = (u * cols + 0.5 * (r % 2)) % cols
    c = np.floor(uu).astype(int)
    tone = 0.8 + 0.4 * rng.random((rows, cols))
    base = palette(rng, 1, sat=(0.4, 0.7), val=(0.4, 0.7))[0]
    img = base[None, None, :] * tone[r, c][..., None]
    fu, fv = uu % 1.0, (v * rows) % 1.0
    mortar = (np.minimum(fu, 1 - fu) < 0.04) | (np.minimum(fv, 1 - fv) < 0.08)
    img[mortar] = np.minimum(base * 1.6, ALBEDO_MAX)
    return _grain(rng, size, img, 0.1)


def wood_tex(rng, size):
    planks = int(rng.choice([4, 6, 8]))
    u, v = _grid(size)
    p = np.floor(v * planks).astype(int)
    warp = fbm(rng, size, cells=4, octaves=4)
    rings = 0.5 + 0.5 * np.sin(2 * np.pi * (int(rng.integers(3, 7)) * u + 2.0 * warp + p[:, :1] * 0.37))
    dark = palette(rng, 1, sat=(0.5, 0.7), val=(0.4, 0.5))[0]
    light = palette(rng, 1, sat=(0.4, 0.6), val=(0.55, 0.7))[0]
    img = _mix(dark, light, rings) * (0.85 + 0.3 * rng.random(planks))[p][..., None]
    seam = np.minimum((v * planks) % 1.0, 1 - (v * planks) % 1.0) < 0.02
    img[seam] *= 0.6
    return _grain(rng, size, img, 0.1)


def poster_tex(rng, size):
    """A framed picture of random shapes; its border is uniform so the wrap filter has no seam."""
    u, v = _grid(size)
    img = _mix(palette(rng, 1)[0], palette(rng, 1)[0], fbm(rng, size, cells=2, octaves=2) * 0.5)
    for _ in range(int(rng.integers(6, 14))):
        col = palette(rng, 1, sat=(0.3, 1.0), val=(0.1, 1.0))[0]
        cx, cy, r = rng.uniform(0.15, 0.85), rng.uniform(0.15, 0.85), rng.uniform(0.04, 0.25)
        kind = rng.integers(0, 4)
        if kind == 0:
            mask = (u - cx) ** 2 + (v - cy) ** 2 < r * r
        elif kind == 1:
            mask = (np.abs(u - cx) < r) & (np.abs(v - cy) < r * rng.uniform(0.3, 1.0))
        elif kind == 2:  # triangle
            mask = (v - cy < r) & (v - cy > -r + 2 * np.abs(u - cx))
        else:  # text-like bars
            mask = (np.abs(v - cy) < 0.015) & (np.abs(u - cx) < r) & ((u * 60).astype(int) % 3 != 0)
        img[mask] = col
    frame = (u < 0.05) | (u > 0.95) | (v < 0.05) | (v > 0.95)
    img[frame] = palette(rng, 1, sat=(0, 0.2), val=(0.1, 0.9))[0]
    return _grain(rng, size, img, 0.05)


def carpet_tex(rng, size):
    c = palette(rng, 2, sat=(0.3, 0.7))
    w = (fbm(rng, size, cells=16, octaves=3) > 0.5).astype(np.float64) * 0.7 + 0.3 * fbm(rng, size, cells=64, octaves=2)
    return _mix(c[0], c[1], w)


KINDS = {
    "noise": noise_tex, "checker": checker_tex, "stripes": stripes_tex, "tiles": tiles_tex,
    "bricks": bricks_tex, "wood": wood_tex, "poster": poster_tex, "carpet": carpet_tex,
}


def make_texture(kind: str, rng: np.random.Generator, size: int) -> np.ndarray:  # [S, S, 3] float32
    return np.clip(KINDS[kind](rng, size), ALBEDO_MIN, ALBEDO_MAX).astype(np.float32)


def mip_pyramid(textures: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stack textures [T, S, S, 3] and box-filter them down to 1 x 1.

    Returns (texels [sum_l T * S_l^2, 3], level_offset [L]): level l of texture t, texel (r, c) is
    ``texels[level_offset[l] + (t * S_l + r) * S_l + c]`` with S_l = S >> l.
    """
    level = np.stack(textures).astype(np.float32)  # [T, S, S, 3]
    size = level.shape[1]
    if size & (size - 1):
        raise ValueError(f"texture size must be a power of two, got {size}")
    chunks, offsets, n = [], [], 0
    while True:
        offsets.append(n)
        chunks.append(level.reshape(-1, 3))
        n += chunks[-1].shape[0]
        if level.shape[1] == 1:
            break
        t, s = level.shape[0], level.shape[1] // 2
        level = level.reshape(t, s, 2, s, 2, 3).mean(axis=(2, 4))
    return np.concatenate(chunks), np.asarray(offsets, dtype=np.int32)
