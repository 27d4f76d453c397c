"""An Ignis JSON scene (shapes as PLY parts, bsdfs, entities, lights, camera)
as a .blend, for the real scenes of ../shared/scenes.

    python blender_scenes/import_ignis.py SCENE.json OUT.blend [--resolution N]

What is read: PLY parts (Blender's own importer, no axis change: the
entities' 4x4 row-major transforms place them); diffuse, principled and
normal-mapping ('transform') bsdfs as a Principled BSDF of their base
colour or image texture (a missing image falls back to its grey, with a
warning); 'area' lights as Emission materials on their entity (radiance
expressions such as "(color(4, 4, 4, 1) * 1.0)"); 'direction' lights as a
Sun of that irradiance; the camera (looks along its local +Z, +Y up,
vertical field of view). Other bsdf types (glass, conductors) are left out
of the scene, so that light passes where glass would be.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys

import bpy
import numpy as np
from mathutils import Matrix

GREY = (0.5, 0.5, 0.5)
_COLOR = re.compile(r"color\(\s*([-\d.eE+]+)(?:\s*,\s*([-\d.eE+]+)\s*,\s*([-\d.eE+]+))?[^)]*\)")


def parse_colour(value, textures: dict) -> tuple[tuple | None, str | None]:
    """(rgb, texture name): a number, [r, g, b], a texture name, or an
    expression "color(r, g, b, a)" optionally times a number."""
    if isinstance(value, (int, float)):
        return (float(value),) * 3, None
    if isinstance(value, list):
        v = [float(x) for x in value[:3]]
        return (tuple(v * 3)[:3] if len(v) == 1 else tuple(v)), None
    if isinstance(value, str):
        if value in textures:
            return None, value
        m = _COLOR.search(value)
        if m:
            rgb = [float(m.group(1))] * 3 if m.group(2) is None else [float(m.group(k)) for k in (1, 2, 3)]
            scale = re.search(r"\)\s*\*\s*([-\d.eE+]+)", value[m.end():] if ")" in value[m.end():] else value)
            k = float(scale.group(1)) if scale else 1.0
            return tuple(c * k for c in rgb), None
        try:
            return (float(value),) * 3, None
        except ValueError:
            pass
    return None, None


def _material(name, rgb, texture_path, warnings):
    mat = bpy.data.materials.new(name)
    nt = mat.node_tree
    bsdf = nt.nodes.get("Principled BSDF")
    if texture_path:
        if os.path.exists(texture_path):
            tex = nt.nodes.new("ShaderNodeTexImage")
            tex.image = bpy.data.images.load(texture_path, check_existing=True)
            nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
            return mat
        warnings.append(f"texture {texture_path} is missing: {name} uses grey")
        rgb = rgb or GREY
    bsdf.inputs["Base Color"].default_value = (*(rgb or GREY), 1.0)
    return mat


def _emission_material(name, radiance):
    mat = bpy.data.materials.new(name)
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    em = nt.nodes.new("ShaderNodeEmission")
    peak = max(max(radiance), 1e-12)
    em.inputs["Color"].default_value = (*(c / peak for c in radiance), 1.0)
    em.inputs["Strength"].default_value = peak
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    return mat


def import_ignis(path: str, out: str, resolution: int | None = None) -> list[str]:
    folder = os.path.dirname(os.path.abspath(path))
    with open(path) as f:
        d = json.load(f)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.world = bpy.data.worlds.new("World")
    for node in scene.world.node_tree.nodes:
        if node.bl_idname == "ShaderNodeBackground":
            node.inputs["Strength"].default_value = 0.0
    warnings: list[str] = []
    textures = {t["name"]: os.path.join(folder, t["filename"]) for t in d.get("textures", []) if "filename" in t}
    bsdfs = {b["name"]: b for b in d.get("bsdfs", [])}

    def material_for(name):
        b = bsdfs.get(name)
        while b is not None and b["type"] == "transform":  # normal mapping: the inner bsdf's colour
            b = bsdfs.get(b.get("bsdf"))
        if b is None:
            return _material(name, GREY, None, warnings)
        if b["type"] == "diffuse":
            rgb, tex = parse_colour(b.get("reflectance", 0.5), textures)
        elif b["type"] == "principled":
            rgb, tex = parse_colour(b.get("base_color", 0.8), textures)
        else:
            return None  # glass, conductors...: not part of a diffuse bake
        return _material(name, rgb, textures.get(tex) if tex else None, warnings)

    emitters = {}
    for light in d.get("lights", []):
        if light["type"] == "area":
            rgb, _ = parse_colour(light.get("radiance", 1.0), {})
            emitters[light["entity"]] = rgb or (1.0, 1.0, 1.0)
        elif light["type"] == "direction":
            rgb, _ = parse_colour(light.get("irradiance", 1.0), {})
            rgb = rgb or (1.0, 1.0, 1.0)
            sun = bpy.data.lights.new(light.get("name", "Sun"), "SUN")
            peak = max(rgb)
            sun.energy, sun.color, sun.angle = peak, tuple(c / peak for c in rgb), 0.0
            obj = bpy.data.objects.new(sun.name, sun)
            z = -np.asarray(light["direction"], float)
            z /= np.linalg.norm(z)
            x = np.cross([0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0], z)
            x /= np.linalg.norm(x)
            m = np.eye(4)
            m[:3, 0], m[:3, 1], m[:3, 2] = x, np.cross(z, x), z
            obj.matrix_world = Matrix(m.tolist())
            scene.collection.objects.link(obj)
        else:
            warnings.append(f"light type {light['type']!r} is not imported")

    shapes = {s["name"]: s for s in d.get("shapes", [])}
    meshes = {}
    for ent in d.get("entities", []):
        shape = shapes.get(ent["shape"])
        if shape is None or shape.get("type") != "ply":
            warnings.append(f"entity {ent['name']!r}: shape {ent['shape']!r} is not a PLY part")
            continue
        emitting = ent["name"] in emitters
        mat = _emission_material(ent["name"], emitters[ent["name"]]) if emitting else material_for(ent.get("bsdf"))
        if mat is None:
            continue
        if shape["name"] not in meshes:
            bpy.ops.wm.ply_import(filepath=os.path.join(folder, shape["filename"]), forward_axis="Y", up_axis="Z")
            imported = bpy.context.selected_objects[0]
            meshes[shape["name"]] = imported.data
            bpy.data.objects.remove(imported)
        obj = bpy.data.objects.new(ent["name"], meshes[shape["name"]])
        obj.matrix_world = Matrix(np.asarray(ent["transform"], float).reshape(4, 4).tolist())
        if not obj.data.materials:
            obj.data.materials.append(None)
        obj.material_slots[0].link = "OBJECT"  # one PLY part may serve several entities
        obj.material_slots[0].material = mat
        scene.collection.objects.link(obj)

    cam = d["camera"]
    data = bpy.data.cameras.new("Camera")
    data.sensor_fit = "VERTICAL"
    data.angle = math.radians(float(cam.get("fov", 60.0)))
    data.clip_start = float(cam.get("near_clip", 0.1))
    data.clip_end = float(cam.get("far_clip", 1000.0))
    t = np.asarray(cam["transform"], float).reshape(4, 4)
    y = t[:3, 1] / np.linalg.norm(t[:3, 1])
    z = -t[:3, 2] / np.linalg.norm(t[:3, 2])  # Blender cameras look down their -Z
    x = np.cross(y, z)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(z, x), z, t[:3, 3]
    cobj = bpy.data.objects.new("Camera", data)
    cobj.matrix_world = Matrix(m.tolist())
    scene.collection.objects.link(cobj)
    scene.camera = cobj
    size = d.get("film", {}).get("size", [512, 512])
    scene.render.resolution_x = int(resolution or size[0])
    scene.render.resolution_y = int(resolution or size[1])
    scene.render.resolution_percentage = 100
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(out))
    return warnings


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("json")
    ap.add_argument("out")
    ap.add_argument("--resolution", type=int, default=None)
    args = ap.parse_args(argv)
    for w in import_ignis(args.json, args.out, args.resolution):
        print(f"warning: {w}", file=sys.stderr)
    print(os.path.abspath(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
