"""Scenes the project builds itself, as numpy: the Cornell box from its
published measurements, and an occluded interior for benchmarks."""
from __future__ import annotations

import math

import numpy as np

from .camera import Camera, look_at
from .lights import Light
from .scene import Scene

# The Cornell box as measured (Cornell Program of Computer Graphics, "Cornell
# Box Data"): millimetres, Y up; each face a quad of corner points.
_CORNELL_FACES = {
    "floor": [(552.8, 0, 0), (0, 0, 0), (0, 0, 559.2), (549.6, 0, 559.2)],
    "ceiling": [(556.0, 548.8, 0), (556.0, 548.8, 559.2), (0, 548.8, 559.2), (0, 548.8, 0)],
    "back": [(549.6, 0, 559.2), (0, 0, 559.2), (0, 548.8, 559.2), (556.0, 548.8, 559.2)],
    "green": [(0, 0, 559.2), (0, 0, 0), (0, 548.8, 0), (0, 548.8, 559.2)],
    "red": [(552.8, 0, 0), (549.6, 0, 559.2), (556.0, 548.8, 559.2), (556.0, 548.8, 0)],
}
_SHORT_BLOCK = [
    [(130.0, 165.0, 65.0), (82.0, 165.0, 225.0), (240.0, 165.0, 272.0), (290.0, 165.0, 114.0)],
    [(290.0, 0.0, 114.0), (290.0, 165.0, 114.0), (240.0, 165.0, 272.0), (240.0, 0.0, 272.0)],
    [(130.0, 0.0, 65.0), (130.0, 165.0, 65.0), (290.0, 165.0, 114.0), (290.0, 0.0, 114.0)],
    [(82.0, 0.0, 225.0), (82.0, 165.0, 225.0), (130.0, 165.0, 65.0), (130.0, 0.0, 65.0)],
    [(240.0, 0.0, 272.0), (240.0, 165.0, 272.0), (82.0, 165.0, 225.0), (82.0, 0.0, 225.0)],
]
_TALL_BLOCK = [
    [(423.0, 330.0, 247.0), (265.0, 330.0, 296.0), (314.0, 330.0, 456.0), (472.0, 330.0, 406.0)],
    [(423.0, 0.0, 247.0), (423.0, 330.0, 247.0), (472.0, 330.0, 406.0), (472.0, 0.0, 406.0)],
    [(472.0, 0.0, 406.0), (472.0, 330.0, 406.0), (314.0, 330.0, 456.0), (314.0, 0.0, 456.0)],
    [(314.0, 0.0, 456.0), (314.0, 330.0, 456.0), (265.0, 330.0, 296.0), (265.0, 0.0, 296.0)],
    [(265.0, 0.0, 296.0), (265.0, 330.0, 296.0), (423.0, 330.0, 247.0), (423.0, 0.0, 247.0)],
]
# Light opening in the ceiling: x 213-343, z 227-332 mm.
_LIGHT = ((213.0, 343.0), (227.0, 332.0))
WHITE, RED, GREEN = (0.725, 0.71, 0.68), (0.63, 0.065, 0.05), (0.14, 0.45, 0.091)


def _to_blender(p) -> np.ndarray:
    """Cornell (x, y up, z into the box) mm -> Blender metres, Z up; a rotation,
    so the red wall stays on the camera's left."""
    p = np.asarray(p, dtype=np.float64) / 1000.0
    return np.stack([-p[..., 0], p[..., 2], p[..., 1]], axis=-1)


class MeshBuilder:
    """Accumulates triangles with one albedo (and emission) each."""

    def __init__(self):
        self.v, self.t, self.albedo, self.emission = [], [], [], []
        self.count = 0

    def quad(self, corners, albedo, emission=(0.0, 0.0, 0.0)):
        self.polygon(corners, albedo, emission)

    def polygon(self, corners, albedo, emission=(0.0, 0.0, 0.0)):
        c = np.asarray(corners, dtype=np.float64)
        base = self.count
        self.v.append(c)
        self.count += len(c)
        for k in range(1, len(c) - 1):
            self.t.append((base, base + k, base + k + 1))
            self.albedo.append(albedo)
            self.emission.append(emission)

    def grid(self, origin, du, dv, nu, nv, albedo):
        """A planar rectangle origin + [0,1]du + [0,1]dv split into nu x nv quads."""
        o, du, dv = (np.asarray(a, dtype=np.float64) for a in (origin, du, dv))
        i, j = np.meshgrid(np.arange(nu + 1), np.arange(nv + 1), indexing="ij")
        pts = o + (i / nu)[..., None] * du + (j / nv)[..., None] * dv
        base = self.count
        self.v.append(pts.reshape(-1, 3))
        self.count += (nu + 1) * (nv + 1)
        idx = base + np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
        a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
        tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
        self.t.extend(map(tuple, tris))
        self.albedo.extend([albedo] * len(tris))
        self.emission.extend([(0.0, 0.0, 0.0)] * len(tris))

    def box(self, lo, hi, albedo):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        x0, y0, z0 = lo
        x1, y1, z1 = hi
        for q in ([(x0, y0, z0), (x0, y1, z0), (x1, y1, z0), (x1, y0, z0)],
                  [(x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)],
                  [(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)],
                  [(x0, y1, z0), (x0, y1, z1), (x1, y1, z1), (x1, y1, z0)],
                  [(x0, y0, z0), (x0, y0, z1), (x0, y1, z1), (x0, y1, z0)],
                  [(x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)]):
            self.quad(q, albedo)

    def cylinder(self, center, radius, height, segments, rings, albedo):
        cx, cy, cz = center
        phi = np.linspace(0, 2 * math.pi, segments + 1)
        for r in range(rings):
            z0, z1 = cz + height * r / rings, cz + height * (r + 1) / rings
            for k in range(segments):
                a0, a1 = phi[k], phi[k + 1]
                p0 = (cx + radius * math.cos(a0), cy + radius * math.sin(a0))
                p1 = (cx + radius * math.cos(a1), cy + radius * math.sin(a1))
                self.quad([(*p0, z0), (*p1, z0), (*p1, z1), (*p0, z1)], albedo)

    def arrays(self):
        v = np.concatenate(self.v)
        return (v, np.asarray(self.t, dtype=np.int32), np.asarray(self.albedo, dtype=np.float32),
                np.asarray(self.emission, dtype=np.float32))


def cornell_box(light_power: float = 40.0) -> Scene:
    """The Cornell box, lit by a Blender area light (rectangle, facing down)
    in the opening of the ceiling, seen by the published camera."""
    mb = MeshBuilder()
    for name, quad in _CORNELL_FACES.items():
        mb.quad(_to_blender(quad), {"red": RED, "green": GREEN}.get(name, WHITE))
    for block in (_SHORT_BLOCK, _TALL_BLOCK):
        for quad in block:
            mb.quad(_to_blender(quad), WHITE)
    v, t, albedo, _ = mb.arrays()
    (x0, x1), (z0, z1) = _LIGHT
    centre = _to_blender(((x0 + x1) / 2, 548.8 - 0.5, (z0 + z1) / 2))
    m = np.eye(4)
    m[:3, 3] = centre  # local -Z is world -Z: the light faces the floor
    light = Light("AREA", color=(1.0, 0.85, 0.6), power=light_power, matrix=m, shape="RECTANGLE",
                  size=(x1 - x0) / 1000.0, size_y=(z1 - z0) / 1000.0, name="ceiling light")
    # Camera at (278, 273, -800) mm looking into the box, 35 mm lens on a 25 mm film.
    eye = _to_blender((278.0, 273.0, -800.0))
    cam = Camera(look_at(eye, eye + np.array([0.0, 1.0, 0.0])), fov=2 * math.atan(12.5 / 35.0),
                 clip_start=0.01, clip_end=10.0)
    return Scene(v, t, albedo, lights=[light], camera=cam, name="cornell")


def occluded_interior(rooms: tuple[int, int] = (3, 3), detail: int = 1) -> Scene:
    """A floor of rooms (6 x 6 x 3 m each) joined by doorways, with shelves of
    books and fluted columns: high occlusion, about 200k triangles at detail 1.
    Two rooms have ceiling lights; the others get only indirect light."""
    rng = np.random.default_rng(7)
    mb = MeshBuilder()
    size, height, wall = 6.0, 3.0, 0.15
    nx, ny = rooms
    W, D = nx * size, ny * size
    cell = 0.2
    plaster, floor_c, wood, stone = (0.75, 0.73, 0.7), (0.45, 0.35, 0.25), (0.5, 0.32, 0.18), (0.6, 0.6, 0.58)
    mb.grid((0, 0, 0), (W, 0, 0), (0, D, 0), int(W / cell), int(D / cell), floor_c)
    mb.grid((0, 0, height), (0, D, 0), (W, 0, 0), int(D / cell), int(W / cell), plaster)
    # Outer walls.
    for o, du in (((0, 0, 0), (W, 0, 0)), ((W, D, 0), (-W, 0, 0))):
        mb.grid(o, du, (0, 0, height), int(W / cell), int(height / cell), plaster)
    for o, du in (((W, 0, 0), (0, D, 0)), ((0, D, 0), (0, -D, 0))):
        mb.grid(o, du, (0, 0, height), int(D / cell), int(height / cell), plaster)
    # Inner walls with a 1.2 m doorway in the middle of each room side.
    door = 1.2
    for i in range(1, nx):
        x = i * size
        for j in range(ny):
            y0, y1 = j * size, (j + 1) * size
            ym = 0.5 * (y0 + y1)
            mb.box((x - wall / 2, y0, 0), (x + wall / 2, ym - door / 2, height), plaster)
            mb.box((x - wall / 2, ym + door / 2, 0), (x + wall / 2, y1, height), plaster)
            mb.box((x - wall / 2, ym - door / 2, 2.1), (x + wall / 2, ym + door / 2, height), plaster)
    for j in range(1, ny):
        y = j * size
        for i in range(nx):
            x0, x1 = i * size, (i + 1) * size
            xm = 0.5 * (x0 + x1)
            mb.box((x0, y - wall / 2, 0), (xm - door / 2, y + wall / 2, height), plaster)
            mb.box((xm + door / 2, y - wall / 2, 0), (x1, y + wall / 2, height), plaster)
            mb.box((xm - door / 2, y - wall / 2, 2.1), (xm + door / 2, y + wall / 2, height), plaster)
    for i in range(nx):
        for j in range(ny):
            ox, oy = i * size, j * size
            # Columns in the four quarters of the room.
            for cx, cy in ((1.5, 1.5), (4.5, 1.5), (1.5, 4.5), (4.5, 4.5)):
                mb.cylinder((ox + cx, oy + cy, 0), 0.2, height, 32 * detail, 14 * detail, stone)
            # Shelves along two walls: boards with rows of books.
            for k in range(2):
                y = oy + 0.35 + k * (size - 0.7 - 0.35)
                for s in range(3):
                    x0 = ox + 0.6 + s * 1.7
                    mb.box((x0, y, 0), (x0 + 0.04, y + 0.35, 2.0), wood)
                    mb.box((x0 + 1.46, y, 0), (x0 + 1.5, y + 0.35, 2.0), wood)
                    for b in range(5):
                        z = 0.1 + b * 0.4
                        mb.box((x0, y, z), (x0 + 1.5, y + 0.35, z + 0.03), wood)
                        bx = x0 + 0.05
                        while bx < x0 + 1.4:
                            w = rng.uniform(0.02, 0.05)
                            h = rng.uniform(0.2, 0.33)
                            col = tuple(rng.uniform(0.1, 0.8, 3))
                            mb.box((bx, y + 0.03, z + 0.03), (bx + w, y + 0.3, z + 0.03 + h), col)
                            bx += w + 0.003
    v, t, albedo, emission = mb.arrays()
    lights = []
    for i, j, p in ((0, 0, 300.0), (nx - 1, ny // 2, 200.0)):
        m = np.eye(4)
        m[:3, 3] = (i * size + size / 2, j * size + size / 2, height - 0.02)
        lights.append(Light("AREA", power=p, matrix=m, shape="SQUARE", size=1.0, name=f"lamp {i}{j}"))
    cam = Camera(look_at((1.0, 3.2, 1.6), (9.0, 3.0, 1.2)), fov=math.radians(75.0), clip_start=0.05,
                 clip_end=100.0)
    return Scene(v, t, albedo, emission=emission, lights=lights, camera=cam, name="interior")


BUILTIN = {"cornell": cornell_box, "interior": occluded_interior}
