"""Each Blender light kind against Cycles' Diffuse Direct on a white plane:
the emitter model that light tracing uses must give Cycles' numbers."""
import math
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from cycles_util import render_cycles
from vwspd_addon.core.camera import Camera, look_at
from vwspd_addon.core.direct import direct_pass
from vwspd_addon.core.lights import Light
from vwspd_addon.core.procedural import MeshBuilder
from vwspd_addon.core.rays import RayService
from vwspd_addon.core.render import primary_hits
from vwspd_addon.core.scene import Scene

RES = 32


def light_matrix(height, tilt=0.0):
    m = np.eye(4)
    c, s = math.cos(tilt), math.sin(tilt)
    m[:3, :3] = [[1, 0, 0], [0, c, -s], [0, s, c]]
    m[2, 3] = height
    return m


LIGHTS = {
    "point": Light("POINT", power=100.0, color=(1.0, 0.8, 0.6), matrix=light_matrix(1.0)),
    "spot": Light("SPOT", power=100.0, matrix=light_matrix(1.0), spot_size=math.radians(50), spot_blend=0.3),
    "area_square": Light("AREA", power=100.0, matrix=light_matrix(1.0), shape="SQUARE", size=0.5),
    "area_ellipse": Light("AREA", power=60.0, matrix=light_matrix(0.8, 0.3), shape="ELLIPSE", size=0.6,
                          size_y=0.3),
    "sun": Light("SUN", power=3.0, matrix=light_matrix(5.0, 0.4)),
}


def write_blend(scene, folder, name) -> str:
    """The core scene as a .blend, written by blender_scenes/from_core.py in a bpy process."""
    blend, pkl = str(folder / f"{name}.blend"), str(folder / f"{name}.pkl")
    with open(pkl, "wb") as f:
        pickle.dump(scene, f)
    code = (f"import sys; sys.path[:0] = [{ROOT!r}, {os.path.join(ROOT, 'blender_scenes')!r}];"
            "import pickle; from from_core import scene_to_blend;"
            f"scene_to_blend(pickle.load(open({pkl!r}, 'rb')), {blend!r}, resolution=({RES}, {RES}))")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, timeout=300)
    return blend


def plane_scene(light):
    mb = MeshBuilder()
    mb.quad([(-3, -3, 0), (3, -3, 0), (3, 3, 0), (-3, 3, 0)], (1.0, 1.0, 1.0))
    v, t, a, _ = mb.arrays()
    cam = Camera(look_at((0, -0.01, 3.0), (0, 0, 0), up=(0, 1, 0)), fov=math.radians(70), clip_start=0.01)
    return Scene(v, t, a, lights=[light], camera=cam, name="plane")


@pytest.mark.parametrize("name", list(LIGHTS))
def test_light_units_match_cycles(name, tmp_path):
    scene = plane_scene(LIGHTS[name])
    blend = write_blend(scene, tmp_path, name)
    ref = render_cycles(blend, str(tmp_path) + os.sep, RES, 512, passes=("Diffuse Direct",))["DiffuseDirect"]
    scene.validate()
    with RayService(scene.vertices, scene.triangles) as rays:
        hits = primary_hits(scene, rays, RES, RES)
        ours = np.zeros((RES * RES, 3))
        ours[hits.pixel] = direct_pass(scene.lights, rays, hits.points, hits.normals, scene.ray_eps,
                                       area_samples=1024)
    ours = ours.reshape(RES, RES, 3)
    lit = ref.sum(2) > 0.05 * ref.sum(2).max()
    ratio = ours[lit].sum() / ref[lit].sum()
    bright = ref.sum(2) > 0.2 * ref.sum(2).max()
    worst = np.abs(ours[bright].sum(1) / ref[bright].sum(1) - 1).max()
    print(f"{name}: ours / Cycles = {ratio:.4f} over {lit.sum()} lit pixels, worst pixel {worst:.4f}")
    assert abs(ratio - 1) < 0.02
    assert worst < 0.05  # per pixel: the spot's blend and the area shapes follow Cycles too


def test_emission_strength_is_radiance(tmp_path):
    """An Emission material of strength S and colour C emits radiance S C
    (both sides), as the exporter assumes: Cycles' Diffuse Direct under an
    emissive quad against the emitter model."""
    mb = MeshBuilder()
    mb.quad([(-3, -3, 0), (3, -3, 0), (3, 3, 0), (-3, 3, 0)], (1.0, 1.0, 1.0))
    mb.quad([(-0.3, -0.3, 1), (0.3, -0.3, 1), (0.3, 0.3, 1), (-0.3, 0.3, 1)], (0.0, 0.0, 0.0),
            emission=(2.0, 1.5, 1.0))
    v, t, a, e = mb.arrays()
    cam = Camera(look_at((0, -0.01, 0.9), (0, 0, 0), up=(0, 1, 0)), fov=math.radians(100), clip_start=0.01)
    scene = Scene(v, t, a, emission=e, lights=[], camera=cam, name="emit")
    blend = write_blend(scene, tmp_path, "emit")
    ref = render_cycles(blend, str(tmp_path) + os.sep, RES, 1024, passes=("Diffuse Direct",))["DiffuseDirect"]
    scene.validate()
    with RayService(scene.vertices, scene.triangles) as rays:
        hits = primary_hits(scene, rays, RES, RES)
        floor = hits.points[:, 2] < 0.5
        ours = np.zeros((RES * RES, 3))
        ours[hits.pixel[floor]] = direct_pass([], rays, hits.points[floor], hits.normals[floor], scene.ray_eps,
                                              area_samples=2048, scene=scene)
    ours = ours.reshape(RES, RES, 3)
    mask = np.zeros(RES * RES, bool)
    mask[hits.pixel[floor]] = True
    mask = mask.reshape(RES, RES) & (ref.sum(2) > 0)
    ratio = ours[mask].sum() / ref[mask].sum()
    print(f"emission: ours / Cycles = {ratio:.4f} over {mask.sum()} pixels")
    assert abs(ratio - 1) < 0.02
