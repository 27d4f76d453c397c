"""The structure cache in Blender: a camera fly-through builds once, animated
geometry and lights rebuild (and say why), two farm processes share one
entry, and the panel's Clear Cache empties the folder."""
import json
import os
import shutil
import subprocess
import sys

import numpy as np

from blender_util import ROOT, cli, run_bpy
from vwspd_addon.core import exr
from vwspd_addon.core.cache import StructureCache

ANIMATE = """
bpy.ops.wm.open_mainfile(filepath={blend!r})
scene = bpy.context.scene
cam = scene.camera
for f in range(1, 11):  # a fly-through: the camera moves every frame
    cam.location.x = 0.02 * (f - 5)
    cam.keyframe_insert("location", frame=f)
{extra}
scene.frame_start, scene.frame_end = 1, 10
bpy.ops.wm.save_as_mainfile(filepath={blend!r})
result(ok=True)
"""

# The box moves at frame 5 (constant keys), the light's power changes at 8.
MOVES = """
bpy.context.preferences.edit.keyframe_new_interpolation_type = "CONSTANT"
box = next(o for o in scene.objects if o.type == "MESH")
lamp = next(o for o in scene.objects if o.type == "LIGHT")
for f, z in ((1, 0.0), (4, 0.0), (5, 0.01)):
    box.location.z = z
    box.keyframe_insert("location", frame=f)
for f, e in ((1, lamp.data.energy), (7, lamp.data.energy), (8, 2 * lamp.data.energy)):
    lamp.data.energy = e
    lamp.data.keyframe_insert("energy", frame=f)
"""


def shot(cornell_blend, folder, extra=""):
    blend = str(folder / "shot.blend")
    shutil.copy(cornell_blend, blend)
    run_bpy(ANIMATE.format(blend=blend, extra=extra))
    return blend


def bake_frames(blend, folder, frames="1-10", *more):
    stats = folder / "stats.json"
    r = cli("bake", blend, "--frames", frames, "--vpls", "20000", "--resolution", "48x48",
            "--out", "//fly_####.exr", "--stats", str(stats), *more)
    assert r.returncode == 0, r.stderr
    return json.loads(stats.read_text())["frames"], r.stdout


def test_fly_through_builds_once(cornell_blend, tmp_path):
    blend = shot(cornell_blend, tmp_path)
    frames, out = bake_frames(blend, tmp_path)
    assert [f["cache"] for f in frames] == ["miss"] + ["hit"] * 9
    line = next(l for l in out.splitlines() if l.startswith("[2/10]"))
    assert "cache hit (loaded in" in line, "the progress line says so"
    images = [exr.read_pass(f["out"])[0] for f in frames]
    assert not np.array_equal(images[0], images[5]), "the camera moved"
    entries = StructureCache(str(tmp_path / "vwspd_cache")).entries()
    assert len(entries) == 1, "one entry, beside the .blend in //vwspd_cache/"
    build = frames[0]["vpl_seconds"] + frames[0]["build_seconds"]
    load = max(f["cache_load_seconds"] for f in frames[1:])
    print(f"build {build:.3f} s, load {load:.3f} s")
    assert load < build
    # The metadata names the structure and the cache's part in it.
    _, meta = exr.read_pass(frames[3]["out"])
    assert meta["cache"] == "hit" and meta["structure_hash"] == frames[0]["structure_hash"]


def test_animated_geometry_and_lights_rebuild_and_say_why(cornell_blend, tmp_path):
    blend = shot(cornell_blend, tmp_path, MOVES)
    frames, _ = bake_frames(blend, tmp_path)
    got = [(f["cache"], f.get("cache_reason", "")) for f in frames]
    assert got[0][0] == "miss"
    assert [c for c, _ in got[1:4]] == ["hit"] * 3
    assert got[4] == ("miss", "geometry changed")
    assert [c for c, _ in got[5:7]] == ["hit"] * 2
    assert got[7] == ("miss", "lights changed")
    assert [c for c, _ in got[8:]] == ["hit"] * 2


def test_no_cache_and_other_folder(cornell_blend, tmp_path):
    blend = shot(cornell_blend, tmp_path)
    frames, _ = bake_frames(blend, tmp_path, "1-2", "--no-cache")
    assert [f["cache"] for f in frames] == ["off", "off"]
    assert not (tmp_path / "vwspd_cache").exists()
    frames, _ = bake_frames(blend, tmp_path, "1-2", "--cache", str(tmp_path / "elsewhere"))
    assert [f["cache"] for f in frames] == ["miss", "hit"]
    assert len(StructureCache(str(tmp_path / "elsewhere")).entries()) == 1


def test_two_farm_processes_share_one_valid_entry(cornell_blend, tmp_path):
    blend = shot(cornell_blend, tmp_path)
    env = {**os.environ, "PYTHONPATH": ROOT}
    procs = [subprocess.Popen([sys.executable, "-m", "vwspd_addon", "bake", blend, "--frames", "3",
                               "--vpls", "30000", "--resolution", "48x48", "--out", f"//farm{k}_####.exr",
                               "--quiet"], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for k in range(2)]
    assert all(p.wait(timeout=600) == 0 for p in procs)
    a, _ = exr.read_pass(str(tmp_path / "farm0_0003.exr"))
    b, _ = exr.read_pass(str(tmp_path / "farm1_0003.exr"))
    assert np.array_equal(a, b)
    cache = StructureCache(str(tmp_path / "vwspd_cache"))
    assert len(cache.entries()) == 1
    assert not [n for n in os.listdir(cache.folder) if n.endswith(".tmp")]
    frames, _ = bake_frames(blend, tmp_path, "3", "--vpls", "30000")
    assert frames[0]["cache"] == "hit", "the entry left behind is valid"


def test_operator_panel_state_and_clear_cache(cornell_blend, tmp_path):
    blend = shot(cornell_blend, tmp_path)
    r = run_bpy(f"""
        from vwspd_addon import registration, bake_job
        registration.register()
        bpy.ops.wm.open_mainfile(filepath={blend!r})
        bpy.context.scene.render.resolution_x = bpy.context.scene.render.resolution_y = 32
        p = bpy.context.view_layer.vwspd
        p.vpls, p.filepath = 5000, "//op_####.exr"
        bpy.ops.vwspd.bake()
        first = p.last_cache
        bpy.context.scene.frame_set(4)
        bpy.ops.vwspd.bake()
        second = p.last_cache
        error_line = p.last_error
        folder, size, entries = bake_job.cache_size(bpy.context.view_layer)
        bpy.ops.vwspd.clear_cache()
        after = bake_job.cache_size(bpy.context.view_layer)
        # An unsaved file keeps its cache outside any project folder.
        bpy.ops.wm.read_homefile(use_empty=True)
        unsaved = bake_job.cache_of(bpy.context.view_layer).folder
        result(first=first, second=second, folder=folder, size=size, entries=entries, after=list(after[1:]),
               unsaved=unsaved, error_line=error_line)
    """)
    assert r["first"].startswith("built: no cached structure") and r["second"].startswith("cache hit")
    assert r["folder"] == str(tmp_path / "vwspd_cache") and r["entries"] == 1 and r["size"] > 0
    assert r["after"] == [0, 0]
    assert "LAB RMSE vs naive" in r["error_line"] and "CI" in r["error_line"], "the panel shows the estimate"
    assert not r["unsaved"].startswith(str(tmp_path))
