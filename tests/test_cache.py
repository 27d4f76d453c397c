"""The structure cache in the core: hits and misses, what invalidates an
entry, the size cap, concurrent writers, and a loader that refuses every
damaged file with a one-line reason (fuzzed)."""
import dataclasses
import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from conftest import ROOT
from vwspd_addon.core import cache as cachemod
from vwspd_addon.core.cache import CacheError, StructureCache, cache_key, read_entry
from vwspd_addon.core.camera import look_at
from vwspd_addon.core.procedural import cornell_box
from vwspd_addon.core.render import Settings, bake

SMALL = dict(vpls=3000, width=24, height=24)


def run(cache, scene=None, shot="cb", **kw):
    return bake(scene or cornell_box(), Settings(**{**SMALL, **kw}), cache=cache, shot=shot)


@pytest.fixture(scope="module")
def entry(tmp_path_factory):
    """A valid cache entry of the Cornell box, its key and the clean pass."""
    folder = tmp_path_factory.mktemp("entry")
    r = run(StructureCache(str(folder)))
    key = cache_key(cornell_box().validate(), Settings(**SMALL))
    return folder / key.filename, key, r.image


def test_second_bake_hits_and_gives_the_same_pass(tmp_path):
    c = StructureCache(str(tmp_path))
    first, second = run(c), run(c)
    assert first.stats["cache"] == "miss" and second.stats["cache"] == "hit"
    assert first.stats["cache_reason"] == "no cached structure for this shot yet"
    assert np.array_equal(first.image, second.image), "a hit renders bit-identically"
    assert second.stats["pairs"] == first.stats["pairs"] and second.stats["build_seconds"] == 0.0
    assert second.stats["cached_build_seconds"] > 0
    assert c.size()[1] == 1


def test_naive_caches_the_vpls_alone(tmp_path):
    c = StructureCache(str(tmp_path))
    a, b = run(c, method="naive"), run(c, method="naive")
    assert b.stats["cache"] == "hit" and np.array_equal(a.image, b.image)
    assert b.structure is None


def moved_light(s):
    s.lights[0].matrix = s.lights[0].matrix.copy()
    s.lights[0].matrix[0, 3] += 0.01
    return s


def moved_vertex(s):
    s.vertices = s.vertices.copy()
    s.vertices[0, 2] += 1e-4
    return s


def recoloured(s):
    s.albedo = s.albedo.copy()
    s.albedo[0] *= 0.5
    return s


def new_camera(s):
    s.camera = dataclasses.replace(s.camera, matrix=look_at((0.1, -1.0, 0.3), (0, 0, 0.27)))
    return s


@pytest.mark.parametrize("change, settings_change, expect", [
    (moved_vertex, {}, "geometry changed"),
    (recoloured, {}, "materials changed"),
    (moved_light, {}, "lights changed"),
    (None, {"vpls": 3500}, "VPL count changed"),
    (None, {"seed": 9}, "seed changed"),
    (None, {"epsilon": 0.5}, "epsilon changed"),
    (None, {"spv": 3}, "spv changed"),
])
def test_what_invalidates(tmp_path, change, settings_change, expect):
    c = StructureCache(str(tmp_path))
    run(c)
    scene = cornell_box()
    if change:
        scene = change(scene)
    r = run(c, scene, **settings_change)
    assert r.stats["cache"] == "miss"
    assert r.stats["cache_reason"] == expect


@pytest.mark.parametrize("change, settings_change", [
    (new_camera, {}),
    (None, {"width": 40, "height": 16}),
    (None, {"clamp": 0.0}),       # applied when shading, not in the structure
    (None, {"threads": 1}),
])
def test_what_does_not_invalidate(tmp_path, change, settings_change):
    c = StructureCache(str(tmp_path))
    run(c)
    scene = change(cornell_box()) if change else cornell_box()
    assert run(c, scene, **settings_change).stats["cache"] == "hit"


def test_size_cap_removes_the_least_recently_used(tmp_path):
    c = StructureCache(str(tmp_path))
    for seed in range(3):
        run(c, seed=seed)
    entries = c.entries()
    sizes = [s for _, s, _ in entries]
    os.utime(entries[0][2], (1, 1))       # seed 0: the oldest ...
    os.utime(entries[1][2], (2, 2))
    assert run(c, seed=0).stats["cache"] == "hit"  # ... until a hit touches it
    capped = StructureCache(str(tmp_path), limit_bytes=sum(sizes) - 1)
    capped.enforce_limit()
    left = [p for _, _, p in capped.entries()]
    assert len(left) == 2 and entries[1][2] not in left, "the least recently used entry went first"
    assert capped.size()[0] <= capped.limit_bytes
    freed = capped.clear()
    assert freed > 0 and capped.size() == (0, 0)


def test_entry_larger_than_the_cap_is_not_kept(tmp_path):
    c = StructureCache(str(tmp_path), limit_bytes=1000)
    with pytest.warns(UserWarning, match="larger than the cache limit"):
        r = run(c)
    assert "larger than the cache limit" in r.stats["cache_note"] and c.size() == (0, 0)


def test_unwritable_cache_folder_does_not_fail_the_bake(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.warns(UserWarning, match="not cached"):
        r = run(StructureCache(str(blocker / "cache")))
    assert r.stats["cache"] == "miss" and np.isfinite(r.image).all()


# ------------------------------------------------------------ damaged files

def rewrite(path, dst, header_edit=None, array_edit=None):
    """Copy of an entry with its header and arrays edited, re-checksummed so
    that only the loader's own checks can catch the edit."""
    raw = bytearray(open(path, "rb").read())
    pre = len(cachemod.MAGIC) + 8
    hlen = int.from_bytes(raw[len(cachemod.MAGIC):pre], "little")
    header = json.loads(raw[pre:pre + hlen])
    start = cachemod._align(pre + hlen)
    arrays = {t["name"]: np.frombuffer(raw, np.dtype(t["dtype"]), int(np.prod(t["shape"])), start + t["offset"])
              .reshape(t["shape"]).copy() for t in header["arrays"]}
    if array_edit:
        array_edit(arrays)
    for t in header["arrays"]:
        a = arrays[t["name"]]
        raw[start + t["offset"]:start + t["offset"] + a.nbytes] = a.tobytes()
    if header_edit:
        header_edit(header)
        head = json.dumps(header).encode()
        head += b" " * max(0, hlen - len(head))  # JSON allows trailing blanks: same layout
        assert cachemod._align(pre + len(head)) == start, "the edit must keep the header's padded length"
        raw[len(cachemod.MAGIC):pre] = len(head).to_bytes(8, "little")
        raw[pre:start] = head + b"\0" * (start - pre - len(head))
    raw[-32:] = hashlib.sha256(raw[:-32]).digest()
    open(dst, "wb").write(bytes(raw))


def set_array(name, index, value):
    def edit(a):
        a[name].reshape(-1)[index] = value
    return edit


@pytest.mark.parametrize("header_edit, array_edit, reason", [
    (lambda h: h.update(format=2), None, "another vwspd version"),
    (lambda h: h.update(vpl_count=h["vpl_count"] + 1), None, "does not hold"),
    (lambda h: h["arrays"][0].update(offset=10 ** 9), None, "outside the file"),
    (lambda h: h["arrays"][0].update(dtype="<f4"), None, "unexpected array"),
    (lambda h: h.update(topology_hash="1"), None, "does not match the one rebuilt"),
    (lambda h: h["arrays"][1].update(offset=float("inf")), None, "malformed"),
    (lambda h: h.update(arrays=[[[[]]]]), None, "malformed"),
    (None, set_array("vpl_positions", 7, np.nan), "NaN"),
    (None, set_array("vpl_power", 2, -1.0), "out of range"),
    (None, set_array("vpl_normals", 0, 3.0), "out of range"),
    (None, set_array("pair_targets", 5, 10 ** 8), "not a node"),
    (None, set_array("pair_targets", 5, 0), "not a well-separated pair"),
    (None, set_array("pair_offsets", 3, -5), "offsets"),
    (None, set_array("pair_offsets", -1, 10 ** 9), "offsets"),
])
def test_edited_entries_are_refused(entry, tmp_path, header_edit, array_edit, reason):
    path, key, _ = entry
    bad = tmp_path / key.filename
    rewrite(path, bad, header_edit, array_edit)
    with pytest.raises(CacheError, match=reason):
        read_entry(str(bad), key)


def test_a_refused_entry_is_rebuilt_and_replaced(entry, tmp_path):
    path, key, clean = entry
    rewrite(path, tmp_path / key.filename, array_edit=set_array("pair_targets", 5, 10 ** 8))
    c = StructureCache(str(tmp_path))
    r = run(c)
    assert r.stats["cache"] == "miss" and "ignored: its pairs are invalid" in r.stats["cache_reason"]
    assert np.array_equal(r.image, clean)
    assert run(c).stats["cache"] == "hit", "the rebuilt entry replaced the bad one"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzzed_files_are_refused_in_one_line(entry, tmp_path, data):
    """Flipped bytes, truncation and garbage anywhere: CacheError, never
    another exception (nor a crash of the process running this)."""
    path, key, _ = entry
    original = open(path, "rb").read()
    raw = bytearray(original)
    kind = data.draw(st.sampled_from(["flip", "truncate", "garbage", "zero"]))
    if kind == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] ^= 1 << data.draw(st.integers(0, 7))
    elif kind == "truncate":
        raw = raw[:data.draw(st.integers(0, len(raw) - 1))]
    elif kind == "garbage":
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i:i + 64] = data.draw(st.binary(min_size=1, max_size=64))
    else:
        raw = bytearray(data.draw(st.integers(0, 4096)))
    assume(bytes(raw) != original)  # two flips of one bit cancel out
    bad = tmp_path / key.filename
    bad.write_bytes(bytes(raw))
    with pytest.raises(CacheError) as err:
        read_entry(str(bad), key)
    assert "\n" not in str(err.value)


def test_concurrent_writers_leave_one_valid_entry(tmp_path):
    """Two processes bake the same scene into one cache at once: both finish,
    their passes agree, and the one entry left loads."""
    code = ("import sys, numpy as np; sys.path.insert(0, %r);"
            "from vwspd_addon.core.cache import StructureCache;"
            "from vwspd_addon.core.procedural import cornell_box;"
            "from vwspd_addon.core.render import Settings, bake;"
            "r = bake(cornell_box(), Settings(vpls=20000, width=24, height=24), cache=StructureCache(sys.argv[1]));"
            "np.save(sys.argv[2], r.image)") % ROOT
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "c"), str(tmp_path / f"{k}.npy")])
             for k in range(2)]
    assert all(p.wait(timeout=600) == 0 for p in procs)
    a, b = np.load(tmp_path / "0.npy"), np.load(tmp_path / "1.npy")
    assert np.array_equal(a, b)
    c = StructureCache(str(tmp_path / "c"))
    assert c.size()[1] == 1 and not [n for n in os.listdir(tmp_path / "c") if n.endswith(".tmp")]
    r = bake(cornell_box(), Settings(vpls=20000, width=24, height=24), cache=c)
    assert r.stats["cache"] == "hit" and np.array_equal(r.image, a)


def test_validate_is_idempotent_for_the_key():
    """A scene validated twice (once by the caller, once by bake) keeps its
    key: smooth normals are not renormalised bit by bit again."""
    s = cornell_box().validate()
    rng = np.random.default_rng(2)
    n = np.repeat(s.face_normals[:, None, :], 3, axis=1) + rng.normal(0, 0.05, (len(s.triangles), 3, 3))
    s.corner_normals = n.astype(np.float32)
    first = cache_key(s.validate(), Settings(**SMALL)).digest
    assert cache_key(s.validate(), Settings(**SMALL)).digest == first
