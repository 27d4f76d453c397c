"""Real scenes from ../shared/scenes, turned into .blend files by
blender_scenes/ and baked through the add-on. Skipped without ../shared."""
import os
import subprocess
import sys

import numpy as np
import pytest

from blender_util import cli, run_bpy
from conftest import ROOT, SHARED
from vwspd_addon.core import exr

CORNELL_OBJ = os.path.join(SHARED, "scenes", "cornell_box_original", "CornellBox-Original.obj")
needs_shared = pytest.mark.skipif(not os.path.exists(CORNELL_OBJ),
                                  reason="../shared/scenes is not here: the real-scene tests need it")


@needs_shared
def test_cornell_obj_to_blend_and_bake(tmp_path):
    blend = str(tmp_path / "cbo.blend")
    r = subprocess.run([sys.executable, os.path.join(ROOT, "blender_scenes", "import_obj.py"), CORNELL_OBJ, blend,
                        "--resolution", "32"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    sys.path.insert(0, os.path.join(ROOT, "blender_scenes"))
    from import_obj import read_obj

    _, tris, names, mtls = read_obj(CORNELL_OBJ)
    assert "light" in mtls and mtls["light"]["Ke"] == (17.0, 12.0, 4.0), "the MTL is found beside the OBJ"
    got = run_bpy(f"""
        bpy.ops.wm.open_mainfile(filepath={blend!r})
        from vwspd_addon.export import export_scene
        s, rep = export_scene(bpy.context)
        s.validate()
        result(tris=len(s.triangles), emitting=int((s.emission.sum(1) > 0).sum()), warnings=rep.warnings)
    """)
    assert got["tris"] == len(tris) and got["emitting"] == names.count("light") and got["warnings"] == []
    out = tmp_path / "p_#.exr"
    r = cli("bake", blend, "--vpls", "5000", "--out", str(out))
    assert r.returncode == 0, r.stderr
    img, _ = exr.read_pass(str(tmp_path / "p_1.exr"))
    assert img.shape == (32, 32, 3) and np.isfinite(img).all() and img.mean() > 0


IGNIS = {  # scene file, triangles (../shared/scenes/README.md), what lights it
    "veach_ajar": ("veach_ajar/veach_ajar.json", 130_585, "emission"),
    "fireplace_room": ("fireplace_room/fireplace_room.json", 128_261, "sun+emission"),
    "sibenik": ("sibenik/church.json", 74_694, "sun"),
}


@pytest.mark.parametrize("name", list(IGNIS))
def test_ignis_scene_to_blend_and_bake(name, tmp_path):
    rel, triangles, lit_by = IGNIS[name]
    path = os.path.join(SHARED, "scenes", rel)
    if not os.path.exists(path):
        pytest.skip(f"{path} is not here: the real-scene tests need ../shared/scenes")
    blend = str(tmp_path / f"{name}.blend")
    r = subprocess.run([sys.executable, os.path.join(ROOT, "blender_scenes", "import_ignis.py"), path, blend,
                        "--resolution", "32"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    got = run_bpy(f"""
        bpy.ops.wm.open_mainfile(filepath={blend!r})
        from vwspd_addon.export import export_scene
        s, rep = export_scene(bpy.context)
        kinds = sorted(l.kind for l in s.lights)
        emitting = int((s.emission.sum(1) > 0).sum()) if s.emission is not None else 0
        result(tris=len(s.triangles), kinds=kinds, emitting=emitting)
    """)
    assert abs(got["tris"] - triangles) <= 0.01 * triangles
    assert (got["emitting"] > 0) == ("emission" in lit_by) and (got["kinds"] == ["SUN"]) == ("sun" in lit_by)
    r = cli("bake", blend, "--vpls", "3000", "--out", str(tmp_path / "p_#.exr"))
    assert r.returncode == 0, r.stderr
    img, _ = exr.read_pass(str(tmp_path / "p_1.exr"))
    assert img.shape == (32, 32, 3) and np.isfinite(img).all() and img.mean() > 0
