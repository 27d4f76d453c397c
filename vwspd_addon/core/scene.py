"""The scene as flat numpy arrays: the only thing the core knows of Blender.

Units and conventions follow Blender: metres, Z up, a camera looking down its
local -Z with +Y up. Colours are linear Rec.709 RGB.
"""
from __future__ import annotations

import copy
import dataclasses
import warnings

import numpy as np

from .camera import Camera
from .errors import InputError
from .lights import Light
from .texture import Texture


@dataclasses.dataclass
class Scene:
    vertices: np.ndarray            # (V, 3) float64
    triangles: np.ndarray           # (T, 3) int32
    albedo: np.ndarray              # (T, 3) float32 in [0, 1], diffuse reflectance
    emission: np.ndarray | None = None        # (T, 3) float32, radiance W/(m^2 sr), both sides
    corner_normals: np.ndarray | None = None  # (T, 3, 3) float32, shading normals per corner
    holdout: np.ndarray | None = None         # (T,) bool: blocks and reflects light, shaded 0
    # Image textures of the albedo: where texture_index >= 0 the albedo of a
    # triangle is textures[texture_index] at its interpolated corner UVs, and
    # the albedo array holds that texture's mean (what a lookup-free user sees).
    uv: np.ndarray | None = None              # (T, 3, 2) float32, UV per corner
    texture_index: np.ndarray | None = None   # (T,) int32, -1 for a constant albedo
    textures: list[Texture] = dataclasses.field(default_factory=list)
    lights: list[Light] = dataclasses.field(default_factory=list)
    camera: Camera | None = None
    name: str = "scene"

    # Derived on validate(): geometric unit normals and areas per triangle.
    face_normals: np.ndarray = dataclasses.field(init=False, repr=False, default=None)
    areas: np.ndarray = dataclasses.field(init=False, repr=False, default=None)

    def validate(self) -> "Scene":
        """Checks every array, drops degenerate triangles (with a warning), and
        derives normals and areas. Raises InputError on what cannot be fixed."""
        v = np.asarray(self.vertices, dtype=np.float64)
        t = np.asarray(self.triangles)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
            raise InputError("the scene has no vertices: add at least one renderable mesh")
        if t.ndim != 2 or t.shape[1] != 3 or len(t) == 0:
            raise InputError("the scene has no triangles: add at least one renderable mesh")
        if not np.isfinite(v).all():
            bad = int(np.argwhere(~np.isfinite(v).all(axis=1))[0, 0])
            raise InputError(f"vertex {bad} is NaN or Inf: fix or remove the mesh that holds it")
        if not np.issubdtype(t.dtype, np.integer) or t.min() < 0 or t.max() >= len(v):
            raise InputError("triangle indices must be integers in [0, number of vertices)")
        t = t.astype(np.int32)
        albedo = _per_triangle(self.albedo, len(t), "albedo")
        if (albedo < 0).any() or (albedo > 1).any():
            raise InputError("albedo must lie in [0, 1]: a diffuse surface cannot reflect more than it gets")
        emission = None
        if self.emission is not None:
            emission = _per_triangle(self.emission, len(t), "emission")
            if (emission < 0).any():
                raise InputError("emission must be >= 0")
            if not emission.any():
                emission = None  # nothing emits: no emissive sampling
        holdout = None
        if self.holdout is not None:
            holdout = np.asarray(self.holdout, dtype=bool)
            if holdout.shape != (len(t),):
                raise InputError("holdout must be one flag per triangle")
        uv, tex_index = self._validate_textures(len(t))
        normals = None
        if self.corner_normals is not None:
            normals = np.asarray(self.corner_normals, dtype=np.float32)
            if normals.shape != (len(t), 3, 3) or not np.isfinite(normals).all():
                raise InputError("corner normals must be a finite (T, 3, 3) array")

        e1 = v[t[:, 1]] - v[t[:, 0]]
        e2 = v[t[:, 2]] - v[t[:, 0]]
        cr = np.cross(e1, e2)
        twice_area = np.linalg.norm(cr, axis=1)
        extent = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
        degenerate = ~(twice_area > (1e-12 * max(extent, 1e-30)) ** 2)
        if degenerate.all():
            raise InputError("every triangle of the scene has zero area: nothing can be lit or shaded")
        if degenerate.any():
            warnings.warn(f"{int(degenerate.sum())} zero-area triangles ignored", stacklevel=2)
            keep = ~degenerate
            t, albedo, cr, twice_area = t[keep], albedo[keep], cr[keep], twice_area[keep]
            emission = None if emission is None else emission[keep]
            normals = None if normals is None else normals[keep]
            holdout = None if holdout is None else holdout[keep]
            uv = None if uv is None else uv[keep]
            tex_index = None if tex_index is None else tex_index[keep]
        if normals is not None:
            # Only normals that are not unit already: validate() is idempotent,
            # bit for bit (the structure cache hashes these arrays).
            lengths = np.linalg.norm(normals, axis=2, keepdims=True)
            off = np.abs(lengths - 1) > 1e-6
            if off.any():
                fixed = np.where(lengths > 0, normals / np.maximum(lengths, 1e-30), 0).astype(np.float32)
                normals = np.where(off, fixed, normals).astype(np.float32)

        self.vertices, self.triangles, self.albedo = v, t, albedo
        self.emission, self.corner_normals, self.holdout = emission, normals, holdout
        self.uv, self.texture_index = uv, tex_index
        self.face_normals = cr / twice_area[:, None]
        self.areas = 0.5 * twice_area
        for light in self.lights:
            light.validate()
        if not any(light.power_weight() > 0 for light in self.lights) and emission is None:
            raise InputError("the scene has no light: add a lamp or an emissive material")
        if self.camera is not None:
            self.camera.validate()
        return self

    def _validate_textures(self, count: int):
        if self.texture_index is None:
            return None, None
        idx = np.asarray(self.texture_index)
        if idx.shape != (count,) or not np.issubdtype(idx.dtype, np.integer):
            raise InputError("texture_index must be one integer per triangle")
        if idx.size and (idx.min() < -1 or idx.max() >= len(self.textures)):
            raise InputError(f"texture_index must lie in [-1, {len(self.textures)}): one texture per index")
        if not (idx >= 0).any():
            return None, None  # no triangle is textured: no lookups
        uv = np.asarray(self.uv, dtype=np.float32) if self.uv is not None else None
        if uv is None or uv.shape != (count, 3, 2):
            raise InputError("textured triangles need UVs: a (T, 3, 2) array of corner UVs")
        if not np.isfinite(uv[idx >= 0]).all():
            raise InputError("the UVs of textured triangles contain NaN or Inf")
        for tex in self.textures:
            tex.validate()
        return uv, idx.astype(np.int32)

    def albedo_at(self, prim: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(m, 3) float32 diffuse albedo at barycentric (u, v) of triangles
        prim: the constant per triangle, or its texture at the interpolated UV."""
        out = self.albedo[prim].copy()
        if self.texture_index is None:
            return out
        which = self.texture_index[prim]
        for k in np.unique(which[which >= 0]):
            sel = np.flatnonzero(which == k)
            c = self.uv[prim[sel]].astype(np.float64)
            w0 = (1.0 - u[sel] - v[sel])[:, None]
            uv = w0 * c[:, 0] + u[sel, None] * c[:, 1] + v[sel, None] * c[:, 2]
            out[sel] = self.textures[k].sample(uv)
        return out

    def centred(self) -> tuple["Scene", np.ndarray]:
        """(a copy of this validated scene moved so that its bounding box is
        centred on the origin, the offset subtracted). embreex and the shadow
        rays work in float32, whose spacing at 10^6 is 6 cm: a scene far from
        the origin is shaded in this local frame, where float32 keeps its
        precision, and the pass (translation-invariant) is unchanged."""
        lo, hi = self.bounds
        offset = 0.5 * (lo + hi)
        moved = copy.copy(self)
        moved.vertices = self.vertices - offset
        shift = np.eye(4)
        shift[:3, 3] = -offset
        moved.lights = [dataclasses.replace(l, matrix=shift @ l.matrix) for l in self.lights]
        for light in moved.lights:
            light.validate()
        if self.camera is not None:
            moved.camera = dataclasses.replace(self.camera, matrix=shift @ self.camera.matrix)
            moved.camera.validate()
        return moved, offset

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    @property
    def diagonal(self) -> float:
        lo, hi = self.bounds
        return float(np.linalg.norm(hi - lo))

    @property
    def ray_eps(self) -> float:
        """Offset of ray origins off surfaces. embreex casts from tnear = 0 in
        float32, so the offset must clear both the scene's scale (1e-5 of its
        diagonal) and float32 rounding at these coordinates (8 ulps of the
        largest one)."""
        lo, hi = self.bounds
        far = float(max(np.abs(lo).max(), np.abs(hi).max()))
        return 1e-5 * self.diagonal + far * 2.0 ** -20

    def shading_normals(self, prim: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Unit shading normals at barycentric (u, v) of triangles prim: the
        corner normals interpolated where there are any, else the face normal."""
        if self.corner_normals is None:
            return self.face_normals[prim]
        c = self.corner_normals[prim].astype(np.float64)
        w0 = (1.0 - u - v)[:, None]
        n = w0 * c[:, 0] + u[:, None] * c[:, 1] + v[:, None] * c[:, 2]
        length = np.linalg.norm(n, axis=1, keepdims=True)
        ok = length[:, 0] > 1e-12
        return np.where(ok[:, None], n / np.maximum(length, 1e-30), self.face_normals[prim])

    def surface_points(self, prim: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Positions at barycentric (u, v), in float64 from the vertices (more
        exact than origin + t * direction in float32)."""
        tri = self.triangles[prim]
        p0 = self.vertices[tri[:, 0]]
        return p0 + u[:, None] * (self.vertices[tri[:, 1]] - p0) + v[:, None] * (self.vertices[tri[:, 2]] - p0)


def _per_triangle(values, count: int, name: str) -> np.ndarray:
    a = np.asarray(values, dtype=np.float32)
    if a.shape == (3,):
        a = np.broadcast_to(a, (count, 3)).copy()
    if a.shape != (count, 3):
        raise InputError(f"{name} must be one RGB value per triangle, shape ({count}, 3), got {a.shape}")
    if not np.isfinite(a).all():
        raise InputError(f"{name} contains NaN or Inf")
    return a
