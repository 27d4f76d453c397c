"""python -m vwspd_addon bake [SCENE] ...: the pass from the command line.

Exit codes: 0 done, 2 bad input (a one-line message says what to do),
1 any other failure."""
from __future__ import annotations

import argparse
import json
import os
import sys

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse exits with 2 as well; keep our one-line style
        self.print_usage(sys.stderr)
        sys.stderr.write(f"vwspd: error: {message}\n")
        sys.exit(EXIT_BAD_INPUT)


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"resolution must look like 512x512, got {text!r}") from None
    return w, h


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m vwspd_addon", description="Bake an indirect-diffuse pass with V-WSPD.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    b = sub.add_parser("bake", help="bake the pass of a scene to EXR")
    b.add_argument("scene", nargs="?", default="cornell",
                   help="a .blend file, or a built-in scene: cornell (default) or interior")
    b.add_argument("--method", default=None, help="naive, wspd or vwspd (default: vwspd, or the view layer's)")
    b.add_argument("--vpls", type=int, default=None, help="number of VPLs (default 100000)")
    b.add_argument("--epsilon", type=float, default=None, help="WSPD separation in (0, 1] (default 0.25)")
    b.add_argument("--spv", type=int, default=None, help="visibility samples per pair for vwspd (default 5)")
    b.add_argument("--clamp", type=float, default=None,
                   help="clamping distance in mean VPL spacings, 0 for none (default 4)")
    b.add_argument("--resolution", type=_resolution, default=None,
                   help="WxH (default 512x512, or the .blend's render resolution)")
    b.add_argument("--seed", type=int, default=None)
    b.add_argument("--threads", type=int, default=None, help="worker threads (default: all cores)")
    b.add_argument("--out", default=None,
                   help="output EXR; for a .blend '#' is the frame and '//' its folder "
                        "(default out/<scene>_<method>.exr, or the view layer's output path)")
    b.add_argument("--frames", default=None, help="frames of a .blend to bake, e.g. 1-24 or 1,5,10-12")
    b.add_argument("--view-layer", default=None, help="view layer (default: the active one; ViewLayer for built-ins)")
    b.add_argument("--preview", default=None, help="also write a tone-mapped PNG here (built-in scenes)")
    b.add_argument("--stats", default=None, help="write the bake's statistics as JSON here")
    b.add_argument("--albedo-pass", action="store_const", const=True, default=None,
                   help="also write the albedo at the first hit as the VWSPD_DiffCol pass")
    b.add_argument("--cache", default=None, metavar="DIR",
                   help="structure cache folder (default: the view layer's for a .blend, none for built-ins)")
    b.add_argument("--no-cache", action="store_true", help="build the structure, neither reading nor writing the cache")
    b.add_argument("--memory-budget", type=float, default=None, metavar="GB",
                   help="refuse a bake expected to need more memory than this (default: 80%% of RAM)")
    b.add_argument("--no-error-estimate", action="store_true",
                   help="skip the estimate of the error against naive on a few pixels (about 5%% of the bake)")
    b.add_argument("--error-pixels", type=int, default=None, metavar="K",
                   help="pixels of the error estimate (default: a 5%% ray budget, at least 64)")
    b.add_argument("--quiet", action="store_true", help="no progress lines")
    r = sub.add_parser("report", help="error against run time: methods, parameters and Cycles on one scene")
    r.add_argument("scene", nargs="?", default="cornell", help="a .blend file, or a built-in scene")
    r.add_argument("--out", default=None, help="folder of the report (default out/report_<scene>)")
    r.add_argument("--resolution", type=_resolution, default=None, help="WxH (default 512x512)")
    r.add_argument("--vpls", type=int, default=None, help="default VPL count of the sweeps (default 100000)")
    r.add_argument("--vpl-sweep", default=None, help="VPL counts, comma separated (default 10000,100000,600000)")
    r.add_argument("--naive-pixels", type=int, default=None, help="lit pixels of the naive reference (default 1024)")
    r.add_argument("--ladder", default=None, help="Cycles samples, comma separated (default 16,64,256)")
    r.add_argument("--reference-spp", type=int, default=None, help="samples of the Cycles reference (default 2048)")
    r.add_argument("--cycles-factor", type=int, default=None,
                   help="Cycles renders at resolution / this (default 4: it is the slow part)")
    r.add_argument("--no-cycles", action="store_true", help="leave Cycles out (no total error)")
    r.add_argument("--tiny", action="store_true", help="a seconds-long plan at 32x32 (for tests)")
    return p


def report_command(args) -> int:
    from .core.errors import InputError
    from .report import Plan, report

    plan = Plan.tiny() if args.tiny else Plan()

    def ints(text, name):
        try:
            values = tuple(int(x) for x in text.split(","))
        except ValueError:
            raise InputError(f"--{name} must be whole numbers separated by commas, got {text!r}") from None
        if not values or min(values) < 1:
            raise InputError(f"--{name} must be whole numbers >= 1")
        return values

    if args.resolution:
        plan.resolution = args.resolution
    if args.vpls:
        plan.vpls = args.vpls
    if args.vpl_sweep:
        plan.vpl_sweep = ints(args.vpl_sweep, "vpl-sweep")
    if args.naive_pixels:
        plan.naive_pixels = args.naive_pixels
    if args.ladder:
        plan.ladder = ints(args.ladder, "ladder")
    if args.reference_spp:
        plan.reference_spp = max(2, args.reference_spp)
    if args.cycles_factor:
        plan.cycles_factor = args.cycles_factor
    plan.cycles = not args.no_cycles
    w, h = plan.resolution
    if w % plan.cycles_factor or h % plan.cycles_factor:
        raise InputError(f"--resolution {w}x{h} must be a multiple of --cycles-factor {plan.cycles_factor}")
    name = os.path.splitext(os.path.basename(args.scene))[0]
    out = args.out or os.path.join("out", f"report_{name}")
    os.makedirs(out, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise InputError(f"report folder {out} is not writable")
    report(args.scene, out, plan)
    print(f"report: {os.path.join(out, 'report.md')}")
    return EXIT_OK


def bake_command(args) -> int:
    from .core import exr
    from .core.errors import InputError
    from .core.procedural import BUILTIN
    from .core.progress import TerminalProgress
    from .core.render import Settings, bake

    if args.scene.endswith(".blend"):
        from .batch import bake_blend

        return bake_blend(args)
    if args.scene not in BUILTIN:
        raise InputError(f"unknown scene {args.scene!r}: give a .blend file or one of {', '.join(BUILTIN)}")
    if args.frames:
        raise InputError("--frames needs a .blend scene")
    method = args.method or "vwspd"
    out = args.out or os.path.join("out", f"{args.scene}_{method}.exr")
    if not out.lower().endswith(".exr"):
        raise InputError(f"--out must end in .exr, got {out!r}")
    exr.check_writable(out)
    for extra in (args.preview, args.stats):
        if extra:
            exr.check_writable(extra)
    w, h = args.resolution or (512, 512)
    given = {k: v for k, v in overrides(args).items() if v is not None}
    settings = Settings(**{"method": method, **given}, width=w, height=h, threads=args.threads).validate()
    progress = None if args.quiet else TerminalProgress()
    cache = None
    if args.cache and not args.no_cache:
        from .core.cache import StructureCache

        cache = StructureCache(args.cache)
    try:
        result = bake(BUILTIN[args.scene](), settings, progress, cache=cache, shot=f"builtin:{args.scene}")
    finally:
        if progress:
            progress.close()
    stats = result.stats
    meta = exr.metadata_of(stats)
    stats["out"] = exr.write_pass(out, result.image, layer=args.view_layer or exr.DEFAULT_LAYER, metadata=meta,
                                  extra=exr.extra_passes(result))
    if args.preview:
        stats["preview"] = exr.write_preview(args.preview, result.image)
    if args.stats:
        write_json(args.stats, stats)
    print(_summary(stats))
    return EXIT_OK


def overrides(args) -> dict:
    """The bake settings given on the command line (None where not given)."""
    return dict(method=args.method, vpls=args.vpls, epsilon=args.epsilon, spv=args.spv, seed=args.seed,
                clamp=args.clamp, albedo_pass=args.albedo_pass, error_pixels=args.error_pixels,
                error_estimate=False if args.no_error_estimate else None,
                memory_budget=None if args.memory_budget is None else int(args.memory_budget * 2**30))


def write_json(path: str, data) -> None:
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        with open(tmp, "w") as f:
            json.dump(data, f, indent=2, sort_keys=True)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _summary(s: dict) -> str:
    return (f"{s['method']}: {s['vpl_count']} VPLs, build {s['build_seconds']:.2f} s, render {s['render_seconds']:.2f} s "
            f"({100 * s['embree_fraction']:.0f}% in embreex), {s['shadow_rays_per_pixel']:.1f} shadow rays/pixel, "
            f"{s['pairs']} pairs, {s['bytes_per_vpl']:.0f} B/VPL, peak {s['peak_rss_mb']:.0f} MB"
            + (f", {s['error_line']} in {s['error_seconds']:.2f} s" if "error_line" in s else "") + f" -> {s['out']}")


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    sys.stderr.write(f"vwspd: warning: {message}\n")


def main(argv=None) -> int:
    import warnings

    from .core.errors import InputError

    warnings.showwarning = _one_line_warning
    args = parser().parse_args(argv)
    try:
        if args.command == "bake":
            return bake_command(args)
        if args.command == "report":
            return report_command(args)
    except InputError as e:
        sys.stderr.write(f"vwspd: error: {e}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("vwspd: interrupted\n")
        return EXIT_FAILURE
    except Exception as e:  # a bug or an environment problem: say what, keep the traceback short
        sys.stderr.write(f"vwspd: failed: {type(e).__name__}: {e}\n")
        if os.environ.get("VWSPD_DEBUG"):
            raise
        return EXIT_FAILURE
    return EXIT_FAILURE
