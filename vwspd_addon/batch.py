"""`python -m vwspd_addon bake shot.blend ...`: the batch path for farms, with
the bpy module, through the same bake job as the panel's button."""
from __future__ import annotations

import os
import re
import sys

from .core.errors import InputError

EXIT_OK = 0


def parse_frames(text: str | None, current: int) -> list[int]:
    """'1-24', '1,5,10-12', '7' -> frames in order; None -> the current frame."""
    if text is None:
        return [current]
    frames: list[int] = []
    for part in text.split(","):
        m = re.fullmatch(r"\s*(-?\d+)\s*(?:-\s*(-?\d+)\s*)?", part)
        if not m:
            raise InputError(f"--frames {text!r} is not a frame range: use e.g. 1-24 or 1,5,10-12")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) is not None else a
        frames.extend(range(a, b + 1))
    if not frames:
        raise InputError(f"--frames {text!r} is empty: the end frame is before the start")
    return frames


def bake_blend(args) -> int:
    path = os.path.abspath(args.scene)
    if not os.path.isfile(path):
        raise InputError(f"{args.scene} does not exist: give the path of a .blend file")
    import bpy  # before anything imports OpenImageIO: Blender's own must be the one loaded

    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()
    from . import bake_job, registration
    from .cli import overrides, write_json
    from .core.progress import TerminalProgress

    if not hasattr(bpy.types.ViewLayer, "vwspd"):
        registration.register()
    try:
        bpy.ops.wm.open_mainfile(filepath=path)
    except RuntimeError as e:
        raise InputError(f"{args.scene} cannot be opened as a .blend file: {e}") from None
    context = bpy.context
    frames = parse_frames(args.frames, context.scene.frame_current)
    if len(frames) > 1 and args.out and "#" not in args.out:
        raise InputError("--out needs '#' for the frame number when baking more than one frame")
    if args.stats:
        from .core.exr import check_writable

        check_writable(args.stats)
    given = overrides(args)
    if args.resolution:
        context.scene.render.resolution_x, context.scene.render.resolution_y = args.resolution
        context.scene.render.resolution_percentage = 100
    all_stats = []
    for k, frame in enumerate(frames):
        job = bake_job.prepare(context, args.view_layer, frame, args.out, cache_dir=args.cache,
                               use_cache=False if args.no_cache else None, **given, threads=args.threads)
        progress = None if args.quiet or not sys.stderr.isatty() else TerminalProgress()
        try:
            result = bake_job.run(job, progress)
        finally:
            if progress:
                progress.close()
        for w in job.report.warnings:
            sys.stderr.write(f"vwspd: warning: {w}\n")
        print(f"[{k + 1}/{len(frames)}] {bake_job.summary(result)}", flush=True)
        all_stats.append(result.stats)
    if args.stats:
        write_json(args.stats, {"blend": path, "frames": all_stats})
    return EXIT_OK
