"""Blender -> core scene arrays: the evaluated depsgraph as flat numpy arrays.

Everything that renders is exported once per evaluated mesh datablock and
placed by each instance's world matrix (collection and geometry-nodes
instances included); arrays are read with foreach_get. Objects hidden from
render, in collections hidden from render, or not visible to the camera and
to diffuse rays are left out; holdout objects block light and are shaded 0.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .core.camera import Camera
from .core.errors import InputError
from .core.lights import Light
from .core.scene import Scene
from .core.texture import Texture

GEOMETRY_TYPES = {"MESH", "CURVE", "SURFACE", "FONT", "META"}
FALLBACK_GREY = (0.5, 0.5, 0.5)   # albedo of surfaces whose material cannot be read
DEFAULT_SURFACE = (0.8, 0.8, 0.8)  # Blender's look for an object without material


@dataclasses.dataclass
class ExportReport:
    objects: int = 0
    instances: int = 0
    triangles: int = 0
    lights: int = 0
    warnings: list = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class TextureRef:
    """An image texture that drives a diffuse colour, and how it is looked up."""
    image: object          # bpy.types.Image
    interpolation: str
    extension: str
    uv_map: str            # '' for the mesh's active render UV map

    @property
    def key(self) -> tuple:
        return (self.image.as_pointer(), self.interpolation, self.extension)


@dataclasses.dataclass
class MaterialInfo:
    albedo: tuple          # constant colour, or the texture's mean
    emission: tuple
    warning: str | None = None
    texture: TextureRef | None = None


def _socket_colour(socket):
    v = socket.default_value
    return tuple(float(x) for x in v[:3])


def _linked_from(socket):
    return socket.links[0].from_node if socket.is_linked and socket.links else None


_PIXELS: dict = {}  # image pointer -> linear pixels, for one export


def image_pixels(img) -> tuple[np.ndarray, bool] | None:
    """((h, w, 3) float32 RGB, sRGB-encoded?) of an image, row 0 at the
    bottom, or None when it has no pixels (a missing file). 8-bit sRGB images
    stay encoded, as Cycles keeps them: it decodes after filtering."""
    if img is None:
        return None
    key = img.as_pointer()
    if key in _PIXELS:
        return _PIXELS[key]
    w, h = img.size
    n = len(img.pixels) if w and h else 0
    if n == 0 or n != w * h * img.channels or img.channels < 1:
        return None
    px = np.empty(n, np.float32)
    img.pixels.foreach_get(px)
    px = px.reshape(h, w, img.channels)
    px = np.repeat(px[:, :, :1], 3, axis=2) if img.channels < 3 else px[:, :, :3]
    srgb = not img.is_float and img.colorspace_settings.name == "sRGB"
    _PIXELS[key] = found = (np.ascontiguousarray(px, dtype=np.float32), srgb)
    return found


def _texture_ref(node, mat) -> tuple[TextureRef | None, str | None]:
    """How an Image Texture node is looked up: its UV map (the default one,
    or a UV Map node's), interpolation and extension."""
    uv_map, warning = "", None
    src = node.inputs["Vector"].links[0] if node.inputs["Vector"].is_linked else None
    if src is not None:
        if src.from_node.bl_idname == "ShaderNodeUVMap":
            uv_map = src.from_node.uv_map
        elif not (src.from_node.bl_idname == "ShaderNodeTexCoord" and src.from_socket.name == "UV"):
            warning = (f"material {mat.name!r}: the image {node.image.name!r} is placed by a "
                       f"{src.from_node.bl_idname} node, which vwspd does not read; using the default UV map")
    return TextureRef(node.image, node.interpolation.upper(), node.extension.upper(), uv_map), warning


def read_material(mat) -> MaterialInfo:
    """Diffuse albedo and emitted radiance of a material, as light tracing
    sees them: Principled BSDF (base colour, emission colour x strength),
    Diffuse BSDF, Emission; anything else falls back to grey, with a warning."""
    if mat is None:
        return MaterialInfo(DEFAULT_SURFACE, (0.0, 0.0, 0.0))
    nt = mat.node_tree
    if nt is None:
        return MaterialInfo(tuple(mat.diffuse_color[:3]), (0.0, 0.0, 0.0))
    out = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial" and n.is_active_output), None)
    out = out or next((n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial"), None)
    node = _linked_from(out.inputs["Surface"]) if out else None
    if node is None:
        return MaterialInfo((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # no surface: renders black
    warning, texture = None, None

    def colour(socket, diffuse=True):
        nonlocal warning, texture
        src = _linked_from(socket)
        if src is None:
            return _socket_colour(socket)
        if src.bl_idname == "ShaderNodeTexImage":
            found = image_pixels(src.image)
            if found is not None:
                if diffuse:  # looked up by UV; an emission texture is averaged
                    texture, warning = _texture_ref(src, mat)
                return tuple(float(x) for x in Texture(*found[:1], srgb=found[1]).mean)
            name = src.image.name if src.image else "none"
            warning = f"material {mat.name!r}: the image texture ({name}) has no pixels; using grey"
            return FALLBACK_GREY
        warning = f"material {mat.name!r}: the {socket.name} input is driven by a {src.bl_idname} node, " \
                  f"which vwspd does not read; using grey"
        return FALLBACK_GREY

    kind = node.bl_idname
    if kind == "ShaderNodeBsdfPrincipled":
        albedo = colour(node.inputs["Base Color"])
        strength = float(node.inputs["Emission Strength"].default_value)
        emission = (tuple(strength * c for c in colour(node.inputs["Emission Color"], diffuse=False))
                    if strength > 0 else (0.0,) * 3)
        return MaterialInfo(albedo, emission, warning, texture)
    if kind == "ShaderNodeBsdfDiffuse":
        albedo = colour(node.inputs["Color"])
        return MaterialInfo(albedo, (0.0, 0.0, 0.0), warning, texture)
    if kind == "ShaderNodeEmission":
        strength = float(node.inputs["Strength"].default_value)
        emission = tuple(strength * c for c in colour(node.inputs["Color"], diffuse=False))
        return MaterialInfo((0.0, 0.0, 0.0), emission, warning)
    return MaterialInfo(FALLBACK_GREY, (0.0, 0.0, 0.0),
                        f"material {mat.name!r}: its surface is a {kind} node, which vwspd does not read; using grey")


def world_emits(world) -> bool:
    """True when the world lights the scene (the pass leaves that light out)."""
    if world is None:
        return False
    tree = world.node_tree
    if tree is None:
        return max(world.color) > 0
    for node in tree.nodes:
        if node.bl_idname == "ShaderNodeBackground":
            colour, strength = node.inputs["Color"], node.inputs["Strength"]
            if strength.is_linked or colour.is_linked:
                return True
            if strength.default_value > 0 and max(colour.default_value[:3]) > 0:
                return True
    return False


def _hidden_by_collection(obj, view_layer) -> bool:
    """True when every collection holding obj in this view layer is hidden
    from render (or obj is in none that renders)."""
    holders = set(c.name for c in obj.users_collection)
    if not holders:
        return False

    def walk(layer_coll, hidden):
        hidden = hidden or layer_coll.collection.hide_render or layer_coll.exclude
        if layer_coll.collection.name in holders and not hidden:
            return True
        return any(walk(ch, hidden) for ch in layer_coll.children)

    if view_layer.layer_collection.collection.name in holders and not view_layer.layer_collection.collection.hide_render:
        return False
    return not walk(view_layer.layer_collection, False)


def _mesh_arrays(obj_eval):
    """Local-space arrays of an evaluated object's mesh, or None if empty."""
    mesh = obj_eval.to_mesh()
    try:
        mesh.calc_loop_triangles()
        nt = len(mesh.loop_triangles)
        if nt == 0:
            return None
        nv = len(mesh.vertices)
        co = np.empty(nv * 3, np.float32)
        mesh.vertices.foreach_get("co", co)
        tri = np.empty(nt * 3, np.int32)
        mesh.loop_triangles.foreach_get("vertices", tri)
        loops = np.empty(nt * 3, np.int32)
        mesh.loop_triangles.foreach_get("loops", loops)
        mat_index = np.empty(nt, np.int32)
        mesh.loop_triangles.foreach_get("material_index", mat_index)
        nl = len(mesh.loops)
        corner = np.empty(nl * 3, np.float32)
        mesh.corner_normals.foreach_get("vector", corner)
        smooth = bool(np.any(np.abs(corner.reshape(-1, 3) - np.repeat(_poly_normals(mesh), _loop_counts(mesh), 0)) > 1e-6))
        mats = [read_material(slot.material) for slot in obj_eval.material_slots] or [read_material(None)]
        mat_index = np.clip(mat_index, 0, len(mats) - 1)
        uv, textured = _corner_uvs(mesh, obj_eval.name, loops, mat_index, mats)
        return {
            "co": co.reshape(-1, 3).astype(np.float64),
            "tri": tri.reshape(-1, 3),
            "normals": corner.reshape(-1, 3)[loops].reshape(-1, 3, 3) if smooth else None,
            "mat_index": mat_index,
            "materials": mats,
            "uv": uv,                # (T, 3, 2) or None when no material here has a texture
            "textured": textured,    # per material: its texture is looked up by UV here
        }
    finally:
        obj_eval.to_mesh_clear()


def _corner_uvs(mesh, name, loops, mat_index, mats):
    """Corner UVs of the triangles whose material has an image texture, from
    the UV map that texture uses; None when no material needs any."""
    textured = [m.texture is not None for m in mats]
    if not any(textured):
        return None, textured
    uv = np.zeros((len(mat_index), 3, 2), np.float32)
    layers: dict = {}
    for k, m in enumerate(mats):
        if m.texture is None or not (mat_index == k).any():
            continue
        wanted = m.texture.uv_map
        layer = mesh.uv_layers.get(wanted) if wanted else next(
            (l for l in mesh.uv_layers if l.active_render), None)
        if layer is None:
            m.warning = m.warning or (f"object {name!r} has no UV map {wanted or ''!r} for the image "
                                      f"{m.texture.image.name!r}: using its mean colour")
            textured[k] = False
            continue
        if layer.name not in layers:
            a = np.empty(len(mesh.loops) * 2, np.float32)
            layer.uv.foreach_get("vector", a)
            layers[layer.name] = a.reshape(-1, 2)
        sel = mat_index == k
        uv[sel] = layers[layer.name][loops.reshape(-1, 3)[sel]]
    return uv, textured


def _poly_normals(mesh):
    n = np.empty(len(mesh.polygons) * 3, np.float32)
    mesh.polygons.foreach_get("normal", n)
    return n.reshape(-1, 3)


def _loop_counts(mesh):
    c = np.empty(len(mesh.polygons), np.int32)
    mesh.polygons.foreach_get("loop_total", c)
    return c


def _light(obj_eval, matrix) -> Light | None:
    data = obj_eval.data
    m = np.array(matrix, dtype=np.float64)
    common = dict(color=tuple(data.color), power=float(data.energy), matrix=m, name=obj_eval.name)
    if data.type == "POINT":
        return Light("POINT", **common)
    if data.type == "SPOT":
        return Light("SPOT", spot_size=float(data.spot_size), spot_blend=float(data.spot_blend), **common)
    if data.type == "AREA":
        return Light("AREA", shape=data.shape, size=float(data.size), size_y=float(data.size_y), **common)
    if data.type == "SUN":
        return Light("SUN", **common)
    return None


def _camera(scene, depsgraph) -> Camera:
    cam_obj = scene.camera
    if cam_obj is None:
        raise InputError(f"scene {scene.name!r} has no camera: add one and make it the active camera")
    ev = cam_obj.evaluated_get(depsgraph)
    data = ev.data
    m = np.array(ev.matrix_world, dtype=np.float64)
    # Blender ignores the camera object's scale for projection.
    for k in range(3):
        m[:3, k] /= max(np.linalg.norm(m[:3, k]), 1e-30)
    if data.type not in ("PERSP", "ORTHO"):
        raise InputError(f"camera {cam_obj.name!r} is panoramic: vwspd renders perspective and orthographic cameras")
    return Camera(m, kind=data.type, fov=float(data.angle), ortho_scale=float(data.ortho_scale),
                  sensor_fit=data.sensor_fit, shift_x=float(data.shift_x), shift_y=float(data.shift_y),
                  clip_start=float(data.clip_start), clip_end=float(data.clip_end))


def export_scene(context, view_layer=None) -> tuple[Scene, ExportReport]:
    """The evaluated scene of the context's view layer as core arrays."""
    scene = context.scene
    view_layer = view_layer or context.view_layer
    depsgraph = view_layer.depsgraph if view_layer != context.view_layer else context.evaluated_depsgraph_get()
    depsgraph.update()
    report = ExportReport()
    if world_emits(view_layer.world_override or scene.world):
        report.warnings.append("the World lights this scene, and world light is not part of the V-WSPD pass "
                               "(Cycles' Diffuse Indirect includes it): set the World's strength to 0 to compare")
    cache: dict[tuple, dict | None] = {}
    _PIXELS.clear()
    textures, texture_slots, uvs, tex_index = [], {}, [], []
    verts, tris, local_tris, albedo, emission, normals, holdout = [], [], [], [], [], [], []
    lights: list[Light] = []
    base = 0
    any_smooth = False
    for inst in depsgraph.object_instances:
        obj = inst.object
        original = obj.original
        if original.hide_render or not (original.visible_camera or original.visible_diffuse):
            continue
        # An instance renders when its instancer does (a collection instance's
        # empty, or a curve or text object's own evaluated mesh).
        owner = inst.parent.original if inst.is_instance and inst.parent is not None else original
        if owner.hide_render or _hidden_by_collection(owner, view_layer):
            continue
        if obj.type == "LIGHT":
            light = _light(obj, inst.matrix_world)
            if light is not None:
                lights.append(light)
                report.lights += 1
            continue
        if obj.type not in GEOMETRY_TYPES:
            continue
        # One read per mesh datablock, unless object-linked materials differ.
        key = (obj.data.as_pointer() if obj.data is not None else id(obj),
               tuple(slot.material.as_pointer() if slot.material else 0 for slot in obj.material_slots))
        if key not in cache:
            cache[key] = _mesh_arrays(obj)
        arrays = cache[key]
        if arrays is None:
            continue
        m = np.array(inst.matrix_world, dtype=np.float64)
        co = arrays["co"] @ m[:3, :3].T + m[:3, 3]
        verts.append(co)
        tris.append(arrays["tri"] + base)
        local_tris.append(arrays["tri"])
        base += len(co)
        mats = arrays["materials"]
        for mi in mats:
            if mi.warning and mi.warning not in report.warnings:
                report.warnings.append(mi.warning)
        table_a = np.array([mi.albedo for mi in mats], np.float32)
        table_e = np.array([mi.emission for mi in mats], np.float32)
        albedo.append(table_a[arrays["mat_index"]])
        emission.append(table_e[arrays["mat_index"]])
        table_t = np.array([_texture_slot(mi, ok, textures, texture_slots)
                            for mi, ok in zip(mats, arrays["textured"])], np.int32)
        tex_index.append(table_t[arrays["mat_index"]])
        uvs.append(arrays["uv"])
        is_holdout = bool(getattr(original, "is_holdout", False))
        holdout.append(np.full(len(arrays["tri"]), is_holdout))
        if arrays["normals"] is not None:
            any_smooth = True
            nm = np.linalg.inv(m[:3, :3]).T
            n = arrays["normals"].reshape(-1, 3).astype(np.float64) @ nm.T
            normals.append(n.reshape(-1, 3, 3))
        else:
            normals.append(None)
        report.instances += int(inst.is_instance)
        report.objects += 1
    if not verts:
        raise InputError(f"view layer {view_layer.name!r} has no renderable mesh: nothing to bake")
    corner = _corner_normals(verts, local_tris, normals) if any_smooth else None
    alb = np.concatenate(albedo)
    hold = np.concatenate(holdout)
    tex = np.concatenate(tex_index)
    uv = None
    if textures:  # only where a material looks up an image
        uv = np.concatenate([u if u is not None else np.zeros((len(t), 3, 2), np.float32)
                             for u, t in zip(uvs, local_tris)])
    _PIXELS.clear()
    s = Scene(np.concatenate(verts), np.concatenate(tris), alb, emission=np.concatenate(emission),
              corner_normals=corner, holdout=hold if hold.any() else None, lights=lights,
              camera=_camera(scene, depsgraph), name=scene.name,
              uv=uv, texture_index=tex if textures else None, textures=textures)
    report.triangles = int(sum(len(t) for t in tris))
    warning = precision_warning(s.vertices)
    if warning:
        report.warnings.append(warning)
    return s, report


def precision_warning(vertices: np.ndarray) -> str | None:
    """Blender keeps positions and object matrices in float32: far from the
    origin neighbouring objects may be placed a float32 step apart, which the
    bake (working in a frame centred on the scene) cannot undo."""
    far = float(np.abs(vertices).max())
    size = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    step = far * 2.0 ** -24
    if step > 1e-5 * size:
        return (f"the scene lies {far:.3g} units from the origin, where Blender's float32 positions are "
                f"{step:.2g} units apart ({step / max(size, 1e-30):.1e} of the scene's size): expect cracks "
                f"and light leaks between objects; move the shot nearer to the origin")
    return None


def _texture_slot(mi: MaterialInfo, looked_up: bool, textures: list, slots: dict) -> int:
    """Index of a material's texture in the scene's table (one entry per
    image and lookup mode), or -1 for a constant albedo."""
    if mi.texture is None or not looked_up:
        return -1
    key = mi.texture.key
    if key not in slots:
        slots[key] = len(textures)
        pixels, srgb = image_pixels(mi.texture.image)
        textures.append(Texture(pixels, mi.texture.interpolation, mi.texture.extension,
                                name=mi.texture.image.name, srgb=srgb))
    return slots[key]


def _corner_normals(verts, local_tris, normals):
    """Corner normals for every triangle: the smooth ones as exported, flat
    ones from the geometry where a mesh has none."""
    out = []
    for co, t, n in zip(verts, local_tris, normals):
        if n is not None:
            out.append(n.astype(np.float32))
            continue
        p = co[t]
        f = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        f /= np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-30)
        out.append(np.repeat(f[:, None, :], 3, axis=1).astype(np.float32))
    return np.concatenate(out)
