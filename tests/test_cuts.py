"""Cut extraction: zeta_p partitions the VPLs (geometric WSPD) and each
cluster is well separated from the shading point."""
import numpy as np
import pytest
import vwspd_native

from conftest import make_vpls


def random_normals(rng, m):
    n = rng.normal(size=(m, 3))
    return (n / np.linalg.norm(n, axis=1, keepdims=True)).astype(np.float32)


@pytest.mark.parametrize("eps", [0.5, 0.25, 0.1])
@pytest.mark.parametrize("kind", ["volume", "planes", "clustered"])
def test_cut_partitions_vpls(kind, eps):
    rng = np.random.default_rng(hash((kind, eps)) % 2**32)
    n = 3000
    if kind == "volume":
        pts = rng.uniform(0, 1, (n, 3))
    elif kind == "planes":
        pts = np.concatenate([np.c_[rng.uniform(0, 1, (n // 2, 2)), np.zeros(n // 2)],
                              np.c_[np.zeros(n - n // 2), rng.uniform(0, 1, (n - n // 2, 2))]])
    else:
        pts = rng.normal(0, 1e-3, (n, 3)) + rng.uniform(0, 1, (8, 3))[rng.integers(0, 8, n)]
    p, nrm, w = make_vpls(pts)
    s = vwspd_native.Structure.build(p, nrm, w, eps, seed=1)
    s.set_pairs(None)
    a = s.arrays()
    # Shading points: near VPLs, far away, and exactly on one.
    q = np.concatenate([pts[rng.integers(0, n, 40)] + rng.normal(0, 0.01, (40, 3)),
                        rng.uniform(-2, 3, (20, 3)), pts[:5]])
    qn = random_normals(rng, len(q))
    offsets, nodes = s.cuts(q, qn)
    b, e, c, r, leaf = a["begin"], a["end"], a["center"], a["radius"], a["child_count"] == 0
    for i in range(len(q)):
        cut = nodes[offsets[i]:offsets[i + 1]]
        cover = np.zeros(n, np.int32)
        for node in cut:
            cover[b[node]:e[node]] += 1
        assert (cover == 1).all(), "zeta_p covers every VPL exactly once"
        d = np.linalg.norm(c[cut] - q[i], axis=1) - r[cut]
        separated = eps * d > r[cut]
        assert (separated | leaf[cut]).all()


def test_visibility_cut_is_a_subset(cornell, cornell_rays):
    from vwspd_addon.core.structure import build_structure
    from vwspd_addon.core.vpl import trace_vpls

    vpls = trace_vpls(cornell, cornell_rays, 3000, seed=2)
    s, stats = build_structure(vpls, 0.25, 4, 2, cornell_rays, cornell.ray_eps)
    assert 0 < stats.pairs < 2 * stats.candidate_pairs
    a = s.arrays()
    rng = np.random.default_rng(0)
    q = vpls.positions[rng.integers(0, len(vpls), 50)] + vpls.normals[:50] * 0.01
    offsets, nodes = s.cuts(q, vpls.normals[:50])
    for i in range(len(q)):
        cover = np.zeros(len(vpls), np.int32)
        for node in nodes[offsets[i]:offsets[i + 1]]:
            cover[a["begin"][node]:a["end"][node]] += 1
        assert cover.max() == 1, "no VPL is counted twice"
