"""EXR files through OpenImageIO: Blender's multilayer naming, exact floats, metadata."""
import os
import stat

import numpy as np
import OpenImageIO as oiio

from vwspd_addon.core import exr


def test_roundtrip_names_and_metadata(tmp_path):
    rng = np.random.default_rng(0)
    img = (rng.random((7, 5, 3)) * 100).astype(np.float32)
    path = exr.write_pass(str(tmp_path / "a.exr"), img, layer="RenderLayer",
                          metadata={"method": "vwspd", "spv": 5, "epsilon": 0.25, "big": 2**40})
    spec = oiio.ImageInput.open(path).spec()
    assert list(spec.channelnames) == ["RenderLayer.VWSPD_DiffInd.R", "RenderLayer.VWSPD_DiffInd.G",
                                       "RenderLayer.VWSPD_DiffInd.B"]
    assert spec.format == oiio.FLOAT
    back, meta = exr.read_pass(path, layer="RenderLayer")
    np.testing.assert_array_equal(back, img)
    assert meta["method"] == "vwspd" and meta["spv"] == 5 and abs(meta["epsilon"] - 0.25) < 1e-7
    assert meta["big"] == float(2**40)


def test_pass_name_is_not_cycles(tmp_path):
    assert "Diffuse Indirect" not in exr.PASS_NAME and exr.PASS_NAME != "DiffInd"


def test_overwrite_is_atomic(tmp_path):
    path = str(tmp_path / "a.exr")
    exr.write_pass(path, np.ones((2, 2, 3), np.float32))
    exr.write_pass(path, np.full((3, 3, 3), 2, np.float32))
    img, _ = exr.read_pass(path)
    assert img.shape == (3, 3, 3) and (img == 2).all()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.exr"]


def test_preview_is_srgb_8bit(tmp_path):
    img = np.zeros((4, 4, 3), np.float32)
    img[0, 0] = 10
    img[1, 1] = 0.5
    path = exr.write_preview(str(tmp_path / "p.png"), img)
    buf = oiio.ImageBuf(path)
    px = np.asarray(buf.get_pixels(oiio.UINT8))
    # The 99th luminance percentile of the lit pixels maps to about 0.8 (sRGB ~231).
    assert px.shape == (4, 4, 3) and 225 <= px[0, 0].max() <= 240
    assert 0 < px[1, 1].max() < px[0, 0].max() and px[2, 2].max() == 0


def test_files_get_the_usual_permissions(tmp_path):
    umask = os.umask(0)
    os.umask(umask)
    path = exr.write_pass(str(tmp_path / "a.exr"), np.ones((2, 2, 3), np.float32))
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o666 & ~umask
