"""Numerical stability on stiff and extreme cases: every case gives a finite
pass that is right to a stated tolerance, or a clear error; never NaN/Inf,
a hang or a crash."""
import dataclasses
import math

import numpy as np
import pytest
import vwspd_native

from conftest import make_vpls
from vwspd_addon.core.camera import Camera, look_at
from vwspd_addon.core.errors import InputError
from vwspd_addon.core.lights import Light
from vwspd_addon.core.metrics import lab_rmse
from vwspd_addon.core.procedural import MeshBuilder, cornell_box
from vwspd_addon.core.rays import RayService
from vwspd_addon.core.render import Settings, bake
from vwspd_addon.core.scene import Scene
from vwspd_addon.core.structure import estimate_bytes
from vwspd_addon.core.vpl import MAX_BOUNCES, trace_vpls

RES = 40


def settings(**kw):
    return Settings(**{"vpls": 8000, "width": RES, "height": RES, **kw})


def transformed(scene: Scene, scale=1.0, offset=(0.0, 0.0, 0.0), power=1.0) -> Scene:
    """The scene scaled about the origin and moved; light powers times power."""
    s = scene.validate()
    t = np.asarray(offset, np.float64)
    m = np.diag([scale, scale, scale, 1.0])
    m[:3, 3] = t

    def place(matrix):
        out = m @ matrix
        out[:3, :3] = matrix[:3, :3]  # rotation only: Blender ignores scale here
        return out

    lights = []
    for l in s.lights:
        extra = {} if l.kind == "SUN" else dict(size=l.size * scale, size_y=l.size_y * scale)
        # Irradiance from a light of power P at distance d goes as P / d^2; a
        # sun's strength is an irradiance already.
        lp = l.power * power * (1.0 if l.kind == "SUN" else scale * scale)
        lights.append(dataclasses.replace(l, matrix=place(l.matrix), power=lp, **extra))
    cam = dataclasses.replace(s.camera, matrix=place(s.camera.matrix), clip_start=s.camera.clip_start * scale,
                              clip_end=s.camera.clip_end * scale, ortho_scale=s.camera.ortho_scale * scale)
    return Scene(s.vertices * scale + t, s.triangles, s.albedo, emission=s.emission, lights=lights, camera=cam,
                 name=s.name)


def rel_diff(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.fixture(scope="module")
def reference():
    return bake(cornell_box(), settings()).image


# ---------------------------------------------------------------- scale and position

@pytest.mark.parametrize("scale", [1e-4, 1e4])
def test_scale_invariance(reference, scale):
    """Ray offsets and the clamping distance follow the scene's size, so the
    pass does not depend on the unit."""
    img = bake(transformed(cornell_box(), scale=scale), settings()).image
    assert np.isfinite(img).all()
    assert abs(img.mean() / reference.mean() - 1) < 0.01
    assert rel_diff(img, reference) < 0.01


@pytest.mark.parametrize("offset", [1e5, 1e6])
def test_far_from_the_origin(reference, offset):
    """Shaded in a frame centred on the scene: float32 rays keep their
    precision however far the scene lies (at 10^6 float32 steps are 6 cm,
    a tenth of this box)."""
    img = bake(transformed(cornell_box(), offset=(offset, -0.5 * offset, 0.25 * offset)), settings()).image
    assert np.isfinite(img).all()
    assert rel_diff(img, reference) < 0.01


# ---------------------------------------------------------------- the singularity

def test_clamping_bounds_the_singularity_and_says_what_it_costs():
    """Unclamped, VPLs in the corners give pixels far above their
    neighbourhood; clamping bounds them and removes a stated, small share of
    the energy, and less as the clamping distance shrinks."""
    s = cornell_box()
    free = bake(s, settings(method="naive", clamp=0.0)).image
    removed = []
    for c in (8.0, 4.0, 1.0):
        img = bake(s, settings(method="naive", clamp=c)).image
        assert np.isfinite(img).all() and (img <= free + 1e-9).all(), "clamping only removes light"
        removed.append(1 - img.sum() / free.sum())
    assert removed[0] > removed[1] > removed[2] >= 0
    assert removed[1] < 0.06, f"clamp 4 removes {removed[1]:.3f} of the energy"


def test_vpl_on_the_shaded_point_stays_finite():
    """A VPL at distance 0, 1e-20 and 1e-9 from the shaded point, with
    clamping off: the contribution stops growing at the ray offset."""
    p = np.array([[0.0, 0.0, 0.0]] * 3)
    n = np.tile(np.float32([0, 0, 1]), (3, 1))
    vpos = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1e-20], [1e-9, 0.0, 1e-9]])
    vnrm = np.tile(np.float32([0, 0, -1]), (3, 1))
    power = np.ones((3, 3), np.float32)
    eps = 1e-5
    *_, contrib, _ = vwspd_native.naive_rays(vpos, vnrm, power, p[:1], n[:1], eps, 0.0)
    assert np.isfinite(contrib).all() and contrib.max() <= 1 / (math.pi ** 2 * eps ** 2) * 1.0001


# ---------------------------------------------------------------- VPL sets

def degenerate_sets():
    rng = np.random.default_rng(5)
    t = rng.random(5000)
    return {
        "one point": np.zeros((1000, 3)),
        "duplicates": np.repeat(rng.random((50, 3)), 40, axis=0),
        "line": np.c_[t, 2 * t, -t],
        "plane": np.c_[rng.random((5000, 2)), np.zeros(5000)],
        "one": rng.random((1, 3)),
        "two": rng.random((2, 3)),
        "spread 1e-9 and 1e9": np.r_[rng.random((2500, 3)) * 1e-9, rng.random((2500, 3)) * 1e9],
    }


@pytest.mark.parametrize("name", list(degenerate_sets()))
def test_degenerate_vpl_sets_partition_every_cut(name):
    """Every cut covers each VPL exactly once, whatever the point set."""
    pts = degenerate_sets()[name]
    pos, nrm, power = make_vpls(pts)
    s = vwspd_native.Structure.build(pos, nrm, power, 0.25)
    s.set_pairs(None)
    a = s.arrays()
    q = np.random.default_rng(1).random((50, 3)) * (pts.max() - pts.min() + 1) + pts.min()
    offsets, nodes = s.cuts(q, np.tile(np.float32([0, 0, 1]), (50, 1)))
    sizes = (a["end"] - a["begin"])[nodes]
    for i in range(50):
        covered = np.zeros(len(pts), int)
        for c in nodes[offsets[i]:offsets[i + 1]]:
            covered[a["begin"][c]:a["end"][c]] += 1
        assert (covered == 1).all(), f"point {i}: the cut must partition the VPLs"
    assert sizes.sum() == 50 * len(pts)


def test_no_vpls_is_a_clear_error():
    pos, nrm, power = make_vpls(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="no VPLs"):
        vwspd_native.Structure.build(pos, nrm, power, 0.25)


def test_memory_budget_is_checked_before_any_work():
    with pytest.raises(InputError, match="above the memory budget.*lower --vpls"):
        bake(cornell_box(), settings(vpls=2_000_000, memory_budget=1 << 30))
    assert estimate_bytes(2_000_000, "vwspd") < 4 << 30


@pytest.mark.slow
def test_two_million_vpls_fit_their_estimate():
    """2 x 10^6 VPLs, built for real: the structure stays below the estimate."""
    r = bake(cornell_box(), settings(method="wspd", vpls=2_000_000, width=16, height=16))
    s = r.stats
    assert s["vpl_count"] >= 2_000_000 and np.isfinite(r.image).all()
    assert s["structure_bytes"] < s["estimated_bytes"]
    assert s["peak_rss_mb"] * 2**20 < s["estimated_bytes"] + (1 << 30)
    print(f"2e6 VPLs: structure {s['structure_bytes'] / 2**20:.0f} MB, estimate "
          f"{s['estimated_bytes'] / 2**20:.0f} MB, peak RSS {s['peak_rss_mb']:.0f} MB, build {s['build_seconds']:.1f} s")


# ---------------------------------------------------------------- geometry

def scene_of(mb: MeshBuilder, lights, eye=(0, -4, 1.5), target=(0, 0, 0.5), **kw):
    v, t, a, e = mb.arrays()
    return Scene(v, t, a, emission=e if e is not None and e.any() else None, lights=lights,
                 camera=Camera(look_at(eye, target), clip_start=0.01), **kw)


def floor_and_wall(extra=None):
    mb = MeshBuilder()
    mb.quad([(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)], (0.7, 0.7, 0.7))
    mb.quad([(-2, 1, 0), (2, 1, 0), (2, 1, 2), (-2, 1, 2)], (0.6, 0.3, 0.3))
    if extra:
        extra(mb)
    return mb


LAMP = [Light("POINT", power=200.0, position=(0.5, -0.5, 1.5))]


def test_needles_and_duplicated_faces():
    base = bake(scene_of(floor_and_wall(), LAMP), settings()).image

    def needles(mb):
        for k in range(20):  # 1e-7 wide slivers standing on the floor
            x = -1 + 0.1 * k
            mb.quad([(x, 0, 0), (x + 1e-7, 0, 0), (x + 1e-7, 0, 1), (x, 0, 1)], (0.5, 0.5, 0.5))

    def zfight(mb):  # the floor once more, on the same plane
        mb.quad([(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)], (0.7, 0.7, 0.7))

    for extra in (needles, zfight):
        img = bake(scene_of(floor_and_wall(extra), LAMP), settings()).image
        assert np.isfinite(img).all()
        # Another VPL set (the extra triangles change the random paths):
        # equal up to VPL noise, and no speckles of self-shadowing.
        assert abs(img.mean() / base.mean() - 1) < 0.03, extra.__name__
        lit = base.sum(axis=2) > 0.1 * base.sum(axis=2).max()
        off = np.abs(img.sum(axis=2) - base.sum(axis=2)) > 0.3 * base.sum(axis=2)
        assert (off & lit).mean() < 0.02, extra.__name__


def test_surfaces_are_two_sided():
    """A wall lit and seen from its back side shades as from its front."""
    front = bake(scene_of(floor_and_wall(), LAMP), settings()).image
    mb = MeshBuilder()
    mb.quad([(-2, -2, 0), (-2, 2, 0), (2, 2, 0), (2, -2, 0)], (0.7, 0.7, 0.7))   # reversed winding
    mb.quad([(-2, 1, 0), (-2, 1, 2), (2, 1, 2), (2, 1, 0)], (0.6, 0.3, 0.3))
    back = bake(scene_of(mb, LAMP), settings()).image
    assert rel_diff(back, front) < 1e-3


def test_light_inside_closed_geometry_and_camera_inside_an_object():
    def sealed(mb):
        mb.box((0.2, -0.8, 1.2), (0.8, -0.2, 1.8), (0.5, 0.5, 0.5))  # around the lamp
    img = bake(scene_of(floor_and_wall(sealed), LAMP), settings()).image
    assert np.isfinite(img).all() and img.max() == 0, "a sealed lamp lights nothing outside"

    def around_camera(mb):
        mb.box((-0.3, -4.3, 1.2), (0.3, -3.7, 1.8), (0.5, 0.5, 0.5))
    img = bake(scene_of(floor_and_wall(around_camera), LAMP), settings()).image
    assert np.isfinite(img).all() and img.max() == 0, "the camera sees the unlit inside of its box"


def test_huge_and_tiny_triangles_in_one_scene():
    def mixed(mb):
        mb.quad([(-1e4, -1e4, -0.01), (1e4, -1e4, -0.01), (1e4, 1e4, -0.01), (-1e4, 1e4, -0.01)],
                (0.5, 0.5, 0.5))  # a 20 km ground under everything
        for k in range(200):  # 1 mm pebbles
            x, y = np.random.default_rng(k).uniform(-1, 1, 2)
            mb.box((x, y, 0), (x + 1e-3, y + 1e-3, 1e-3), (0.8, 0.8, 0.8))
    img = bake(scene_of(floor_and_wall(mixed), LAMP), settings()).image
    assert np.isfinite(img).all() and img.mean() > 0


def test_open_mesh_leaks_no_nan():
    mb = MeshBuilder()
    mb.quad([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], (0.8, 0.8, 0.8))  # a lone card
    img = bake(scene_of(mb, [Light("SPOT", power=100.0, matrix=look_at((0, 0, 2), (0, 0, 0)))]),
               settings()).image
    assert np.isfinite(img).all()


# ---------------------------------------------------------------- intensity

@pytest.mark.parametrize("power", [1e-6, 1e6])
def test_light_power_scales_the_pass_and_nothing_else(reference, power):
    img = bake(transformed(cornell_box(), power=power), settings()).image / power
    assert np.isfinite(img).all() and rel_diff(img, reference) < 1e-5


def test_powers_twelve_orders_apart_in_one_scene():
    """A 1e-6 W and a 1e6 W lamp: the pass is the sum of each alone (linear),
    and the error of vwspd against naive is what it is with the strong lamp
    alone."""
    weak = Light("POINT", power=1e-6, position=(-0.5, 0.5, 1.0), name="weak")
    strong = Light("POINT", power=1e6, position=(0.5, -0.5, 1.5), name="strong")
    both = scene_of(floor_and_wall(), [weak, strong])
    alone = scene_of(floor_and_wall(), [dataclasses.replace(strong)])
    kw = dict(vpls=6000)
    b, a = bake(both, settings(**kw)), bake(alone, settings(**kw))
    assert np.isfinite(b.image).all()
    err_b = lab_rmse(b.image, bake(both, settings(method="naive", **kw)).image)
    err_a = lab_rmse(a.image, bake(alone, settings(method="naive", **kw)).image)
    assert abs(err_b - err_a) < 0.2 * err_a + 1e-4
    assert abs(b.image.mean() / a.image.mean() - 1) < 0.02


def test_zero_power_light_beside_others_is_ignored():
    zero = Light("POINT", power=0.0, position=(0, 0, 1), name="off")
    with_zero = bake(scene_of(floor_and_wall(), [zero] + LAMP), settings()).image
    without = bake(scene_of(floor_and_wall(), LAMP), settings()).image
    assert np.array_equal(with_zero, without)


def test_white_closed_box_reaches_the_truncated_furnace_value():
    """Albedo 1 in a closed box: every light path bounces until the bounce
    cap, so the VPLs carry exactly MAX_BOUNCES x the lamp's power (the
    infinite series diverges; Cycles stops at its max bounces the same way)."""
    mb = MeshBuilder()
    mb.box((0, 0, 0), (2.0, 1.5, 1.0), (1.0, 1.0, 1.0))
    v, t, a, _ = mb.arrays()
    s = Scene(v, t, a, lights=[Light("POINT", power=5.0, position=(0.7, 0.6, 0.4))]).validate()
    with RayService(s.vertices, s.triangles) as rays:
        vpls = trace_vpls(s, rays, 20_000, seed=1)
    total = vpls.power.astype(np.float64).sum(axis=0)
    np.testing.assert_allclose(total, 5.0 * MAX_BOUNCES, rtol=1e-3)


# ---------------------------------------------------------------- parameters

def test_epsilon_and_spv_are_monotone(interior_small):
    """Smaller epsilon: more pairs and less error against naive; more
    visibility samples: more pairs kept (spv 0 keeps every candidate)."""
    scene, naive = interior_small
    errs, pairs = [], []
    for eps in (1.0, 0.5, 0.25, 0.05):
        r = bake(scene, settings(method="wspd", vpls=4000, epsilon=eps, width=24, height=24))
        errs.append(lab_rmse(r.image, naive))
        pairs.append(r.stats["pairs"])
        assert r.stats["structure_bytes"] < 4000 * 40_000, "no blow-up of memory at small epsilon"
    assert pairs == sorted(pairs) and len(set(pairs)) == 4
    assert errs[3] < errs[2] < errs[0]
    kept = [bake(scene, settings(vpls=4000, spv=k, width=24, height=24)).stats["pairs"] for k in (1, 64)]
    everything = bake(scene, settings(method="wspd", vpls=4000, width=24, height=24)).stats["pairs"]
    assert kept[0] <= kept[1] <= everything


@pytest.fixture(scope="module")
def interior_small():
    from vwspd_addon.core.procedural import occluded_interior

    scene = occluded_interior(rooms=(2, 1))
    naive = bake(scene, settings(method="naive", vpls=4000, width=24, height=24)).image
    return scene, naive


def test_emitters_and_black_surfaces_in_view_are_zero():
    """Cycles' Diffuse Indirect is 0 where the surface has no diffuse part: an
    Emission material in view, or a black albedo (found on fireplace_room,
    whose window panes are its emitters: they made half its total error)."""
    def extras(mb):
        mb.quad([(-0.5, -1, 0.3), (0.5, -1, 0.3), (0.5, -1, 1.3), (-0.5, -1, 1.3)], (0.0, 0.0, 0.0),
                emission=(5.0, 5.0, 5.0))
        mb.quad([(0.8, -1, 0.3), (1.6, -1, 0.3), (1.6, -1, 1.3), (0.8, -1, 1.3)], (0.0, 0.0, 0.0))
    scene = scene_of(floor_and_wall(extras), LAMP, eye=(0.5, -4, 0.8), target=(0.5, 0, 0.8))
    s = scene.validate()
    with RayService(s.vertices, s.triangles) as rays:
        org, dirs, tnear, tfar = s.camera.rays(RES, RES)
        prim = rays.intersect(org + dirs * tnear[:, None], dirs, tfar - tnear)[0]
    dark = np.zeros(RES * RES, bool)
    dark[prim >= 0] = s.albedo[prim[prim >= 0]].max(axis=1) == 0
    assert dark.sum() > 50, "the emitter and the black card are in view"
    img = bake(scene, settings()).image.reshape(-1, 3)
    assert (img[dark] == 0).all() and img[~dark & (prim >= 0)].max() > 0
