"""Each emitter sends the flux of Cycles' convention: the first-bounce VPLs
on a large plane carry exactly the flux that reaches it, times its albedo."""
import math

import numpy as np
import pytest

from vwspd_addon.core.lights import Light
from vwspd_addon.core.procedural import MeshBuilder
from vwspd_addon.core.rays import RayService
from vwspd_addon.core.scene import Scene
from vwspd_addon.core.vpl import trace_vpls

RHO = 0.5
HALF = 1000.0  # the plane's half-size, metres: it catches everything sent down


def plane(lights=(), emission=None):
    mb = MeshBuilder()
    mb.quad([(-HALF, -HALF, 0), (HALF, -HALF, 0), (HALF, HALF, 0), (-HALF, HALF, 0)], (RHO,) * 3)
    if emission is not None:
        mb.quad([(-0.5, -0.5, 1), (0.5, -0.5, 1), (0.5, 0.5, 1), (-0.5, 0.5, 1)], (0.0,) * 3)
    v, t, a, e = mb.arrays()
    if emission is not None:
        e[-2:] = emission
    return Scene(v, t, a, emission=e, lights=list(lights)).validate()


def first_bounce_power(scene, count=40_000):
    with RayService(scene.vertices, scene.triangles) as rays:
        v = trace_vpls(scene, rays, count, seed=1)
    return v.power[v.bounce == 0].astype(np.float64).sum(0)


def down(h=1.0):
    m = np.eye(4)
    m[2, 3] = h
    return m  # local -Z is world -Z


def omega_square(a, h):
    return 4 * math.asin(a * a / (a * a + h * h))


@pytest.mark.parametrize("light, expected", [
    (Light("POINT", power=100.0, color=(1, 0.5, 0.25), matrix=down()),
     100.0 * omega_square(HALF, 1.0) / (4 * math.pi) * np.array([1, 0.5, 0.25])),
    (Light("SPOT", power=100.0, matrix=down(), spot_size=math.radians(60), spot_blend=0.0),
     100.0 * (1 - math.cos(math.radians(30))) / 2 * np.ones(3)),
    (Light("AREA", power=100.0, matrix=down(), shape="DISK", size=0.3), 100.0 * np.ones(3)),
    (Light("AREA", power=100.0, matrix=down(), shape="RECTANGLE", size=0.5, size_y=0.1), 100.0 * np.ones(3)),
    (Light("SUN", power=3.0, matrix=down(5.0)), 3.0 * (2 * HALF) ** 2 * np.ones(3)),
])
def test_flux_reaching_the_plane(light, expected):
    got = first_bounce_power(plane([light]))
    np.testing.assert_allclose(got, RHO * expected, rtol=0.02)


def test_spot_blend_removes_the_edge():
    sharp = Light("SPOT", power=100.0, matrix=down(), spot_size=math.radians(60), spot_blend=0.0)
    soft = Light("SPOT", power=100.0, matrix=down(), spot_size=math.radians(60), spot_blend=1.0)
    a, b = first_bounce_power(plane([sharp])), first_bounce_power(plane([soft]))
    assert 0.2 < b[0] / a[0] < 0.8


def test_emissive_quad_both_sides():
    """A 1 m^2 quad of radiance L one metre above the plane: its lower side
    sends pi L A down (all of it reaches the plane), its upper side escapes."""
    L = np.array([2.0, 1.0, 0.5])
    got = first_bounce_power(plane(emission=L))
    # (A Lambertian emitter 1 m above a plane of half-size 1000 m: all but ~1e-6 arrives.)
    np.testing.assert_allclose(got, RHO * math.pi * L, rtol=0.02)
