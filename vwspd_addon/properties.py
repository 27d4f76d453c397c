"""The bake settings, stored on each view layer (ViewLayer.vwspd)."""
import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty


class VWSPD_ViewLayerSettings(bpy.types.PropertyGroup):
    __slots__ = ()  # Blender 5 asks property groups not to take arbitrary attributes

    method: EnumProperty(
        name="Method", default="VWSPD",
        items=[("VWSPD", "V-WSPD", "Pairs kept by visibility (the paper's method)"),
               ("WSPD", "WSPD", "Geometric pairs only: more shadow rays"),
               ("NAIVE", "Naive", "Every VPL for every pixel: the slow reference")])
    vpls: IntProperty(name="VPLs", default=100_000, min=1, soft_max=2_000_000,
                      description="Virtual point lights left by light tracing")
    epsilon: FloatProperty(name="Epsilon", default=0.25, min=0.01, max=1.0,
                           description="WSPD separation: smaller is more accurate and slower")
    spv: IntProperty(name="Samples per Visibility", default=5, min=0, soft_max=16,
                     description="Visibility samples per cluster pair (0 keeps every pair)")
    seed: IntProperty(name="Seed", default=0, min=0)
    clamp: FloatProperty(name="Clamp", default=4.0, min=0.0, soft_max=16.0,
                         description="Clamping distance in mean VPL spacings (0: none); hides bright dots in creases")
    albedo_pass: BoolProperty(name="Albedo Pass", default=False,
                              description="Also write the diffuse albedo at the first hit (VWSPD_DiffCol), "
                                          "to multiply the pass by in the compositor, as Cycles' Diffuse Color")
    filepath: StringProperty(name="Output", default="//vwspd/indirect_####.exr", subtype="FILE_PATH",
                             description="EXR per frame: '#' is the frame number, '//' the .blend's folder")
    error_estimate: BoolProperty(name="Estimate Error", default=True,
                                 description="Shade a few pixels with every VPL and report the error of the pass "
                                             "against that naive sum (about 5% of the bake's time)")
    use_cache: BoolProperty(name="Cache Structure", default=True,
                            description="Save the VPLs and pairs once per static shot and reuse them for every "
                                        "frame and camera move (rebuilt when geometry, materials or lights change)")
    cache_dir: StringProperty(name="Cache Folder", default="//vwspd_cache/", subtype="DIR_PATH",
                              description="Folder of the structure cache; '//' is the .blend's folder "
                                          "(an unsaved file uses the extension's user folder)")
    cache_limit_gb: FloatProperty(name="Cache Limit", default=4.0, min=0.0, soft_max=64.0, unit="NONE",
                                  description="Size cap of the cache folder in GB: the least recently used "
                                              "entries are removed beyond it")
    # The last bake, shown in the panel.
    last_build_seconds: FloatProperty(name="Build", default=0.0, options={"SKIP_SAVE"})
    last_render_seconds: FloatProperty(name="Render", default=0.0, options={"SKIP_SAVE"})
    last_shadow_rays: IntProperty(name="Shadow Rays", default=0, options={"SKIP_SAVE"})
    last_pairs: IntProperty(name="Pairs", default=0, options={"SKIP_SAVE"})
    last_vpls: IntProperty(name="VPLs", default=0, options={"SKIP_SAVE"})
    last_output: StringProperty(name="Last Output", default="", options={"SKIP_SAVE"})
    last_cache: StringProperty(name="Last Cache", default="", options={"SKIP_SAVE"})
    last_error: StringProperty(name="Last Error Estimate", default="", options={"SKIP_SAVE"})


CLASSES = (VWSPD_ViewLayerSettings,)
