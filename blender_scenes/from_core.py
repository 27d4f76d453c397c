"""Writes a core Scene (numpy arrays) as a .blend file with bpy: one mesh
with a Diffuse BSDF material per distinct albedo (and an Emission material
per distinct emission), the lights and the camera. The project's built-in
scenes become .blend files this way, so that the add-on's export can be
checked against the very arrays it should give back.

    python blender_scenes/from_core.py cornell OUT.blend
    python blender_scenes/from_core.py interior OUT.blend
"""
from __future__ import annotations

import os
import sys

import bpy
import numpy as np
from mathutils import Matrix

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)


def _material(name, albedo, emission):
    mat = bpy.data.materials.new(name)
    nt = mat.node_tree if mat.node_tree else None
    if nt is None:
        mat.use_nodes = True
        nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    if emission is not None and max(emission) > 0:
        em = nt.nodes.new("ShaderNodeEmission")
        em.inputs["Color"].default_value = (*emission, 1.0)
        em.inputs["Strength"].default_value = 1.0
        nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    else:
        bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
        bsdf.inputs["Color"].default_value = (*albedo, 1.0)
        nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    mat.diffuse_color = (*albedo, 1.0)
    return mat


def scene_to_blend(core_scene, path: str, resolution=(512, 512)) -> str:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    # No environment light: the VPL pass has none (Blender's default world
    # emits grey 0.05, which Cycles would bounce into the scene).
    scene.world.color = (0, 0, 0)
    if scene.world.node_tree is not None:
        for node in scene.world.node_tree.nodes:
            if node.bl_idname == "ShaderNodeBackground":
                node.inputs["Strength"].default_value = 0.0
    s = core_scene.validate()
    emission = s.emission if s.emission is not None else np.zeros_like(s.albedo)
    keys = np.concatenate([s.albedo, emission], axis=1).round(6)
    uniq, slot = np.unique(keys, axis=0, return_inverse=True)
    mesh = bpy.data.meshes.new(s.name)
    mesh.from_pydata(s.vertices.tolist(), [], s.triangles.tolist())
    for k, key in enumerate(uniq):
        mesh.materials.append(_material(f"{s.name}_{k}", tuple(key[:3]), tuple(key[3:])))
    mesh.polygons.foreach_set("material_index", slot.ravel().astype(np.int32))
    mesh.update()
    obj = bpy.data.objects.new(s.name, mesh)
    scene.collection.objects.link(obj)
    for light in s.lights:
        data = bpy.data.lights.new(light.name, light.kind)
        data.color = tuple(light.color)
        data.energy = light.power
        if light.kind in ("POINT", "SPOT"):
            data.shadow_soft_size = 0.0
        if light.kind == "SPOT":
            data.spot_size, data.spot_blend = light.spot_size, light.spot_blend
        if light.kind == "AREA":
            data.shape, data.size, data.size_y = light.shape, light.size, light.size_y
        if light.kind == "SUN":
            data.angle = 0.0
        lo = bpy.data.objects.new(light.name, data)
        lo.matrix_world = Matrix(light.matrix.tolist())
        scene.collection.objects.link(lo)
    cam = s.camera
    data = bpy.data.cameras.new("Camera")
    data.type = cam.kind
    data.sensor_fit = cam.sensor_fit
    if cam.kind == "PERSP":
        data.angle = cam.fov
    else:
        data.ortho_scale = cam.ortho_scale
    data.shift_x, data.shift_y = cam.shift_x, cam.shift_y
    data.clip_start, data.clip_end = cam.clip_start, cam.clip_end
    co = bpy.data.objects.new("Camera", data)
    co.matrix_world = Matrix(cam.matrix.tolist())
    scene.collection.objects.link(co)
    scene.camera = co
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(path))
    return os.path.abspath(path)


def main(argv):
    from vwspd_addon.core.procedural import BUILTIN

    if len(argv) != 2 or argv[0] not in BUILTIN:
        print(__doc__)
        return 2
    print(scene_to_blend(BUILTIN[argv[0]](), argv[1]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
