"""One bake, the same for the panel's button, the operator in `blender -b`,
and `python -m vwspd_addon bake shot.blend`: prepare() reads Blender on the
main thread, run() needs no bpy (a worker thread may run it), finish() writes
the results back into Blender on the main thread."""
from __future__ import annotations

import dataclasses
import os
import re
import threading
import time

import bpy

from .core import exr
from .core.cache import StructureCache
from .core.errors import InputError
from .core.render import BakeResult, Settings, bake
from .export import ExportReport, export_scene


class Cancelled(Exception):
    """The user cancelled the bake."""


@dataclasses.dataclass
class Job:
    scene_name: str
    view_layer: str
    frame: int
    out_path: str
    settings: Settings
    core_scene: object
    report: ExportReport
    cache: StructureCache | None = None
    shot: str = ""


def expand_path(template: str, frame: int) -> str:
    """'//' relative to the .blend, runs of '#' as the zero-padded frame."""
    if template.startswith("//") and not bpy.data.filepath:
        raise InputError(f"output path {template!r} is relative to the .blend file, which is not saved yet: "
                         "save the file or give an absolute path")
    path = bpy.path.abspath(template)
    path = re.sub(r"#+", lambda m: f"{frame:0{len(m.group(0))}d}", path)
    if not path.lower().endswith(".exr"):
        path += ".exr"
    return os.path.abspath(path)


def user_cache_folder() -> str:
    """Where an unsaved file's cache goes: the extension's user folder, or
    Blender's temporary folder when not installed as an extension."""
    try:
        return bpy.utils.extension_path_user(__package__, path="cache", create=True)
    except (ValueError, RuntimeError, AttributeError):
        import tempfile

        return os.path.join(bpy.app.tempdir or tempfile.gettempdir(), "vwspd_cache")


def cache_of(view_layer, folder: str | None = None, enabled: bool | None = None) -> StructureCache | None:
    """The view layer's structure cache (None when switched off)."""
    p = view_layer.vwspd
    if not (p.use_cache if enabled is None else enabled):
        return None
    folder = folder or p.cache_dir
    if folder.startswith("//") and not bpy.data.filepath:
        folder = user_cache_folder()
    return StructureCache(bpy.path.abspath(folder), int(p.cache_limit_gb * (1 << 30)))


_SIZE: dict = {}  # folder -> (time, bytes, entries): the panel redraws often


def cache_size(view_layer) -> tuple[str, int, int]:
    """(folder, bytes, entries) of the view layer's cache, re-read at most every 2 s."""
    cache = cache_of(view_layer, enabled=True)
    now = time.monotonic()
    seen = _SIZE.get(cache.folder)
    if seen is None or now - seen[0] > 2.0:
        seen = _SIZE[cache.folder] = (now, *cache.size())
    return cache.folder, seen[1], seen[2]


def forget_cache_size() -> None:
    _SIZE.clear()


def settings_of(view_layer, **overrides) -> Settings:
    p = view_layer.vwspd
    values = dict(method=p.method.lower(), vpls=int(p.vpls), epsilon=float(p.epsilon), spv=int(p.spv),
                  seed=int(p.seed), clamp=float(p.clamp), albedo_pass=bool(p.albedo_pass),
                  error_estimate=bool(p.error_estimate))
    values.update({k: v for k, v in overrides.items() if v is not None})
    return Settings(**values)


def resolution(scene) -> tuple[int, int]:
    r = scene.render
    return (max(1, int(r.resolution_x * r.resolution_percentage / 100)),
            max(1, int(r.resolution_y * r.resolution_percentage / 100)))


def prepare(context, view_layer_name: str | None = None, frame: int | None = None, out: str | None = None,
            cache_dir: str | None = None, use_cache: bool | None = None, **overrides) -> Job:
    scene = context.scene
    name = view_layer_name or context.view_layer.name
    view_layer = scene.view_layers.get(name)
    if view_layer is None:
        raise InputError(f"view layer {name!r} does not exist in scene {scene.name!r}: "
                         f"use one of {', '.join(v.name for v in scene.view_layers)}")
    if frame is not None and frame != scene.frame_current:
        scene.frame_set(frame)
    w, h = resolution(scene)
    r = scene.render
    border = (r.border_min_x, r.border_max_x, r.border_min_y, r.border_max_y) if r.use_border else None
    settings = settings_of(view_layer, width=w, height=h, border=border, crop=bool(r.use_crop_to_border),
                           **overrides).validate()
    out_path = expand_path(out or view_layer.vwspd.filepath, scene.frame_current)
    exr.check_writable(out_path)
    core_scene, report = export_scene(context, view_layer)
    core_scene.validate()
    shot = f"{bpy.data.filepath}|{scene.name}|{view_layer.name}"
    return Job(scene.name, view_layer.name, scene.frame_current, out_path, settings, core_scene, report,
               cache_of(view_layer, cache_dir, use_cache), shot)


def run(job: Job, progress=None, cancel: threading.Event | None = None) -> BakeResult:
    """Bakes and writes the EXR (nothing is written when cancelled)."""
    def report(stage, fraction):
        if cancel is not None and cancel.is_set():
            raise Cancelled()
        if progress:
            progress(stage, fraction)

    t0 = time.perf_counter()
    result = bake(job.core_scene, job.settings, report, cache=job.cache, shot=job.shot)
    if cancel is not None and cancel.is_set():
        raise Cancelled()
    s = result.stats
    s.update(frame=job.frame, view_layer=job.view_layer, export_warnings=list(job.report.warnings),
             exported_objects=job.report.objects, exported_instances=job.report.instances)
    meta = exr.metadata_of(s)
    s["out"] = exr.write_pass(job.out_path, result.image, layer=job.view_layer, metadata=meta,
                              extra=exr.extra_passes(result))
    s["total_seconds"] = time.perf_counter() - t0
    forget_cache_size()
    return result


def finish(context, job: Job, result: BakeResult, load_image: bool = True) -> None:
    """Stats into the view layer's settings, the EXR as an Image datablock."""
    scene = bpy.data.scenes.get(job.scene_name) or context.scene
    vl = scene.view_layers.get(job.view_layer)
    if vl is None:
        return
    s, p = result.stats, vl.vwspd
    p.last_build_seconds = s["build_seconds"]
    p.last_render_seconds = s["render_seconds"]
    p.last_shadow_rays = int(min(s["shadow_rays"], 2**31 - 1))
    p.last_pairs = int(min(s["pairs"], 2**31 - 1))
    p.last_vpls = int(s["vpl_count"])
    p.last_output = s["out"]
    p.last_cache = cache_line(s)
    p.last_error = (f"{s['error_line']}, {s['error_seconds']:.2f} s" if "error_line" in s else "")
    if load_image:
        img = bpy.data.images.load(s["out"], check_existing=True)
        img.reload()


def cache_line(s: dict) -> str:
    """What the cache did, for the panel and the progress line."""
    if s.get("cache") == "hit":
        return f"cache hit (loaded in {s['cache_load_seconds']:.2f} s)"
    if s.get("cache") == "miss":
        return f"built: {s.get('cache_reason', 'not cached')}"
    return "cache off"


def summary(result: BakeResult) -> str:
    s = result.stats
    return (f"frame {s['frame']}: {s['vpl_count']} VPLs, {cache_line(s)}, build {s['build_seconds']:.2f} s, "
            f"render {s['render_seconds']:.2f} s, {s['shadow_rays']} shadow rays, {s['pairs']} pairs"
            + (f", {s['error_line']}" if "error_line" in s else "") + f" -> {s['out']}")
