"""Octree invariants and WSPD properties on random and adversarial point sets."""
import numpy as np
import vwspd_native
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import make_vpls


def build(points, eps=0.25, seed=0, threads=0, power=None):
    p, n, w = make_vpls(points, seed, power)
    s = vwspd_native.Structure.build(p, n, w, eps, seed=seed, threads=threads)
    return s, s.arrays(), (p, n, w)


@st.composite
def point_sets(draw, max_n=150):
    kind = draw(st.sampled_from(["uniform", "clusters", "duplicates", "line", "plane", "single", "two",
                                 "coincident", "tiny"]))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(3, max_n))
    if kind == "uniform":
        p = rng.uniform(-1, 1, (n, 3)) * 10 ** draw(st.integers(-3, 3))
    elif kind == "clusters":
        centres = rng.uniform(-5, 5, (draw(st.integers(1, 5)), 3))
        p = centres[rng.integers(0, len(centres), n)] + rng.normal(0, 1e-3, (n, 3))
    elif kind == "duplicates":
        base = rng.uniform(0, 1, (max(1, n // 4), 3))
        p = base[rng.integers(0, len(base), n)]
    elif kind == "line":
        p = np.outer(rng.uniform(0, 1, n), rng.normal(size=3))
    elif kind == "plane":
        p = np.c_[rng.uniform(0, 1, (n, 2)), np.zeros(n)]
    elif kind == "single":
        p = rng.uniform(0, 1, (1, 3))
    elif kind == "two":
        p = rng.uniform(0, 1, (2, 3))
    elif kind == "coincident":
        p = np.tile(rng.uniform(0, 1, 3), (n, 1))
    else:  # distinct points closer than the Morton grid
        p = 1.0 + rng.uniform(0, 1e-9, (n, 3))
        p[0] += 1.0
    return p


def coverage(a, n):
    """n x n matrix: how many ws-pairs cover each ordered pair of sorted VPLs."""
    m = np.zeros((n, n), np.int32)
    b, e = a["begin"], a["end"]
    for x, y in zip(a["candidates_a"], a["candidates_b"]):
        m[b[x]:e[x], b[y]:e[y]] += 1
        m[b[y]:e[y], b[x]:e[x]] += 1
    return m


def bucket_mask(a, n):
    """True where two sorted VPLs share a leaf (a bucket of coincident points)."""
    leaf = a["leaf_of"]
    return leaf[:, None] == leaf[None, :]


def check_octree(a, points, power):
    n = len(points)
    order = a["order"]
    assert sorted(order) == list(range(n))
    np.testing.assert_array_equal(a["positions"], points[order])
    b, e, fc, cc, par = a["begin"], a["end"], a["first_child"], a["child_count"], a["parent"]
    assert b[0] == 0 and e[0] == n and par[0] == -1
    for i in range(len(b)):
        assert b[i] < e[i]
        if cc[i]:
            kids = range(fc[i], fc[i] + cc[i])
            assert cc[i] >= 2, "compressed: an internal node has at least two children"
            assert [b[k] for k in kids][0] == b[i] and e[fc[i] + cc[i] - 1] == e[i]
            for k0, k1 in zip(kids, list(kids)[1:]):
                assert e[k0] == b[k1]
            assert all(par[k] == i for k in kids)
        else:
            assert fc[i] == -1
            assert (a["leaf_of"][b[i]:e[i]] == i).all()
        pts = a["positions"][b[i]:e[i]]
        np.testing.assert_array_equal(a["box_min"][i], pts.min(0))  # tight AABB
        np.testing.assert_array_equal(a["box_max"][i], pts.max(0))
        np.testing.assert_allclose(a["center"][i], 0.5 * (pts.min(0) + pts.max(0)), rtol=1e-15, atol=1e-300)
        dist = np.linalg.norm(pts - a["center"][i], axis=1)
        assert dist.max() <= a["radius"][i] * (1 + 1e-12) + 1e-300
        np.testing.assert_allclose(a["intensity"][i], a["power"][b[i]:e[i]].astype(np.float64).sum(0), rtol=1e-5)
        assert b[i] <= a["rep"][i] < e[i]
        assert a["shading_radius"][i] >= a["radius"][i]
    leaves = np.flatnonzero(cc == 0)
    # A leaf holds one VPL, or a bucket of VPLs in one cell of the 2^21 Morton grid.
    cell = a["cube"] * 2.0**-21 * np.sqrt(3) * 2
    for i in leaves:
        if e[i] - b[i] > 1:
            assert a["radius"][i] <= cell + 1e-300


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(point_sets(), st.sampled_from([1.0, 0.5, 0.25, 0.1]))
def test_wspd_exact_cover_and_separation(points, eps):
    s, a, (p, _, w) = build(points, eps)
    n = len(p)
    check_octree(a, p, w)
    m = coverage(a, n)
    same = bucket_mask(a, n)
    # Every unordered pair of VPLs in exactly one ws-pair, except pairs inside one bucket.
    assert (m[~same] == 1).all()
    assert (m[same] == 0).all()
    # Every pair is well separated, unless it joins two leaves (which cannot be split).
    x, y = a["candidates_a"], a["candidates_b"]
    c, r, leaf = a["center"], a["radius"], a["child_count"] == 0
    d = np.linalg.norm(c[x] - c[y], axis=1) - r[x] - r[y]
    ok = eps * d > np.maximum(r[x], r[y])
    assert (ok | (leaf[x] & leaf[y])).all()
    # Pairs of leaves that are not separated exist only for near-coincident buckets.
    assert (ok | (r[x] > 0) | (r[y] > 0)).all()


def test_exhaustive_three_thousand_points():
    rng = np.random.default_rng(3)
    # Surface-like: points on three planes with clusters and duplicates mixed in.
    p = np.concatenate([np.c_[rng.uniform(0, 4, (1000, 2)), np.zeros(1000)],
                        np.c_[np.zeros(1000), rng.uniform(0, 4, (1000, 2))],
                        rng.normal(2, 0.01, (700, 3)),
                        np.repeat(rng.uniform(0, 4, (100, 3)), 3, axis=0)])
    s, a, (p, _, w) = build(p, 0.25)
    check_octree(a, p, w)
    m = coverage(a, len(p))
    same = bucket_mask(a, len(p))
    assert (m[~same] == 1).all() and (m[same] == 0).all()


def test_count_identity_and_sampled_pairs_at_1e5():
    rng = np.random.default_rng(5)
    n = 100_000
    p = np.c_[rng.uniform(0, 10, (n, 2)), rng.uniform(0, 0.5, n)]
    s, a, _ = build(p, 0.25)
    b, e = a["begin"].astype(np.int64), a["end"].astype(np.int64)
    x, y = a["candidates_a"], a["candidates_b"]
    assert ((e[x] - b[x]) * (e[y] - b[y])).sum() == n * (n - 1) // 2
    # Sampled pairs: exactly one ws-pair has one VPL on each side.
    ba, ea, bb, eb = b[x], e[x], b[y], e[y]
    for i, j in rng.integers(0, n, (100, 2)):
        if i == j:
            continue
        ij = (ba <= i) & (i < ea) & (bb <= j) & (j < eb)
        ji = (ba <= j) & (j < ea) & (bb <= i) & (i < eb)
        assert int(ij.sum() + ji.sum()) == 1


def test_determinism_and_threads():
    rng = np.random.default_rng(11)
    p = rng.uniform(0, 1, (5000, 3))
    _, a1, _ = build(p, 0.25, seed=4, threads=1)
    _, a2, _ = build(p, 0.25, seed=4, threads=2)
    _, a3, _ = build(p, 0.25, seed=4, threads=7)
    for k in a1:
        np.testing.assert_array_equal(a1[k], a2[k])
        np.testing.assert_array_equal(a1[k], a3[k])
    _, b, _ = build(p, 0.25, seed=5)
    assert (b["rep"] != a1["rep"]).any(), "the seed drives the representatives"


def test_representative_is_drawn_by_intensity():
    p = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    power = np.array([[1, 1, 1], [3, 3, 3]], np.float32)
    picks = [build(p, 0.5, seed=s, power=power)[1]["rep"][0] for s in range(3000)]
    # Sorted order keeps x = 0 first; the brighter VPL is sorted index 1.
    assert abs(np.mean(picks) - 0.75) < 0.03


def test_geometric_pairs_are_both_directions():
    rng = np.random.default_rng(2)
    s, a, _ = build(rng.uniform(0, 1, (500, 3)), 0.5)
    s.set_pairs(None)
    assert s.pair_count == 2 * s.candidate_count
    a = s.arrays()
    off, tgt = a["pair_offsets"], a["pair_targets"]
    assert off[0] == 0 and off[-1] == len(tgt) and (np.diff(off) >= 0).all()


def test_pairs_per_vpl_on_surfaces():
    """Scale of the structure: unordered pairs per VPL at eps = 0.25 on a surface."""
    rng = np.random.default_rng(1)
    n = 50_000
    s, _, _ = build(np.c_[rng.uniform(0, 1, (n, 2)), np.zeros(n)], 0.25)
    assert 10 < s.candidate_count / n < 60
