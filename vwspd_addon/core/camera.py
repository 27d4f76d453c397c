"""Blender's camera model and the primary rays of the pass (one per pixel
centre: the pass is noise free and needs no anti-aliasing samples)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .errors import InputError


@dataclasses.dataclass
class Camera:
    matrix: np.ndarray                 # (4, 4) camera to world; looks down local -Z, +Y up
    kind: str = "PERSP"                # 'PERSP' or 'ORTHO'
    fov: float = math.radians(39.6)    # angle across the fitted sensor side (PERSP)
    ortho_scale: float = 6.0           # width of the fitted side in metres (ORTHO)
    sensor_fit: str = "AUTO"           # 'AUTO', 'HORIZONTAL' or 'VERTICAL'
    shift_x: float = 0.0               # in units of the larger image side, as Blender
    shift_y: float = 0.0
    clip_start: float = 0.1
    clip_end: float = 1000.0

    def validate(self) -> None:
        m = np.asarray(self.matrix, dtype=np.float64)
        if m.shape != (4, 4) or not np.isfinite(m).all():
            raise InputError("the camera matrix must be a finite 4x4 matrix")
        if abs(np.linalg.det(m[:3, :3])) < 1e-12:
            raise InputError("the camera matrix is singular: reset the camera's scale")
        self.matrix = m
        if self.kind not in ("PERSP", "ORTHO"):
            raise InputError(f"camera type {self.kind!r} is not supported: use perspective or orthographic")
        if self.kind == "PERSP" and not (0 < self.fov < math.pi):
            raise InputError("the camera's field of view must be between 0 and 180 degrees")
        if self.kind == "ORTHO" and not self.ortho_scale > 0:
            raise InputError("the orthographic scale must be > 0")
        if self.sensor_fit not in ("AUTO", "HORIZONTAL", "VERTICAL"):
            raise InputError(f"unknown sensor fit {self.sensor_fit!r}")
        if not (0 <= self.clip_start < self.clip_end):
            raise InputError("the camera's clip start must be >= 0 and below its clip end")

    def rays(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Origins, unit directions, tnear and tfar for the pixel centres,
        row 0 at the top of the image."""
        if width < 1 or height < 1:
            raise InputError(f"resolution {width}x{height} is empty: use at least 1x1")
        horizontal = self.sensor_fit == "HORIZONTAL" or (self.sensor_fit == "AUTO" and width >= height)
        # Half-extents of the image plane at distance 1 (PERSP) or in metres (ORTHO).
        half = math.tan(0.5 * self.fov) if self.kind == "PERSP" else 0.5 * self.ortho_scale
        if horizontal:
            hx, hy = half, half * height / width
        else:
            hx, hy = half * width / height, half
        big = max(hx, hy)
        xs = (np.arange(width) + 0.5) / width * 2.0 - 1.0
        ys = 1.0 - (np.arange(height) + 0.5) / height * 2.0
        px, py = np.meshgrid(xs * hx + 2.0 * self.shift_x * big, ys * hy + 2.0 * self.shift_y * big)
        rot, eye = self.matrix[:3, :3], self.matrix[:3, 3]
        count = width * height
        if self.kind == "PERSP":
            local = np.stack([px.ravel(), py.ravel(), -np.ones(count)], axis=1)
            d = local @ rot.T
            origins = np.broadcast_to(eye, (count, 3)).copy()
            # Blender clips along the view axis; convert to distances along each ray.
            scale = np.linalg.norm(d, axis=1) / np.linalg.norm(rot[:, 2])
            tnear, tfar = self.clip_start * scale, self.clip_end * scale
        else:
            local = np.stack([px.ravel(), py.ravel(), np.zeros(count)], axis=1)
            origins = local @ rot.T + eye
            d = np.broadcast_to(-rot[:, 2], (count, 3)).copy()
            tnear = np.full(count, self.clip_start)
            tfar = np.full(count, self.clip_end)
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        return origins, d / norm, tnear * 1.0, tfar * 1.0


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-to-world matrix of a camera at eye looking at target (Blender axes)."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    back = eye - target
    if not np.linalg.norm(back) > 0:
        raise InputError("look_at: the eye and the target are the same point")
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    if np.linalg.norm(right) < 1e-9:  # looking along up: any right angle will do
        right = np.cross((0.0, 1.0, 0.0) if abs(back[1]) < 0.9 else (1.0, 0.0, 0.0), back)
    right /= np.linalg.norm(right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, np.cross(back, right), back, eye
    return m
