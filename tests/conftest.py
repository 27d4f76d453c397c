import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
SHARED = os.path.join(os.path.dirname(ROOT), "shared")


def make_vpls(points, seed=0, power=None):
    """Arrays the native Structure takes, for a point set (normals +Z)."""
    p = np.ascontiguousarray(points, dtype=np.float64)
    n = np.tile(np.array([0, 0, 1], np.float32), (len(p), 1))
    if power is None:
        power = np.random.default_rng(seed).uniform(0.1, 1.0, (len(p), 3)).astype(np.float32)
    return p, n, np.ascontiguousarray(power, dtype=np.float32)


@pytest.fixture(scope="session")
def cornell():
    from vwspd_addon.core.procedural import cornell_box

    return cornell_box().validate()


@pytest.fixture(scope="session")
def cornell_rays(cornell):
    from vwspd_addon.core.rays import RayService

    with RayService(cornell.vertices, cornell.triangles) as rays:
        yield rays


@pytest.fixture(scope="session")
def cornell_blend(tmp_path_factory):
    """The built-in Cornell box as a .blend, written by blender_scenes/from_core.py."""
    import subprocess

    path = tmp_path_factory.mktemp("blend") / "cornell.blend"
    subprocess.run([sys.executable, os.path.join(ROOT, "blender_scenes", "from_core.py"), "cornell", str(path)],
                   check=True, capture_output=True, timeout=300)
    return str(path)


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a bounded-size case that takes tens of seconds (still in the suite)")
