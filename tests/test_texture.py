"""Image textures of the albedo: lookups as Cycles does them, and light
tracing and the albedo pass reading them by UV."""
import numpy as np
import pytest

from vwspd_addon.core.camera import Camera, look_at
from vwspd_addon.core.errors import InputError
from vwspd_addon.core.lights import Light
from vwspd_addon.core.rays import RayService
from vwspd_addon.core.render import Settings, bake
from vwspd_addon.core.scene import Scene
from vwspd_addon.core.texture import Texture
from vwspd_addon.core.vpl import trace_vpls

# 2 x 2 texels: row 0 (v < 0.5) black, white; row 1 red, green.
PIXELS = np.array([[[0, 0, 0], [1, 1, 1]], [[1, 0, 0], [0, 1, 0]]], np.float32)


def test_closest_picks_the_texel_holding_the_point():
    t = Texture(PIXELS, "CLOSEST").validate()
    got = t.sample(np.array([[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]]))
    assert np.array_equal(got, PIXELS.reshape(-1, 3))


def test_linear_blends_between_texel_centres():
    t = Texture(PIXELS, "LINEAR", "EXTEND").validate()
    # Texel centres give the texel; halfway between two centres, the mean.
    assert np.allclose(t.sample(np.array([[0.25, 0.25]])), [0, 0, 0])
    assert np.allclose(t.sample(np.array([[0.5, 0.25]])), [0.5, 0.5, 0.5])
    assert np.allclose(t.sample(np.array([[0.5, 0.5]])), PIXELS.reshape(-1, 3).mean(axis=0))


@pytest.mark.parametrize("extension, expect", [
    ("REPEAT", [1, 1, 1]),    # u = 1.75 tiles onto u = 0.75
    ("EXTEND", [1, 1, 1]),    # clamped to the last column
    ("MIRROR", [0, 0, 0]),    # reflected onto u = 0.25
    ("CLIP", [0, 0, 0]),      # outside the image: black
])
def test_extensions(extension, expect):
    t = Texture(PIXELS, "CLOSEST", extension).validate()
    assert np.allclose(t.sample(np.array([[1.75, 0.25]])), expect)
    assert np.allclose(t.sample(np.array([[0.75, 0.25]])), [1, 1, 1]), "inside, every extension agrees"


def test_bad_textures_are_refused():
    with pytest.raises(InputError, match="NaN"):
        Texture(np.full((2, 2, 3), np.nan, np.float32)).validate()
    with pytest.raises(InputError, match="interpolation"):
        Texture(PIXELS, "BLURRY").validate()
    assert Texture(PIXELS * 5).validate().pixels.max() == 1.0, "albedo above 1 is clamped"


def plane_scene(texture: Texture | None = None, index=0, uv=None) -> Scene:
    """A 2 x 2 m floor at z = 0 with UVs 0..1 over it, a point light above,
    and a camera looking straight down."""
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    t = np.array([[0, 1, 2], [0, 2, 3]])
    corner_uv = np.array([[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]], np.float32)
    cam = Camera(look_at((0, 0, 3), (0, 0, 0), up=(0, 1, 0)), kind="ORTHO", ortho_scale=2.0)
    return Scene(v, t, np.full((2, 3), 0.5, np.float32), lights=[Light("POINT", position=(0, 0, 1), power=100)],
                 camera=cam, uv=corner_uv if uv is None else uv,
                 texture_index=np.full(2, index), textures=[texture] if texture is not None else [])


def test_vpls_take_the_albedo_at_their_uv():
    s = plane_scene(Texture(PIXELS, "CLOSEST")).validate()
    with RayService(s.vertices, s.triangles, 1) as rays:
        vpls = trace_vpls(s, rays, 4000, seed=3)
    first = vpls.bounce == 0
    x, y = vpls.positions[first, 0], vpls.positions[first, 1]
    colour = vpls.power[first] / vpls.power[first].max(axis=1, keepdims=True)
    # VPLs are only left where the texture reflects (black reflects nothing),
    # and each has its texel's colour: white, red or green by quadrant.
    assert not ((x < 0) & (y < 0)).any()
    assert np.allclose(colour[(x > 0) & (y < 0)], [1, 1, 1])
    assert np.allclose(colour[(x < 0) & (y > 0)], [1, 0, 0])
    assert np.allclose(colour[(x > 0) & (y > 0)], [0, 1, 0])
    assert min(((x > 0) & (y < 0)).sum(), ((x < 0) & (y > 0)).sum()) > 500


def test_albedo_pass_shows_the_texture_as_the_camera_sees_it():
    s = plane_scene(Texture(PIXELS, "CLOSEST"))
    r = bake(s, Settings(method="naive", vpls=200, width=8, height=8, albedo_pass=True))
    a = r.albedo
    # Row 0 of the image is the top (+y, v = 1): red then green; the bottom
    # row is black then white.
    assert np.allclose(a[0, 0], [1, 0, 0]) and np.allclose(a[0, -1], [0, 1, 0])
    assert np.allclose(a[-1, 0], [0, 0, 0]) and np.allclose(a[-1, -1], [1, 1, 1])
    assert r.image.shape == a.shape


def test_untextured_scene_makes_no_lookups():
    s = plane_scene(None, index=-1).validate()
    assert s.texture_index is None and s.uv is None, "no texture is used: nothing of it is kept"


@pytest.mark.parametrize("kw, message", [
    (dict(index=1), "texture_index"),
    (dict(uv=np.zeros((2, 3), np.float32)), "UVs"),
    (dict(uv=np.full((2, 3, 2), np.nan, np.float32)), "NaN"),
])
def test_bad_texture_arrays(kw, message):
    with pytest.raises(InputError, match=message):
        plane_scene(Texture(PIXELS), **kw).validate()


def test_hdr_texture_mean_stays_an_albedo():
    """A float texture with values above 1 (HDR data used as a colour) gives
    a mean albedo within [0, 1], like its clamped lookups."""
    t = Texture(np.full((2, 2, 3), 3.0, np.float32))
    assert np.allclose(t.mean, 1.0)
