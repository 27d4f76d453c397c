"""`python -m vwspd_addon report SCENE`: error against run time on one scene.

Sweeps methods and parameters one factor at a time around the defaults
(wspd; vwspd with spv 1, 2, 4, 5, 8; epsilon 0.5, 0.25, 0.125; VPL counts
10k, 100k, 600k where they fit the memory budget) and runs Cycles on the
same .blend as the peer ('Diffuse Indirect' at a ladder of samples, noisy
and through the compositor's Denoise node). Two references, each named:

- naive: the sum over every VPL of the same VPL set, on a seeded subset of
  the lit pixels (the full frame is too slow; its time is scaled to the
  frame). The error against it is the clustering error (the paper's).
- cycles: a converged Cycles render (two halves of the reference samples
  with different seeds, averaged; half their difference is its own noise
  floor), at the Cycles resolution; our images are box-averaged to it. The
  error against it is the total error, the VPL method's bias included.

Writes into --out: report.md, runs.json, error_vs_time.png, and per run the
tone-mapped image and its LAB error image (x128, as the paper's Table 2)
against the Cycles reference under images/ and errors/.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

SPV_SWEEP = (1, 2, 4, 5, 8)
EPS_SWEEP = (0.5, 0.25, 0.125)
VPL_SWEEP = (10_000, 100_000, 600_000)
LADDER = (16, 64, 256)


@dataclasses.dataclass
class Plan:
    resolution: tuple = (512, 512)
    vpls: int = 100_000
    vpl_sweep: tuple = VPL_SWEEP
    spv_sweep: tuple = SPV_SWEEP
    eps_sweep: tuple = EPS_SWEEP
    naive_pixels: int = 1024
    naive_rays: float = 1e8         # at most pixels x VPLs shadow rays per naive reference
    cycles: bool = True
    ladder: tuple = LADDER
    reference_spp: int = 2048
    cycles_factor: int = 4          # Cycles renders at resolution / factor
    seed: int = 0

    @classmethod
    def tiny(cls) -> "Plan":
        """Seconds on the Cornell box: for the test suite."""
        return cls(resolution=(32, 32), vpls=3000, vpl_sweep=(1000, 3000), spv_sweep=(1, 5), eps_sweep=(0.5, 0.25),
                   naive_pixels=128, ladder=(4, 16), reference_spp=64, cycles_factor=2)


def _log(msg):
    sys.stderr.write(f"report: {msg}\n")
    sys.stderr.flush()


def load_scene(name: str, folder: str):
    """(core scene, .blend for Cycles or None): a built-in scene (written to a
    .blend by blender_scenes/from_core.py when the checkout has it) or a
    .blend (exported in this process with bpy)."""
    from .core.errors import InputError
    from .core.procedural import BUILTIN

    if name in BUILTIN:
        blend = os.path.join(folder, f"{name}.blend")
        script = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "blender_scenes",
                              "from_core.py")
        if os.path.exists(script):
            r = subprocess.run([sys.executable, script, name, blend], capture_output=True, text=True, timeout=600)
            if r.returncode != 0:
                _log(f"cannot write {name} as a .blend, Cycles left out: {r.stderr.strip()[-300:]}")
                blend = None
        else:
            blend = None
        return BUILTIN[name](), blend
    if not name.endswith(".blend") or not os.path.isfile(name):
        raise InputError(f"unknown scene {name!r}: give a .blend file or one of {', '.join(BUILTIN)}")
    import bpy

    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()
    from . import registration
    from .export import export_scene

    if not hasattr(bpy.types.ViewLayer, "vwspd"):
        registration.register()
    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(name))
    scene, rep = export_scene(bpy.context)
    for w in rep.warnings:
        _log(f"warning: {w}")
    return scene, os.path.abspath(name)


def configurations(plan: Plan, budget_ok) -> list[dict]:
    n = plan.vpls
    out = [dict(method="wspd", vpls=n, epsilon=0.25, spv=0)]
    out += [dict(method="vwspd", vpls=n, epsilon=0.25, spv=k) for k in plan.spv_sweep]
    out += [dict(method="vwspd", vpls=n, epsilon=e, spv=5) for e in plan.eps_sweep if e != 0.25]
    out += [dict(method="vwspd", vpls=m, epsilon=0.25, spv=5) for m in plan.vpl_sweep if m != n and budget_ok(m)]
    return out


def run_name(c: dict) -> str:
    if c["method"] == "cycles":
        return f"cycles_{c['spp']}spp" + ("_denoised" if c.get("denoised") else "")
    if c["method"] == "naive":
        return f"naive_{c['vpls']}"
    return f"{c['method']}_{c['vpls']}_eps{c['epsilon']:g}_spv{c['spv']}"


def downsample(img: np.ndarray, f: int) -> np.ndarray:
    h, w, _ = img.shape
    return img[:h - h % f, :w - w % f].reshape(h // f, f, w // f, f, 3).mean(axis=(1, 3))


def report(scene_name: str, out: str, plan: Plan | None = None) -> dict:
    from .core import exr
    from .core.metrics import exposure_of, flip, lab_distance, lab_rmse, rel_mse
    from .core.rays import RayService
    from .core.render import Settings, Shader, bake, primary_hits
    from .core.structure import fits_budget

    plan = plan or Plan()
    os.makedirs(os.path.join(out, "images"), exist_ok=True)
    os.makedirs(os.path.join(out, "errors"), exist_ok=True)
    work = tempfile.mkdtemp(prefix="vwspd-report-")
    try:
        scene, blend = load_scene(scene_name, work)
        scene.validate()
        w, h = plan.resolution
        runs, images = [], {}

        def settings(c):
            return Settings(method=c["method"], vpls=c["vpls"], epsilon=c["epsilon"], spv=c["spv"], seed=plan.seed,
                            width=w, height=h, error_estimate=False)

        # ---- our methods
        vpl_sets = {}
        for c in configurations(plan, lambda m: fits_budget(m, "vwspd")):
            _log(f"{run_name(c)}")
            r = bake(scene, settings(c))
            s = r.stats
            vpl_sets.setdefault(c["vpls"], (r.vpls, s["vpl_seconds"], s["clamp_distance"]))
            pre = s["vpl_seconds"] + s["build_seconds"]
            row = dict(c, name=run_name(c), preprocess_s=pre, render_s=s["primary_seconds"] + s["render_seconds"],
                       total_s=pre + s["primary_seconds"] + s["render_seconds"],
                       shadow_rays_per_px=s["shadow_rays_per_pixel"], pairs=s["pairs"],
                       structure_mb=s["structure_bytes"] / 1e6, peak_rss_mb=s["peak_rss_mb"])
            runs.append(row)
            images[row["name"]] = r.image

        # ---- naive on a subset of the lit pixels, per VPL set
        centred, origin = scene.centred()
        naive = {}
        with RayService(centred.vertices, centred.triangles) as rays:
            hits = primary_hits(centred, rays, w, h)
            rng = np.random.default_rng(plan.seed + 77)
            order = rng.permutation(len(hits.pixel))  # nested subsets: fewer pixels for more VPLs
            for n, (vpls, vpl_seconds, clamp) in sorted(vpl_sets.items()):
                k = int(min(plan.naive_pixels, max(64, plan.naive_rays / max(1, len(vpls))), len(hits.pixel)))
                pick = np.sort(order[:k])
                _log(f"naive over {len(vpls)} VPLs on {len(pick)} pixels")
                local = dataclasses.replace(vpls, positions=vpls.positions - origin)
                shader = Shader("naive", local, rays, centred.ray_eps, clamp)
                t0 = time.perf_counter()
                values = shader.shade(hits.points[pick], hits.normals[pick])
                t = (time.perf_counter() - t0) * len(hits.pixel) / max(1, len(pick))
                naive[n] = (hits.pixel[pick], values)
                runs.append(dict(method="naive", vpls=n, epsilon=None, spv=None, name=run_name(dict(method="naive", vpls=n)),
                                 preprocess_s=vpl_seconds, render_s=t, total_s=vpl_seconds + t,
                                 shadow_rays_per_px=shader.shadow_rays / max(1, len(pick)) * len(hits.pixel) / (w * h),
                                 pairs=None, structure_mb=0.0, peak_rss_mb=None, scaled_from_pixels=int(len(pick))))
        for row in runs:
            flat, ref = naive[row["vpls"]]
            img = images[row["name"]].reshape(-1, 3)[flat] if row["method"] != "naive" else ref
            row["lab_vs_naive"] = lab_rmse(img[None].astype(np.float64), ref[None])
            row["relmse_vs_naive"] = rel_mse(img, ref)

        # ---- Cycles: reference and ladder
        cyc = None
        if plan.cycles and blend is not None:
            from .cycles_peer import CyclesError, render

            f = plan.cycles_factor
            cw, ch = max(1, w // f), max(1, h // f)
            try:
                _log(f"Cycles reference: 2 x {plan.reference_spp // 2} spp at {cw}x{ch}")
                halves = [render(blend, os.path.join(work, f"ref{k}"), cw, ch, plan.reference_spp // 2, seed=11 + k)
                          for k in range(2)]
                a, b = (x[0]["DiffuseIndirect"] for x in halves)
                reference = 0.5 * (a + b)
                cyc = dict(width=cw, height=ch, spp=plan.reference_spp, seconds=sum(x[1] for x in halves),
                           noise_floor_lab=0.5 * lab_rmse(a, b), image=reference)
                for spp in plan.ladder:
                    _log(f"Cycles {spp} spp")
                    px, sec = render(blend, os.path.join(work, f"c{spp}"), cw, ch, spp, seed=3, denoise=True)
                    for den in (False, True):
                        c = dict(method="cycles", spp=spp, denoised=den)
                        img = px["DiffuseIndirectDenoised" if den else "DiffuseIndirect"]
                        scale = (w * h) / (cw * ch)
                        runs.append(dict(c, name=run_name(c), vpls=None, epsilon=None, spv=None, preprocess_s=0.0,
                                         render_s=sec, render_s_at_full=sec * scale, total_s=sec * scale,
                                         shadow_rays_per_px=None, pairs=None, structure_mb=0.0, peak_rss_mb=None))
                        images[run_name(c)] = img
            except CyclesError as e:
                _log(f"Cycles left out: {str(e).splitlines()[0]}")
                cyc = None
        if cyc is not None:
            for row in runs:
                if row["name"] not in images:
                    continue
                img = images[row["name"]]
                if row["method"] != "cycles":
                    img = downsample(img, plan.cycles_factor)
                row["lab_vs_cycles"] = lab_rmse(img, cyc["image"])
                row["relmse_vs_cycles"] = rel_mse(img, cyc["image"])
                row["flip_vs_cycles"] = flip(img, cyc["image"])
                d = np.clip(lab_distance(img, cyc["image"]) / 100.0 * 128.0, 0, 1)
                grey = (np.repeat(d[:, :, None], 3, axis=2) * 255 + 0.5).astype(np.uint8)
                exr.write_png(os.path.join(out, "errors", f"{row['name']}_x128.png"), grey)

        # ---- images
        # One exposure for all: the default vwspd image's 99th percentile at 0.8.
        k = 0.8 * exposure_of(images[run_name(dict(method="vwspd", vpls=plan.vpls, epsilon=0.25, spv=5))])
        for name, img in images.items():
            exr.write_preview(os.path.join(out, "images", f"{name}.png"), img, exposure=k)
        if cyc is not None:
            exr.write_preview(os.path.join(out, "images", "cycles_reference.png"), cyc["image"], exposure=k)

        # ---- break-even frame counts
        default = next(r for r in runs if r["name"] == run_name(dict(method="vwspd", vpls=plan.vpls, epsilon=0.25,
                                                                      spv=5)))
        be = _break_even(scene, settings(dict(default)), default, runs, cyc)
        summary = dict(scene=os.path.splitext(os.path.basename(scene_name))[0], resolution=[w, h], vpls=plan.vpls, triangles=int(len(scene.triangles)),
                       cycles=None if cyc is None else {k: v for k, v in cyc.items() if k != "image"},
                       break_even=be, naive_pixels={str(n): int(len(v[0])) for n, v in naive.items()})
        data = dict(summary=summary, runs=runs)
        with open(os.path.join(out, "runs.json"), "w") as fh:
            json.dump(data, fh, indent=2, default=float)
        _plot(runs, os.path.join(out, "error_vs_time.png"), scene_name)
        with open(os.path.join(out, "report.md"), "w") as fh:
            fh.write(markdown(data))
        return data
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _break_even(scene, settings, default, runs, cyc) -> dict:
    """Frames from which caching the structure beats rebuilding it every
    frame, and from which vwspd beats Cycles at equal total error."""
    from .core.cache import StructureCache
    from .core.render import bake

    folder = tempfile.mkdtemp(prefix="vwspd-report-cache-")
    try:
        c = StructureCache(folder)
        first = bake(scene, settings, cache=c).stats
        second = bake(scene, settings, cache=c).stats
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    build = first["vpl_seconds"] + first["build_seconds"]
    load, store = second.get("cache_load_seconds", 0.0), first.get("cache_store_seconds", 0.0)
    per_frame = second["primary_seconds"] + second["render_seconds"]
    out = dict(build_s=build, load_s=load, store_s=store, frame_s_cached=per_frame,
               cache_pays_from_frame=(1 + math.ceil(store / (build - load)) if build > load else None))
    if cyc is not None and "lab_vs_cycles" in default:
        target = default["lab_vs_cycles"]
        peers = [r for r in runs if r["method"] == "cycles" and r.get("lab_vs_cycles", 1e9) <= target]
        if peers:
            p = min(peers, key=lambda r: r["total_s"])
            gain = p["total_s"] - per_frame
            out.update(cycles_peer=p["name"], cycles_frame_s=p["total_s"],
                       beats_cycles_from_frame=(math.ceil((build + store) / gain) if gain > 0 else None))
        else:
            out.update(cycles_peer=None, note="no Cycles step of the ladder reaches vwspd's total error")
    return out


def _plot(runs, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    groups = [("wspd", lambda r: r["method"] == "wspd", "s"),
              ("vwspd: spv", lambda r: r["method"] == "vwspd" and r["epsilon"] == 0.25 and r["vpls"] == _default(runs),
               "o"),
              ("vwspd: epsilon", lambda r: r["method"] == "vwspd" and r["spv"] == 5 and r["vpls"] == _default(runs),
               "^"),
              ("vwspd: VPLs", lambda r: r["method"] == "vwspd" and r["spv"] == 5 and r["epsilon"] == 0.25, "D"),
              ("naive (scaled)", lambda r: r["method"] == "naive", "x"),
              ("Cycles", lambda r: r["method"] == "cycles" and not r["denoised"], "v"),
              ("Cycles + Denoise node", lambda r: r["method"] == "cycles" and r["denoised"], "P")]
    for ax, key, label in ((axes[0], "lab_vs_naive", "LAB RMSE vs naive (clustering error)"),
                           (axes[1], "lab_vs_cycles", "LAB RMSE vs converged Cycles (total error)")):
        for name, sel, marker in groups:
            pts = sorted((r["total_s"], r[key]) for r in runs if sel(r) and r.get(key) is not None and r[key] > 0)
            if pts:
                ax.plot(*zip(*pts), marker=marker, label=name)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("total time per frame, s (preprocess + render)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _default(runs):
    return max((r["vpls"] for r in runs if r["method"] == "wspd"), default=None)


def _fmt(v, spec):
    return "-" if v is None else format(v, spec)


def markdown(data: dict) -> str:
    s, runs = data["summary"], data["runs"]
    lines = [f"# vwspd report: {s['scene']}", "",
             f"{s['triangles']} triangles, {s['resolution'][0]}x{s['resolution'][1]}, default {s['vpls']} VPLs. "
             f"naive on a seeded subset of the lit pixels (per VPL count: "
             f"{', '.join(f'{k}: {v}' for k, v in s['naive_pixels'].items())}), its render time scaled to the frame; "
             f"errors against naive are on those pixels (the clustering error)."]
    if s["cycles"]:
        c = s["cycles"]
        lines.append(f"Cycles reference: {c['spp']} spp at {c['width']}x{c['height']} (2 seeds averaged, "
                     f"{c['seconds']:.1f} s; its own noise floor LAB {c['noise_floor_lab']:.4f}); our images are "
                     f"box-averaged to that size; Cycles times are scaled to the full resolution.")
    else:
        lines.append("Cycles left out (no .blend or Cycles failed): no total error.")
    lines += ["", "| run | preprocess s | render s | total s | shadow rays/px | pairs | structure MB | peak RSS MB | "
                  "LAB vs naive | relMSE vs naive | LAB vs Cycles | relMSE vs Cycles | FLIP vs Cycles |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        lines.append(f"| {r['name']} | {_fmt(r['preprocess_s'], '.2f')} | {_fmt(r['render_s'], '.2f')} | "
                     f"{_fmt(r['total_s'], '.2f')} | {_fmt(r['shadow_rays_per_px'], '.1f')} | {_fmt(r['pairs'], 'd')} | "
                     f"{_fmt(r['structure_mb'], '.1f')} | {_fmt(r['peak_rss_mb'], '.0f')} | "
                     f"{_fmt(r.get('lab_vs_naive'), '.4f')} | {_fmt(r.get('relmse_vs_naive'), '.2e')} | "
                     f"{_fmt(r.get('lab_vs_cycles'), '.4f')} | {_fmt(r.get('relmse_vs_cycles'), '.2e')} | "
                     f"{_fmt(r.get('flip_vs_cycles'), '.4f')} |")
    be = s["break_even"]
    lines += ["", f"Structure cache: build {be['build_s']:.2f} s, store {be['store_s']:.3f} s, load {be['load_s']:.3f} s, "
                  f"a cached frame {be['frame_s_cached']:.2f} s: caching pays from frame "
                  f"{_fmt(be['cache_pays_from_frame'], 'd')} on."]
    if "cycles_peer" in be and be["cycles_peer"]:
        lines.append(f"Against Cycles at equal total error ({be['cycles_peer']}, {be['cycles_frame_s']:.2f} s per frame "
                     f"at full size): vwspd is faster from frame {_fmt(be['beats_cycles_from_frame'], 'd')} on.")
    elif "note" in be:
        lines.append(be["note"] + ".")
    lines += ["", "![error against time](error_vs_time.png)", "",
              "Images in `images/`, LAB error images (x128) against the Cycles reference in `errors/`.", ""]
    return "\n".join(lines)
