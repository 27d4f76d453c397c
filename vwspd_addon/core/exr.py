"""The pass on disk: a float EXR in Blender's multilayer naming, and a PNG
preview. Files are written to a temporary name in the target folder and
renamed, so a failed or interrupted write leaves nothing behind."""
from __future__ import annotations

import contextlib
import os
import secrets

import numpy as np

from .errors import InputError

PASS_NAME = "VWSPD_DiffInd"  # our own name: it must not shadow Cycles' 'Diffuse Indirect'
ALBEDO_PASS = "VWSPD_DiffCol"  # the albedo at the first hit, like Cycles' 'Diffuse Color'
DEFAULT_LAYER = "ViewLayer"


def _oiio():
    import OpenImageIO  # imported late: inside Blender the bundled module must be exposed first

    return OpenImageIO


# What of a bake's statistics goes into the EXR's vwspd/* attributes.
METADATA_KEYS = ("scene", "frame", "method", "vpl_count", "epsilon", "spv", "seed", "clamp", "build_seconds",
                 "render_seconds", "shadow_rays", "pairs", "structure_hash", "cache", "cache_load_seconds",
                 "error_lab_rmse", "error_lab_low", "error_lab_high", "error_rel_rmse", "error_rel_low",
                 "error_rel_high", "error_confidence", "error_pixels", "error_seconds")


def metadata_of(stats: dict) -> dict:
    return {k: stats[k] for k in METADATA_KEYS if k in stats}


def extra_passes(result) -> dict:
    """The passes of a bake beside the main one: {pass name: image}."""
    return {} if result.albedo is None else {ALBEDO_PASS: result.albedo}


def channel_names(layer: str, pass_name: str = PASS_NAME) -> list[str]:
    """<view layer>.<pass>.<R|G|B>, as Blender's multilayer EXR."""
    return [f"{layer}.{pass_name}.{c}" for c in "RGB"]


def check_writable(path: str) -> str:
    """Fails early (before any work) when path cannot be written."""
    path = os.path.abspath(path)
    folder = os.path.dirname(path)
    if os.path.isdir(path):
        raise InputError(f"output path {path} is a folder: give a file name ending in .exr")
    if not os.path.isdir(folder):
        raise InputError(f"output folder {folder} does not exist: create it or choose another path")
    if not os.access(folder, os.W_OK):
        raise InputError(f"output folder {folder} is not writable: choose another path")
    return path


@contextlib.contextmanager
def _atomic(path: str, suffix: str):
    path = check_writable(path)
    folder = os.path.dirname(path)
    # Created like any new file (mode 0666 less the umask), unlike mkstemp's 0600.
    for _ in range(100):
        tmp = os.path.join(folder, f".vwspd-{os.getpid()}-{secrets.token_hex(4)}{suffix}")
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_pass(path: str, image: np.ndarray, layer: str = DEFAULT_LAYER, pass_name: str = PASS_NAME,
               metadata: dict | None = None, extra: dict | None = None) -> str:
    """Writes an (h, w, 3) image as a float EXR, with any extra passes
    {name: (h, w, 3) image} beside it in the same layer; metadata values
    become 'vwspd/<key>' attributes. Returns the absolute path."""
    oiio = _oiio()
    passes = {pass_name: image, **(extra or {})}
    planes = []
    for name, plane in passes.items():
        plane = np.asarray(plane, dtype=np.float32)
        if plane.ndim != 3 or plane.shape[2] != 3:
            raise ValueError(f"pass {name}: image must have shape (height, width, 3)")
        if plane.shape != np.shape(image):
            raise ValueError(f"pass {name} is {plane.shape[:2]}, the main pass {np.shape(image)[:2]}")
        planes.append(plane)
    img = np.ascontiguousarray(np.concatenate(planes, axis=2))
    h, w, nc = img.shape
    spec = oiio.ImageSpec(w, h, nc, "float")
    spec.channelnames = tuple(c for name in passes for c in channel_names(layer, name))
    spec.attribute("compression", "zip")
    for key, value in (metadata or {}).items():
        if isinstance(value, bool):
            value = int(value)
        if isinstance(value, (int, np.integer)) and abs(int(value)) < 2**31:
            spec.attribute(f"vwspd/{key}", int(value))
        elif isinstance(value, (float, np.floating, int)):
            spec.attribute(f"vwspd/{key}", float(value))
        else:
            spec.attribute(f"vwspd/{key}", str(value))
    return _write_image(path, ".exr", spec, img)


def _write_image(path: str, suffix: str, spec, pixels) -> str:
    oiio = _oiio()
    with _atomic(path, suffix) as tmp:
        out = oiio.ImageOutput.create(tmp)
        if out is None or not out.open(tmp, spec):
            raise OSError(f"cannot write {path}: {oiio.geterror()}")
        ok = out.write_image(pixels)
        out.close()
        if not ok:
            raise OSError(f"cannot write {path}: {out.geterror()}")
    return os.path.abspath(path)


def read_pass(path: str, layer: str = DEFAULT_LAYER, pass_name: str = PASS_NAME):
    """(image (h, w, 3) float32, metadata dict) of a pass written by write_pass."""
    oiio = _oiio()
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise OSError(f"cannot read {path}: {oiio.geterror()}")
    try:
        spec = inp.spec()
        names = list(spec.channelnames)
        idx = [names.index(c) for c in channel_names(layer, pass_name)]
        pixels = inp.read_image(0, 0, 0, spec.nchannels, "float")
    finally:
        inp.close()
    meta = {a.name[len("vwspd/"):]: a.value for a in spec.extra_attribs if a.name.startswith("vwspd/")}
    return np.asarray(pixels)[:, :, idx], meta


def tonemap(image: np.ndarray, exposure: float | None = None) -> np.ndarray:
    """8-bit sRGB preview; by default the 99th luminance percentile of the lit
    pixels maps to 0.8 before the sRGB curve."""
    img = np.maximum(np.asarray(image, dtype=np.float64), 0)
    if exposure is None:
        lum = img @ np.array([0.2126, 0.7152, 0.0722])
        lit = lum[lum > 0]
        exposure = 0.8 / np.percentile(lit, 99) if len(lit) else 1.0
    x = np.clip(img * exposure, 0, 1)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return (srgb * 255 + 0.5).astype(np.uint8)


def write_png(path: str, rgb8: np.ndarray) -> str:
    """An (h, w, 3) uint8 image as PNG, written like every output here."""
    oiio = _oiio()
    rgb = np.ascontiguousarray(rgb8, dtype=np.uint8)
    h, w, _ = rgb.shape
    return _write_image(path, ".png", oiio.ImageSpec(w, h, 3, "uint8"), rgb)


def write_preview(path: str, image: np.ndarray, exposure: float | None = None) -> str:
    return write_png(path, tonemap(image, exposure))
