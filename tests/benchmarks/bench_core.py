#!/usr/bin/env python3
"""Core benchmark (issue: V-WSPD core): naive vs wspd vs vwspd on the
procedural occluded interior, plus the 10^6-VPL geometric build.

    python3 build.py bench [--vpls 100000] [--resolution 512] [--naive-pixels 1024] [--json PATH]

naive is timed on a fixed random subset of the lit pixels and scaled to the
frame; the errors of wspd and vwspd are measured on that same subset against
it. Times are wall-clock seconds on this machine with all its cores.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, ROOT)

import vwspd_native  # noqa: E402

from vwspd_addon.core.metrics import lab_rmse, rel_l2  # noqa: E402
from vwspd_addon.core.procedural import occluded_interior  # noqa: E402
from vwspd_addon.core.rays import RayService  # noqa: E402
from vwspd_addon.core.render import Settings, Shader, clamp_distance, primary_hits  # noqa: E402
from vwspd_addon.core.structure import build_structure  # noqa: E402
from vwspd_addon.core.vpl import trace_vpls  # noqa: E402


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vpls", type=int, default=100_000)
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--epsilon", type=float, default=0.25)
    ap.add_argument("--spv", type=int, default=5)
    ap.add_argument("--naive-pixels", type=int, default=1024)
    ap.add_argument("--million", type=int, default=1_000_000, help="VPLs of the geometric build test (0 skips)")
    ap.add_argument("--json", default=os.path.join(ROOT, "tests", "benchmarks", "results_core.json"))
    args = ap.parse_args(argv)

    scene = occluded_interior().validate()
    res = args.resolution
    out = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
           "scene": scene.name, "triangles": int(len(scene.triangles)), "vpls_requested": args.vpls,
           "resolution": res, "epsilon": args.epsilon, "spv": args.spv}
    log(f"scene {scene.name}: {len(scene.triangles)} triangles")
    with RayService(scene.vertices, scene.triangles) as rays:
        t = time.perf_counter()
        vpls = trace_vpls(scene, rays, args.vpls, seed=1)
        out["vpl_seconds"] = time.perf_counter() - t
        out["vpl_count"] = len(vpls)
        hits = primary_hits(scene, rays, res, res)
        clamp = clamp_distance(scene, len(vpls), Settings().clamp)
        rng = np.random.default_rng(0)
        subset = np.sort(rng.choice(len(hits.pixel), min(args.naive_pixels, len(hits.pixel)), replace=False))
        log(f"{len(vpls)} VPLs; naive on {len(subset)} of {len(hits.pixel)} lit pixels")

        naive = Shader("naive", vpls, rays, scene.ray_eps, clamp)
        r0 = rays.seconds
        t = time.perf_counter()
        ref = naive.shade(hits.points[subset], hits.normals[subset])
        dt = time.perf_counter() - t
        out["naive"] = {"render_seconds_subset": dt, "pixels": len(subset),
                        "render_seconds_frame": dt * len(hits.pixel) / len(subset),
                        "shadow_rays_per_pixel": naive.shadow_rays / len(subset),
                        "embree_fraction": (rays.seconds - r0) / (dt * rays.threads)}

        for method, spv in (("wspd", 0), ("vwspd", args.spv)):
            log(f"{method}: building")
            s, st = build_structure(vpls, args.epsilon, spv, 1, rays, scene.ray_eps)
            shader = Shader(method, vpls, rays, scene.ray_eps, clamp, s)
            log(f"{method}: rendering")
            r0 = rays.seconds
            t = time.perf_counter()
            img = shader.shade(hits.points, hits.normals)
            dt = time.perf_counter() - t
            ray_s = rays.seconds - r0
            part = img[subset]
            out[method] = {
                "build_seconds": st.build_seconds, "octree_wspd_seconds": st.octree_wspd_seconds,
                "visibility_seconds": st.visibility_seconds, "visibility_ray_seconds": st.visibility_ray_seconds,
                "build_over_visibility_rays": st.build_seconds / st.visibility_ray_seconds if spv else None,
                "visibility_rays": st.visibility_rays,
                "visibility_rays_per_direction": st.visibility_rays / max(1, 2 * st.candidate_pairs),
                "candidate_pairs": st.candidate_pairs, "pairs": st.pairs,
                "bytes_per_vpl": st.structure_bytes / len(vpls),
                "render_seconds": dt, "ray_seconds": ray_s, "embree_fraction": ray_s / (dt * rays.threads),
                "shadow_rays": shader.shadow_rays, "shadow_rays_per_pixel": shader.shadow_rays / (res * res),
                "lab_rmse_vs_naive": lab_rmse(part[None], ref[None]), "rel_l2_vs_naive": rel_l2(part, ref),
                "speedup_vs_naive": out["naive"]["render_seconds_frame"] / dt,
            }
            del s
    w, v = out["wspd"], out["vwspd"]
    out["ratios"] = {"vwspd_over_wspd_lab": v["lab_rmse_vs_naive"] / w["lab_rmse_vs_naive"],
                     "vwspd_over_wspd_shadow_rays": v["shadow_rays"] / w["shadow_rays"]}

    if args.million:
        log(f"geometric build over {args.million} VPLs")
        with RayService(scene.vertices, scene.triangles) as rays:
            big = trace_vpls(scene, rays, args.million, seed=2)
        t = time.perf_counter()
        s = vwspd_native.Structure.build(big.positions, big.normals, big.power, args.epsilon, seed=1)
        t_pairs = time.perf_counter() - t
        s.set_pairs(None)
        s.release_candidates()
        out["million"] = {"vpls": len(big), "octree_wspd_seconds": t_pairs,
                          "build_seconds": time.perf_counter() - t,
                          "unordered_pairs_per_vpl": s.pair_count / 2 / len(big),
                          "bytes_per_vpl": s.nbytes / len(big)}
    with open(args.json, "w") as f:
        json.dump(out, f, indent=2)
    print(report(out))


def report(o):
    n, w, v = o["naive"], o["wspd"], o["vwspd"]
    lines = [f"{o['scene']} ({o['triangles']} triangles), {o['vpl_count']} VPLs, {o['resolution']}^2, "
             f"eps {o['epsilon']}, spv {o['spv']}; {o['machine']}", "",
             "| method | build s | render s | speed-up vs naive | shadow rays/px | pairs | LAB RMSE vs naive | rel L2 | in embreex | B/VPL |",
             "|---|---|---|---|---|---|---|---|---|---|",
             f"| naive | - | {n['render_seconds_frame']:.1f} (scaled from {n['pixels']} px) | 1 | "
             f"{n['shadow_rays_per_pixel']:.0f} | - | 0 | 0 | {100 * n['embree_fraction']:.0f}% | - |"]
    for name, r in (("wspd", w), ("vwspd", v)):
        lines.append(f"| {name} | {r['build_seconds']:.2f} | {r['render_seconds']:.2f} | {r['speedup_vs_naive']:.0f}x | "
                     f"{r['shadow_rays_per_pixel']:.1f} | {r['pairs']} | {r['lab_rmse_vs_naive']:.5f} | "
                     f"{r['rel_l2_vs_naive']:.4f} | {100 * r['embree_fraction']:.0f}% | {r['bytes_per_vpl']:.0f} |")
    r = o["ratios"]
    lines += ["", f"vwspd / wspd: LAB RMSE {r['vwspd_over_wspd_lab']:.2f}x, shadow rays {r['vwspd_over_wspd_shadow_rays']:.2f}x",
              f"vwspd build: {v['visibility_rays_per_direction']:.2f} visibility rays per candidate direction, "
              f"build wall {v['build_seconds']:.2f} s = {v['build_over_visibility_rays']:.2f}x its "
              f"{v['visibility_ray_seconds']:.2f} s inside embreex"]
    if "million" in o:
        m = o["million"]
        lines.append(f"geometric WSPD over {m['vpls']} VPLs: {m['build_seconds']:.2f} s "
                     f"(octree + pairs {m['octree_wspd_seconds']:.2f} s), {m['unordered_pairs_per_vpl']:.1f} pairs/VPL, "
                     f"{m['bytes_per_vpl']:.0f} B/VPL")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
