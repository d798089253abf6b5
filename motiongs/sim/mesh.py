"""Triangle-mesh building blocks for the simulator's rooms: quads, boxes, prisms, and furniture.

Geometry is built in a local frame (x along a wall, y away from it, z up) and placed by a rigid
transform; every face carries texture coordinates in texture repeats, so a surface's texture has a
fixed size in metres (``tile``) whatever the size of the surface.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from motiongs.sim.textures import make_texture


@dataclass
class MeshData:
    vertices: np.ndarray  # [V, 3] float32, metres
    faces: np.ndarray  # [F, 3] int32
    face_uv: np.ndarray  # [F, 3, 2] float32, texture repeats
    face_tex: np.ndarray  # [F] int32
    face_density: np.ndarray  # [F] float32, level-0 texels per metre
    textures: list  # T x [S, S, 3] float32 albedo
    texture_kinds: list  # T names


def yaw_matrix(quarter_turns: int) -> np.ndarray:  # [3, 3]
    c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][quarter_turns % 4]
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)


class MeshBuilder:
    def __init__(self, rng: np.random.Generator, texture_size: int):
        self.rng = rng
        self.texture_size = texture_size
        self.textures: list[np.ndarray] = []
        self.kinds: list[str] = []
        self._verts: list[np.ndarray] = []
        self._uvs: list[np.ndarray] = []
        self._tex: list[int] = []
        self.obstacles: list[tuple[np.ndarray, np.ndarray]] = []  # world AABBs (lo [3], hi [3])
        self._R = np.eye(3)
        self._t = np.zeros(3)

    def texture(self, kind: str) -> int:
        self.textures.append(make_texture(kind, self.rng, self.texture_size))
        self.kinds.append(kind)
        return len(self.textures) - 1

    @contextlib.contextmanager
    def placed(self, origin, quarter_turns: int = 0):
        """Build the enclosed geometry in a local frame rotated about z and moved to ``origin``."""
        saved = self._R, self._t
        self._t = saved[1] + saved[0] @ np.asarray(origin, dtype=np.float64)
        self._R = saved[0] @ yaw_matrix(quarter_turns)
        try:
            yield
        finally:
            self._R, self._t = saved

    def _world(self, p) -> np.ndarray:
        return self._t + self._R @ np.asarray(p, dtype=np.float64)

    def quad(self, p0, eu, ev, tex: int, tile: float | None = 0.5):
        """Parallelogram p0, p0+eu, p0+eu+ev, p0+ev. ``tile``: metres per texture repeat (with a
        random offset, so neighbouring surfaces do not line up); None maps the texture once."""
        p0, eu, ev = (np.asarray(a, dtype=np.float64) for a in (p0, eu, ev))
        if tile is None:
            su, sv, off = 1.0, 1.0, np.zeros(2)
        else:
            su, sv, off = np.linalg.norm(eu) / tile, np.linalg.norm(ev) / tile, self.rng.random(2)
        corners = [self._world(p) for p in (p0, p0 + eu, p0 + eu + ev, p0 + ev)]
        uv = [np.array(c) + off for c in ((0.0, 0.0), (su, 0.0), (su, sv), (0.0, sv))]
        for a, b, c in ((0, 1, 2), (0, 2, 3)):
            self._verts.append(np.stack([corners[a], corners[b], corners[c]]))
            self._uvs.append(np.stack([uv[a], uv[b], uv[c]]))
            self._tex.append(tex)

    def box(self, lo, hi, tex: int, tile: float | None = 0.5, bottom: bool = False, obstacle: bool = True):
        lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        dx, dy, dz = np.diag(hi - lo)
        if bottom:
            self.quad(lo, dx, dy, tex, tile)
        self.quad(lo + dz, dx, dy, tex, tile)  # top
        self.quad(lo, dx, dz, tex, tile)  # front (y = lo)
        self.quad(lo + dy, dx, dz, tex, tile)  # back
        self.quad(lo, dy, dz, tex, tile)  # left (x = lo)
        self.quad(lo + dx, dy, dz, tex, tile)
        if obstacle:
            self.add_obstacle(lo, hi)

    def add_obstacle(self, lo, hi):
        corners = np.array([self._world([x, y, z]) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])
        self.obstacles.append((corners.min(0), corners.max(0)))

    def prism(self, center, radius: float, z0: float, z1: float, tex: int, sides: int = 16,
              tile: float | None = 0.3, top_radius: float | None = None, obstacle: bool = True):
        """A vertical n-gon prism (cylinder, or a cone frustum with ``top_radius``) with a top cap."""
        cx, cy = center
        rt = radius if top_radius is None else top_radius
        a = np.linspace(0, 2 * np.pi, sides + 1)
        for i in range(sides):
            b0 = np.array([cx + radius * np.cos(a[i]), cy + radius * np.sin(a[i]), z0])
            b1 = np.array([cx + radius * np.cos(a[i + 1]), cy + radius * np.sin(a[i + 1]), z0])
            t0 = np.array([cx + rt * np.cos(a[i]), cy + rt * np.sin(a[i]), z1])
            self.quad(b0, b1 - b0, t0 - b0, tex, tile)  # near-planar for a frustum: fine
            if rt > 0:
                t1 = np.array([cx + rt * np.cos(a[i + 1]), cy + rt * np.sin(a[i + 1]), z1])
                c = np.array([cx, cy, z1])
                self._verts.append(np.stack([self._world(c), self._world(t0), self._world(t1)]))
                s = 1.0 if tile is None else 1.0 / tile
                self._uvs.append(np.stack([c[:2], t0[:2], t1[:2]]) * s)
                self._tex.append(tex)
        if obstacle:
            self.add_obstacle([cx - radius, cy - radius, z0], [cx + radius, cy + radius, z1])

    def build(self) -> MeshData:
        tri = np.stack(self._verts)  # [F, 3, 3]
        uv = np.stack(self._uvs)  # [F, 3, 2]
        area_w = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
        area_uv = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        density = self.texture_size * np.sqrt(area_uv / np.maximum(area_w, 1e-12))
        return MeshData(
            vertices=tri.reshape(-1, 3).astype(np.float32),
            faces=np.arange(3 * len(tri), dtype=np.int32).reshape(-1, 3),
            face_uv=uv.astype(np.float32),
            face_tex=np.asarray(self._tex, dtype=np.int32),
            face_density=density.astype(np.float32),
            textures=self.textures,
            texture_kinds=self.kinds,
        )


# ---------------------------------------------------------------------------------------------------
# furniture, in the local frame: footprint [0, w] x [0, d], the wall (if any) at y = 0, z up

def table(b: MeshBuilder, w, d, h, top: int, legs: int, leg=0.05):
    b.box([0, 0, h - 0.04], [w, d, h], top, tile=0.6, obstacle=False)
    for x, y in ((0, 0), (w - leg, 0), (0, d - leg), (w - leg, d - leg)):
        b.box([x, y, 0], [x + leg, y + leg, h - 0.04], legs, tile=0.3, obstacle=False)
    b.add_obstacle([0, 0, 0], [w, d, h])


def clutter(b: MeshBuilder, x0, y0, x1, y1, z, texs: list[int], n: int):
    """Small objects (boxes, cans, cones) standing on a surface at height z."""
    rng = b.rng
    for _ in range(n):
        s = rng.uniform(0.05, 0.18)
        x, y = rng.uniform(x0 + s, max(x1 - s, x0 + s)), rng.uniform(y0 + s, max(y1 - s, y0 + s))
        h = rng.uniform(0.05, 0.3)
        tex = int(rng.choice(texs))
        kind = rng.integers(0, 3)
        if kind == 0:
            b.box([x - s / 2, y - s / 2, z], [x + s / 2, y + s / 2, z + h], tex, tile=0.2, obstacle=False)
        else:
            b.prism((x, y), s / 2, z, z + h, tex, sides=12, tile=0.2, top_radius=None if kind == 1 else s / 6,
                    obstacle=False)


def shelf(b: MeshBuilder, w, d, h, wood: int, books: list[int], boards: int = 4):
    t = 0.02
    b.box([0, 0, 0], [w, t, h], wood, tile=0.8, obstacle=False)  # back panel
    b.box([0, 0, 0], [t, d, h], wood, tile=0.8, obstacle=False)
    b.box([w - t, 0, 0], [w, d, h], wood, tile=0.8, obstacle=False)
    gap = h / boards
    for i in range(boards + 1):
        z = min(i * gap, h - t)
        b.box([t, t, z], [w - t, d, z + t], wood, tile=0.8, obstacle=False)
        if i == boards:
            break
        x = t
        while True:  # a row of books of random size and colour
            bw = b.rng.uniform(0.02, 0.06)
            if x + bw > w - t or b.rng.random() < 0.04:
                break
            bh = b.rng.uniform(0.5, 0.9) * (gap - t)
            bd = b.rng.uniform(0.6, 0.95) * (d - t)
            b.box([x, t, z + t], [x + bw, t + bd, z + t + bh], int(b.rng.choice(books)), tile=0.25, obstacle=False)
            x += bw + (b.rng.uniform(0.05, 0.2) if b.rng.random() < 0.05 else 0.0)
    b.add_obstacle([0, 0, 0], [w, d, h])


def cabinet(b: MeshBuilder, w, d, h, body: int, door: int, doors: int = 2):
    b.box([0, 0, 0], [w, d, h], body, tile=0.6, obstacle=False)
    dw = w / doors
    for i in range(doors):  # door panels and handles proud of the front face
        b.box([i * dw + 0.02, d, 0.05], [(i + 1) * dw - 0.02, d + 0.015, h - 0.03], door, tile=0.5, obstacle=False)
        hx = (i + 0.8) * dw if i % 2 == 0 else (i + 0.2) * dw
        b.box([hx - 0.01, d + 0.015, h * 0.5], [hx + 0.01, d + 0.04, h * 0.5 + 0.12], body, tile=0.1, obstacle=False)
    b.add_obstacle([0, 0, 0], [w, d + 0.04, h])


def sofa(b: MeshBuilder, w, d, fabric: int, cushion: int):
    b.box([0, 0, 0], [w, d, 0.42], fabric, tile=0.4, obstacle=False)
    b.box([0, 0, 0.42], [w, 0.22, 0.85], fabric, tile=0.4, obstacle=False)
    for x in (0.0, w - 0.18):
        b.box([x, 0.22, 0.42], [x + 0.18, d, 0.62], fabric, tile=0.4, obstacle=False)
    n = max(1, int((w - 0.36) // 0.6))
    cw = (w - 0.36) / n
    for i in range(n):
        b.box([0.18 + i * cw + 0.02, 0.25, 0.42], [0.18 + (i + 1) * cw - 0.02, 0.45, 0.78], cushion, tile=None,
              obstacle=False)
    b.add_obstacle([0, 0, 0], [w, d, 0.85])


def bed(b: MeshBuilder, w, d, frame: int, sheet: int, pillow: int):
    b.box([0, 0, 0], [w, d, 0.3], frame, tile=0.6, obstacle=False)
    b.box([0.03, 0.05, 0.3], [w - 0.03, d - 0.03, 0.5], sheet, tile=0.8, obstacle=False)
    b.box([0, 0, 0], [w, 0.06, 1.0], frame, tile=0.6, obstacle=False)  # headboard against the wall
    for x in (0.1, w / 2 + 0.05):
        b.box([x, 0.1, 0.5], [x + w / 2 - 0.15, 0.45, 0.62], pillow, tile=None, obstacle=False)
    b.add_obstacle([0, 0, 0], [w, d, 1.0])


def chair(b: MeshBuilder, tex: int):
    s = 0.45
    b.box([0, 0, 0.42], [s, s, 0.46], tex, tile=0.3, obstacle=False)
    b.box([0, 0, 0.46], [s, 0.04, 0.9], tex, tile=0.3, obstacle=False)
    for x, y in ((0, 0), (s - 0.04, 0), (0, s - 0.04), (s - 0.04, s - 0.04)):
        b.box([x, y, 0], [x + 0.04, y + 0.04, 0.42], tex, tile=0.3, obstacle=False)
    b.add_obstacle([0, 0, 0], [s, s, 0.9])


def plant(b: MeshBuilder, pot: int, leaves: int):
    b.prism((0.15, 0.15), 0.12, 0.0, 0.3, pot, sides=12, top_radius=0.15)
    for _ in range(6):
        x, y, z = b.rng.uniform(0.02, 0.2), b.rng.uniform(0.02, 0.2), b.rng.uniform(0.3, 0.8)
        s = b.rng.uniform(0.08, 0.16)
        b.box([x, y, z], [x + s, y + s, z + s], leaves, tile=0.2, obstacle=False)
    b.add_obstacle([0, 0, 0], [0.3, 0.3, 1.0])
