"""The export against Cycles on one .blend: modified, arrayed, collection-
and geometry-nodes-instanced objects and converted text end up where Cycles
draws them (its Depth pass), and image textures are looked up by UV as
Cycles does (its Diffuse Color pass against our albedo pass)."""
import os

import numpy as np
import pytest

from blender_util import EMPTY_SCENE, cli, run_bpy
from cycles_util import render_cycles
from vwspd_addon.core import exr

RES = 64

BUILD = "import math\n" + EMPTY_SCENE + """
scene.render.resolution_x = scene.render.resolution_y = {res}
scene.world = None
cam = add(bpy.data.objects.new("cam", bpy.data.cameras.new("cam")))
cam.location = (0.5, -9, 6)
cam.rotation_euler = (math.radians(55), 0, math.radians(4))
cam.data.lens = 30
cam.data.shift_x = 0.05
scene.camera = cam
lamp = add(bpy.data.objects.new("lamp", bpy.data.lights.new("lamp", "POINT")))
lamp.location = (0, 0, 6)
lamp.data.energy = 500

# A floor with a 4 x 4 image of distinct colours, looked up texel by texel.
img = bpy.data.images.new("checker", 4, 4)
rng = [((i * 37) % 11) / 10 for i in range(48)]
img.pixels.foreach_set([c for k in range(16) for c in (rng[3 * k], rng[3 * k + 1], rng[3 * k + 2], 1.0)])
img.pack()
mat = bpy.data.materials.new("textured")
mat.use_nodes = True
nt = mat.node_tree
nt.nodes.clear()
out = nt.nodes.new("ShaderNodeOutputMaterial")
bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
tex = nt.nodes.new("ShaderNodeTexImage")
tex.image, tex.interpolation = img, "{interp}"
nt.links.new(tex.outputs["Color"], bsdf.inputs["Color"])
nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
bpy.ops.mesh.primitive_plane_add(size=16, location=(0, 0, 0), rotation=(0, 0, 0.3))
floor = bpy.context.active_object
floor.data.materials.append(mat)

# Modified: an arrayed cube, a subdivided sphere.
bpy.ops.mesh.primitive_cube_add(size=0.8, location=(-2.5, 0, 0.4))
arr = bpy.context.active_object.modifiers.new("arr", "ARRAY")
arr.count, arr.relative_offset_displace = 3, (1.6, 0, 0)
bpy.ops.mesh.primitive_uv_sphere_add(radius=0.7, location=(2.4, 1.5, 0.7), segments=8, ring_count=6)
bpy.context.active_object.modifiers.new("sub", "SUBSURF").levels = 2
# A collection instanced twice, rotated and scaled.
src = bpy.data.collections.new("src")
bpy.ops.mesh.primitive_cone_add(radius1=0.5, depth=1.2, location=(0, 0, 0.6))
cone = bpy.context.active_object
for c in cone.users_collection: c.objects.unlink(cone)
src.objects.link(cone)
for k, (x, y) in enumerate([(-1.5, 2.5), (1.0, -1.8)]):
    e = add(bpy.data.objects.new(f"inst{{k}}", None))
    e.instance_type, e.instance_collection = "COLLECTION", src
    e.location, e.rotation_euler, e.scale = (x, y, 0), (0, 0, 0.5 * k), (1 + 0.5 * k,) * 3
# Geometry nodes: an icosphere on every point of a 3 x 3 grid.
bpy.ops.mesh.primitive_ico_sphere_add(radius=0.25, subdivisions=1, location=(0, 0, -30))
ico = bpy.context.active_object
bpy.ops.mesh.primitive_grid_add(x_subdivisions=3, y_subdivisions=3, size=2, location=(0.5, 3.5, 0.3))
grid = bpy.context.active_object
tree = bpy.data.node_groups.new("scatter", "GeometryNodeTree")
tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
gi, go = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
iop, info = tree.nodes.new("GeometryNodeInstanceOnPoints"), tree.nodes.new("GeometryNodeObjectInfo")
info.inputs["Object"].default_value = ico
tree.links.new(gi.outputs[0], iop.inputs["Points"])
tree.links.new(info.outputs["Geometry"], iop.inputs["Instance"])
tree.links.new(iop.outputs["Instances"], go.inputs[0])
grid.modifiers.new("gn", "NODES").node_group = tree
ico.hide_render = True   # the source itself does not render, its instances do
# Text, converted to a mesh.
bpy.ops.object.text_add(location=(-3, -2.5, 0.01))
bpy.context.active_object.data.extrude = 0.1
# Everything else a grey Diffuse BSDF: Cycles' surface for an object without
# material is a Principled BSDF, whose Diffuse Color falls with the specular
# layer's reflectance (the exporter reads its base colour, 0.8).
grey = bpy.data.materials.new("grey")
grey.use_nodes = True
g = grey.node_tree
g.nodes.clear()
g.links.new(g.nodes.new("ShaderNodeBsdfDiffuse").outputs["BSDF"],
            g.nodes.new("ShaderNodeOutputMaterial").inputs["Surface"])
for obj in bpy.data.objects:
    if obj.type in ("MESH", "FONT") and not obj.data.materials:
        obj.data.materials.append(grey)
bpy.ops.wm.save_as_mainfile(filepath={blend!r})
result(ok=True)
"""

DEPTH = """
from vwspd_addon import registration
from vwspd_addon.export import export_scene
from vwspd_addon.core.rays import RayService
from vwspd_addon.core.render import primary_hits
import numpy as np
registration.register()
bpy.ops.wm.open_mainfile(filepath={blend!r})
s, rep = export_scene(bpy.context)
s.validate()
with RayService(s.vertices, s.triangles) as rays:
    hits = primary_hits(s, rays, {res}, {res})
m = s.camera.matrix
depth = np.full({res} * {res}, np.inf)
depth[hits.pixel] = (hits.points - m[:3, 3]) @ -m[:3, 2]
np.save({npy!r}, depth.reshape({res}, {res}))
result(instances=rep.instances, textures=len(s.textures))
"""


@pytest.fixture(scope="module", params=["Closest", "Linear"])
def shot(tmp_path_factory, request):
    folder = tmp_path_factory.mktemp("export_vs_cycles")
    blend = str(folder / "shot.blend")
    run_bpy(BUILD.format(res=RES, blend=blend, interp=request.param))
    cycles = render_cycles(blend, str(folder) + os.sep, RES, 1, passes=("Depth", "Diffuse Color"))
    return folder, blend, cycles


def test_geometry_is_where_cycles_draws_it(shot):
    folder, blend, cycles = shot
    npy = str(folder / "depth.npy")
    r = run_bpy(DEPTH.format(res=RES, blend=blend, npy=npy))
    ours, theirs = np.load(npy), cycles["Depth"][:, :, 0]
    assert r["instances"] >= 2 + 9, "both collection instances and the 9 scattered spheres"
    hit_ours, hit_theirs = np.isfinite(ours), theirs < 1e9
    mask_agree = (hit_ours == hit_theirs).mean()
    both = hit_ours & hit_theirs
    rel = np.abs(ours[both] - theirs[both]) / theirs[both]
    close = (rel < 1e-3).mean()
    print(f"mask agreement {mask_agree:.4f}, depth within 0.1% on {close:.4f} of {both.sum()} pixels")
    assert mask_agree > 0.99
    # Silhouettes may differ by a pixel (Cycles jitters within the 0.01 px
    # filter); everywhere else the depth agrees to float precision.
    assert close > 0.97


def test_textures_are_looked_up_as_cycles_does(shot):
    folder, blend, cycles = shot
    out = folder / "baked_####.exr"
    r = cli("bake", blend, "--method", "naive", "--vpls", "500", "--resolution", f"{RES}x{RES}",
            "--albedo-pass", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    ours, _ = exr.read_pass(str(folder / "baked_0001.exr"), pass_name=exr.ALBEDO_PASS)
    theirs = cycles["DiffuseColor"]
    diff = np.abs(ours - theirs).max(axis=2)
    floor = theirs.max(axis=2) > 0  # black texels and the sky both read 0
    print(f"albedo: {(diff < 1e-3).mean():.4f} of pixels within 1e-3, mean |diff| {diff.mean():.5f}")
    # Texel edges and silhouettes may fall on either side of a pixel centre.
    assert (diff < 1e-3).mean() > 0.95
    assert floor.mean() > 0.3, "the floor fills a good part of the frame"
    assert len(np.unique(np.round(ours[floor], 3), axis=0)) >= 8, "many texels are seen"
