"""Scene validation, bad input through the core API, and determinism."""
import math

import numpy as np
import pytest

from vwspd_addon.core.camera import Camera, look_at
from vwspd_addon.core.errors import InputError
from vwspd_addon.core.lights import Light
from vwspd_addon.core.procedural import MeshBuilder, cornell_box
from vwspd_addon.core.render import Settings, bake
from vwspd_addon.core.scene import Scene


def quad_scene(**kw):
    mb = MeshBuilder()
    mb.quad([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], (0.5, 0.5, 0.5))
    v, t, a, _ = mb.arrays()
    args = dict(lights=[Light("POINT", position=(0, 0, 1))], camera=Camera(look_at((0, -3, 2), (0, 0, 0))))
    args.update(kw)
    return Scene(v, t, a, **args)


@pytest.mark.parametrize("make, message", [
    (lambda: Scene(np.zeros((0, 3)), np.zeros((0, 3), int), np.zeros((0, 3))), "no vertices"),
    (lambda: quad_scene(lights=[]), "no light"),
    (lambda: quad_scene(lights=[Light("POINT", power=0.0)]), "no light"),
    (lambda: quad_scene(lights=[Light("LASER")]), "kind"),
    (lambda: quad_scene(lights=[Light("POINT", power=float("nan"))]), "power"),
])
def test_bad_scenes(make, message):
    with pytest.raises(InputError, match=message):
        make().validate()


def test_nan_vertex_is_named():
    s = quad_scene()
    s.vertices = s.vertices.copy()
    s.vertices[2, 1] = np.nan
    with pytest.raises(InputError, match="vertex 2"):
        s.validate()


def test_degenerate_triangles_are_dropped_or_refused():
    s = quad_scene()
    v = np.concatenate([s.vertices, [[5, 5, 5]]])
    t = np.concatenate([s.triangles, [[4, 4, 4], [0, 0, 1]]])
    a = np.concatenate([s.albedo, [[1, 1, 1], [1, 1, 1]]])
    with pytest.warns(UserWarning, match="2 zero-area triangles"):
        ok = Scene(v, t, a, lights=s.lights).validate()
    assert len(ok.triangles) == 2
    with pytest.raises(InputError, match="zero area"):
        Scene(v, np.array([[4, 4, 4], [0, 0, 1]]), a[:2], lights=s.lights).validate()


def test_index_out_of_range():
    s = quad_scene()
    s.triangles = np.array([[0, 1, 9]])
    s.albedo = s.albedo[:1]
    with pytest.raises(InputError, match="indices"):
        s.validate()


def test_no_camera_for_a_bake():
    with pytest.raises(InputError, match="no camera"):
        bake(quad_scene(camera=None), Settings(vpls=100, width=4, height=4))


def test_black_scene_gives_a_black_pass():
    s = quad_scene()
    s.albedo = np.zeros_like(s.albedo)
    with pytest.warns(UserWarning, match="every albedo 0"):
        r = bake(s, Settings(vpls=200, width=8, height=8))
    assert r.stats["vpl_count"] == 0 and (r.image == 0).all()


@pytest.mark.parametrize("method", ["naive", "wspd", "vwspd"])
def test_same_seed_same_bits_any_thread_count(method):
    settings = dict(method=method, vpls=1500, width=24, height=24, seed=3, spv=3)
    a = bake(cornell_box(), Settings(threads=1, **settings)).image
    b = bake(cornell_box(), Settings(threads=2, **settings)).image
    c = bake(cornell_box(), Settings(threads=2, **settings)).image
    assert a.tobytes() == b.tobytes() == c.tobytes()
    d = bake(cornell_box(), Settings(threads=2, **{**settings, "seed": 4})).image
    assert d.tobytes() != a.tobytes()


def test_camera_models():
    cam = Camera(look_at((0, -5, 0), (0, 0, 0)), fov=math.radians(90))
    o, d, tn, tf = cam.rays(4, 2)
    assert o.shape == (8, 3) and np.allclose(np.linalg.norm(d, axis=1), 1)
    # The middle of the frame looks along +Y; the top row looks up.
    assert d[:, 1].min() > 0 and d[0, 2] > 0 > d[-1, 2]
    # Horizontal fit: 90 degrees across the width, pixel centres at +-1/2 of it.
    o, d, _, _ = cam.rays(2, 1)
    assert abs(math.degrees(math.atan2(d[1, 0], d[1, 1])) - math.degrees(math.atan(0.5))) < 1e-9
    ortho = Camera(look_at((0, -5, 0), (0, 0, 0)), kind="ORTHO", ortho_scale=2.0)
    o, d, _, _ = ortho.rays(2, 2)
    assert np.allclose(d, [0, 1, 0]) and np.allclose(np.ptp(o[:, 0]), 1.0)


def test_render_border_shades_only_inside_and_crops():
    base = dict(method="wspd", vpls=2000, width=40, height=20, seed=1)
    full = bake(cornell_box(), Settings(**base)).image
    part = bake(cornell_box(), Settings(border=(0.25, 0.75, 0.5, 1.0), **base)).image
    assert part.shape == full.shape
    assert (part[10:] == 0).all() and (part[:, :10] == 0).all() and (part[:, 30:] == 0).all()
    np.testing.assert_allclose(part[:10, 10:30], full[:10, 10:30], rtol=1e-5, atol=1e-7)
    crop = bake(cornell_box(), Settings(border=(0.25, 0.75, 0.5, 1.0), crop=True, **base)).image
    assert crop.shape == (10, 20, 3)
    np.testing.assert_allclose(crop, full[:10, 10:30], rtol=1e-5, atol=1e-7)
    with pytest.raises(InputError, match="border"):
        Settings(border=(0.5, 0.2, 0, 1), **base).validate()
