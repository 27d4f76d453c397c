"""vwspd: an indirect-diffuse pass baked with the Visibility based WSPD
(Maria et al. 2018).

vwspd_addon.core is the renderer (numpy, embreex, the native module); it
never imports bpy. The Blender side (export, panel, operators) lives beside
it and is the only code that touches bpy.
"""

__version__ = "0.1.0"


def register():
    from . import registration

    registration.register()


def unregister():
    from . import registration

    registration.unregister()
