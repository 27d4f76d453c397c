"""The per-bake error estimate: how far the clustered pass is from the naive
sum over every VPL, measured on a few pixels.

K pixels are drawn one per stratum of a K-tile grid over the frame (the
render border's part of it), seeded; the hit ones are shaded with every VPL
(the naive sum, the paper's reference), the others are 0 in both. The
per-pixel squared errors give the estimates, in the normalisation of
metrics.lab_rmse (exposure: the 99th luminance percentile, here of the bake
itself, as the naive image is not there) and metrics.rel_mse:

    LAB RMSE = sqrt(mean(dE^2)) / 100,  rel RMSE = sqrt(mean relative squared error)

with a bootstrap-t confidence interval on the mean of the squared errors,
mapped through the square root. The interval is for the whole
frame's RMSE against the naive image: the honesty of it is tested in
tests/test_estimate.py.

K follows a ray budget: the naive sum costs K x VPLs shadow rays, kept to
`budget` (default 5%) of the bake's own shadow and visibility rays, within
[MIN_PIXELS, MAX_PIXELS].
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from .metrics import exposure_of, to_lab

MIN_PIXELS, MAX_PIXELS = 64, 4096
DEFAULT_BUDGET = 0.05
CONFIDENCE = 0.95


@dataclasses.dataclass
class ErrorEstimate:
    pixels: int
    lab_rmse: float
    lab_low: float
    lab_high: float
    rel_rmse: float
    rel_low: float
    rel_high: float
    confidence: float
    seconds: float
    shadow_rays: int

    def as_stats(self) -> dict:
        return {f"error_{k}": v for k, v in dataclasses.asdict(self).items()}

    def line(self) -> str:
        return (f"LAB RMSE vs naive {self.lab_rmse:.4f} [{self.lab_low:.4f}, {self.lab_high:.4f}] "
                f"({100 * self.confidence:.0f}% CI, {self.pixels} px)")


def pixel_count(bake_rays: int, vpl_count: int, budget: float = DEFAULT_BUDGET) -> int:
    if vpl_count <= 0:
        return 0
    return int(np.clip(round(budget * bake_rays / vpl_count), MIN_PIXELS, MAX_PIXELS))


def stratified_pixels(width: int, height: int, k: int, seed: int, rows: slice | None = None,
                      cols: slice | None = None) -> np.ndarray:
    """k flat pixel indices (at most one per pixel), one drawn in each tile of
    a grid over the region, seeded."""
    r0, r1 = (rows.start, rows.stop) if rows is not None else (0, height)
    c0, c1 = (cols.start, cols.stop) if cols is not None else (0, width)
    h, w = r1 - r0, c1 - c0
    k = min(k, h * w)
    ny = max(1, int(round(math.sqrt(k * h / w))))
    nx = max(1, int(math.ceil(k / ny)))
    rng = np.random.default_rng([seed, 0x65727220])
    cells = rng.permutation(nx * ny)[:k]  # which tiles, when k is not a full grid
    cy, cx = np.divmod(cells, nx)
    ylo, yhi = r0 + (cy * h) // ny, r0 + ((cy + 1) * h) // ny
    xlo, xhi = c0 + (cx * w) // nx, c0 + ((cx + 1) * w) // nx
    y = ylo + (rng.random(k) * np.maximum(yhi - ylo, 1)).astype(int)
    x = xlo + (rng.random(k) * np.maximum(xhi - xlo, 1)).astype(int)
    return np.unique(np.minimum(y, r1 - 1) * width + np.minimum(x, c1 - 1))


def _interval(x: np.ndarray, confidence: float, resamples: int = 1000) -> tuple[float, float, float]:
    """(estimate, low, high) of sqrt(E[x]) from samples x >= 0: a bootstrap-t
    interval for the mean, mapped through the square root. Squared errors
    are right-skewed (a few pixels carry most of them), where Student's t
    interval covers the mean too rarely; measured over 10 scenes and
    settings at 64 pixels: t 90%, bootstrap-t 94.5% for a 95% interval."""
    n = len(x)
    m = float(x.mean())
    if n < 2:
        return math.sqrt(m), 0.0, math.inf
    se = float(x.std(ddof=1)) / math.sqrt(n)
    if se == 0:
        return math.sqrt(m), math.sqrt(m), math.sqrt(m)
    rng = np.random.default_rng(0x626f6f74)  # the same interval for the same samples
    b = x[rng.integers(0, n, (resamples, n))]
    bse = b.std(axis=1, ddof=1) / math.sqrt(n)
    ok = bse > 0
    t = (b.mean(axis=1)[ok] - m) / bse[ok]
    alpha = 1 - confidence
    t_hi, t_lo = np.quantile(t, [1 - alpha / 2, alpha / 2])
    return math.sqrt(m), math.sqrt(max(m - t_hi * se, 0.0)), math.sqrt(max(m - t_lo * se, 0.0))


def estimate_error(image: np.ndarray, pixels: np.ndarray, naive: np.ndarray, confidence: float = CONFIDENCE,
                   seconds: float = 0.0, rays: int = 0) -> ErrorEstimate:
    """The estimate from the bake (h * w, 3), the sampled flat pixels and the
    naive values there."""
    img = np.asarray(image, np.float64).reshape(-1, 3)
    ours = img[pixels]
    ref = np.asarray(naive, np.float64)
    k = exposure_of(img)
    d2 = np.sum((to_lab(ours, k) - to_lab(ref, k)) ** 2, axis=1) / 100.0 ** 2
    mean_b = img.mean()  # rel_mse's floor, from the bake: the naive mean is not known
    rel = np.mean((ours - ref) ** 2 / (ref ** 2 + 1e-2 * mean_b ** 2 + 1e-300), axis=1)
    lab, lab_lo, lab_hi = _interval(d2, confidence)
    r, r_lo, r_hi = _interval(rel, confidence)
    return ErrorEstimate(len(pixels), lab, lab_lo, lab_hi, r, r_lo, r_hi, confidence, seconds, rays)


def run_estimate(image_flat, hits, shader_naive, width, height, k, seed, rows=None, cols=None,
                 confidence=CONFIDENCE, progress=None) -> ErrorEstimate:
    """Samples k pixels, shades the hit ones with every VPL, and estimates."""
    t0 = time.perf_counter()
    pixels = stratified_pixels(width, height, k, seed, rows, cols)
    where = np.full(width * height, -1, np.int64)
    where[hits.pixel] = np.arange(len(hits.pixel))
    idx = where[pixels]
    naive = np.zeros((len(pixels), 3))
    lit = idx >= 0
    before = shader_naive.shadow_rays
    if lit.any():
        naive[lit] = shader_naive.shade(hits.points[idx[lit]], hits.normals[idx[lit]], progress)
    return estimate_error(image_flat, pixels, naive, confidence, time.perf_counter() - t0,
                          shader_naive.shadow_rays - before)
