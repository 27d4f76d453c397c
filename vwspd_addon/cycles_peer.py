"""Cycles as the peer and the reference: its passes of a .blend rendered in a
process of its own (bpy wants one, and its OpenImageIO must not meet the
PyPI one), written through the compositor's File Output node (Blender 5.x)
into a multilayer EXR, and read back by part.

Settings follow what makes Cycles' 'Diffuse Indirect' comparable with the
VPL pass: CPU, no sample clamping, adaptive sampling off, 64 diffuse and
glossy bounces with reflective caustics, transmission off, a 0.01 px
filter (pixel centres). With
denoise=True the pass also goes through the compositor's Denoise node
(OIDN, with the albedo and normal passes), as a user who wants a clean
pass from Cycles would do: Cycles' own denoiser only touches Combined.
"""
from __future__ import annotations

import os
import subprocess
import sys

PASS_FLAGS = {"Diffuse Indirect": "use_pass_diffuse_indirect", "Diffuse Direct": "use_pass_diffuse_direct",
              "Diffuse Color": "use_pass_diffuse_color", "Depth": "use_pass_z"}

SCRIPT = r'''
import bpy, sys, time
blend, folder, w, h, spp, seed, denoise, passes = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), \
    int(sys.argv[5]), int(sys.argv[6]), sys.argv[7] == "1", sys.argv[8].split(",")
flags = eval(sys.argv[9])
bpy.ops.wm.open_mainfile(filepath=blend)
sc = bpy.context.scene
sc.render.engine = "CYCLES"
c = sc.cycles
c.device, c.samples, c.use_adaptive_sampling, c.use_denoising, c.seed = "CPU", spp, False, False, seed
c.sample_clamp_direct = c.sample_clamp_indirect = 0
# VPL paths end by Russian roulette only. Glossy transport stays on, with
# reflective caustics (Blender's defaults): a Principled surface sends part
# of its light to its specular layer, and that light goes on to light the
# scene, as the VPLs' diffuse reflection of the whole base colour does.
# Transmission is off: the VPL pass has no refraction.
c.max_bounces = c.diffuse_bounces = c.glossy_bounces = 64
c.transmission_bounces = 0
c.caustics_reflective, c.caustics_refractive = True, False
c.filter_width = 0.01  # the VPL pass samples pixel centres
sc.render.resolution_x, sc.render.resolution_y = w, h
sc.render.resolution_percentage = 100
sc.render.use_border = False
vl = sc.view_layers[0]
for p in passes:
    setattr(vl, flags[p], True)
if denoise:
    vl.use_pass_diffuse_indirect = True
    vl.cycles.denoising_store_passes = True
tree = bpy.data.node_groups.new("vwspd_peer", "CompositorNodeTree")
sc.compositing_node_group = tree
rl = tree.nodes.new("CompositorNodeRLayers")
fo = tree.nodes.new("CompositorNodeOutputFile")
fo.format.media_type = "MULTI_LAYER_IMAGE"
fo.format.file_format = "OPEN_EXR_MULTILAYER"
fo.format.color_depth = "32"
fo.directory, fo.file_name = folder, "cycles"
for p in passes:
    key = p.replace(" ", "")
    fo.file_output_items.new("RGBA", key)
    tree.links.new(rl.outputs[p], fo.inputs[key])
if denoise:
    dn = tree.nodes.new("CompositorNodeDenoise")
    tree.links.new(rl.outputs["Diffuse Indirect"], dn.inputs["Image"])
    tree.links.new(rl.outputs["Denoising Normal"], dn.inputs["Normal"])
    tree.links.new(rl.outputs["Denoising Albedo"], dn.inputs["Albedo"])
    fo.file_output_items.new("RGBA", "DiffuseIndirectDenoised")
    tree.links.new(dn.outputs["Image"], fo.inputs["DiffuseIndirectDenoised"])
t0 = time.perf_counter()
bpy.ops.render.render(write_still=False)
print(f"SECONDS:{time.perf_counter() - t0}", flush=True)
'''


class CyclesError(RuntimeError):
    pass


def render(blend: str, folder: str, width: int, height: int, spp: int, seed: int = 0, denoise: bool = False,
           passes=("Diffuse Indirect",), timeout: float = 3600) -> tuple[dict, float]:
    """({pass key: (h, w, 3) float32}, seconds of the render call). Pass keys
    drop the spaces ('DiffuseIndirect'); the denoised one is
    'DiffuseIndirectDenoised'."""
    os.makedirs(folder, exist_ok=True)
    folder = folder.rstrip(os.sep) + os.sep
    path = os.path.join(folder, "cycles.exr")
    if os.path.exists(path):
        os.unlink(path)
    r = subprocess.run([sys.executable, "-c", SCRIPT, blend, folder, str(width), str(height), str(spp), str(seed),
                        "1" if denoise else "0", ",".join(passes), repr(PASS_FLAGS)],
                       capture_output=True, text=True, timeout=timeout)
    seconds = [float(l[8:]) for l in r.stdout.splitlines() if l.startswith("SECONDS:")]
    if r.returncode != 0 or not os.path.exists(path) or not seconds:
        raise CyclesError(f"Cycles render of {blend} failed:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    return read_parts(path), seconds[0]


def read_parts(path: str) -> dict:
    """{pass: (h, w, 3) float32} over every part of a multilayer EXR."""
    import numpy as np
    import OpenImageIO as oiio

    out = {}
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise CyclesError(f"cannot read {path}: {oiio.geterror()}")
    k = 0
    try:
        while True:
            spec = inp.spec()
            px = np.asarray(inp.read_image(k, 0, 0, spec.nchannels, "float"))
            for i, name in enumerate(spec.channelnames):
                key, _, ch = name.rpartition(".")
                if ch == "R":
                    out[key] = px[:, :, i:i + 3]
            k += 1
            if not inp.seek_subimage(k, 0):
                break
    finally:
        inp.close()
    return out
