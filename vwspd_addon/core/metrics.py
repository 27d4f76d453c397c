"""Image error metrics, defined exactly so numbers can be compared.

lab_rmse: both images are divided by the same exposure, the 99th percentile
    of the reference's luminance (so the reference's bright end sits at 1),
    taken as linear Rec.709 RGB (D65), converted to CIE L*a*b* by
    colour-science; the per-pixel Euclidean distance (Delta E 1976) is
    averaged in RMS over the pixels and divided by 100 (the range of L*).
rel_mse: mean over pixels and channels of (a - b)^2 / (b^2 + 1e-2 mean(b)^2).
rel_l2:  ||a - b|| / ||b|| over all pixels and channels.
flip:    mean HDR-FLIP (NVIDIA's flip-evaluator; linear input, its own
    exposure range and ACES tone mapping) of a against reference b.
"""
from __future__ import annotations

import warnings

import numpy as np


def _colour():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import colour
    return colour


def exposure_of(reference: np.ndarray) -> float:
    ref = np.asarray(reference, dtype=np.float64).reshape(-1, 3)
    lum = ref @ np.array([0.2126, 0.7152, 0.0722])
    p99 = np.percentile(lum, 99) if lum.size else 0.0
    return 1.0 / p99 if p99 > 0 else 1.0


def to_lab(image: np.ndarray, exposure: float) -> np.ndarray:
    colour = _colour()
    rgb = np.maximum(np.asarray(image, dtype=np.float64).reshape(-1, 3) * exposure, 0.0)
    xyz = colour.RGB_to_XYZ(rgb, colour.RGB_COLOURSPACES["ITU-R BT.709"], apply_cctf_decoding=False)
    return colour.XYZ_to_Lab(xyz, colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"])


def lab_distance(image: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per-pixel Delta E 1976 in the normalisation of lab_rmse."""
    k = exposure_of(reference)
    d = np.linalg.norm(to_lab(image, k) - to_lab(reference, k), axis=1)
    return d.reshape(np.asarray(reference).shape[:-1])


def lab_rmse(image: np.ndarray, reference: np.ndarray) -> float:
    return float(np.sqrt(np.mean(lab_distance(image, reference) ** 2)) / 100.0)


def rel_mse(image: np.ndarray, reference: np.ndarray) -> float:
    a, b = np.asarray(image, np.float64), np.asarray(reference, np.float64)
    return float(np.mean((a - b) ** 2 / (b**2 + 1e-2 * np.mean(b) ** 2 + 1e-300)))


def rel_l2(image: np.ndarray, reference: np.ndarray) -> float:
    a, b = np.asarray(image, np.float64), np.asarray(reference, np.float64)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def flip(image: np.ndarray, reference: np.ndarray) -> float:
    import flip_evaluator

    a = np.ascontiguousarray(np.maximum(image, 0), dtype=np.float32)
    b = np.ascontiguousarray(np.maximum(reference, 0), dtype=np.float32)
    if not b.any():
        return 0.0 if not a.any() else 1.0
    return float(flip_evaluator.evaluate(b, a, "HDR", applyMagma=False)[1])
