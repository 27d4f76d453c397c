#!/usr/bin/env python3
"""The benchmark of record (`python3 build.py bench`): the report of
`python -m vwspd_addon report` on the built-in scenes and, when
../shared/scenes is there, on veach_ajar, fireplace_room and sibenik (built
as .blend files by blender_scenes/import_ignis.py), at 512x512.

Full reports (with images) go to out/bench/<scene>/; their report.md,
runs.json and plot are copied to tests/benchmarks/reports/<scene>/, and
tests/benchmarks/RESULTS.md sums them up.

    python3 build.py bench [--scenes cornell,interior,...] [--resolution 512]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, ROOT)
SHARED = os.path.join(os.path.dirname(ROOT), "shared", "scenes")
REAL = {"veach_ajar": "veach_ajar/veach_ajar.json", "fireplace_room": "fireplace_room/fireplace_room.json",
        "sibenik": "sibenik/church.json"}
HERE = os.path.join(ROOT, "tests", "benchmarks")


def log(msg):
    print(f"bench: {msg}", file=sys.stderr, flush=True)


def scene_source(name: str, folder: str, resolution: int) -> str | None:
    if name in ("cornell", "interior"):
        return name
    path = os.path.join(SHARED, REAL[name])
    if not os.path.exists(path):
        log(f"{path} is not here: {name} left out")
        return None
    blend = os.path.join(folder, f"{name}.blend")
    r = subprocess.run([sys.executable, os.path.join(ROOT, "blender_scenes", "import_ignis.py"), path, blend,
                        "--resolution", str(resolution)], capture_output=True, text=True, timeout=1200)
    if r.returncode != 0:
        log(f"{name} could not be imported: {r.stderr.strip()[-300:]}")
        return None
    return blend


def pick(runs, name):
    return next((r for r in runs if r["name"] == name), None)


def fmt(v, spec):
    return "-" if v is None else format(v, spec)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="cornell,interior,veach_ajar,fireplace_room,sibenik")
    ap.add_argument("--resolution", type=int, default=512)
    args = ap.parse_args(argv)

    os.makedirs(os.path.join(ROOT, "out", "bench"), exist_ok=True)
    done = {}
    t_all = time.perf_counter()
    for name in args.scenes.split(","):
        out = os.path.join(ROOT, "out", "bench", name)
        src = scene_source(name, os.path.join(ROOT, "out", "bench"), args.resolution)
        if src is None:
            continue
        t0 = time.perf_counter()
        log(f"{name} ...")
        r = subprocess.run([sys.executable, "-m", "vwspd_addon", "report", src, "--out", out, "--resolution",
                            f"{args.resolution}x{args.resolution}"], cwd=ROOT, timeout=3600,
                           env={**os.environ, "PYTHONPATH": ROOT})
        if r.returncode != 0:
            log(f"{name}: the report failed (exit {r.returncode})")
            continue
        keep = os.path.join(HERE, "reports", name)
        os.makedirs(keep, exist_ok=True)
        for f in ("report.md", "runs.json", "error_vs_time.png"):
            shutil.copy(os.path.join(out, f), os.path.join(keep, f))
        done[name] = (json.load(open(os.path.join(out, "runs.json"))), time.perf_counter() - t0)
        log(f"{name}: {done[name][1]:.0f} s")
    write_results(done, args.resolution, time.perf_counter() - t_all)


def write_results(done: dict, res: int, seconds: float):
    lines = ["# Benchmark results", "",
             f"`python3 build.py bench` on {platform.machine()}, {os.cpu_count()} cores, {res}x{res}, "
             f"{seconds / 60:.1f} minutes in all. Each scene's full report (every run, the plot, the images) is "
             "written by `python -m vwspd_addon report SCENE`; the tables and plots are kept under "
             "[reports/](reports/). Errors: LAB RMSE against the naive sum over the same VPLs (on a pixel subset: "
             "the clustering error) and against a converged Cycles render (the total error, at a quarter of the "
             "resolution, Cycles being the slow part; our images box-averaged to it). Cycles times are scaled to "
             "the full resolution; 'Cycles at equal error' is the cheapest step of its ladder (16, 64, 256 spp, "
             "noisy or through the compositor's Denoise node) whose total error is at most vwspd's. 'cache pays "
             "from frame': caching the structure against rebuilding it per frame; 'beats Cycles from frame': vwspd "
             "(built once, then cached frames) against that Cycles step per frame.", "",
             "| scene | triangles | method | preprocess s | render s | shadow rays/px | pairs | LAB vs naive | "
             "LAB vs Cycles | FLIP vs Cycles | Cycles noise floor | cache pays from frame | beats Cycles from frame |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, (data, _) in done.items():
        s, runs = data["summary"], data["runs"]
        n = s["vpls"]
        be = s["break_even"]
        floor = s["cycles"]["noise_floor_lab"] if s["cycles"] else None
        rows = [("vwspd", pick(runs, f"vwspd_{n}_eps0.25_spv5")), ("wspd", pick(runs, f"wspd_{n}_eps0.25_spv0")),
                ("naive (scaled)", pick(runs, f"naive_{n}"))]
        cyc = [r for r in runs if r["method"] == "cycles"]
        if be.get("cycles_peer"):
            rows.append((f"Cycles at equal error ({be['cycles_peer'].replace('cycles_', '')})",
                         pick(runs, be["cycles_peer"])))
        elif cyc:
            best = min(cyc, key=lambda r: r.get("lab_vs_cycles", 1e9))
            rows.append((f"Cycles, best of the ladder ({best['name'].replace('cycles_', '')})", best))
        for k, (label, r) in enumerate(rows):
            if r is None:
                continue
            lead = (f"[{name}](reports/{name}/report.md) | {s['triangles']}" if k == 0 else " | ")
            tail = (f"{fmt(floor, '.4f')} | {fmt(be.get('cache_pays_from_frame'), 'd')} | "
                    f"{fmt(be.get('beats_cycles_from_frame'), 'd')}") if k == 0 else " | | "
            render = r["total_s"] if r["method"] == "cycles" else r["render_s"]  # Cycles: scaled to full size
            lines.append(f"| {lead} | {label} | {fmt(r['preprocess_s'], '.2f')} | {fmt(render, '.2f')} | "
                         f"{fmt(r['shadow_rays_per_px'], '.1f')} | {fmt(r['pairs'], 'd')} | "
                         f"{fmt(r.get('lab_vs_naive'), '.4f')} | {fmt(r.get('lab_vs_cycles'), '.4f')} | "
                         f"{fmt(r.get('flip_vs_cycles'), '.4f')} | {tail} |")
    lines += ["", "Error against time, per scene:", ""]
    lines += [f"![{name}](reports/{name}/error_vs_time.png)" for name in done]
    lines.append("")
    with open(os.path.join(HERE, "RESULTS.md"), "w") as f:
        f.write("\n".join(lines))
    log(f"wrote {os.path.join(HERE, 'RESULTS.md')}")


def rewrite(minutes: float, res: int = 512):
    """RESULTS.md again from the reports under out/bench/ (no rendering)."""
    done = {}
    for name in ("cornell", "interior", "veach_ajar", "fireplace_room", "sibenik"):
        path = os.path.join(ROOT, "out", "bench", name, "runs.json")
        if os.path.exists(path):
            done[name] = (json.load(open(path)), 0.0)
    write_results(done, res, 60 * minutes)


if __name__ == "__main__":
    main()
