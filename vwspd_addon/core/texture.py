"""Image textures for the diffuse albedo, looked up by UV as Cycles does.

Pixels are linear RGB, or sRGB-encoded 8-bit values decoded after the
lookup (Cycles filters those in their encoding), with row 0 at v = 0
(Blender's own order). Lookups
follow Cycles' CPU image filtering: 'CLOSEST' takes the texel holding the
point, 'LINEAR' blends the four texels around it with texel centres at
(i + 0.5) / width; 'CUBIC' and 'SMART' are read as 'LINEAR' (the albedo
feeds diffuse light, where the difference stays below the noise of the
rest). Outside [0, 1] the extension decides: 'REPEAT' tiles, 'EXTEND'
clamps to the border texel, 'CLIP' gives black, 'MIRROR' reflects.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .errors import InputError

INTERPOLATIONS = ("CLOSEST", "LINEAR", "CUBIC", "SMART")
EXTENSIONS = ("REPEAT", "EXTEND", "CLIP", "MIRROR")


@dataclasses.dataclass
class Texture:
    pixels: np.ndarray            # (h, w, 3) float32, row 0 at v = 0
    interpolation: str = "LINEAR"
    extension: str = "REPEAT"
    name: str = "texture"
    srgb: bool = False            # pixels are sRGB-encoded: decoded after filtering, as Cycles
                                  # does for 8-bit images

    def validate(self) -> "Texture":
        px = np.asarray(self.pixels, dtype=np.float32)
        if px.ndim != 3 or px.shape[2] != 3 or px.shape[0] < 1 or px.shape[1] < 1:
            raise InputError(f"texture {self.name!r} must be an (h, w, 3) RGB image, got shape {px.shape}")
        if not np.isfinite(px).all():
            raise InputError(f"texture {self.name!r} has NaN or Inf pixels: fix the image")
        if self.interpolation not in INTERPOLATIONS:
            raise InputError(f"texture {self.name!r}: interpolation must be one of {', '.join(INTERPOLATIONS)}")
        if self.extension not in EXTENSIONS:
            raise InputError(f"texture {self.name!r}: extension must be one of {', '.join(EXTENSIONS)}")
        # An albedo outside [0, 1] is not a diffuse surface (HDR or Non-Color
        # data used as a colour): clamp it, as light cannot be created there.
        self.pixels = np.ascontiguousarray(np.clip(px, 0.0, 1.0))
        return self

    def sample(self, uv: np.ndarray) -> np.ndarray:
        """(m, 3) float32 colours at (m, 2) UV coordinates."""
        uv = np.asarray(uv, dtype=np.float64)
        h, w, _ = self.pixels.shape
        x, y = uv[:, 0] * w, uv[:, 1] * h
        if self.interpolation == "CLOSEST":
            ix, iy = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
            out = self._texels(ix, iy, w, h)
        else:
            x, y = x - 0.5, y - 0.5
            fx, fy = np.floor(x), np.floor(y)
            tx, ty = (x - fx)[:, None], (y - fy)[:, None]
            ix, iy = fx.astype(np.int64), fy.astype(np.int64)
            out = ((1 - ty) * ((1 - tx) * self._texels(ix, iy, w, h) + tx * self._texels(ix + 1, iy, w, h))
                   + ty * ((1 - tx) * self._texels(ix, iy + 1, w, h) + tx * self._texels(ix + 1, iy + 1, w, h)))
        if self.extension == "CLIP":
            inside = (uv[:, 0] >= 0) & (uv[:, 0] <= 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= 1)
            out = np.where(inside[:, None], out, 0.0)
        if self.srgb:
            out = srgb_to_linear(out)
        return out.astype(np.float32)

    def _texels(self, ix: np.ndarray, iy: np.ndarray, w: int, h: int) -> np.ndarray:
        ix, iy = _wrap(ix, w, self.extension), _wrap(iy, h, self.extension)
        return self.pixels[iy, ix].astype(np.float64)

    @property
    def mean(self) -> np.ndarray:
        """Mean linear colour: what the texture reflects on average."""
        px = np.clip(self.pixels.reshape(-1, 3).astype(np.float64), 0.0, 1.0)  # as validate() clamps
        return (srgb_to_linear(px) if self.srgb else px).mean(axis=0)


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return np.where(x <= 0.04045, x / 12.92, ((np.maximum(x, 0.04045) + 0.055) / 1.055) ** 2.4)


def _wrap(i: np.ndarray, n: int, extension: str) -> np.ndarray:
    if extension == "REPEAT":
        return np.mod(i, n)
    if extension == "MIRROR":
        period = np.mod(i, 2 * n)
        return np.where(period < n, period, 2 * n - 1 - period)
    return np.clip(i, 0, n - 1)  # EXTEND, and CLIP (masked by the caller)
