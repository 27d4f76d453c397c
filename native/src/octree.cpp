#include "octree.hpp"

#include <algorithm>
#include <atomic>
#include <limits>
#include <numeric>
#include <thread>

namespace vwspd {
namespace {

// Spreads the low 21 bits of v so that there are two zero bits between each.
uint64_t spread3(uint64_t v) {
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffull;
    v = (v | v << 16) & 0x1f0000ff0000ffull;
    v = (v | v << 8) & 0x100f00f00f00f00full;
    v = (v | v << 4) & 0x10c30c30c30c30c3ull;
    v = (v | v << 2) & 0x1249249249249249ull;
    return v;
}

int digit_shift(int level) { return 3 * (kMortonLevels - 1 - level); }

// Octree level (0 = root cube) of the first octal digit where a and b differ.
int first_differing_level(uint64_t a, uint64_t b) {
    const int msb = 63 - __builtin_clzll(a ^ b);
    return kMortonLevels - 1 - msb / 3;
}

double weight(const float *rgb) { return double(rgb[0]) + double(rgb[1]) + double(rgb[2]); }

}  // namespace

size_t Octree::bytes() const {
    const size_t per_vpl = sizeof(double) * 3 + sizeof(float) * 6 + sizeof(int32_t) * 2;
    const size_t per_node = sizeof(int32_t) * 5 + 1 + sizeof(double) * 10 + sizeof(float) * 3;
    return size_t(n) * per_vpl + size_t(nodes()) * per_node + shade_radius.size() * sizeof(float) +
           hot.size() * sizeof(HotNode);
}

void Octree::pack_hot() {
    hot.resize(size_t(nodes()));
    for (int32_t i = 0; i < nodes(); ++i) {
        HotNode &h = hot[size_t(i)];
        const size_t r = size_t(rep[i]);
        h.radius = radius[i];
        h.first_child = first_child[i];
        h.child_count = child_count[i];
        for (int k = 0; k < 3; ++k) {
            h.center[k] = center[3 * size_t(i) + k];
            h.rep_pos[k] = pos[3 * r + k];
            h.rep_nrm[k] = nrm[3 * r + k];
            h.intensity[k] = intensity[3 * size_t(i) + k];
        }
    }
}

namespace {

// Distance from leaf to the nearest other leaf centre (0 when it is alone).
double nearest_other_leaf(const Octree &t, int32_t leaf) {
    double best = std::numeric_limits<double>::infinity();
    walk_nearest(
        t, t.ball_center(leaf), [&] { return best; },
        [&](int32_t i, double d2) {
            if (i != leaf) best = std::min(best, d2);
        });
    return std::isfinite(best) ? std::sqrt(best) : 0.0;
}

}  // namespace

void compute_shading_radii(Octree &t, double scale, int threads) {
    const int32_t m = t.nodes();
    std::vector<float> r(m, 0.0f);
    std::atomic<int64_t> next{0};
    run_parallel(threads, [&] {
        for (int64_t i; (i = next.fetch_add(1024)) < m;)
            for (int32_t k = int32_t(i); k < int32_t(std::min<int64_t>(m, i + 1024)); ++k)
                if (t.is_leaf(k))
                    r[k] = float(std::max(t.radius[k], scale * nearest_other_leaf(t, k)));
    });
    for (int32_t i = m - 1; i >= 0; --i) {
        if (t.is_leaf(i)) continue;
        double ri = t.radius[i];
        const Vec3 c = t.ball_center(i);
        for (int32_t k = t.first_child[i]; k < t.first_child[i] + t.child_count[i]; ++k)
            ri = std::max(ri, length(t.ball_center(k) - c) + double(r[k]));
        r[i] = float(ri * (1.0 + 1e-6));  // round up: the ball must hold its children's
    }
    t.shade_radius.swap(r);
}

Octree build_octree(const double *pos, const float *nrm, const float *power, int32_t n,
                    uint64_t seed) {
    if (n < 1) throw InputError("the octree needs at least one VPL");
    Octree t;
    t.n = n;

    // Bounding cube and Morton codes.
    Vec3 lo = load3(pos), hi = lo;
    for (int32_t i = 1; i < n; ++i) {
        const Vec3 p = load3(pos + 3 * size_t(i));
        lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
        hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
    }
    t.origin = lo;
    t.cube = std::max({hi.x - lo.x, hi.y - lo.y, hi.z - lo.z});
    const double cells = double((1u << kMortonLevels) - 1);
    const double scale = t.cube > 0 ? cells / t.cube : 0.0;
    std::vector<uint64_t> code(n);
    for (int32_t i = 0; i < n; ++i) {
        uint64_t q[3];
        for (int k = 0; k < 3; ++k) {
            const double f = (pos[3 * size_t(i) + k] - (&lo.x)[k]) * scale;
            q[k] = uint64_t(std::clamp(f, 0.0, cells));
        }
        code[i] = spread3(q[0]) << 2 | spread3(q[1]) << 1 | spread3(q[2]);
    }
    t.order.resize(n);
    std::iota(t.order.begin(), t.order.end(), 0);
    std::sort(t.order.begin(), t.order.end(), [&](int32_t a, int32_t b) {
        return code[a] != code[b] ? code[a] < code[b] : a < b;
    });
    std::vector<uint64_t> sorted(n);
    t.pos.resize(3 * size_t(n));
    t.nrm.resize(3 * size_t(n));
    t.power.resize(3 * size_t(n));
    for (int32_t i = 0; i < n; ++i) {
        const size_t s = size_t(t.order[i]);
        sorted[i] = code[s];
        for (int k = 0; k < 3; ++k) {
            t.pos[3 * size_t(i) + k] = pos[3 * s + k];
            t.nrm[3 * size_t(i) + k] = nrm[3 * s + k];
            t.power[3 * size_t(i) + k] = power[3 * s + k];
        }
    }
    code.clear();
    code.shrink_to_fit();

    // Topology, breadth first.
    auto add_node = [&](int32_t par, int32_t b, int32_t e) {
        t.parent.push_back(par);
        t.first_child.push_back(-1);
        t.child_count.push_back(0);
        t.begin.push_back(b);
        t.end.push_back(e);
    };
    add_node(-1, 0, n);
    for (int32_t i = 0; i < t.nodes(); ++i) {
        const int32_t b = t.begin[i], e = t.end[i];
        if (sorted[b] == sorted[e - 1]) continue;  // one cell: a leaf (bucket if e - b > 1)
        const int lvl = first_differing_level(sorted[b], sorted[e - 1]);
        const int shift = digit_shift(lvl);
        t.first_child[i] = t.nodes();
        int32_t start = b;
        while (start < e) {
            const uint64_t key = sorted[start] >> shift;
            const int32_t stop = int32_t(
                std::upper_bound(sorted.begin() + start, sorted.begin() + e, key,
                                 [&](uint64_t k, uint64_t c) { return k < (c >> shift); }) -
                sorted.begin());
            add_node(i, start, stop);
            ++t.child_count[i];
            start = stop;
        }
    }

    // Attributes, bottom up (children have larger ids than their parent).
    const int32_t m = t.nodes();
    std::vector<double> &bmin = t.box_min, &bmax = t.box_max, w(m);
    bmin.resize(3 * size_t(m));
    bmax.resize(3 * size_t(m));
    t.center.resize(3 * size_t(m));
    t.radius.resize(m);
    t.intensity.resize(3 * size_t(m));
    t.rep.resize(m);
    t.leaf_of.resize(n);
    for (int32_t i = m - 1; i >= 0; --i) {
        double sum[3] = {0, 0, 0};
        double *mn = &bmin[3 * size_t(i)], *mx = &bmax[3 * size_t(i)];
        if (t.is_leaf(i)) {
            for (int k = 0; k < 3; ++k) mn[k] = mx[k] = t.pos[3 * size_t(t.begin[i]) + k];
            for (int32_t s = t.begin[i]; s < t.end[i]; ++s) {
                t.leaf_of[s] = i;
                for (int k = 0; k < 3; ++k) {
                    mn[k] = std::min(mn[k], t.pos[3 * size_t(s) + k]);
                    mx[k] = std::max(mx[k], t.pos[3 * size_t(s) + k]);
                    sum[k] += t.power[3 * size_t(s) + k];
                }
            }
            // Representative of a bucket: one of its VPLs, by intensity.
            double total = 0;
            for (int32_t s = t.begin[i]; s < t.end[i]; ++s) total += weight(&t.power[3 * size_t(s)]);
            const double u = uniform01(seed, uint64_t(i)) * total;
            int32_t pick = t.begin[i];
            double acc = 0;
            for (int32_t s = t.begin[i]; s < t.end[i]; ++s) {
                acc += weight(&t.power[3 * size_t(s)]);
                pick = s;
                if (acc > u) break;
            }
            t.rep[i] = pick;
        } else {
            const int32_t c0 = t.first_child[i], c1 = c0 + t.child_count[i];
            for (int k = 0; k < 3; ++k) {
                mn[k] = bmin[3 * size_t(c0) + k];
                mx[k] = bmax[3 * size_t(c0) + k];
            }
            double total = 0;
            for (int32_t c = c0; c < c1; ++c) {
                for (int k = 0; k < 3; ++k) {
                    mn[k] = std::min(mn[k], bmin[3 * size_t(c) + k]);
                    mx[k] = std::max(mx[k], bmax[3 * size_t(c) + k]);
                    sum[k] += t.intensity[3 * size_t(c) + k];
                }
                total += w[c];
            }
            // Representative: a child's representative, drawn in proportion to
            // the children's intensities (as Lightcuts and IlluminationCut).
            const double u = uniform01(seed, uint64_t(i)) * total;
            int32_t pick = c0;
            double acc = 0;
            for (int32_t c = c0; c < c1; ++c) {
                acc += w[c];
                pick = c;
                if (acc > u) break;
            }
            t.rep[i] = t.rep[pick];
        }
        w[i] = sum[0] + sum[1] + sum[2];
        for (int k = 0; k < 3; ++k) {
            t.intensity[3 * size_t(i) + k] = float(sum[k]);
            t.center[3 * size_t(i) + k] = 0.5 * (mn[k] + mx[k]);
        }
        // Exact radius of the points about the box centre: tighter than the
        // box's circumsphere, so pairs separate earlier.
        const Vec3 c = t.ball_center(i);
        double r2 = 0;
        for (int32_t s = t.begin[i]; s < t.end[i]; ++s) {
            const Vec3 d = t.vpl_pos(s) - c;
            r2 = std::max(r2, dot(d, d));
        }
        t.radius[i] = std::sqrt(r2);
    }
    t.pack_hot();
    return t;
}

}  // namespace vwspd
