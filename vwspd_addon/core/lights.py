"""Blender's light kinds as emitters of light paths.

Conventions measured against Cycles (../shared/notes/blender-light-units.md):
  POINT  power P: isotropic, radiant intensity P / (4 pi) W/sr, flux P.
  SPOT   power P: the point light's intensity P / (4 pi) inside the cone (the
         power is not concentrated into it), smoothstep blend at the edge.
  AREA   power P: one-sided Lambertian emitter, intensity (P / pi) cos(theta).
  SUN    strength E: irradiance E W/m^2 on a surface facing it.
Emissive triangles have a radiance L per side, both sides: flux 2 pi A L.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .errors import InputError

KINDS = ("POINT", "SPOT", "AREA", "SUN")
SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")


@dataclasses.dataclass
class Light:
    kind: str
    color: tuple = (1.0, 1.0, 1.0)
    power: float = 100.0                   # W; for SUN the strength in W/m^2
    position: tuple = (0.0, 0.0, 0.0)
    matrix: np.ndarray | None = None       # (4, 4) light to world: emits down local -Z
    spot_size: float = math.radians(45.0)  # full cone angle
    spot_blend: float = 0.15
    shape: str = "SQUARE"
    size: float = 1.0                      # AREA: side or diameter along local X
    size_y: float = 1.0                    # AREA: along local Y for RECTANGLE / ELLIPSE
    name: str = "light"

    def validate(self) -> None:
        if self.kind not in KINDS:
            raise InputError(f"light {self.name!r}: kind {self.kind!r} is not one of {', '.join(KINDS)}")
        c = np.asarray(self.color, dtype=np.float64)
        if c.shape != (3,) or not np.isfinite(c).all() or (c < 0).any():
            raise InputError(f"light {self.name!r}: colour must be three finite values >= 0")
        if not (math.isfinite(self.power) and self.power >= 0):
            raise InputError(f"light {self.name!r}: power must be finite and >= 0")
        m = np.eye(4) if self.matrix is None else np.asarray(self.matrix, dtype=np.float64)
        if self.matrix is None:
            m[:3, 3] = self.position
        if m.shape != (4, 4) or not np.isfinite(m).all():
            raise InputError(f"light {self.name!r}: its matrix must be a finite 4x4 matrix")
        self.matrix = m
        if self.kind == "SPOT" and not (0 < self.spot_size <= math.pi and 0 <= self.spot_blend <= 1):
            raise InputError(f"light {self.name!r}: spot size must be in (0, 180] degrees and blend in [0, 1]")
        if self.kind == "AREA":
            if self.shape not in SHAPES:
                raise InputError(f"light {self.name!r}: area shape {self.shape!r} is not one of {', '.join(SHAPES)}")
            if not (self.size > 0 and (self.shape in ("SQUARE", "DISK") or self.size_y > 0)):
                raise InputError(f"light {self.name!r}: an area light needs a size > 0")

    @property
    def origin(self) -> np.ndarray:
        return self.matrix[:3, 3]

    @property
    def axis(self) -> np.ndarray:
        """Unit direction the light points to (local -Z)."""
        z = -self.matrix[:3, 2]
        return z / np.linalg.norm(z)

    def flux(self, scene_radius: float) -> np.ndarray:
        """RGB flux (W) the light sends into the scene (for SUN, through the
        disc of the scene's bounding sphere)."""
        c = np.asarray(self.color, dtype=np.float64)
        if self.kind == "POINT" or self.kind == "AREA":
            return self.power * c
        if self.kind == "SPOT":
            return self.power / (4 * math.pi) * _cone_solid_angle(self.spot_size) * c
        return self.power * math.pi * scene_radius**2 * c  # SUN

    def power_weight(self) -> float:
        return float(self.power * np.sum(self.color))

    def sample(self, count: int, rng: np.random.Generator, center: np.ndarray, radius: float):
        """count emitted rays: origins, unit directions, and a per-ray weight
        in [0, 1] that scales flux() (the spot's blend; 1 elsewhere)."""
        u1, u2 = rng.random(count), rng.random(count)
        weight = np.ones(count)
        if self.kind == "POINT":
            o = np.broadcast_to(self.origin, (count, 3)).copy()
            d = _uniform_sphere(u1, u2)
        elif self.kind == "SPOT":
            o = np.broadcast_to(self.origin, (count, 3)).copy()
            cos_half = math.cos(0.5 * self.spot_size)
            cos_t = 1.0 - u1 * (1.0 - cos_half)
            d = _around(self.axis, cos_t, 2 * math.pi * u2)
            smooth = (1.0 - cos_half) * self.spot_blend
            if smooth > 0:
                x = np.clip((cos_t - cos_half) / smooth, 0.0, 1.0)
                weight = x * x * (3.0 - 2.0 * x)
        elif self.kind == "AREA":
            local = self._area_points(rng, count)
            o = local @ self.matrix[:3, :3].T + self.origin
            d = _around(self.axis, np.sqrt(1.0 - u1), 2 * math.pi * u2)  # cosine weighted
        else:  # SUN: parallel rays through a disc covering the scene
            r = radius * np.sqrt(u1)
            phi = 2 * math.pi * u2
            t, b = _frame(self.axis)
            o = center - self.axis * (2.0 * radius) + (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * b
            d = np.broadcast_to(self.axis, (count, 3)).copy()
        return o, d, weight

    def _area_points(self, rng: np.random.Generator, count: int) -> np.ndarray:
        sx = self.size
        sy = self.size if self.shape in ("SQUARE", "DISK") else self.size_y
        if self.shape in ("SQUARE", "RECTANGLE"):
            x, y = (rng.random(count) - 0.5) * sx, (rng.random(count) - 0.5) * sy
        else:
            r, phi = np.sqrt(rng.random(count)), 2 * math.pi * rng.random(count)
            x, y = 0.5 * sx * r * np.cos(phi), 0.5 * sy * r * np.sin(phi)
        return np.stack([x, y, np.zeros(count)], axis=1)


def _cone_solid_angle(spot_size: float) -> float:
    return 2 * math.pi * (1.0 - math.cos(0.5 * spot_size))


def _uniform_sphere(u1, u2):
    z = 1.0 - 2.0 * u1
    s = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = 2 * math.pi * u2
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


def _frame(w):
    w = np.asarray(w, dtype=np.float64)
    a = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t = np.cross(w, a)
    t /= np.linalg.norm(t)
    return t, np.cross(w, t)


def _around(w, cos_t, phi):
    """Unit vectors at angle acos(cos_t) from the single axis w."""
    t, b = _frame(w)
    s = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
    return (s * np.cos(phi))[:, None] * t + (s * np.sin(phi))[:, None] * b + cos_t[:, None] * w


def around_normals(n: np.ndarray, cos_t: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Unit vectors at angle acos(cos_t) from each row of n (unit)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    c = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * c, -sign * n[:, 0]], axis=1)
    b = np.stack([c, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    s = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
    return (s * np.cos(phi))[:, None] * t + (s * np.sin(phi))[:, None] * b + cos_t[:, None] * n
