"""The embreex ray service: closest hits and occlusion, split over threads.

embreex releases the GIL inside EmbreeScene.run(), so chunks of one batch run
in parallel on every core. It casts from tnear = 0 in float32: callers offset
their origins (Scene.ray_eps) and pass tfar as a distance."""
from __future__ import annotations

import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

CHUNK = 1 << 16  # rays per embreex call: large enough to hide the call's cost


def default_threads() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


class RayService:
    def __init__(self, vertices: np.ndarray, triangles: np.ndarray, threads: int | None = None):
        self.threads = threads or default_threads()
        self._scene = rtcore_scene.EmbreeScene()
        # Keep the arrays alive as long as the scene: embree reads them in place.
        self._v = np.ascontiguousarray(vertices, dtype=np.float32)
        self._t = np.ascontiguousarray(triangles, dtype=np.int32)
        self._mesh = TriangleMesh(self._scene, self._v, self._t)
        self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="vwspd-rays") if self.threads > 1 else None
        self._lock = threading.Lock()
        self.seconds = 0.0  # time spent inside embreex, summed over threads
        self.rays = 0

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _account(self, seconds: float, count: int) -> None:
        with self._lock:
            self.seconds += seconds
            self.rays += count

    # -- single-threaded calls, for callers that are already on a worker thread
    def occluded_serial(self, org: np.ndarray, dirs: np.ndarray, tfar: np.ndarray) -> np.ndarray:
        """uint8 flags, 1 where something lies on the segment [0, tfar)."""
        out = np.empty(len(tfar), dtype=np.uint8)
        spent = 0.0
        for lo in range(0, len(tfar), CHUNK):
            hi = min(lo + CHUNK, len(tfar))
            t0 = time.perf_counter()
            hit = self._scene.run(org[lo:hi], dirs[lo:hi], dists=tfar[lo:hi], query="OCCLUDED")
            spent += time.perf_counter() - t0
            out[lo:hi] = hit != -1
        self._account(spent, len(tfar))
        return out

    def intersect_serial(self, org: np.ndarray, dirs: np.ndarray, tfar: np.ndarray | None = None):
        t0 = time.perf_counter()
        r = self._scene.run(org, dirs, dists=tfar, output=1)
        self._account(time.perf_counter() - t0, len(org))
        return r["primID"], r["tfar"], r["u"], r["v"]

    # -- batch calls, split over the pool
    def occluded(self, org, dirs, tfar) -> np.ndarray:
        org, dirs, tfar = _f32(org, 3), _f32(dirs, 3), _f32(tfar, 1)
        if len(tfar) == 0:
            return np.zeros(0, dtype=np.uint8)
        return np.concatenate(self._map(lambda s: self.occluded_serial(org[s], dirs[s], tfar[s]), len(tfar)))

    def intersect(self, org, dirs, tfar=None):
        """Closest hits before tfar (default: unbounded): (primID, -1 for a
        miss; t; u; v)."""
        org, dirs = _f32(org, 3), _f32(dirs, 3)
        if len(org) == 0:
            return np.zeros(0, np.int32), np.zeros(0, np.float32), np.zeros(0, np.float32), np.zeros(0, np.float32)
        tfar = np.full(len(org), 1e37, np.float32) if tfar is None else _f32(tfar, 1)
        parts = self._map(lambda s: self.intersect_serial(org[s], dirs[s], tfar[s]), len(org))
        return tuple(np.concatenate([p[k] for p in parts]) for k in range(4))

    def _map(self, fn, count):
        slices = [slice(lo, min(lo + CHUNK, count)) for lo in range(0, count, CHUNK)]
        if self._pool is None or len(slices) == 1:
            return [fn(s) for s in slices]
        return list(self._pool.map(fn, slices))


def _f32(a, cols):
    a = np.ascontiguousarray(a, dtype=np.float32)
    return a.reshape(-1, cols) if cols > 1 else a.reshape(-1)
