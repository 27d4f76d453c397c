"""The Bake operator: a worker thread and a modal timer in the UI, a plain
synchronous call under `blender -b` and from scripts."""
import threading

import bpy
from bpy.props import StringProperty

from . import bake_job
from .core.errors import InputError


class VWSPD_OT_bake(bpy.types.Operator):
    """Bake the indirect-diffuse pass of this view layer to EXR"""

    bl_idname = "vwspd.bake"
    bl_label = "Bake Indirect Diffuse"
    bl_options = {"REGISTER"}

    view_layer: StringProperty(name="View Layer", default="", description="Empty: the active view layer")

    _timer = None
    _thread = None

    def execute(self, context):
        try:
            job = bake_job.prepare(context, self.view_layer or None)
            result = bake_job.run(job)
        except InputError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        bake_job.finish(context, job, result, load_image=not bpy.app.background)
        for w in job.report.warnings:
            self.report({"WARNING"}, w)
        self.report({"INFO"}, bake_job.summary(result))
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background:
            return self.execute(context)
        try:
            self._job = bake_job.prepare(context, self.view_layer or None)
        except InputError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        for w in self._job.report.warnings:
            self.report({"WARNING"}, w)
        self._cancel = threading.Event()
        self._state = {"stage": "starting", "fraction": 0.0, "result": None, "error": None}

        def progress(stage, fraction):
            self._state["stage"], self._state["fraction"] = stage, fraction

        def work():  # no bpy in here: Blender data is touched only on the main thread
            try:
                self._state["result"] = bake_job.run(self._job, progress, self._cancel)
            except bake_job.Cancelled:
                pass
            except Exception as e:  # reported on the main thread
                self._state["error"] = e

        self._thread = threading.Thread(target=work, name="vwspd-bake", daemon=True)
        self._thread.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._cancel.set()
        if event.type != "TIMER":
            return {"RUNNING_MODAL"} if not self._cancel.is_set() else {"RUNNING_MODAL", "PASS_THROUGH"}
        st = self._state
        if self._thread.is_alive():
            context.window_manager.progress_update(int(100 * st["fraction"]))
            context.workspace.status_text_set(f"V-WSPD: {st['stage']} {100 * st['fraction']:.0f}%  (Esc to cancel)")
            return {"RUNNING_MODAL"}
        self._cleanup(context)
        if self._cancel.is_set():
            self.report({"WARNING"}, "V-WSPD bake cancelled: nothing written")
            return {"CANCELLED"}
        if st["error"] is not None:
            self.report({"ERROR"}, f"V-WSPD bake failed: {st['error']}")
            return {"CANCELLED"}
        bake_job.finish(context, self._job, st["result"])
        self.report({"INFO"}, bake_job.summary(st["result"]))
        return {"FINISHED"}

    def _cleanup(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        context.workspace.status_text_set(None)


class VWSPD_OT_clear_cache(bpy.types.Operator):
    """Remove every cached structure of this view layer's cache folder"""

    bl_idname = "vwspd.clear_cache"
    bl_label = "Clear Cache"
    bl_options = {"REGISTER"}

    def execute(self, context):
        cache = bake_job.cache_of(context.view_layer, enabled=True)
        freed = cache.clear()
        bake_job.forget_cache_size()
        self.report({"INFO"}, f"V-WSPD cache cleared: {freed / 1e6:.1f} MB freed in {cache.folder}")
        return {"FINISHED"}


CLASSES = (VWSPD_OT_bake, VWSPD_OT_clear_cache)
