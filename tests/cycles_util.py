"""Renders Cycles' own passes of a .blend into a multilayer EXR (Blender
5.x: through the compositor's File Output node), in a process of its own."""
import os
import subprocess
import sys

import numpy as np
import OpenImageIO as oiio

SCRIPT = r'''
import bpy, sys
blend, folder, res, spp, passes = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5].split(",")
bpy.ops.wm.open_mainfile(filepath=blend)
sc = bpy.context.scene
sc.render.engine = "CYCLES"
c = sc.cycles
c.device, c.samples, c.use_adaptive_sampling, c.use_denoising = "CPU", spp, False, False
c.sample_clamp_direct = c.sample_clamp_indirect = 0
c.max_bounces = c.diffuse_bounces = 64  # VPL paths end by Russian roulette only
c.glossy_bounces = c.transmission_bounces = 0
c.caustics_reflective = c.caustics_refractive = False
c.filter_width = 0.01  # the VPL pass samples pixel centres
sc.render.resolution_x = sc.render.resolution_y = res
sc.render.resolution_percentage = 100
vl = sc.view_layers[0]
flags = {"Diffuse Indirect": "use_pass_diffuse_indirect", "Diffuse Direct": "use_pass_diffuse_direct",
         "Diffuse Color": "use_pass_diffuse_color", "Depth": "use_pass_z"}
for p in passes:
    setattr(vl, flags[p], True)
tree = bpy.data.node_groups.new("vwspd_check", "CompositorNodeTree")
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
bpy.ops.render.render(write_still=False)
'''


def render_cycles(blend: str, folder: str, res: int, spp: int,
                  passes=("Diffuse Indirect", "Diffuse Direct")) -> dict:
    r = subprocess.run([sys.executable, "-c", SCRIPT, blend, folder, str(res), str(spp), ",".join(passes)],
                       capture_output=True, text=True, timeout=1800)
    path = os.path.join(folder, "cycles.exr")
    if r.returncode != 0 or not os.path.exists(path):
        raise AssertionError(f"Cycles render failed:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    return read_parts(path)


def read_parts(path: str) -> dict:
    """{pass: (h, w, 3) float32} over every part of a multilayer EXR."""
    out = {}
    inp = oiio.ImageInput.open(path)
    k = 0
    while True:
        spec = inp.spec()
        px = np.asarray(inp.read_image(k, 0, 0, spec.nchannels, "float"))
        names = list(spec.channelnames)
        for i, name in enumerate(names):
            key, _, ch = name.rpartition(".")
            if ch == "R":
                out[key] = px[:, :, i:i + 3]
        k += 1
        if not inp.seek_subimage(k, 0):
            break
    inp.close()
    return out
