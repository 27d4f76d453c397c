"""The add-on in real Blender (the bpy module): export, operator, batch."""
import json
import os

import pytest

from blender_util import cli, run_bpy
from vwspd_addon.core import exr


def test_export_gives_back_the_core_arrays(cornell_blend):
    r = run_bpy(f"""
        import numpy as np
        bpy.ops.wm.open_mainfile(filepath={cornell_blend!r})
        from vwspd_addon.export import export_scene
        from vwspd_addon.core.procedural import cornell_box
        s, rep = export_scene(bpy.context)
        s.validate()
        c = cornell_box().validate()
        key = lambda sc: np.sort(np.round(np.concatenate([sc.vertices[sc.triangles].reshape(-1, 9), sc.albedo], 1), 5), 0)
        result(tris=len(s.triangles), geometry=float(np.abs(key(s) - key(c)).max()),
               light=float(np.abs(s.lights[0].matrix - c.lights[0].matrix).max()),
               light_power=s.lights[0].power, shape=s.lights[0].shape,
               size=[s.lights[0].size, s.lights[0].size_y],
               camera=float(np.abs(s.camera.matrix - c.camera.matrix).max()),
               fov=s.camera.fov - c.camera.fov, warnings=rep.warnings)
    """)
    assert r["tris"] == 30 and r["geometry"] < 1e-6 and r["light"] < 1e-6 and r["camera"] < 1e-6
    assert r["light_power"] == 40.0 and r["shape"] == "RECTANGLE" and abs(r["size"][0] - 0.13) < 1e-6
    assert abs(r["fov"]) < 1e-6 and r["warnings"] == []


def test_operator_in_background_matches_the_core(cornell_blend, tmp_path):
    out = str(tmp_path / "op_####.exr")
    r = run_bpy(f"""
        from vwspd_addon import registration
        registration.register()
        bpy.ops.wm.open_mainfile(filepath={cornell_blend!r})
        scene = bpy.context.scene
        scene.render.resolution_x = scene.render.resolution_y = 48
        p = bpy.context.view_layer.vwspd
        p.vpls, p.spv, p.seed, p.filepath = 20000, 4, 2, {out!r}
        status = bpy.ops.vwspd.bake()
        import OpenImageIO
        result(status=sorted(status), last=p.last_output, pairs=p.last_pairs, rays=p.last_shadow_rays,
               build=p.last_build_seconds, oiio=OpenImageIO.__file__)
    """)
    assert r["status"] == ["FINISHED"] and r["pairs"] > 0 and r["rays"] > 0
    assert r["last"].endswith("op_0001.exr") and os.path.exists(r["last"])
    assert os.sep + "bpy" + os.sep in r["oiio"], "inside Blender the bundled OpenImageIO is used"
    img, meta = exr.read_pass(r["last"])
    assert img.shape == (48, 48, 3) and meta["frame"] == 1 and meta["spv"] == 4
    from vwspd_addon.core.procedural import cornell_box
    from vwspd_addon.core.render import Settings, bake
    ref = bake(cornell_box(), Settings(vpls=20000, spv=4, seed=2, width=48, height=48)).image
    assert abs(img.mean() / ref.mean() - 1) < 0.03


def test_register_unregister_twice_leaves_nothing():
    r = run_bpy("""
        import vwspd_addon
        before = set(dir(bpy.types))
        for _ in range(2):
            vwspd_addon.register()
            ok = hasattr(bpy.types.ViewLayer, "vwspd") and hasattr(bpy.ops.vwspd, "bake")
            vwspd_addon.unregister()
        after = set(dir(bpy.types))
        result(ok=ok, prop=hasattr(bpy.types.ViewLayer, "vwspd"), added=sorted(after - before),
               op="bake" in dir(bpy.ops.vwspd))
    """)
    assert r["ok"] and not r["prop"] and r["added"] == [] and not r["op"]


def test_batch_frames_and_stats(cornell_blend, tmp_path):
    stats = tmp_path / "stats.json"
    r = cli("bake", cornell_blend, "--frames", "2-3", "--vpls", "5000", "--resolution", "24x16",
            "--out", str(tmp_path / "f_##.exr"), "--stats", str(stats), "--view-layer", "ViewLayer")
    assert r.returncode == 0, r.stderr
    progress = [l for l in r.stdout.splitlines() if l.startswith("[")]
    assert len(progress) == 2 and progress[0].startswith("[1/2] frame 2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f_02.exr", "f_03.exr", "stats.json"]
    img, _ = exr.read_pass(str(tmp_path / "f_02.exr"), layer="ViewLayer")
    assert img.shape == (16, 24, 3)
    frames = json.loads(stats.read_text())["frames"]
    assert [f["frame"] for f in frames] == [2, 3]


@pytest.mark.parametrize("setup, args, message", [
    ("", ["--view-layer", "Nope"], "view layer 'Nope' does not exist"),
    ("", ["--frames", "9-3"], "is empty"),
    ("", ["--frames", "a-b"], "not a frame range"),
    ("", ["--frames", "1-3", "--out", "ABS/x.exr"], "needs '#'"),
    ("bpy.context.scene.camera = None", [], "has no camera"),
    ("[bpy.data.objects.remove(o) for o in list(bpy.data.objects) if o.type == 'LIGHT']", [], "no light"),
    ("[bpy.data.objects.remove(o) for o in list(bpy.data.objects) if o.type == 'MESH']", [], "no renderable mesh"),
])
def test_batch_bad_input(cornell_blend, tmp_path, setup, args, message):
    blend = cornell_blend
    if setup:
        blend = str(tmp_path / "edited.blend")
        run_bpy(f"""
            bpy.ops.wm.open_mainfile(filepath={cornell_blend!r})
            {setup}
            bpy.ops.wm.save_as_mainfile(filepath={blend!r})
            result(ok=True)
        """)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    args = [a.replace("ABS", str(out_dir)) for a in args]
    if "--out" not in args:
        args += ["--out", str(out_dir / "x_#.exr")]
    r = cli("bake", blend, "--vpls", "1000", "--resolution", "8x8", *args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    errors = [l for l in r.stderr.splitlines() if l.startswith("vwspd: error")]
    assert len(errors) == 1 and message in errors[0], r.stderr
    assert os.listdir(out_dir) == []


def test_unsaved_file_with_relative_path():
    r = run_bpy("""
        from vwspd_addon import registration, bake_job
        from vwspd_addon.core.errors import InputError
        registration.register()
        try:
            bake_job.expand_path("//x_#.exr", 1)
            result(msg=None)
        except InputError as e:
            result(msg=str(e))
    """)
    assert r["msg"] and "not saved" in r["msg"]


def test_missing_blend_file(tmp_path):
    r = cli("bake", str(tmp_path / "none.blend"))
    assert r.returncode == 2 and "does not exist" in r.stderr
