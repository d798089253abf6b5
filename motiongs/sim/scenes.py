"""The simulator's indoor scenes: rooms of textured triangle meshes, in metres, built from a seed.

World frame: z up, floor at z = 0, the room spans [0, W] x [0, D] x [0, H]. Each scene recipe picks a
room size, surface textures, furniture and lights from its Generator; the same (name, seed) gives the
same scene everywhere. Tall furniture stands against the walls, so the camera's free space (the room
shrunk by the trajectory's wall margin, above low furniture) stays clear.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motiongs.errors import ConfigError
from motiongs.sim import mesh as m
from motiongs.sim.mesh import MeshBuilder, MeshData
from motiongs.sim.params import SceneParams


@dataclass
class Scene:
    name: str
    seed: int
    mesh: MeshData
    light_pos: np.ndarray  # [NL, 3] world
    light_power: np.ndarray  # [NL] irradiance at 1 m
    ambient: float
    room_lo: np.ndarray  # [3]
    room_hi: np.ndarray  # [3]
    obstacles: list  # (lo [3], hi [3]) world AABBs of furniture

    def summary(self) -> dict:
        return {
            "name": self.name, "seed": self.seed, "triangles": int(len(self.mesh.faces)),
            "textures": list(self.mesh.texture_kinds), "room_size_m": [round(float(v), 3) for v in self.room_hi],
            "lights": int(len(self.light_pos)),
        }


class Room:
    """A room being furnished: the builder plus the floor plan used to place furniture."""

    def __init__(self, b: MeshBuilder, size, walls: list[str], floor: list[str], ceiling: list[str]):
        rng = b.rng
        self.b = b
        self.W, self.D, self.H = (rng.uniform(*r) for r in size)
        W, D, H = self.W, self.D, self.H
        wall_tex = [b.texture(str(rng.choice(walls))) for _ in range(2)]
        for i, (p0, eu) in enumerate((([0, 0, 0], [W, 0, 0]), ([W, 0, 0], [0, D, 0]), ([W, D, 0], [-W, 0, 0]),
                                      ([0, D, 0], [0, -D, 0]))):
            b.quad(p0, eu, [0, 0, H], wall_tex[i % 2], tile=rng.uniform(0.6, 1.2))
        b.quad([0, 0, 0], [W, 0, 0], [0, D, 0], b.texture(str(rng.choice(floor))), tile=rng.uniform(0.6, 1.2))
        b.quad([0, 0, H], [W, 0, 0], [0, D, 0], b.texture(str(rng.choice(ceiling))), tile=rng.uniform(0.8, 1.5))
        self.footprints: list[tuple[np.ndarray, np.ndarray]] = []  # 2D (lo, hi) of placed items

    def _free(self, lo, hi, clearance) -> bool:
        if lo[0] < -1e-9 or lo[1] < -1e-9 or hi[0] > self.W + 1e-9 or hi[1] > self.D + 1e-9:
            return False
        return all(np.any(lo >= q_hi + clearance) or np.any(hi <= q_lo - clearance) for q_lo, q_hi in self.footprints)

    def place(self, w, d, *, wall: bool, clearance=0.15, tries=60):
        """A pose (origin, quarter_turns) for a w x d footprint: against a random wall (the local
        y = 0 side on the wall) or free-standing; None when the floor plan has no room left."""
        rng = self.b.rng
        for _ in range(tries):
            if wall:
                side = int(rng.integers(0, 4))
                length = (self.W, self.D)[side % 2]
                if w > length - 0.1:
                    continue
                s = rng.uniform(0.05, length - w - 0.05)
                W, D = self.W, self.D
                origin = [(s, 0.02, 0), (W - 0.02, s, 0), (W - s, D - 0.02, 0), (0.02, D - s, 0)][side]
                turns = side
            else:
                turns = int(rng.integers(0, 4))
                origin = (rng.uniform(0.6, self.W - 0.6), rng.uniform(0.6, self.D - 0.6), 0)
            R = m.yaw_matrix(turns)[:2, :2]
            corners = np.array([R @ [x, y] for x in (0, w) for y in (0, d)]) + np.asarray(origin[:2])
            lo, hi = corners.min(0), corners.max(0)
            if self._free(lo, hi, clearance):
                self.footprints.append((lo, hi))
                return origin, turns
        return None

    def add(self, w, d, build, *, wall: bool, clearance=0.15) -> bool:
        pose = self.place(w, d, wall=wall, clearance=clearance)
        if pose is None:
            return False
        with self.b.placed(*pose):
            build()
        return True

    def posters(self, n: int):
        """Framed pictures on the walls, 1 cm proud of them, between 1.0 m and the ceiling."""
        b, rng = self.b, self.b.rng
        for _ in range(n):
            side = int(rng.integers(0, 4))
            length = (self.W, self.D)[side % 2]
            pw, ph = rng.uniform(0.4, 1.2), rng.uniform(0.4, 1.0)
            s, z = rng.uniform(0.1, length - pw - 0.1), rng.uniform(1.0, self.H - ph - 0.15)
            origin = [(s, 0.0, 0), (self.W, s, 0), (self.W - s, self.D, 0), (0.0, self.D - s, 0)][side]
            with b.placed(origin, side):
                b.quad([0, 0.01, z], [pw, 0, 0], [0, 0, ph], b.texture("poster"), tile=None)

    def lights(self, n: int, power: float) -> tuple[np.ndarray, np.ndarray]:
        rng = self.b.rng
        pos = np.array([[rng.uniform(0.2, 0.8) * self.W, rng.uniform(0.2, 0.8) * self.D, self.H - 0.3]
                        for _ in range(n)])
        return pos, np.full(n, power / n)


# ---------------------------------------------------------------------------------------------------
# recipes: (room, builder, rng) -> lights

def _office(r: Room, b: MeshBuilder, rng):
    wood, metal, dark = b.texture("wood"), b.texture("noise"), b.texture("noise")
    books = [b.texture(k) for k in ("stripes", "checker", "noise")]
    things = [b.texture(k) for k in ("checker", "stripes", "poster")]
    for _ in range(int(rng.integers(2, 4))):
        def desk():
            m.table(b, 1.4, 0.7, 0.74, wood, metal)
            b.box([0.45, 0.45, 0.74], [0.95, 0.48, 1.06], dark, tile=None, obstacle=False)  # monitor
            m.clutter(b, 0.05, 0.05, 1.35, 0.4, 0.74, things, 4)
        r.add(1.4, 0.7, desk, wall=bool(rng.random() < 0.5))
    for _ in range(int(rng.integers(2, 5))):
        r.add(0.45, 0.45, lambda: m.chair(b, metal), wall=False, clearance=0.05)
    for _ in range(int(rng.integers(1, 3))):
        r.add(1.0, 0.35, lambda: m.shelf(b, 1.0, 0.35, 1.9, wood, books), wall=True)
    r.add(0.9, 0.5, lambda: m.cabinet(b, 0.9, 0.5, 1.1, metal, b.texture("tiles")), wall=True)
    r.add(0.3, 0.3, lambda: m.plant(b, dark, b.texture("carpet")), wall=True, clearance=0.05)
    r.posters(int(rng.integers(3, 7)))
    return r.lights(2, 4.0)


def _living(r: Room, b: MeshBuilder, rng):
    fabric, cushion, wood = b.texture("carpet"), b.texture("checker"), b.texture("wood")
    r.add(2.0, 0.9, lambda: m.sofa(b, 2.0, 0.9, fabric, cushion), wall=True)
    def coffee():
        m.table(b, 1.0, 0.6, 0.45, wood, wood)
        m.clutter(b, 0.05, 0.05, 0.95, 0.55, 0.45, [b.texture("poster"), cushion], 4)
    r.add(1.0, 0.6, coffee, wall=False)
    def tv():
        m.cabinet(b, 1.6, 0.45, 0.5, wood, b.texture("stripes"), doors=3)
        b.box([0.2, 0.15, 0.5], [1.4, 0.2, 1.2], b.texture("poster"), tile=None, obstacle=False)
    r.add(1.6, 0.5, tv, wall=True)
    r.add(1.0, 0.35, lambda: m.shelf(b, 1.0, 0.35, 1.8, wood, [cushion, fabric, b.texture("stripes")]), wall=True)
    b.box([r.W * 0.3, r.D * 0.3, 0.0], [r.W * 0.7, r.D * 0.7, 0.01], b.texture("poster"), tile=None, obstacle=False)
    for _ in range(2):
        r.add(0.3, 0.3, lambda: m.plant(b, wood, b.texture("noise")), wall=True, clearance=0.05)
    r.posters(int(rng.integers(3, 6)))
    return r.lights(int(rng.integers(1, 3)), 4.0)


def _bedroom(r: Room, b: MeshBuilder, rng):
    wood, sheet, pillow = b.texture("wood"), b.texture("checker"), b.texture("stripes")
    r.add(1.6, 2.0, lambda: m.bed(b, 1.6, 2.0, wood, sheet, pillow), wall=True)
    for _ in range(2):
        def stand():
            m.cabinet(b, 0.45, 0.4, 0.55, wood, b.texture("tiles"), doors=1)
            m.clutter(b, 0.02, 0.02, 0.43, 0.38, 0.55, [pillow, sheet], 2)
        r.add(0.45, 0.45, stand, wall=True, clearance=0.05)
    r.add(1.2, 0.6, lambda: m.cabinet(b, 1.2, 0.6, 2.0, wood, b.texture("noise")), wall=True)
    r.add(1.1, 0.55, lambda: m.table(b, 1.1, 0.55, 0.74, wood, wood), wall=True)
    b.box([r.W * 0.25, r.D * 0.35, 0.0], [r.W * 0.65, r.D * 0.75, 0.01], b.texture("carpet"), tile=0.7,
          obstacle=False)
    r.posters(int(rng.integers(2, 5)))
    return r.lights(1, 3.5)


def _kitchen(r: Room, b: MeshBuilder, rng):
    body, door, top = b.texture("noise"), b.texture("stripes"), b.texture("tiles")
    things = [b.texture(k) for k in ("checker", "poster", "noise")]
    for _ in range(int(rng.integers(3, 6))):
        def counter():
            m.cabinet(b, 1.2, 0.6, 0.88, body, door)
            b.box([0, 0, 0.88], [1.2, 0.64, 0.92], top, tile=0.4, obstacle=False)
            m.clutter(b, 0.05, 0.1, 1.15, 0.55, 0.92, things, 3)
        r.add(1.2, 0.64, counter, wall=True, clearance=0.0)
    r.add(0.8, 0.7, lambda: m.cabinet(b, 0.8, 0.7, 1.9, b.texture("noise"), b.texture("checker"), doors=1),
          wall=True, clearance=0.0)
    def island():
        m.table(b, 1.4, 0.8, 0.9, b.texture("wood"), body)
        m.clutter(b, 0.05, 0.05, 1.35, 0.75, 0.9, things, 5)
    r.add(1.4, 0.8, island, wall=False, clearance=0.6)
    r.posters(int(rng.integers(2, 4)))
    return r.lights(2, 4.0)


def _library(r: Room, b: MeshBuilder, rng):
    wood = b.texture("wood")
    books = [b.texture(k) for k in ("stripes", "checker", "noise", "tiles")]
    for _ in range(int(rng.integers(5, 9))):
        w = float(rng.uniform(0.8, 1.4))
        r.add(w, 0.35, lambda w=w: m.shelf(b, w, 0.35, 2.1, wood, books, boards=5), wall=True, clearance=0.02)
    def reading():
        m.table(b, 1.6, 0.8, 0.75, b.texture("wood"), wood)
        m.clutter(b, 0.05, 0.05, 1.55, 0.75, 0.75, books, 6)
    r.add(1.6, 0.8, reading, wall=False, clearance=0.5)
    for _ in range(3):
        r.add(0.45, 0.45, lambda: m.chair(b, wood), wall=False, clearance=0.05)
    r.posters(2)
    return r.lights(2, 4.5)


def _studio(r: Room, b: MeshBuilder, rng):
    crate, metal = b.texture("wood"), b.texture("noise")
    things = [b.texture(k) for k in ("checker", "stripes", "poster", "bricks")]
    for _ in range(int(rng.integers(4, 8))):
        s = float(rng.uniform(0.4, 0.8))
        def stack(s=s):
            z = 0.0
            for _ in range(int(rng.integers(1, 3))):
                b.box([0, 0, z], [s, s, z + s * 0.8], int(rng.choice(things + [crate])), tile=0.5)
                z += s * 0.8
        r.add(s, s, stack, wall=bool(rng.random() < 0.6), clearance=0.1)
    r.add(1.2, 0.5, lambda: m.shelf(b, 1.2, 0.5, 1.6, metal, things, boards=3), wall=True)
    r.add(1.5, 0.8, lambda: m.table(b, 1.5, 0.8, 0.9, crate, metal), wall=True)
    r.posters(int(rng.integers(3, 6)))
    return r.lights(3, 5.0)


# name -> (recipe, room size ranges (W, D, H), wall / floor / ceiling texture kinds)
SCENES = {
    "office": (_office, ((5.0, 7.0), (4.5, 6.5), (2.6, 3.0)), ["noise", "stripes", "bricks"], ["carpet", "tiles"],
               ["tiles", "noise"]),
    "living": (_living, ((4.5, 6.5), (4.0, 6.0), (2.5, 2.9)), ["noise", "stripes"], ["wood"], ["noise"]),
    "bedroom": (_bedroom, ((4.0, 5.5), (4.0, 5.0), (2.5, 2.8)), ["stripes", "checker", "noise"], ["wood", "carpet"],
                ["noise"]),
    "kitchen": (_kitchen, ((4.0, 5.5), (4.0, 5.5), (2.5, 2.8)), ["tiles", "bricks"], ["tiles", "checker"],
                ["noise"]),
    "library": (_library, ((5.0, 7.0), (5.0, 7.0), (2.8, 3.2)), ["bricks", "noise"], ["wood", "carpet"],
                ["tiles"]),
    "studio": (_studio, ((5.0, 8.0), (5.0, 7.0), (3.0, 3.6)), ["bricks", "noise"], ["tiles", "noise"],
               ["noise", "tiles"]),
}


def build_scene(params: SceneParams, seed: int) -> Scene:
    if params.name not in SCENES:
        raise ConfigError(f"unknown scene {params.name!r} (known: {', '.join(SCENES)})")
    recipe, size, walls, floor, ceiling = SCENES[params.name]
    # the scene's stream is independent of the trajectory's and the sensor's, all from one seed
    rng = np.random.default_rng([seed, 0])
    b = MeshBuilder(rng, params.texture_size)
    room = Room(b, size, walls, floor, ceiling)
    light_pos, light_power = recipe(room, b, rng)
    return Scene(
        name=params.name, seed=seed, mesh=b.build(), light_pos=light_pos, light_power=light_power,
        ambient=params.ambient, room_lo=np.zeros(3), room_hi=np.array([room.W, room.D, room.H]),
        obstacles=b.obstacles,
    )
