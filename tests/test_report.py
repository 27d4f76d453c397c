"""`python -m vwspd_addon report` end to end on the built-in Cornell box at a
tiny size: every run, both references, the plot, the images."""
import json
import os

import OpenImageIO as oiio

from blender_util import cli


def test_tiny_report_on_the_cornell_box(tmp_path):
    out = tmp_path / "rep"
    r = cli("report", "cornell", "--tiny", "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    data = json.loads((out / "runs.json").read_text())
    runs = {x["name"]: x for x in data["runs"]}
    methods = {x["method"] for x in data["runs"]}
    assert methods == {"naive", "wspd", "vwspd", "cycles"}
    assert {"vwspd_3000_eps0.25_spv1", "vwspd_3000_eps0.25_spv5", "vwspd_3000_eps0.5_spv5",
            "vwspd_1000_eps0.25_spv5", "cycles_16spp_denoised"} <= set(runs)
    for x in data["runs"]:
        assert x["total_s"] >= x["render_s"] >= 0
        if x["method"] in ("wspd", "vwspd"):
            assert x["lab_vs_naive"] > 0 and x["lab_vs_cycles"] > 0 and 0 < x["flip_vs_cycles"] < 1
            assert x["pairs"] > 0 and x["shadow_rays_per_px"] > 0
            assert (out / "errors" / f"{x['name']}_x128.png").exists()
    assert runs["naive_3000"]["lab_vs_naive"] == 0, "naive is the clustering reference"
    # Smaller epsilon, lower clustering error; denoising helps Cycles at few samples.
    assert runs["vwspd_3000_eps0.25_spv5"]["lab_vs_naive"] < runs["vwspd_3000_eps0.5_spv5"]["lab_vs_naive"]
    assert runs["cycles_4spp_denoised"]["lab_vs_cycles"] < runs["cycles_4spp"]["lab_vs_cycles"]
    s = data["summary"]
    assert s["cycles"]["noise_floor_lab"] > 0 and s["break_even"]["cache_pays_from_frame"] >= 2
    md = (out / "report.md").read_text()
    assert "| run | preprocess s |" in md and "caching pays from frame" in md and "error_vs_time.png" in md
    spec = oiio.ImageInput.open(str(out / "error_vs_time.png"))
    assert spec is not None and spec.spec().width > 500
    spec.close()
    assert len(os.listdir(out / "images")) >= 10
