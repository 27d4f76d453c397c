"""The V-WSPD core: scene arrays, rays, VPLs, structure, renderers, EXR.

Pure Python, numpy, embreex and the native module; never imports bpy.
"""
from .errors import InputError

__all__ = ["InputError"]
