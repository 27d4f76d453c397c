"""The extension as a user gets it: built with Blender's own builder,
installed into an isolated user folder, enabled as bl_ext.user_default.vwspd,
used to bake, and disabled cleanly."""
import glob
import os
import subprocess
import sys

import pytest

from blender_util import run_bpy
from conftest import ROOT


@pytest.fixture(scope="module")
def extension_zip():
    r = subprocess.run([sys.executable, os.path.join(ROOT, "build.py"), "extension"], capture_output=True,
                       text=True, timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    zips = sorted(glob.glob(os.path.join(ROOT, "dist", "vwspd-*.zip")), key=os.path.getmtime)
    return zips[-1]


def user_env(tmp):
    return {f"BLENDER_USER_{k}": os.path.join(tmp, k.lower()) for k in
            ("RESOURCES", "CONFIG", "SCRIPTS", "EXTENSIONS", "DATAFILES")}


def test_install_enable_bake_disable(extension_zip, cornell_blend, tmp_path):
    out = str(tmp_path / "ext_#.exr")
    r = run_bpy(f"""
        import addon_utils
        name = "bl_ext.user_default.vwspd"
        status = bpy.ops.extensions.package_install_files(filepath={extension_zip!r}, repo="user_default",
                                                          enable_on_install=True)
        enabled = name in bpy.context.preferences.addons
        bpy.ops.wm.open_mainfile(filepath={cornell_blend!r})
        bpy.context.scene.render.resolution_x = bpy.context.scene.render.resolution_y = 16
        p = bpy.context.view_layer.vwspd
        p.vpls, p.filepath = 3000, {out!r}
        baked = sorted(bpy.ops.vwspd.bake())
        module_file = sys.modules[name].__file__
        # An unsaved file's structure cache lives in the extension's user folder.
        bpy.ops.wm.read_homefile(use_empty=True)
        unsaved_cache = sys.modules[name + ".bake_job"].cache_of(bpy.context.view_layer).folder
        import glob, os, subprocess
        # While enabled, its wheels sit in the extensions' site-packages: they
        # must work on their own, without the development venv's copies.
        site = glob.glob(os.path.join(bpy.utils.user_resource("EXTENSIONS"), ".local", "lib", "python3.13",
                                      "site-packages"))
        s0 = (site or [""])[0]
        code = ("import sys; sys.path.insert(0, %r); import numpy as np, vwspd_native, embreex;"
                "assert vwspd_native.__file__.startswith(%r) and embreex.__file__.startswith(%r);"
                "p = np.random.default_rng(0).random((50, 3)); n = np.tile(np.float32([0, 0, 1]), (50, 1));"
                "print(vwspd_native.Structure.build(p, n, np.ones((50, 3), np.float32), 0.5).candidate_count)"
                % (s0, s0, s0))
        import numpy
        alone = subprocess.run([sys.executable, "-S", "-c", code], capture_output=True, text=True,
                               env=dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(numpy.__file__))))
        before = set(dir(bpy.types))
        cycles = []
        for _ in range(2):
            addon_utils.disable(name, default_set=True)
            cycles.append([hasattr(bpy.types.ViewLayer, "vwspd"), "bake" in dir(bpy.ops.vwspd)])
            addon_utils.enable(name, default_set=True)
            cycles.append([hasattr(bpy.types.ViewLayer, "vwspd"), "bake" in dir(bpy.ops.vwspd)])
        addon_utils.disable(name, default_set=True)
        left = sorted(n for n in before - set(dir(bpy.types)) if "vwspd" in n.lower())
        result(status=sorted(status), enabled=enabled, baked=baked, module=module_file, cycles=cycles,
               still=hasattr(bpy.types.ViewLayer, "vwspd"), left=left, site=site,
               alone=[alone.returncode, alone.stdout.strip(), alone.stderr[-1500:]], unsaved_cache=unsaved_cache)
    """, env=user_env(str(tmp_path)))
    assert r["status"] == ["FINISHED"] and r["enabled"] and r["baked"] == ["FINISHED"]
    assert r["module"].startswith(str(tmp_path)), "the installed copy is the one enabled"
    assert r["cycles"] == [[False, False], [True, True]] * 2 and not r["still"]
    assert os.path.exists(str(tmp_path / "ext_1.exr"))
    assert r["site"], "the wheels were installed for the extension"
    assert r["unsaved_cache"].startswith(str(tmp_path)) and "vwspd" in r["unsaved_cache"], r["unsaved_cache"]
    code, out, err = r["alone"]
    assert code == 0 and int(out) > 0, err
