#!/usr/bin/env python3
"""The naive VPL pass against Cycles' 'Diffuse Indirect' on the built-in
Cornell box, as the VPL count and the clamping change.

    .venv/bin/python tests/benchmarks/cycles_cornell.py [--res 64] [--spp 8192]

Ratios are means of our pass over Cycles' (back wall 10 cm from its edges,
and the whole frame); LAB RMSE as core/metrics.py defines it (it includes
Cycles' own noise at this sample count).
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path[:0] = [ROOT, os.path.dirname(HERE)]

from cycles_util import render_cycles  # noqa: E402
from test_cycles import back_wall_mask  # noqa: E402
import test_cycles  # noqa: E402
from vwspd_addon.core.metrics import lab_rmse  # noqa: E402
from vwspd_addon.core.procedural import cornell_box  # noqa: E402
from vwspd_addon.core.render import Settings, bake  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--res", type=int, default=64)
    ap.add_argument("--spp", type=int, default=8192)
    args = ap.parse_args()
    test_cycles.RES = args.res
    with tempfile.TemporaryDirectory() as tmp:
        blend = os.path.join(tmp, "cornell.blend")
        subprocess.run([sys.executable, os.path.join(ROOT, "blender_scenes", "from_core.py"), "cornell", blend],
                       check=True, capture_output=True)
        t = time.perf_counter()
        ref = render_cycles(blend, tmp + os.sep, args.res, args.spp)["DiffuseIndirect"]
        t_cycles = time.perf_counter() - t
    scene = cornell_box().validate()
    wall = back_wall_mask(scene)
    print(f"Cornell box {args.res}^2; Cycles {args.spp} spp in {t_cycles:.1f} s\n")
    print("| VPLs | clamp | back wall / Cycles | frame / Cycles | LAB RMSE | naive render s |")
    print("|---|---|---|---|---|---|")
    for vpls in (20_000, 100_000):
        for clamp in (4.0, 0.0):
            r = bake(scene, Settings(method="naive", vpls=vpls, clamp=clamp, width=args.res, height=args.res, seed=1))
            img = r.image
            print(f"| {r.stats['vpl_count']} | {clamp:g} | {img[wall].mean() / ref[wall].mean():.4f} | "
                  f"{img.mean() / ref.mean():.4f} | {lab_rmse(img, ref):.4f} | {r.stats['render_seconds']:.1f} |",
                  flush=True)


if __name__ == "__main__":
    main()
