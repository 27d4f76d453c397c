"""The per-bake error estimate: honest (its interval holds the error measured
on the whole naive image as often as it says), consistent with the bake's
own numbers, and cheap."""
import numpy as np
import pytest

from vwspd_addon.core.estimate import estimate_error, pixel_count, stratified_pixels
from vwspd_addon.core.lights import Light
from vwspd_addon.core.camera import Camera, look_at
from vwspd_addon.core.metrics import lab_rmse, rel_mse
from vwspd_addon.core.procedural import MeshBuilder, cornell_box, occluded_interior
from vwspd_addon.core.render import Settings, bake
from vwspd_addon.core.scene import Scene

RES, K = 48, 64


def boxes_room():
    mb = MeshBuilder()
    mb.box((0, 0, 0), (4, 3, 2.5), (0.7, 0.7, 0.65))
    for k, c in enumerate([(0.8, 0.2, 0.2), (0.2, 0.7, 0.3), (0.3, 0.3, 0.8)]):
        mb.box((0.5 + 1.2 * k, 0.8, 0), (1.2 + 1.2 * k, 1.6 + 0.3 * k, 0.6 + 0.5 * k), c)
    v, t, a, _ = mb.arrays()
    spot = Light("SPOT", power=400.0, matrix=look_at((3.5, 2.5, 2.3), (1.5, 1.0, 0.0)), spot_size=1.0)
    return Scene(v, t, a, lights=[spot], camera=Camera(look_at((3.8, 0.2, 1.8), (1.0, 2.0, 0.5)), clip_start=0.01))


SCENES = {"cornell": cornell_box, "interior": lambda: occluded_interior(rooms=(2, 1)), "boxes": boxes_room}
SETTINGS = [dict(method="wspd", epsilon=0.5), dict(spv=1), dict(), dict(epsilon=0.125),
            dict(method="wspd", vpls=2000)]


@pytest.fixture(scope="module")
def cases():
    out = []
    for name, make in SCENES.items():
        scene = make()
        for s in SETTINGS:
            kw = {"vpls": 5000, "width": RES, "height": RES, **s}
            r = bake(scene, Settings(**kw, error_pixels=K))
            naive = bake(scene, Settings(**{**kw, "method": "naive"})).image
            out.append((name, s, r, naive))
    return out


def test_interval_holds_the_measured_error(cases):
    """3 scenes x 5 settings x 8 pixel draws: the 95% interval of the
    estimate holds the LAB RMSE measured on the full naive image in at least
    90% of them (measured: about 94%), and the relative one likewise."""
    held_lab, held_rel, n = 0, 0, 0
    for name, s, r, naive in cases:
        true_lab = lab_rmse(r.image, naive)
        true_rel = np.sqrt(rel_mse(r.image, naive))
        img, ref = r.image.reshape(-1, 3), naive.reshape(-1, 3)
        for seed in range(8):
            px = stratified_pixels(RES, RES, K, seed)
            e = estimate_error(img, px, ref[px])
            held_lab += e.lab_low <= true_lab <= e.lab_high
            held_rel += e.rel_low <= true_rel <= e.rel_high
            n += 1
    print(f"LAB interval held in {held_lab}/{n}, relative in {held_rel}/{n}")
    assert held_lab >= 0.9 * n and held_rel >= 0.9 * n


def test_the_bake_reports_its_own_estimate(cases):
    """The numbers in a bake's stats are the estimate on its seeded pixels,
    against the naive values there (the bake shades them itself)."""
    for name, s, r, naive in cases:
        st = r.stats
        px = stratified_pixels(RES, RES, K, Settings(**s).seed)
        e = estimate_error(r.image.reshape(-1, 3), px, naive.reshape(-1, 3)[px])
        assert st["error_pixels"] == len(px) == K
        assert st["error_lab_rmse"] == pytest.approx(e.lab_rmse, rel=1e-6, abs=1e-9), name
        assert st["error_lab_low"] <= st["error_lab_rmse"] <= st["error_lab_high"]
        assert st["error_shadow_rays"] > 0 and st["error_seconds"] >= 0


def test_strata_cover_the_frame_once_each():
    px = stratified_pixels(64, 32, 128, seed=3)
    assert len(px) == 128 and len(np.unique(px)) == 128
    y, x = np.divmod(px, 64)
    hist, _, _ = np.histogram2d(y, x, bins=(4, 8), range=((0, 32), (0, 64)))
    assert hist.min() >= 2, "every part of the frame is sampled"
    border = stratified_pixels(64, 32, 40, seed=3, rows=slice(8, 16), cols=slice(10, 50))
    by, bx = np.divmod(border, 64)
    assert by.min() >= 8 and by.max() < 16 and bx.min() >= 10 and bx.max() < 50


def test_cost_follows_the_ray_budget():
    # The default bake: 512^2 at about 380 shadow rays per pixel, 100k VPLs.
    k = pixel_count(int(512 * 512 * 380 + 13e6), 100_000)
    assert k * 100_000 < 0.1 * 512 * 512 * 380, "under 10% of the bake's rays"
    assert pixel_count(10, 100_000) == 64 and pixel_count(10**12, 10) == 4096


def test_switch_off_and_naive(cornell):
    off = bake(cornell, Settings(vpls=2000, width=16, height=16, error_estimate=False)).stats
    assert not any(k.startswith("error_") for k in off)
    naive = bake(cornell, Settings(method="naive", vpls=2000, width=16, height=16)).stats
    assert "error_lab_rmse" not in naive, "naive is its own reference"
