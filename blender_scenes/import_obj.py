"""OBJ + MTL (diffuse Kd, emission Ke) as a .blend, with a camera and, for the
Cornell box of ../shared/scenes, its usual view.

    python blender_scenes/import_obj.py SCENE.obj OUT.blend [--camera x,y,z --target x,y,z --fov DEG]

The file is read by this script rather than by Blender's OBJ importer: the
shared Cornell box names its MTL under a folder that does not exist, and the
importer would then drop every material. OBJ is Y up; Blender is Z up.
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path[:0] = [ROOT, HERE]

SHARED_SCENES = os.path.join(os.path.dirname(ROOT), "shared", "scenes")
GREY = (0.5, 0.5, 0.5)


def read_mtl(path: str) -> dict[str, dict]:
    mats: dict[str, dict] = {}
    current = None
    with open(path) as f:
        for line in f:
            parts = line.split("#", 1)[0].split()
            if not parts:
                continue
            if parts[0] == "newmtl":
                current = mats.setdefault(parts[1], {"Kd": GREY, "Ke": (0.0, 0.0, 0.0)})
            elif current is not None and parts[0] in ("Kd", "Ke") and len(parts) >= 4:
                current[parts[0]] = tuple(float(x) for x in parts[1:4])
    return mats


def read_obj(path: str):
    """Vertices (Blender axes), triangles, and the material name of each triangle."""
    folder = os.path.dirname(path)
    verts, tris, names, mtls = [], [], [], {}
    material = None
    with open(path) as f:
        for line in f:
            parts = line.split("#", 1)[0].split()
            if not parts:
                continue
            if parts[0] == "v":
                x, y, z = (float(c) for c in parts[1:4])
                verts.append((x, -z, y))  # Y up -> Z up, a rotation
            elif parts[0] == "f":
                idx = [int(p.split("/")[0]) for p in parts[1:]]
                idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
                for k in range(1, len(idx) - 1):
                    tris.append((idx[0], idx[k], idx[k + 1]))
                    names.append(material)
            elif parts[0] == "usemtl":
                material = parts[1]
            elif parts[0] == "mtllib":
                # Try the path as written, then beside the OBJ.
                for cand in (os.path.join(folder, parts[1]), os.path.join(folder, os.path.basename(parts[1]))):
                    if os.path.exists(cand):
                        mtls.update(read_mtl(cand))
                        break
                else:
                    print(f"warning: {parts[1]} not found: its materials are grey", file=sys.stderr)
    return np.array(verts), np.array(tris, dtype=np.int32), names, mtls


def obj_scene(path: str, eye, target, fov_deg: float):
    from vwspd_addon.core.camera import Camera, look_at
    from vwspd_addon.core.scene import Scene

    v, t, names, mtls = read_obj(path)
    albedo = np.array([mtls.get(n, {}).get("Kd", GREY) for n in names], np.float32)
    emission = np.array([mtls.get(n, {}).get("Ke", (0.0, 0.0, 0.0)) for n in names], np.float32)
    emitting = emission.sum(axis=1) > 0
    albedo[emitting] = 0.0  # an emitter is an Emission material in Blender: it reflects nothing
    cam = Camera(look_at(eye, target), fov=math.radians(fov_deg), clip_start=0.01, clip_end=100.0)
    return Scene(v, t, albedo, emission=emission, camera=cam, name=os.path.splitext(os.path.basename(path))[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("obj")
    ap.add_argument("out")
    # The usual view of the Williams Cornell box (Blender axes).
    ap.add_argument("--camera", default="0,-3.9,1.0")
    ap.add_argument("--target", default="0,0,1.0")
    ap.add_argument("--fov", type=float, default=39.3)
    ap.add_argument("--resolution", type=int, default=512)
    args = ap.parse_args(argv)
    from from_core import scene_to_blend

    vec = lambda s: tuple(float(x) for x in s.split(","))  # noqa: E731
    scene = obj_scene(args.obj, vec(args.camera), vec(args.target), args.fov)
    print(scene_to_blend(scene, args.out, resolution=(args.resolution, args.resolution)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
