// Rendering from the structure: per shading point, the nearest VPL, the
// clustering zeta_p extracted from the pairs on its leaf-to-root path (paper
// §4.1 "Extraction"), one shadow ray per cluster, and the accumulation.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <vector>

#include "octree.hpp"
#include "wspd.hpp"

namespace vwspd {

struct ShadeParams {
    double epsilon = 0.25;     // separation, for the refinement of zeta_p
    double ray_eps = 1e-4;     // origin offset along the normals
    double clamp_distance = 0; // contributions use 1 / max(d, clamp)^2
    // The distance below which 1/d^2 stops growing even without clamping:
    // the ray offset, below which no shadow ray can be told apart from the
    // surfaces anyway.  It keeps every contribution finite in float32 (a VPL
    // 1e-20 from the point would give 1e40), and scales with the scene.
    double min_distance() const { return std::max(clamp_distance, ray_eps); }
};

// Shadow rays with the unoccluded contribution each would add to its point:
// a scratch buffer that a worker thread reuses from tile to tile, so the
// arrays are allocated (and page-faulted) once, not per tile.  reserve() keeps
// the storage when it is big enough; arrays handed out before a reallocation
// stay valid (shared ownership).  size() rays are valid.
struct ShadowRays {
    std::shared_ptr<float[]> org, dir, tfar, contrib;  // org, dir, contrib: 3 per ray
    std::shared_ptr<int32_t[]> point;
    size_t count = 0, capacity = 0;
    std::atomic<bool> busy{false};  // one thread at a time (module.cpp refuses a second)
    size_t size() const { return count; }
    void reserve(size_t n);  // also resets count to 0
    void grow();             // doubles the storage, keeping the rays
    // A ray from p (normal np) to the light at x (normal nx), both offset by eps.
    void push(const Vec3 &p, const Vec3 &np, const Vec3 &x, const Vec3 &nx, double eps,
              const double c[3], int32_t pt);
};

// One VPL's (or cluster representative's) contribution to the Diffuse
// Indirect pass at p: I cos(theta_x) cos(theta_p) / (pi^2 max(d, clamp)^2),
// the Cycles convention (irradiance / pi, no albedo of the shaded surface).
// Returns false when either cosine is not positive.
bool contribution(const Vec3 &p, const Vec3 &np, const Vec3 &x, const Vec3 &nx,
                  const float *intensity, double clamp, double out[3], Vec3 &dir,
                  double &dist);

// Leaf holding the VPL nearest to p among those whose normal is within 90
// degrees of np (a VPL facing the other way usually sits on the other side of
// a wall, and its pairs describe what is visible from there); any nearest
// leaf when there is none.
int32_t nearest_leaf(const Octree &t, const Vec3 &p, const Vec3 &np);

// zeta_p: the leaf of the nearest VPL s, then, for every node A on the path
// from that leaf to the root, every B in pairs(A), refined into its children
// until it is both at least as far from s as p is (the paper's rule) and
// well separated from p itself (d(p, b(C)) > r(C) / eps).  Leaves are taken
// as they are.  emit(node, hot) is called once per cluster.
template <class Emit>
void extract_cut(const Octree &t, const PairsCSR &pairs, const Vec3 &p, const Vec3 &np,
                 double epsilon, std::vector<int32_t> &stack, Emit &&emit) {
    stack.clear();
    const int32_t leaf = nearest_leaf(t, p, np);
    const HotNode &lh = t.hot[size_t(leaf)];
    const Vec3 s = load3(lh.center);
    const double d_ps = length(p - s);
    emit(leaf, lh);  // zeta_s covers S \ {s}: s itself (its bucket) is ours
    for (int32_t a = leaf; a >= 0; a = t.parent[a])
        for (int64_t k = pairs.offsets[a]; k < pairs.offsets[a + 1]; ++k)
            stack.push_back(pairs.targets[size_t(k)]);
    while (!stack.empty()) {
        const int32_t c = stack.back();
        stack.pop_back();
        const HotNode &h = t.hot[size_t(c)];
        const Vec3 cc = load3(h.center);
        const double r = h.radius;
        if (h.first_child < 0 ||
            (length(s - cc) - r >= d_ps && epsilon * (length(p - cc) - r) > r)) {
            emit(c, h);
            continue;
        }
        for (int32_t k = h.child_count - 1; k >= 0; --k) stack.push_back(h.first_child + k);
    }
}

// Shadow rays of zeta_p for points [0, m).  clusters[i] receives |zeta_p|.
void cut_rays(const Octree &t, const PairsCSR &pairs, const double *p, const float *np,
              int32_t m, const ShadeParams &sp, ShadowRays &out, int32_t *clusters);

// Shadow rays of every VPL for every point: the naive reference.
void naive_rays(const double *vpos, const float *vnrm, const float *vpow, int32_t n,
                const double *p, const float *np, int32_t m, const ShadeParams &sp,
                ShadowRays &out);

// out[point[i]] += contrib[i] where the ray was not occluded (k rays).
void accumulate(const int32_t *point, const float *contrib, const uint8_t *occluded, size_t k,
                double *out);

}  // namespace vwspd
