"""register() / unregister() of the add-on's classes and properties."""
import bpy

from . import operators, properties, ui

CLASSES = (*properties.CLASSES, *operators.CLASSES, *ui.CLASSES)


def register():
    # Inside Blender, OpenImageIO must be Blender's own (never the PyPI wheel
    # in the same process).
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.ViewLayer.vwspd = bpy.props.PointerProperty(type=properties.VWSPD_ViewLayerSettings)


def unregister():
    del bpy.types.ViewLayer.vwspd
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
