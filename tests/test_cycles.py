"""Against Cycles itself: on the diffuse Cornell box, the naive VPL pass and
Cycles' 'Diffuse Indirect' pass rendered from the same .blend."""
import os

import numpy as np
import pytest

from cycles_util import render_cycles
from vwspd_addon.core.metrics import lab_rmse
from vwspd_addon.core.procedural import cornell_box
from vwspd_addon.core.rays import RayService
from vwspd_addon.core.render import Settings, bake, primary_hits

RES, SPP = 64, 2048


@pytest.fixture(scope="module")
def cycles(tmp_path_factory, cornell_blend):
    folder = tmp_path_factory.mktemp("cycles")
    return render_cycles(cornell_blend, str(folder) + os.sep, RES, SPP)["DiffuseIndirect"]


def back_wall_mask(scene):
    """Pixels that see the back wall at least 10 cm from its edges."""
    with RayService(scene.vertices, scene.triangles) as rays:
        hits = primary_hits(scene, rays, RES, RES)
    mask = np.zeros(RES * RES, bool)
    p = hits.points
    inner = (p[:, 0] < -0.1) & (p[:, 0] > -0.45) & (p[:, 2] > 0.1) & (p[:, 2] < 0.45) & (p[:, 1] > 0.55)
    mask[hits.pixel[inner]] = True
    return mask.reshape(RES, RES)


def test_naive_matches_cycles_diffuse_indirect(cycles):
    scene = cornell_box().validate()
    ours = bake(scene, Settings(method="naive", vpls=20_000, width=RES, height=RES, seed=1)).image
    wall = back_wall_mask(scene)
    assert wall.sum() > 200
    ratio_wall = ours[wall].mean() / cycles[wall].mean()
    ratio_frame = ours.mean() / cycles.mean()
    print(f"back wall {ratio_wall:.4f}, frame {ratio_frame:.4f}, LAB RMSE {lab_rmse(ours, cycles):.4f}")
    assert abs(ratio_wall - 1) < 0.03
    assert abs(ratio_frame - 1) < 0.10
