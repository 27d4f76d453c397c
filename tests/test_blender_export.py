"""Export of what Blender renders: modifiers, instances, curves, visibility,
holdout, materials; and cancellation of a running bake."""
import os
import textwrap

from blender_util import EMPTY_SCENE, run_bpy

SETUP = """
from vwspd_addon import registration
from vwspd_addon.export import export_scene
import numpy as np
registration.register()
""" + EMPTY_SCENE + """
cam = add(bpy.data.objects.new("cam", bpy.data.cameras.new("cam")))
cam.location = (0, -10, 2)
cam.rotation_euler = (1.4, 0, 0)
scene.camera = cam
lamp = add(bpy.data.objects.new("lamp", bpy.data.lights.new("lamp", "POINT")))
lamp.location = (0, 0, 5)
bpy.ops.mesh.primitive_cube_add(size=1.0)
cube = bpy.context.active_object
"""


def test_modifiers_instances_curves_and_visibility():
    r = run_bpy(SETUP + textwrap.dedent("""
        arr = cube.modifiers.new("arr", "ARRAY")
        arr.count = 3                                   # 3 cubes of 12 triangles
        # A collection instanced twice: one mesh datablock, placed twice.
        src = bpy.data.collections.new("src")
        bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=1, location=(0, 5, 0))
        ico = bpy.context.active_object
        for c in ico.users_collection: c.objects.unlink(ico)
        src.objects.link(ico)
        for k in range(2):
            e = add(bpy.data.objects.new(f"inst{k}", None))
            e.instance_type, e.instance_collection = "COLLECTION", src
            e.location = (10 * (k + 1), 0, 0)
        # Text and a curve are converted to meshes.
        bpy.ops.object.text_add(location=(0, 0, 3))
        hidden_text = bpy.data.collections.new("hidden_text")
        col.children.link(hidden_text)
        hidden_text.hide_render = True
        bpy.ops.object.text_add(location=(0, 0, -20))
        t2 = bpy.context.active_object
        for c in t2.users_collection: c.objects.unlink(t2)
        hidden_text.objects.link(t2)
        bpy.ops.curve.primitive_bezier_circle_add(location=(0, 0, 6))
        circle = bpy.context.active_object
        circle.data.bevel_depth = 0.1
        # Hidden from render, alone and through its collection: left out.
        bpy.ops.mesh.primitive_monkey_add(location=(0, 0, -5))
        bpy.context.active_object.hide_render = True
        hidden = bpy.data.collections.new("hidden")
        col.children.link(hidden)
        hidden.hide_render = True
        bpy.ops.mesh.primitive_monkey_add(location=(0, 0, -8))
        m = bpy.context.active_object
        for c in m.users_collection: c.objects.unlink(m)
        hidden.objects.link(m)
        s, rep = export_scene(bpy.context)
        s.validate()
        xs = s.vertices[:, 0]
        result(tris=len(s.triangles), instances=rep.instances, objects=rep.objects, lights=rep.lights,
               far=[bool(((xs > 9) & (xs < 11)).any()), bool(((xs > 19) & (xs < 21)).any())],
               low=float(s.vertices[:, 2].min()), ico=len(ico.data.polygons))
    """))
    # 2 collection instances, plus the text and the curve, whose evaluated
    # meshes come as instances of their own objects.
    assert r["instances"] == 4 and r["lights"] == 1
    assert r["far"] == [True, True], "both collection instances are placed by their matrices"
    assert r["low"] > -1.5, "objects hidden from render (directly or by collection) are left out"
    # 3 arrayed cubes + 2 instanced icospheres + text + bevelled curve
    assert r["tris"] > 3 * 12 + 2 * r["ico"] + 10


def test_holdout_and_material_fallback():
    r = run_bpy(SETUP + textwrap.dedent("""
        mat = bpy.data.materials.new("Glassy")
        mat.use_nodes = True
        nt = mat.node_tree
        nt.nodes.clear()
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        glass = nt.nodes.new("ShaderNodeBsdfGlass")
        nt.links.new(glass.outputs[0], out.inputs["Surface"])
        cube.data.materials.append(mat)
        bpy.ops.mesh.primitive_plane_add(size=20, location=(0, 0, -0.5))
        plane = bpy.context.active_object
        red = bpy.data.materials.new("Red")
        red.use_nodes = True
        red.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.8, 0.1, 0.1, 1)
        red.node_tree.nodes["Principled BSDF"].inputs["Emission Strength"].default_value = 2.0
        red.node_tree.nodes["Principled BSDF"].inputs["Emission Color"].default_value = (1, 0.5, 0, 1)
        plane.data.materials.append(red)
        cube.is_holdout = True
        s, rep = export_scene(bpy.context)
        s.validate()
        result(warnings=rep.warnings, albedo=sorted(set(map(tuple, np.round(s.albedo.astype(float), 3).tolist()))),
               emission=sorted(set(map(tuple, np.round(s.emission.astype(float), 3).tolist()))) if s.emission is not None else [],
               holdout=int(s.holdout.sum()) if s.holdout is not None else 0)
    """))
    assert len(r["warnings"]) == 1 and "Glassy" in r["warnings"][0] and "grey" in r["warnings"][0]
    # (read_factory_settings(use_empty=True) gives no world: no world warning)
    assert [0.5, 0.5, 0.5] in r["albedo"] and [0.8, 0.1, 0.1] in r["albedo"]
    assert [2.0, 1.0, 0.0] in r["emission"]
    assert r["holdout"] == 12


def test_shared_mesh_with_object_materials():
    r = run_bpy(SETUP + textwrap.dedent("""
        twin = add(bpy.data.objects.new("twin", cube.data))   # the same mesh datablock
        twin.location = (3, 0, 0)
        cube.data.materials.clear()
        cube.data.materials.append(None)  # one slot, filled per object below
        for obj, colour in ((cube, (0.9, 0.1, 0.1, 1)), (twin, (0.1, 0.1, 0.9, 1))):
            m = bpy.data.materials.new(obj.name)
            m.diffuse_color = colour
            if m.node_tree:
                m.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = colour
            obj.material_slots[0].link = "OBJECT"
            obj.material_slots[0].material = m
        s, rep = export_scene(bpy.context)
        s.validate()
        result(albedo=sorted(set(map(tuple, np.round(s.albedo.astype(float), 2).tolist()))))
    """))
    assert [0.9, 0.1, 0.1] in r["albedo"] and [0.1, 0.1, 0.9] in r["albedo"]


def test_image_texture_albedo_is_linear(tmp_path):
    png = str(tmp_path / "half.png")
    r = run_bpy(SETUP + textwrap.dedent(f"""
        img = bpy.data.images.new("half", 4, 4)
        img.pixels.foreach_set([0.5, 0.5, 0.5, 1.0] * 16)   # sRGB 0.5 is linear 0.214
        img.filepath_raw, img.file_format = {png!r}, "PNG"
        img.save()
        img = bpy.data.images.load({png!r})
        m = bpy.data.materials.new("Tex")
        tex = m.node_tree.nodes.new("ShaderNodeTexImage")
        tex.image = img
        m.node_tree.links.new(tex.outputs["Color"], m.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
        cube.data.materials.append(m)
        s, rep = export_scene(bpy.context)
        result(albedo=s.albedo[0].tolist(), warnings=rep.warnings)
    """))
    assert abs(r["albedo"][0] - 0.214) < 0.01 and r["warnings"] == []


def test_world_light_is_reported():
    r = run_bpy(SETUP + textwrap.dedent("""
        scene.world = bpy.data.worlds.new("W")      # Blender's default: grey 0.05, strength 1
        s, rep = export_scene(bpy.context)
        warm = [w for w in rep.warnings if "World" in w]
        scene.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
        s, rep = export_scene(bpy.context)
        result(first=warm, second=[w for w in rep.warnings if "World" in w])
    """))
    assert len(r["first"]) == 1 and r["second"] == []


def test_cancel_stops_within_a_second_and_writes_nothing(tmp_path):
    out = str(tmp_path / "c_#.exr")
    r = run_bpy(SETUP + textwrap.dedent(f"""
        import threading, time
        from vwspd_addon import bake_job
        bpy.ops.mesh.primitive_plane_add(size=20, location=(0, 0, -0.5))
        scene.render.resolution_x = scene.render.resolution_y = 256
        p = bpy.context.view_layer.vwspd
        p.vpls, p.method, p.filepath = 20000, "NAIVE", {out!r}
        job = bake_job.prepare(bpy.context)
        cancel = threading.Event()
        state = {{}}
        def work():
            try:
                bake_job.run(job, None, cancel)
                state["outcome"] = "finished"
            except bake_job.Cancelled:
                state["outcome"] = "cancelled"
        t = threading.Thread(target=work)
        t.start()
        time.sleep(1.0)
        t0 = time.perf_counter()
        cancel.set()
        t.join()
        result(outcome=state.get("outcome"), stop=time.perf_counter() - t0)
    """))
    assert r["outcome"] == "cancelled" and r["stop"] < 1.0
    assert os.listdir(tmp_path) == []


def test_far_from_the_origin_warns_about_float32():
    r = run_bpy(SETUP + textwrap.dedent("""
        s, rep = export_scene(bpy.context)
        near = [w for w in rep.warnings if "float32" in w]
        for o in (cube, cam, lamp):
            o.location.x += 1e6
        s, rep = export_scene(bpy.context)
        far = [w for w in rep.warnings if "float32" in w]
        result(near=near, far=far)
    """))
    assert r["near"] == []
    assert len(r["far"]) == 1 and "move the shot nearer to the origin" in r["far"][0]
