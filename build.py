#!/usr/bin/env python3
"""Set-up, tests and tools of vwspd, with nothing but a Python 3.13 on the machine.

    python3 build.py test [pytest args]   .venv, pinned dependencies, native module, whole test suite
    python3 build.py demo                 bake the built-in Cornell box to out/ (EXR, PNG, stats)
    python3 build.py bench [args]         the report on every scene -> tests/benchmarks/RESULTS.md (~30 min)
    python3 build.py bench-core [args]    the core benchmark (tests/benchmarks/bench_core.py)
    python3 build.py extension            the Blender extension zip in dist/ (official builder + validate)
    python3 build.py env                  only create .venv and build the native module

This script runs on any Python 3; it finds a 3.13 interpreter (the one bpy
5.3 and Blender 5.1+ use) for the virtual environment.
"""
from __future__ import annotations

import glob
import hashlib
import os
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.abspath(__file__))
VENV = os.path.join(ROOT, ".venv")
PY_VERSION = (3, 13)

# Every dependency, pinned. bpy 5.3.0 is Blender 5.3 as a module (Python 3.13 only).
REQUIREMENTS = [
    "bpy==5.3.0",
    "embreex==4.4.0.post1",
    "numpy==2.5.5",
    "OpenImageIO==3.2.2.0",
    "scipy==1.18.1",
    "colour-science==0.4.7",
    # the report: FLIP and the error-against-time plot
    "flip-evaluator==1.7",
    "matplotlib==3.11.2",
    # build of the native module
    "nanobind==3.1.0",
    "scikit-build-core==1.1.2",
    # tests
    "pytest==9.2.0",
    "hypothesis==6.170.40",
]


def log(msg: str) -> None:
    print(f"[build] {msg}", flush=True)


def fail(msg: str) -> None:
    print(f"build.py: error: {msg}", file=sys.stderr)
    sys.exit(2)


def _version_of(exe: str) -> tuple[int, int] | None:
    try:
        out = subprocess.run([exe, "-c", "import sys; print(*sys.version_info[:2])"], capture_output=True,
                             text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    try:
        major, minor = out.stdout.split()
        return int(major), int(minor)
    except ValueError:
        return None


def find_python() -> str:
    """A Python 3.13 interpreter: VWSPD_PYTHON, this one, PATH, the py
    launcher, pyenv, uv, and the usual install folders."""
    wanted = "%d.%d" % PY_VERSION
    looked: list[str] = []
    candidates: list[list[str]] = []
    if os.environ.get("VWSPD_PYTHON"):
        candidates.append([os.environ["VWSPD_PYTHON"]])
    candidates.append([sys.executable])
    for name in (f"python{wanted}", "python3", "python"):
        exe = shutil.which(name)
        if exe:
            candidates.append([exe])
    home = os.path.expanduser("~")
    pyenv_root = os.environ.get("PYENV_ROOT", os.path.join(home, ".pyenv"))
    patterns = [
        os.path.join(pyenv_root, "versions", f"{wanted}*", "bin", "python3"),
        os.path.join(home, ".local", "share", "uv", "python", f"cpython-{wanted}*", "bin", "python3"),
        f"/usr/local/bin/python{wanted}", f"/usr/bin/python{wanted}", f"/opt/python*/bin/python{wanted}",
        os.path.join(os.environ.get("LOCALAPPDATA", ""), "Programs", "Python", "Python313", "python.exe"),
    ]
    for pat in patterns:
        for exe in sorted(glob.glob(pat), reverse=True):
            candidates.append([exe])
    launcher = shutil.which("py")
    for cmd in candidates:
        looked.append(cmd[0])
        if _version_of(cmd[0]) == PY_VERSION:
            return cmd[0]
    if launcher:
        looked.append(f"py -{wanted}")
        out = subprocess.run([launcher, f"-{wanted}", "-c", "import sys; print(sys.executable)"],
                             capture_output=True, text=True)
        if out.returncode == 0:
            return out.stdout.strip()
    fail(f"no Python {wanted} found (bpy 5.3 needs exactly {wanted}); looked at: {', '.join(looked)}, "
         f"py -{wanted}. Install Python {wanted} (for example with pyenv or uv) or set VWSPD_PYTHON to it.")
    raise AssertionError


def venv_python() -> str:
    return os.path.join(VENV, "Scripts", "python.exe") if os.name == "nt" else os.path.join(VENV, "bin", "python")


def run(cmd: list[str], **kw) -> None:
    log(" ".join(cmd))
    r = subprocess.run(cmd, cwd=kw.pop("cwd", ROOT), **kw)
    if r.returncode != 0:
        print(f"build.py: command failed ({r.returncode}): {' '.join(cmd)}", file=sys.stderr)
        sys.exit(r.returncode or 1)


def _stamp(path: str) -> str | None:
    try:
        with open(path) as f:
            return f.read().strip()
    except OSError:
        return None


def ensure_venv() -> str:
    py = venv_python()
    if os.path.exists(py) and _version_of(py) != PY_VERSION:
        log(f"{VENV} is not Python {PY_VERSION[0]}.{PY_VERSION[1]}: recreating it")
        shutil.rmtree(VENV)
    if not os.path.exists(py):
        base = find_python()
        log(f"creating {VENV} with {base}")
        run([base, "-m", "venv", VENV])
    reqs = hashlib.sha256("\n".join(REQUIREMENTS).encode()).hexdigest()
    stamp = os.path.join(VENV, ".vwspd-requirements")
    if _stamp(stamp) != reqs:
        run([py, "-m", "pip", "install", "--disable-pip-version-check", "-q", *REQUIREMENTS])
        with open(stamp, "w") as f:
            f.write(reqs)
    return py


def native_hash() -> str:
    h = hashlib.sha256()
    native = os.path.join(ROOT, "native")
    for folder, dirs, files in os.walk(native):
        dirs[:] = sorted(d for d in dirs if d != "build")
        for name in sorted(files):
            path = os.path.join(folder, name)
            h.update(os.path.relpath(path, native).encode())
            with open(path, "rb") as f:
                h.update(f.read())
    return h.hexdigest()


def ensure_native(py: str) -> None:
    stamp = os.path.join(VENV, ".vwspd-native")
    digest = native_hash()
    probe = subprocess.run([py, "-c", "import vwspd_native"], capture_output=True)
    if _stamp(stamp) == digest and probe.returncode == 0:
        return
    log("building the native module")
    run([py, "-m", "pip", "install", "--disable-pip-version-check", "-q", "--no-build-isolation",
         "--force-reinstall", "--no-deps", os.path.join(ROOT, "native")])
    with open(stamp, "w") as f:
        f.write(digest)


def ensure_repo_on_path(py: str) -> None:
    """A .pth file puts this checkout on the venv's path, so that
    `python -m vwspd_addon` works from any folder."""
    site = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    pth = os.path.join(site, "vwspd-checkout.pth")
    if _stamp(pth) != ROOT:
        with open(pth, "w") as f:
            f.write(ROOT + "\n")


def env() -> str:
    py = ensure_venv()
    ensure_native(py)
    ensure_repo_on_path(py)
    return py


EMBREEX_WHEEL = "embreex==4.4.0.post1"


def blender_ext(py: str) -> str:
    """The extension builder that ships inside the bpy wheel."""
    site = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    tool = glob.glob(os.path.join(site, "bpy", "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py"))
    if not tool:
        fail(f"the bpy wheel in {site} has no scripts/addons_core/bl_pkg/cli/blender_ext.py")
    return tool[0]


def extension(py: str) -> str:
    """Stages vwspd_addon/ with its wheels, fills the manifest's wheel list,
    builds the zip with Blender's own builder and validates it."""
    stage = os.path.join(ROOT, "build", "extension")
    src = os.path.join(stage, "vwspd")
    shutil.rmtree(stage, ignore_errors=True)
    shutil.copytree(os.path.join(ROOT, "vwspd_addon"), src,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "wheels"))
    wheels = os.path.join(src, "wheels")
    os.makedirs(wheels)
    run([py, "-m", "pip", "wheel", "--disable-pip-version-check", "-q", "--no-build-isolation", "--no-deps",
         "-w", wheels, os.path.join(ROOT, "native")])
    run([py, "-m", "pip", "download", "--disable-pip-version-check", "-q", "--no-deps", "--only-binary=:all:",
         "--python-version", "3.13", "--platform", "manylinux_2_28_x86_64", "-d", wheels, EMBREEX_WHEEL])
    names = sorted(os.listdir(wheels))
    manifest = os.path.join(src, "blender_manifest.toml")
    with open(manifest) as f:
        text = f.read()
    listed = ",\n".join(f'  "./wheels/{n}"' for n in names)
    if "wheels = []" not in text:
        fail("vwspd_addon/blender_manifest.toml must hold the line 'wheels = []' for build.py to fill")
    with open(manifest, "w") as f:
        f.write(text.replace("wheels = []", f"wheels = [\n{listed},\n]"))
    dist = os.path.join(ROOT, "dist")
    os.makedirs(dist, exist_ok=True)
    tool = blender_ext(py)
    run([py, tool, "build", "--source-dir", src, "--output-dir", dist])
    zips = sorted(glob.glob(os.path.join(dist, "vwspd-*.zip")), key=os.path.getmtime)
    run([py, tool, "validate", zips[-1]])
    log(f"extension: {zips[-1]}")
    return zips[-1]


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(__doc__)
        return 0
    command, rest = argv[0], argv[1:]
    if command == "env":
        env()
        return 0
    if command == "test":
        py = env()
        r = subprocess.run([py, "-m", "pytest", "tests", *rest], cwd=ROOT)
        return r.returncode
    if command == "demo":
        py = env()
        os.makedirs(os.path.join(ROOT, "out"), exist_ok=True)
        r = subprocess.run([py, "-m", "vwspd_addon", "bake", "cornell", "--vpls", "100000", "--resolution", "512x512",
                            "--out", "out/cornell_vwspd.exr", "--preview", "out/cornell_vwspd.png",
                            "--stats", "out/cornell_vwspd.json", *rest], cwd=ROOT)
        return r.returncode
    if command in ("bench", "bench-core"):
        py = env()
        script = "bench_report.py" if command == "bench" else "bench_core.py"
        r = subprocess.run([py, os.path.join("tests", "benchmarks", script), *rest], cwd=ROOT)
        return r.returncode
    if command == "extension":
        extension(env())
        return 0
    fail(f"unknown command {command!r}: use test, demo, bench, bench-core, extension or env")
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
