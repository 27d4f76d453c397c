"""The command line: a real bake to EXR, and every bad input refused in one
line with exit code 2 and nothing written."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from vwspd_addon.core import exr


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "vwspd_addon", *args], capture_output=True, text=True,
                          cwd=cwd or ROOT, env={**os.environ, "PYTHONPATH": ROOT})


def test_bake_writes_exr_stats_and_preview(tmp_path):
    out, stats, png = tmp_path / "pass.exr", tmp_path / "stats.json", tmp_path / "p.png"
    r = cli("bake", "--vpls", "3000", "--resolution", "40x30", "--spv", "3", "--seed", "4", "--out", str(out),
            "--stats", str(stats), "--preview", str(png), "--view-layer", "Shot")
    assert r.returncode == 0, r.stderr
    img, meta = exr.read_pass(str(out), layer="Shot")
    assert img.shape == (30, 40, 3) and np.isfinite(img).all() and img.max() > 0
    assert meta["method"] == "vwspd" and meta["spv"] == 3 and meta["seed"] == 4
    s = json.loads(stats.read_text())
    for key in ("method", "vpl_count", "epsilon", "spv", "width", "height", "build_seconds", "render_seconds",
                "ray_seconds", "shadow_rays", "pairs", "peak_rss_mb"):
        assert key in s, key
    assert s["width"] == 40 and s["height"] == 30 and s["vpl_count"] >= 3000 and s["shadow_rays"] > 0
    assert png.stat().st_size > 0
    assert sorted(os.listdir(tmp_path)) == ["p.png", "pass.exr", "stats.json"], "no temporary files left"
    # The error estimate, in the stats, the EXR and the summary line.
    assert s["error_lab_low"] <= s["error_lab_rmse"] <= s["error_lab_high"] and s["error_pixels"] >= 64
    assert meta["error_lab_rmse"] == pytest.approx(s["error_lab_rmse"]) and "LAB RMSE vs naive" in r.stdout


def test_error_estimate_can_be_switched_off(tmp_path):
    stats = tmp_path / "s.json"
    r = cli("bake", "--vpls", "2000", "--resolution", "16x16", "--out", str(tmp_path / "a.exr"),
            "--stats", str(stats), "--no-error-estimate", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "error_lab_rmse" not in json.loads(stats.read_text())
    r = cli("bake", "--error-pixels", "1", "--out", str(tmp_path / "b.exr"))
    assert r.returncode == 2 and "--error-pixels must be" in r.stderr


@pytest.mark.parametrize("args, message", [
    (["--epsilon", "0"], "--epsilon must be in (0, 1]"),
    (["--epsilon", "1.5"], "--epsilon must be in (0, 1]"),
    (["--spv", "-1"], "--spv must be"),
    (["--vpls", "0"], "--vpls must be"),
    (["--resolution", "0x10"], "is empty"),
    (["--resolution", "wide"], "resolution must look like"),
    (["--method", "fast"], "--method must be one of"),
    (["--clamp", "-1"], "--clamp must be"),
    (["nowhere"], "unknown scene"),
    (["shot.blend"], "does not exist"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, args, message):
    out = tmp_path / "x.exr"
    r = cli("bake", *args, "--out", str(out))
    assert r.returncode == 2
    lines = [l for l in r.stderr.splitlines() if l.startswith("vwspd: error")]
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert not out.exists() and os.listdir(tmp_path) == []


def test_unwritable_output_is_refused_before_work(tmp_path):
    r = cli("bake", "--out", str(tmp_path / "missing" / "x.exr"))
    assert r.returncode == 2 and "does not exist" in r.stderr
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user who can write anywhere")
        r = cli("bake", "--out", str(locked / "x.exr"))
        assert r.returncode == 2 and "not writable" in r.stderr
    finally:
        locked.chmod(0o700)
    r = cli("bake", "--out", str(tmp_path))
    assert r.returncode == 2 and "is a folder" in r.stderr


def test_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(ValueError):
        exr.write_pass(str(tmp_path / "bad.exr"), np.zeros((4, 4)))
    assert os.listdir(tmp_path) == []
