"""The three renderers of the pass, on one VPL set.

naive  every VPL for every shading point: the reference.
wspd   the geometric WSPD (spv = 0): one shadow ray per cluster of zeta_p.
vwspd  the V-WSPD of the paper: the same, over pairs kept by visibility.

The pass follows Cycles' Diffuse Indirect: irradiance / pi from light that
has bounced at least once, at the first camera hit, without the albedo of
the shaded surface. Pixels that see no geometry, or a surface without a
diffuse part (emitters, black albedo), are 0, as in Cycles.
"""
from __future__ import annotations

import dataclasses
import math
import resource
import threading
import time
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import vwspd_native

from .cache import StructureCache, cache_key
from .errors import InputError
from .estimate import pixel_count, run_estimate
from .rays import RayService
from .scene import Scene
from .structure import BuildStats, build_structure, check_budget
from .vpl import VPLSet, trace_vpls

METHODS = ("naive", "wspd", "vwspd")
RAYS_PER_TILE = 1 << 18


@dataclasses.dataclass
class Settings:
    method: str = "vwspd"
    vpls: int = 100_000
    epsilon: float = 0.25
    spv: int = 5
    seed: int = 0
    clamp: float = 4.0      # clamping distance in mean VPL spacings; 0 disables
    width: int = 512
    height: int = 512
    threads: int | None = None
    border: tuple | None = None  # Blender's render border (min_x, max_x, min_y, max_y), 0-1, y up
    crop: bool = False           # crop the image to the border, as use_crop_to_border
    albedo_pass: bool = False    # also the diffuse albedo at the first hit, as Cycles' Diffuse Color
    memory_budget: int | None = None  # bytes; None: 80% of physical memory
    error_estimate: bool = True  # estimate the error against naive on a few pixels (core/estimate.py)
    error_pixels: int | None = None  # pixels of the estimate; None: a 5% ray budget

    def validate(self) -> "Settings":
        if self.method not in METHODS:
            raise InputError(f"--method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if not isinstance(self.vpls, int) or self.vpls < 1:
            raise InputError(f"--vpls must be a whole number >= 1, got {self.vpls}")
        if not (isinstance(self.epsilon, (int, float)) and 0 < self.epsilon <= 1):
            raise InputError(f"--epsilon must be in (0, 1], got {self.epsilon}")
        if not isinstance(self.spv, int) or self.spv < 0:
            raise InputError(f"--spv must be a whole number >= 0, got {self.spv}")
        if not (math.isfinite(self.clamp) and self.clamp >= 0):
            raise InputError(f"--clamp must be finite and >= 0, got {self.clamp}")
        if self.width < 1 or self.height < 1:
            raise InputError(f"--resolution {self.width}x{self.height} is empty: use at least 1x1")
        if self.error_pixels is not None and not (isinstance(self.error_pixels, int) and self.error_pixels >= 2):
            raise InputError(f"--error-pixels must be a whole number >= 2, got {self.error_pixels}")
        if self.memory_budget is not None and not self.memory_budget > 0:
            raise InputError("--memory-budget must be > 0")
        if self.threads is not None and self.threads < 1:
            raise InputError("--threads must be >= 1")
        if self.border is not None:
            x0, x1, y0, y1 = self.border
            if not (0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1):
                raise InputError("the render border must satisfy 0 <= min < max <= 1 on both axes")
        return self

    def border_pixels(self) -> tuple[slice, slice]:
        """(rows, columns) of the image inside the render border, rows from the top."""
        if self.border is None:
            return slice(0, self.height), slice(0, self.width)
        x0, x1, y0, y1 = self.border
        cols = slice(int(round(x0 * self.width)), max(int(round(x1 * self.width)), int(round(x0 * self.width)) + 1))
        rows = slice(self.height - max(int(round(y1 * self.height)), int(round(y0 * self.height)) + 1),
                     self.height - int(round(y0 * self.height)))
        return rows, cols

    @property
    def structure_spv(self) -> int:
        return 0 if self.method == "wspd" else self.spv


@dataclasses.dataclass
class ShadingPoints:
    points: np.ndarray   # (m, 3) float64
    normals: np.ndarray  # (m, 3) float32, facing the viewer
    pixel: np.ndarray    # (m,) flat pixel index
    albedo: np.ndarray | None = None  # (m, 3) float32 diffuse albedo, when asked for

    def subset(self, keep: np.ndarray) -> "ShadingPoints":
        return ShadingPoints(self.points[keep], self.normals[keep], self.pixel[keep],
                             None if self.albedo is None else self.albedo[keep])


def clamp_distance(scene: Scene, vpl_count: int, clamp: float) -> float:
    """clamp mean VPL spacings, the spacing being sqrt(scene area / VPLs):
    scale free, and shrinking as the VPL count grows."""
    if clamp <= 0 or vpl_count == 0:
        return 0.0
    return clamp * math.sqrt(float(scene.areas.sum()) / vpl_count)


def primary_hits(scene: Scene, rays: RayService, width: int, height: int, albedo: bool = False) -> ShadingPoints:
    if scene.camera is None:
        raise InputError("the scene has no camera: add one and make it the scene's active camera")
    org, dirs, tnear, tfar = scene.camera.rays(width, height)
    start = org + dirs * tnear[:, None]
    prim, _, u, v = rays.intersect(start, dirs, np.maximum(tfar - tnear, 0))
    hit = prim >= 0
    if scene.holdout is not None:
        hit[hit] = ~scene.holdout[prim[hit]]  # holdout surfaces stay 0 in the pass
    hit = np.flatnonzero(hit)
    prim, u, v = prim[hit], u[hit].astype(np.float64), v[hit].astype(np.float64)
    # A surface with no diffuse part (an Emission material, a black albedo or
    # texel) reflects no indirect diffuse light: Cycles' Diffuse Indirect is
    # 0 there, and so is this pass (it leaves the albedo out otherwise).
    alb = scene.albedo_at(prim, u, v)
    diffuse = alb.max(axis=1) > 0
    if not diffuse.all():
        hit, prim, u, v, alb = hit[diffuse], prim[diffuse], u[diffuse], v[diffuse], alb[diffuse]
    d = dirs[hit]
    ng = scene.face_normals[prim]
    ng = np.where((np.einsum("ij,ij->i", ng, d) > 0)[:, None], -ng, ng)
    ns = scene.shading_normals(prim, u, v)
    ns = np.where((np.einsum("ij,ij->i", ns, ng) < 0)[:, None], -ns, ns)
    return ShadingPoints(scene.surface_points(prim, u, v), _unit32(ns), hit, alb if albedo else None)


class Shader:
    """Shades arbitrary surface points with one method, tile by tile on a
    thread pool: native ray emission, embreex, native accumulation, each
    without the GIL."""

    def __init__(self, method: str, vpls: VPLSet, rays: RayService, ray_eps: float, clamp: float,
                 structure: vwspd_native.Structure | None = None):
        if method != "naive" and structure is None and len(vpls):
            raise InputError(f"method {method} needs a structure")
        self.method, self.vpls, self.rays, self.structure = method, vpls, rays, structure
        self.ray_eps, self.clamp = ray_eps, clamp
        self.shadow_rays = 0
        self.clusters = 0

    def shade(self, points: np.ndarray, normals: np.ndarray, progress=None) -> np.ndarray:
        m = len(points)
        out = np.zeros((m, 3))
        if m == 0 or len(self.vpls) == 0:
            return out
        points = np.ascontiguousarray(points, dtype=np.float64)
        normals = _unit32(normals)
        if self.method == "naive":
            tile = max(1, RAYS_PER_TILE // len(self.vpls))
        else:
            tile = 512
        tiles = [(lo, min(lo + tile, m)) for lo in range(0, m, tile)]
        done = 0
        local = threading.local()  # one reusable ray buffer per worker thread

        def run(lohi):
            lo, hi = lohi
            buf = getattr(local, "buffer", None)
            if buf is None:
                buf = local.buffer = vwspd_native.RayBuffer()
            if self.method == "naive":
                v = self.vpls
                org, dirs, tfar, contrib, point = vwspd_native.naive_rays(
                    v.positions, v.normals, v.power, points[lo:hi], normals[lo:hi], self.ray_eps, self.clamp, buf)
                clusters = len(tfar)
            else:
                org, dirs, tfar, contrib, point, per_point = self.structure.cut_rays(
                    points[lo:hi], normals[lo:hi], self.ray_eps, self.clamp, buf)
                clusters = int(per_point.sum())
            occluded = self.rays.occluded_serial(org, dirs, tfar)
            return lo, hi, vwspd_native.accumulate(point, contrib, occluded, hi - lo), len(tfar), clusters

        pool = ThreadPoolExecutor(self.rays.threads, thread_name_prefix="vwspd-shade")
        try:
            for lo, hi, values, count, clusters in pool.map(run, tiles):
                out[lo:hi] = values
                self.shadow_rays += count
                self.clusters += clusters
                done += hi - lo
                if progress:
                    progress("rendering", done / m)  # may raise to cancel
        finally:
            pool.shutdown(wait=True, cancel_futures=True)  # a cancel waits for running tiles only
        return out


@dataclasses.dataclass
class BakeResult:
    image: np.ndarray   # (height, width, 3) float32, row 0 at the top
    stats: dict
    vpls: VPLSet                      # in world space
    structure: vwspd_native.Structure | None  # in the bake's frame: world minus stats['origin']
    albedo: np.ndarray | None = None  # (height, width, 3) float32 when Settings.albedo_pass


def bake(scene: Scene, settings: Settings, progress=None, cache: StructureCache | None = None,
         shot: str = "") -> BakeResult:
    """The whole pass: VPLs and structure (from the cache when it holds
    them), primary hits, shading. shot names the scene for the cache's
    explanations of a miss."""
    settings.validate()
    scene.validate()
    if scene.camera is None:
        raise InputError("the scene has no camera: add one and make it the scene's active camera")
    stats: dict = {"scene": scene.name, "triangles": int(len(scene.triangles))}
    stats["estimated_bytes"] = check_budget(settings.vpls, settings.method, settings.memory_budget)
    # The key is of the scene as given (what the artist changed is what the
    # cache reports); the bake runs in a frame centred on the scene, where
    # float32 rays keep their precision, and its VPLs, structure and cache
    # entry live in that frame (its offset follows from the geometry).
    key = cache_key(scene, settings)
    scene, origin = scene.centred()
    stats["origin"] = [float(x) for x in origin]
    stats["structure_hash"] = key.digest[:16]
    with RayService(scene.vertices, scene.triangles, settings.threads) as rays:
        vpls, structure, build = _vpls_and_structure(scene, settings, rays, key, cache, shot, stats, progress)
        t1 = time.perf_counter()
        hits = primary_hits(scene, rays, settings.width, settings.height, settings.albedo_pass)
        if settings.border is not None:
            rows, cols = settings.border_pixels()
            y, x = np.divmod(hits.pixel, settings.width)
            hits = hits.subset((y >= rows.start) & (y < rows.stop) & (x >= cols.start) & (x < cols.stop))
        stats["primary_seconds"] = time.perf_counter() - t1
        clamp = clamp_distance(scene, len(vpls), settings.clamp)
        shader = Shader(settings.method, vpls, rays, scene.ray_eps, clamp, structure)
        ray_t0 = rays.seconds
        t2 = time.perf_counter()
        values = shader.shade(hits.points, hits.normals, progress)
        render_seconds = time.perf_counter() - t2
        ray_seconds = rays.seconds - ray_t0
        threads = rays.threads
        image = np.zeros((settings.width * settings.height, 3), np.float32)
        image[hits.pixel] = values
        if not np.isfinite(image).all():  # never hand a silently wrong image on
            raise RuntimeError("the pass has NaN or Inf pixels: please report this scene")
        if settings.error_estimate and settings.method != "naive" and len(vpls):
            k = settings.error_pixels or pixel_count(shader.shadow_rays + build.visibility_rays, len(vpls))
            rows, cols = settings.border_pixels() if settings.border is not None else (None, None)
            est = run_estimate(image, hits, Shader("naive", vpls, rays, scene.ray_eps, clamp),
                               settings.width, settings.height, k, settings.seed, rows, cols,
                               progress=progress)  # a cancel also stops the estimate
            stats.update(est.as_stats())
            stats["error_line"] = est.line()
    pixels = settings.width * settings.height
    stats.update(
        method=settings.method, vpl_count=len(vpls), light_paths=vpls.paths, epsilon=settings.epsilon,
        spv=settings.structure_spv if settings.method != "naive" else 0, seed=settings.seed,
        clamp=settings.clamp, clamp_distance=clamp, width=settings.width, height=settings.height,
        threads=threads, build_seconds=build.build_seconds, octree_wspd_seconds=build.octree_wspd_seconds,
        visibility_seconds=build.visibility_seconds, visibility_ray_seconds=build.visibility_ray_seconds,
        visibility_rays=build.visibility_rays, candidate_pairs=build.candidate_pairs,
        visibility_rays_per_direction=build.visibility_rays / max(1, 2 * build.candidate_pairs),
        pairs=build.pairs, nodes=build.nodes, structure_bytes=build.structure_bytes,
        bytes_per_vpl=build.structure_bytes / max(1, len(vpls)),
        render_seconds=render_seconds, ray_seconds=ray_seconds,
        embree_fraction=ray_seconds / max(1e-12, render_seconds * threads),
        shadow_rays=shader.shadow_rays, shadow_rays_per_pixel=shader.shadow_rays / pixels,
        clusters_per_point=shader.clusters / max(1, len(hits.pixel)),
        peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    )
    image = image.reshape(settings.height, settings.width, 3)
    albedo = None
    if hits.albedo is not None:
        albedo = np.zeros((settings.width * settings.height, 3), np.float32)
        albedo[hits.pixel] = hits.albedo
        albedo = albedo.reshape(settings.height, settings.width, 3)
    if settings.border is not None and settings.crop:
        rows, cols = settings.border_pixels()
        image = np.ascontiguousarray(image[rows, cols])
        albedo = None if albedo is None else np.ascontiguousarray(albedo[rows, cols])
    world_vpls = dataclasses.replace(vpls, positions=vpls.positions + origin)
    return BakeResult(image, stats, world_vpls, structure, albedo)


def _vpls_and_structure(scene, settings, rays, key, cache, shot, stats, progress):
    """From the cache on a hit; else traced and built (and cached)."""
    if cache is not None:
        entry, why = cache.load(key, shot, rays.threads)
        if entry is not None:
            b = entry.build
            stats.update(cache="hit", cache_load_seconds=entry.load_seconds, cache_file=entry.path,
                         vpl_seconds=0.0, cached_build_seconds=float(b.get("total_seconds", 0.0)))
            build = BuildStats(**{f.name: b[f.name] for f in dataclasses.fields(BuildStats)
                                  if isinstance(b.get(f.name), (int, float))})
            build.build_seconds = build.octree_wspd_seconds = 0.0
            build.visibility_seconds = build.visibility_ray_seconds = 0.0
            if entry.structure is not None:
                build.structure_bytes = entry.structure.nbytes
            return entry.vpls, entry.structure, build
        stats.update(cache="miss", cache_reason=why)
    else:
        stats["cache"] = "off"
    t0 = time.perf_counter()
    vpls = trace_vpls(scene, rays, settings.vpls, settings.seed, progress)
    stats["vpl_seconds"] = time.perf_counter() - t0
    structure, build = None, BuildStats()
    if settings.method != "naive" and len(vpls):
        structure, build = build_structure(vpls, settings.epsilon, settings.structure_spv, settings.seed,
                                           rays, scene.ray_eps, progress)
    if cache is not None and len(vpls):
        t1 = time.perf_counter()
        record = {**dataclasses.asdict(build), "vpl_seconds": stats["vpl_seconds"],
                  "total_seconds": stats["vpl_seconds"] + build.build_seconds}
        note = cache.store(key, vpls, structure, record, shot)
        stats["cache_store_seconds"] = time.perf_counter() - t1
        stats["cache_file"] = cache.path(key)
        if note:
            stats["cache_note"] = note
            warnings.warn(note, stacklevel=3)
    return vpls, structure, build


def _unit32(n: np.ndarray) -> np.ndarray:
    n = np.asarray(n, dtype=np.float64)
    return np.ascontiguousarray(n / np.linalg.norm(n, axis=1, keepdims=True), dtype=np.float32)
