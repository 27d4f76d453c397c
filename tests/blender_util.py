"""Runs bpy code in a fresh Python process: bpy wants a process of its own,
and inside it OpenImageIO must be Blender's bundled one, never the PyPI
wheel that the rest of the tests load."""
import json
import os
import subprocess
import sys
import textwrap

from conftest import ROOT

PRELUDE = f"""
import json, sys
sys.path.insert(0, {ROOT!r})
import bpy
def result(**kw):
    print("RESULT:" + json.dumps(kw), flush=True)
"""


# An empty scene and a helper that links an object into it, for scripts that
# build their own .blend.
EMPTY_SCENE = """
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
col = scene.collection
def add(obj):
    col.objects.link(obj)
    return obj
"""


def run_bpy(code: str, timeout: int = 600, env: dict | None = None) -> dict:
    script = PRELUDE + textwrap.dedent(code)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=timeout,
                       env={**os.environ, **(env or {})}, cwd=ROOT)
    lines = [l for l in r.stdout.splitlines() if l.startswith("RESULT:")]
    if r.returncode != 0 or not lines:
        raise AssertionError(f"bpy script failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT:"):])


def cli(*args, cwd=None, timeout=600):
    return subprocess.run([sys.executable, "-m", "vwspd_addon", *args], capture_output=True, text=True,
                          cwd=cwd or ROOT, timeout=timeout, env={**os.environ, "PYTHONPATH": ROOT})
