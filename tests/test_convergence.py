"""Clustering error against the naive sum, as epsilon and visibility vary."""
import pytest

from vwspd_addon.core.metrics import lab_rmse, rel_l2
from vwspd_addon.core.procedural import occluded_interior
from vwspd_addon.core.rays import RayService
from vwspd_addon.core.render import Shader, clamp_distance, primary_hits
from vwspd_addon.core.structure import build_structure
from vwspd_addon.core.vpl import trace_vpls


def render_all(scene, rays, vpls, hits, variants):
    clamp = clamp_distance(scene, len(vpls), 1.0)
    ref = Shader("naive", vpls, rays, scene.ray_eps, clamp).shade(hits.points, hits.normals)
    out = {}
    for eps, spv in variants:
        s, stats = build_structure(vpls, eps, spv, 1, rays, scene.ray_eps)
        sh = Shader("vwspd" if spv else "wspd", vpls, rays, scene.ray_eps, clamp, s)
        img = sh.shade(hits.points, hits.normals)
        out[eps, spv] = (rel_l2(img, ref), lab_rmse(img[None], ref[None]), sh.shadow_rays, stats)
    return out


def test_wspd_error_falls_with_epsilon(cornell, cornell_rays):
    vpls = trace_vpls(cornell, cornell_rays, 4000, seed=5)
    hits = primary_hits(cornell, cornell_rays, 32, 32)
    epsilons = [1.0, 0.5, 0.25, 0.1]
    res = render_all(cornell, cornell_rays, vpls, hits, [(e, 0) for e in epsilons])
    errors = [res[e, 0][0] for e in epsilons]
    rays = [res[e, 0][2] for e in epsilons]
    assert all(a > b for a, b in zip(errors, errors[1:])), errors
    assert all(a < b for a, b in zip(rays, rays[1:])), rays
    assert errors[-1] < 0.03


@pytest.fixture(scope="module")
def interior():
    scene = occluded_interior(rooms=(2, 2)).validate()
    with RayService(scene.vertices, scene.triangles) as rays:
        yield scene, rays


def test_vwspd_casts_fewer_rays_at_similar_error(interior):
    scene, rays = interior
    vpls = trace_vpls(scene, rays, 6000, seed=1)
    hits = primary_hits(scene, rays, 40, 40)
    res = render_all(scene, rays, vpls, hits, [(0.25, 0), (0.25, 5)])
    (e_w, lab_w, rays_w, st_w), (e_v, lab_v, rays_v, st_v) = res[0.25, 0], res[0.25, 5]
    assert st_v.pairs < 0.8 * st_w.pairs
    assert rays_v < 0.8 * rays_w
    # At 6000 VPLs the visibility samples of spv 5 drop about 0.3% of the
    # energy that WSPD keeps (1.04-1.15x its LAB error over 4 seeds); the
    # benchmark's 100k VPLs give 0.99x, the target of 1.1x.
    assert lab_v <= 1.2 * lab_w, (lab_v, lab_w)
    assert e_v <= 1.1 * e_w, (e_v, e_w)
    # Early exit: a visible direction costs about one ray.
    assert st_v.visibility_rays < 2.0 * 2 * st_v.candidate_pairs


def test_more_visibility_samples_keep_more_pairs(interior):
    scene, rays = interior
    vpls = trace_vpls(scene, rays, 3000, seed=2)
    pairs = [build_structure(vpls, 0.25, spv, 1, rays, scene.ray_eps)[1].pairs for spv in (1, 3, 8)]
    assert pairs[0] < pairs[1] < pairs[2]
