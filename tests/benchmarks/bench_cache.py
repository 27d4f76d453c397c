#!/usr/bin/env python3
"""Structure cache benchmark (issue: the .blend-side structure cache): a
camera fly-through of the procedural interior, baked with the cache (frame 1
builds and stores, later frames load) and without it (every frame traces
VPLs and builds), and the break-even frame count.

    .venv/bin/python tests/benchmarks/bench_cache.py [--frames 10] [--vpls 100000] [--resolution 256]

Times are wall-clock seconds of the whole bake (VPLs, structure, primary
hits, shading) on this machine with all its cores.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shutil
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, ROOT)

from vwspd_addon.core.cache import StructureCache  # noqa: E402
from vwspd_addon.core.camera import look_at  # noqa: E402
from vwspd_addon.core.procedural import occluded_interior  # noqa: E402
from vwspd_addon.core.render import Settings, bake  # noqa: E402


def fly_through(scene, frames: int):
    """Cameras walking through the first room, turning as they go."""
    out = []
    for f in range(frames):
        t = f / max(1, frames - 1)
        eye = (1.0 + 3.5 * t, 1.0 + 2.0 * t, 1.6)
        target = (eye[0] + np.cos(0.4 + 0.8 * t), eye[1] + np.sin(0.4 + 0.8 * t), 1.3)
        out.append(dataclasses.replace(scene.camera, matrix=look_at(eye, target)))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--vpls", type=int, default=100_000)
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--json", default=os.path.join(ROOT, "tests", "benchmarks", "results_cache.json"))
    args = ap.parse_args(argv)
    scene = occluded_interior().validate()
    cams = fly_through(scene, args.frames)
    settings = Settings(vpls=args.vpls, width=args.resolution, height=args.resolution)
    folder = tempfile.mkdtemp(prefix="vwspd-bench-cache-")
    rows = []
    try:
        cache = StructureCache(folder)
        for use_cache in (True, False):
            for f, cam in enumerate(cams):
                scene.camera = cam
                t0 = time.perf_counter()
                r = bake(scene, settings, cache=cache if use_cache else None, shot="interior")
                total = time.perf_counter() - t0
                s = r.stats
                rows.append(dict(cache=use_cache, frame=f + 1, status=s["cache"], total_seconds=total,
                                 vpl_seconds=s["vpl_seconds"], build_seconds=s["build_seconds"],
                                 load_seconds=s.get("cache_load_seconds", 0.0),
                                 store_seconds=s.get("cache_store_seconds", 0.0),
                                 render_seconds=s["render_seconds"], primary_seconds=s["primary_seconds"]))
                print(f"cache={use_cache} frame {f + 1}: {s['cache']:4s} {total:6.2f} s", file=sys.stderr)
        size = cache.size()[0]
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    cached = [r for r in rows if r["cache"]]
    plain = [r for r in rows if not r["cache"]]
    first, later = cached[0]["total_seconds"], float(np.mean([r["total_seconds"] for r in cached[1:]]))
    every = float(np.mean([r["total_seconds"] for r in plain]))
    # Cumulative time with the cache falls below rebuilding every frame from
    # this frame count on.
    acc_c, acc_p, even = 0.0, 0.0, None
    for a, b in zip(cached, plain):
        acc_c += a["total_seconds"]
        acc_p += b["total_seconds"]
        if even is None and acc_c <= acc_p and a["frame"] > 1:
            even = a["frame"]
    summary = dict(first_frame_seconds=first, cached_frame_seconds=later, rebuild_frame_seconds=every,
                   load_seconds=float(np.mean([r["load_seconds"] for r in cached[1:]])),
                   store_seconds=cached[0]["store_seconds"], build_seconds=cached[0]["vpl_seconds"] +
                   cached[0]["build_seconds"], break_even_frames=even, entry_mb=size / 1e6,
                   total_cached=sum(r["total_seconds"] for r in cached),
                   total_rebuilt=sum(r["total_seconds"] for r in plain))
    out = dict(machine=platform.processor() or platform.machine(), cores=os.cpu_count(), vpls=args.vpls,
               resolution=args.resolution, frames=args.frames, summary=summary, rows=rows)
    with open(args.json, "w") as f:
        json.dump(out, f, indent=2)
    print("| frames | first frame s | cached frame s | rebuilt frame s | load s | store s | "
          "VPLs + build s | entry MB | total cached s | total rebuilt s | break-even |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    s = summary
    print(f"| {args.frames} | {s['first_frame_seconds']:.2f} | {s['cached_frame_seconds']:.2f} | "
          f"{s['rebuild_frame_seconds']:.2f} | {s['load_seconds']:.3f} | {s['store_seconds']:.3f} | "
          f"{s['build_seconds']:.2f} | {s['entry_mb']:.1f} | {s['total_cached']:.1f} | {s['total_rebuilt']:.1f} | "
          f"frame {s['break_even_frames']} |")


if __name__ == "__main__":
    main()
