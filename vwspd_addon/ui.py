"""The panel in Properties > View Layer, for every render engine."""
import bpy


class VIEWLAYER_PT_vwspd(bpy.types.Panel):
    bl_label = "V-WSPD Indirect Diffuse"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "view_layer"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        p = context.view_layer.vwspd
        col = layout.column()
        col.prop(p, "method")
        col.prop(p, "vpls")
        col.prop(p, "epsilon")
        sub = col.column()
        sub.active = p.method == "VWSPD"
        sub.prop(p, "spv")
        col.prop(p, "clamp")
        col.prop(p, "seed")
        col.prop(p, "filepath")
        col.prop(p, "albedo_pass")
        col.prop(p, "error_estimate")
        layout.operator("vwspd.bake", icon="RENDER_STILL")
        if p.last_output:
            box = layout.box()
            box.label(text=f"Last bake: {p.last_vpls} VPLs")
            box.label(text=f"Build {p.last_build_seconds:.2f} s, render {p.last_render_seconds:.2f} s")
            box.label(text=f"{p.last_shadow_rays:,} shadow rays, {p.last_pairs:,} pairs")
            if p.last_cache:
                box.label(text=f"Structure: {p.last_cache}")
            if p.last_error:
                box.label(text=p.last_error)


class VIEWLAYER_PT_vwspd_cache(bpy.types.Panel):
    bl_label = "Structure Cache"
    bl_parent_id = "VIEWLAYER_PT_vwspd"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "view_layer"

    def draw_header(self, context):
        self.layout.prop(context.view_layer.vwspd, "use_cache", text="")

    def draw(self, context):
        from . import bake_job

        layout = self.layout
        layout.use_property_split = True
        p = context.view_layer.vwspd
        layout.active = p.use_cache
        layout.prop(p, "cache_dir")
        layout.prop(p, "cache_limit_gb")
        folder, size, entries = bake_job.cache_size(context.view_layer)
        row = layout.row()
        row.label(text=f"{size / 1e6:,.1f} MB in {entries} entries")
        row.operator("vwspd.clear_cache", icon="TRASH")


CLASSES = (VIEWLAYER_PT_vwspd, VIEWLAYER_PT_vwspd_cache)
