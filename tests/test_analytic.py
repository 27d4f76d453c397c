"""The renderers against closed forms and an independent numpy sum."""
import math

import numpy as np
import pytest

from vwspd_addon.core.lights import Light
from vwspd_addon.core.procedural import MeshBuilder
from vwspd_addon.core.rays import RayService
from vwspd_addon.core.render import Shader, clamp_distance
from vwspd_addon.core.scene import Scene
from vwspd_addon.core.structure import build_structure
from vwspd_addon.core.vpl import VPLSet, trace_vpls


def plane_scene():
    mb = MeshBuilder()
    mb.quad([(-10, -10, 0), (10, -10, 0), (10, 10, 0), (-10, 10, 0)], (0.8, 0.8, 0.8))
    v, t, a, _ = mb.arrays()
    return Scene(v, t, a, lights=[Light("POINT", power=1.0, position=(0, 0, 5))]).validate()


@pytest.mark.parametrize("method", ["naive", "wspd", "vwspd"])
def test_one_vpl_over_a_plane(method):
    scene = plane_scene()
    h, phi = 0.7, np.array([[2.0, 1.0, 0.5]], np.float32)
    vpls = VPLSet(np.array([[0.3, -0.2, h]]), np.array([[0, 0, -1]], np.float32), phi, np.zeros(1, np.uint8), 1)
    g = np.random.default_rng(0)
    pts = np.c_[g.uniform(-3, 3, (200, 2)), np.zeros(200)]
    nrm = np.tile(np.array([0, 0, 1], np.float32), (200, 1))
    with RayService(scene.vertices, scene.triangles) as rays:
        structure = None
        if method != "naive":
            structure, _ = build_structure(vpls, 0.25, 0 if method == "wspd" else 3, 0, rays, scene.ray_eps)
        got = Shader(method, vpls, rays, scene.ray_eps, 0.0, structure).shade(pts, nrm)
    d2 = ((pts - vpls.positions[0]) ** 2).sum(1)
    cos = h / np.sqrt(d2)
    want = phi[0][None, :] * (cos * cos / (math.pi**2 * d2))[:, None]
    np.testing.assert_allclose(got, want, rtol=2e-5)


def closed_box(albedo):
    mb = MeshBuilder()
    mb.box((0, 0, 0), (2.0, 1.5, 1.0), (albedo,) * 3)
    v, t, a, _ = mb.arrays()
    light = Light("POINT", power=50.0, position=(0.7, 0.6, 0.4))
    return Scene(v, t, a, lights=[light]).validate()


def area_samples(scene, m, rng):
    """Points uniform over the surface, with normals facing into the box."""
    prob = scene.areas / scene.areas.sum()
    prim = rng.choice(len(prob), m, p=prob)
    su, v = np.sqrt(rng.random(m)), rng.random(m)
    p = scene.surface_points(prim, su * (1 - v), su * v)
    n = scene.face_normals[prim]
    centre = 0.5 * (scene.vertices.min(0) + scene.vertices.max(0))
    n = np.where((np.einsum("ij,ij->i", n, centre - p) < 0)[:, None], -n, n)
    return p, n.astype(np.float32)


@pytest.mark.parametrize("rho", [0.3, 0.6])
def test_closed_box_energy_balance(rho):
    """In a closed box of albedo rho around a lamp of power P, the light that
    has bounced at least once carries P rho / (1 - rho); spread over the area A
    its mean pass value (irradiance / pi) is P rho / ((1 - rho) A pi)."""
    scene = closed_box(rho)
    P, A = 50.0, float(scene.areas.sum())
    with RayService(scene.vertices, scene.triangles) as rays:
        vpls = trace_vpls(scene, rays, 40_000, seed=3)
        total = vpls.power.astype(np.float64).sum(0)
        np.testing.assert_allclose(total, P * rho / (1 - rho), rtol=0.03)
        pts, nrm = area_samples(scene, 4000, np.random.default_rng(1))
        clamp = clamp_distance(scene, len(vpls), 0.5)
        value = Shader("naive", vpls, rays, scene.ray_eps, clamp).shade(pts, nrm).mean(0)
    np.testing.assert_allclose(value, P * rho / ((1 - rho) * A * math.pi), rtol=0.06)


def test_naive_matches_numpy_sum(cornell, cornell_rays):
    vpls = trace_vpls(cornell, cornell_rays, 300, seed=9)
    rng = np.random.default_rng(4)
    prim = rng.integers(0, len(cornell.triangles), 60)
    su, v = np.sqrt(rng.random(60)), rng.random(60)
    p = cornell.surface_points(prim, su * (1 - v), su * v)
    n = cornell.face_normals[prim]
    centre = 0.5 * (cornell.vertices.min(0) + cornell.vertices.max(0))
    n = np.where((np.einsum("ij,ij->i", n, centre - p) < 0)[:, None], -n, n).astype(np.float32)
    eps = cornell.ray_eps
    got = Shader("naive", vpls, cornell_rays, eps, 0.0).shade(p, n)
    # Independent sum: every (point, VPL), shadow rays straight through embreex.
    want = np.zeros((60, 3))
    for i in range(60):
        d = vpls.positions - p[i]
        dist = np.linalg.norm(d, axis=1)
        w = d / dist[:, None]
        cos_p = w @ n[i].astype(np.float64)
        cos_x = -np.einsum("ij,ij->i", w, vpls.normals.astype(np.float64))
        ok = (cos_p > 0) & (cos_x > 0)
        # From eps off the point to eps off the VPL, both along their normals.
        org = (p[i] + n[i] * eps)[None, :].repeat(ok.sum(), 0)
        seg = vpls.positions[ok] + vpls.normals[ok] * eps - org
        length = np.linalg.norm(seg, axis=1)
        occl = cornell_rays.occluded(org, seg / length[:, None], length)
        g = cos_p[ok] * cos_x[ok] / (math.pi**2 * dist[ok] ** 2)
        want[i] = ((g * (occl == 0))[:, None] * vpls.power[ok]).sum(0)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-7 * want.max())
