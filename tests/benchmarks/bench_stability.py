#!/usr/bin/env python3
"""Accuracy side of the numerical-stability suite (issue: numerical stability):
how far each stiff case moves the pass, and what clamping costs.

    .venv/bin/python tests/benchmarks/bench_stability.py [--vpls 20000] [--resolution 64]

Writes tests/benchmarks/results_stability.json and prints markdown tables.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path[:0] = [ROOT, os.path.join(ROOT, "tests")]

from test_stability import transformed  # noqa: E402

from vwspd_addon.core.metrics import lab_rmse  # noqa: E402
from vwspd_addon.core.procedural import cornell_box, occluded_interior  # noqa: E402
from vwspd_addon.core.render import Settings, bake  # noqa: E402


def rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vpls", type=int, default=20_000)
    ap.add_argument("--resolution", type=int, default=64)
    ap.add_argument("--json", default=os.path.join(ROOT, "tests", "benchmarks", "results_stability.json"))
    args = ap.parse_args(argv)
    res = args.resolution

    def run(scene, **kw):
        return bake(scene, Settings(**{"vpls": args.vpls, "width": res, "height": res, **kw}))

    out = {"vpls": args.vpls, "resolution": res}
    ref = run(cornell_box()).image
    rows = []
    for name, scene in [("scale 1e-4", transformed(cornell_box(), scale=1e-4)),
                        ("scale 1e4", transformed(cornell_box(), scale=1e4)),
                        ("offset 1e5", transformed(cornell_box(), offset=(1e5, -5e4, 2.5e4))),
                        ("offset 1e6", transformed(cornell_box(), offset=(1e6, -5e5, 2.5e5)))]:
        img = run(scene).image
        rows.append(dict(case=name, rel_l2=rel(img, ref), mean_ratio=float(img.mean() / ref.mean()),
                         finite=bool(np.isfinite(img).all())))
    for p in (1e-6, 1e6):
        img = run(transformed(cornell_box(), power=p)).image / p
        rows.append(dict(case=f"light power x{p:g}", rel_l2=rel(img, ref), mean_ratio=float(img.mean() / ref.mean()),
                         finite=bool(np.isfinite(img).all())))
    out["invariance"] = rows

    clamp_rows = []
    for vpls in (args.vpls, 5 * args.vpls):
        free = run(cornell_box(), method="naive", clamp=0.0, vpls=vpls).image
        lum = free.sum(axis=2)
        for c in (0.0, 1.0, 2.0, 4.0, 8.0):
            img = run(cornell_box(), method="naive", clamp=c, vpls=vpls).image if c else free
            l = img.sum(axis=2)
            clamp_rows.append(dict(vpls=vpls, clamp=c, energy_removed=float(1 - img.sum() / free.sum()),
                                   peak_over_p99=float(l.max() / np.percentile(lum[lum > 0], 99)),
                                   lab_vs_unclamped=lab_rmse(img, free)))
    out["clamping"] = clamp_rows

    scene = occluded_interior(rooms=(2, 1))
    naive = run(scene, method="naive", vpls=10_000, width=48, height=48).image
    param_rows = []
    for method, eps, spv in [("wspd", 1.0, 0), ("wspd", 0.5, 0), ("wspd", 0.25, 0), ("wspd", 0.05, 0),
                             ("vwspd", 0.25, 1), ("vwspd", 0.25, 5), ("vwspd", 0.25, 64)]:
        r = run(scene, method=method, epsilon=eps, spv=spv, vpls=10_000, width=48, height=48)
        param_rows.append(dict(method=method, epsilon=eps, spv=spv, pairs=r.stats["pairs"],
                               lab=lab_rmse(r.image, naive), bytes_per_vpl=r.stats["bytes_per_vpl"],
                               shadow_rays_per_pixel=r.stats["shadow_rays_per_pixel"],
                               build_seconds=r.stats["build_seconds"]))
    out["parameters"] = param_rows
    with open(args.json, "w") as f:
        json.dump(out, f, indent=2)

    print(f"Cornell box {res}^2, {args.vpls} VPLs, vwspd against the unit scene at the origin:\n")
    print("| case | rel L2 | mean ratio | finite |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['rel_l2']:.2e} | {r['mean_ratio']:.5f} | {r['finite']} |")
    print("\nClamping (naive, against the unclamped naive pass):\n")
    print("| VPLs | clamp (spacings) | energy removed | brightest pixel / 99th pct | LAB RMSE |\n|---|---|---|---|---|")
    for r in clamp_rows:
        print(f"| {r['vpls']} | {r['clamp']:g} | {100 * r['energy_removed']:.2f}% | {r['peak_over_p99']:.2f} | "
              f"{r['lab_vs_unclamped']:.4f} |")
    print("\nParameters (2-room interior, 10k VPLs, 48^2, against naive):\n")
    print("| method | epsilon | spv | pairs | LAB RMSE | shadow rays/px | B/VPL | build s |\n|---|---|---|---|---|---|---|---|")
    for r in param_rows:
        print(f"| {r['method']} | {r['epsilon']} | {r['spv']} | {r['pairs']} | {r['lab']:.4f} | "
              f"{r['shadow_rays_per_pixel']:.1f} | {r['bytes_per_vpl']:.0f} | {r['build_seconds']:.2f} |")


if __name__ == "__main__":
    main()
