"""The native module refuses bad arrays with ValueError, never a crash."""
import re

import numpy as np
import pytest
import vwspd_native

from conftest import make_vpls


def structure(n=50, eps=0.5):
    p, nrm, w = make_vpls(np.random.default_rng(0).random((n, 3)))
    return vwspd_native.Structure.build(p, nrm, w, eps), (p, nrm, w)


@pytest.mark.parametrize("change, message", [
    (lambda p, n, w: (p[:, :2], n, w), "shape (n, 3)"),
    (lambda p, n, w: (np.where(np.arange(len(p))[:, None] == 3, np.nan, p), n, w), "NaN or Inf"),
    (lambda p, n, w: (np.where(np.arange(len(p))[:, None] == 3, np.inf, p), n, w), "NaN or Inf"),
    (lambda p, n, w: (p, n * 2, w), "unit vectors"),
    (lambda p, n, w: (p, n, -w), ">= 0"),
    (lambda p, n, w: (p, n[:-1], w), "same length"),
    (lambda p, n, w: (p[:0], n[:0], w[:0]), "no VPLs"),
])
def test_build_rejects(change, message):
    p, n, w = make_vpls(np.random.default_rng(0).random((20, 3)))
    with pytest.raises(ValueError, match=re.escape(message)):
        vwspd_native.Structure.build(*change(p, n, w), 0.25)


@pytest.mark.parametrize("eps", [0.0, -0.1, 1.0001, float("nan")])
def test_epsilon_range(eps):
    p, n, w = make_vpls(np.random.default_rng(0).random((20, 3)))
    with pytest.raises(ValueError, match="epsilon"):
        vwspd_native.Structure.build(p, n, w, eps)


def test_render_calls_validate():
    s, (p, n, w) = structure()
    with pytest.raises(ValueError, match="set_pairs"):
        s.cuts(p, n)
    s.set_pairs(None)
    with pytest.raises(ValueError, match="same length"):
        s.cut_rays(p, n[:3], 1e-4, 0.0)
    with pytest.raises(ValueError, match="ray_eps"):
        s.cut_rays(p, n, float("nan"), 0.0)
    with pytest.raises(ValueError, match="clamp"):
        s.cut_rays(p, n, 1e-4, -1.0)
    with pytest.raises(ValueError, match="two flags"):
        s.set_pairs(np.ones(3, np.uint8))


def test_accumulate_checks_indices():
    contrib = np.ones((3, 3), np.float32)
    occ = np.zeros(3, np.uint8)
    with pytest.raises(ValueError, match="out of range"):
        vwspd_native.accumulate(np.array([0, 1, 5], np.int32), contrib, occ, 3)
    with pytest.raises(ValueError, match="out of range"):
        vwspd_native.accumulate(np.array([0, -1, 1], np.int32), contrib, occ, 3)
    with pytest.raises(ValueError, match="same length"):
        vwspd_native.accumulate(np.array([0, 1], np.int32), contrib, occ, 3)
    out = vwspd_native.accumulate(np.array([0, 2, 2], np.int32), contrib, np.array([0, 1, 0], np.uint8), 3)
    np.testing.assert_array_equal(out, [[1, 1, 1], [0, 0, 0], [1, 1, 1]])


def test_visibility_guards():
    s, _ = structure()
    with pytest.raises(ValueError, match="prepare_visibility"):
        vwspd_native.Visibility(s, 3, ray_eps=1e-4)
    s.prepare_visibility()
    with pytest.raises(ValueError, match="spv"):
        vwspd_native.Visibility(s, -1, ray_eps=1e-4)
    with pytest.raises(ValueError, match="direction range"):
        vwspd_native.Visibility(s, 3, ray_eps=1e-4, begin=0, end=10**9)
    vis = vwspd_native.Visibility(s, 3, ray_eps=1e-4)
    batch = vis.next_round()
    assert batch is not None
    with pytest.raises(ValueError, match="one occlusion flag per ray"):
        vis.consume(np.zeros(len(batch[2]) + 1, np.uint8))
    with pytest.raises(ValueError, match="still reads"):
        s.release_candidates()
    while batch is not None:  # nothing occludes: every direction with a ray is kept
        vis.consume(np.zeros(len(batch[2]), np.uint8))
        batch = vis.next_round()
    assert vis.accepted().mean() > 0.3
    del vis
    s.release_candidates()


def test_gil_is_released_during_build():
    """While a build runs on a thread, Python keeps running on the main one:
    no gap in the main thread's loop comes near the build's length."""
    import threading
    import time

    rng = np.random.default_rng(1)
    p, n, w = make_vpls(rng.random((300_000, 3)))
    worker = threading.Thread(target=vwspd_native.Structure.build, args=(p, n, w, 0.25), kwargs={"threads": 1})
    stamps = []
    t0 = time.perf_counter()
    worker.start()
    while worker.is_alive():
        stamps.append(time.perf_counter())
        time.sleep(0.001)
    duration = time.perf_counter() - t0
    gaps = np.diff([t0, *stamps])
    assert duration > 0.2 and gaps.max() < 0.25 * duration, (duration, gaps.max())


def test_review_findings_stay_fixed():
    s, (p, n, w) = structure(200)
    # Thread counts beyond reason are capped, not an abort.
    vwspd_native.Structure.build(p, n, w, 0.5, threads=5000)
    s.prepare_visibility(threads=5000)
    # Coordinates whose squares overflow are refused.
    with pytest.raises(ValueError, match="beyond 1e30"):
        vwspd_native.Structure.build(np.full((3, 3), 1e155), n[:3], w[:3], 0.5)
    s.set_pairs(None)
    with pytest.raises(ValueError, match="beyond 1e30"):
        s.cuts(np.array([[1e155, 0.0, 0.0]]), n[:1])
    with pytest.raises(ValueError, match="spv"):
        vwspd_native.Visibility(s, 5000, ray_eps=1e-4)
    # Index and flag arrays are not converted silently (2**32 + 1 would wrap to 1).
    with pytest.raises(TypeError):
        vwspd_native.accumulate(np.array([2**32 + 1], np.int64), np.ones((1, 3), np.float32),
                                np.zeros(1, np.uint8), 3)
    with pytest.raises(TypeError):
        s.set_pairs(np.full(2 * s.candidate_count, 256, np.int64))
    s.release_candidates()
    with pytest.raises(ValueError, match="released"):
        s.set_pairs(None)
    with pytest.raises(ValueError, match="released"):
        vwspd_native.Visibility(s, 2, ray_eps=1e-4)


def test_ray_buffer_shared_by_threads_is_refused_not_a_crash():
    import threading

    rng = np.random.default_rng(0)
    pts = rng.random((20_000, 3))
    nrm = rng.normal(size=(20_000, 3))
    nrm = (nrm / np.linalg.norm(nrm, axis=1, keepdims=True)).astype(np.float32)
    s = vwspd_native.Structure.build(pts, nrm, np.ones((20_000, 3), np.float32), 0.25)
    s.set_pairs(None)
    buf = vwspd_native.RayBuffer()
    errors = []

    def work():
        for _ in range(10):
            try:
                s.cut_rays(pts[:200], nrm[:200], 1e-4, 0.0, buf)
            except ValueError as e:
                errors.append(str(e))

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all("in use by another thread" in e for e in errors)


def test_failed_allocation_leaves_the_buffer_usable(tmp_path):
    """A MemoryError while growing a RayBuffer must not leave it claiming
    storage it lacks (it crashed on the next call)."""
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent("""
        import resource, numpy as np, vwspd_native
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
        rng = np.random.default_rng(0)
        n = 100_000
        p = rng.random((n, 3)); nrm = rng.normal(size=(n, 3))
        nrm = (nrm / np.linalg.norm(nrm, axis=1, keepdims=True)).astype(np.float32)
        w = np.ones((n, 3), np.float32)
        buf = vwspd_native.RayBuffer()
        try:
            vwspd_native.naive_rays(p, nrm, w, p, nrm, 1e-4, 0.0, buf)
        except MemoryError:
            pass
        r = vwspd_native.naive_rays(p[:10], nrm[:10], w[:10], p[:10], nrm[:10], 1e-4, 0.0, buf)
        print("ok", len(r[2]))
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.startswith("ok"), r.stderr[-2000:]
