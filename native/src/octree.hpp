// Compressed octree over the VPLs (paper §4.1).
//
// The VPLs are sorted along a 63-bit Morton curve (21 bits per axis over the
// bounding cube).  A node is a contiguous range [begin, end) of that order; an
// internal node splits its range at the first octree level where its codes
// differ, so chains of single-child cells are skipped (compression).
//
// Coincident VPLs: points that share a Morton code (the same cell of side
// cube / 2^21) cannot be split further.  They are *bucketed*: one leaf holds
// the whole run, acts as one merged light (summed intensity, representative
// drawn by intensity like any cluster) and its radius is the exact radius of
// its points, 0 for exact duplicates.  The depth is therefore bounded by 21
// levels whatever the input, and the VPLs themselves are kept unchanged, so
// the naive reference still sums every one of them.
#pragma once

#include <algorithm>
#include <cstdint>
#include <utility>
#include <vector>

#include "common.hpp"

namespace vwspd {

constexpr int kMortonLevels = 21;

// What rendering reads of a node, packed together (two cache lines) because
// cut extraction visits nodes in random order: the bounding ball, the
// children, and the representative light with the cluster's intensity.
struct HotNode {
    double center[3];
    double radius;
    int32_t first_child;  // -1 for a leaf
    int32_t child_count;
    double rep_pos[3];
    float rep_nrm[3];
    float intensity[3];
};

struct Octree {
    // VPLs, in Morton order.
    int32_t n = 0;
    std::vector<double> pos;      // 3n
    std::vector<float> nrm;       // 3n, unit, facing the side the light came from
    std::vector<float> power;     // 3n, flux times albedo (RGB)
    std::vector<int32_t> order;   // sorted index -> caller's index
    std::vector<int32_t> leaf_of; // sorted index -> leaf node

    // Nodes, breadth first: parents before children, siblings contiguous.
    std::vector<int32_t> parent;       // -1 for the root
    std::vector<int32_t> first_child;  // -1 for a leaf
    std::vector<uint8_t> child_count;  // 0 for a leaf
    std::vector<int32_t> begin, end;   // range of sorted VPLs
    std::vector<int32_t> rep;          // sorted index of the representative light
    std::vector<double> box_min, box_max;  // 3 per node: tight AABB of the node's VPLs
    std::vector<double> center;        // 3 per node: centre of the bounding ball (of the AABB)
    std::vector<double> radius;        // radius of the bounding ball (exact over the points)
    std::vector<float> intensity;      // 3 per node: summed power
    std::vector<HotNode> hot;          // per node: a packed copy for the renderer

    Vec3 origin;        // min corner of the root cube
    double cube = 0;    // side of the root cube

    int32_t nodes() const { return int32_t(parent.size()); }
    bool is_leaf(int32_t i) const { return child_count[i] == 0; }
    Vec3 ball_center(int32_t i) const { return load3(&center[3 * size_t(i)]); }
    Vec3 vpl_pos(int32_t s) const { return load3(&pos[3 * size_t(s)]); }
    Vec3 vpl_nrm(int32_t s) const { return load3(&nrm[3 * size_t(s)]); }

    // Radius of a node seen as a *shading* node (§4.2), once computed by
    // compute_shading_radii(); the geometric radius before that.
    std::vector<float> shade_radius;
    double shading_radius(int32_t i) const {
        return shade_radius.empty() ? radius[i] : double(shade_radius[i]);
    }

    size_t bytes() const;
    void pack_hot();  // fills hot[] from the arrays above
};

// Best-first walk toward the leaves nearest p: visit(leaf, d2) sees every
// leaf whose ball may lie nearer than sqrt(bound_d2()), children nearest
// first.  The depth is at most 21 internal levels, so the explicit stack of
// 8 x 23 entries cannot overflow (at most 7 siblings wait per level).
template <class Bound, class Visit>
void walk_nearest(const Octree &t, const Vec3 &p, Bound &&bound_d2, Visit &&visit) {
    int32_t stack[8 * (kMortonLevels + 2)];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
        const int32_t i = stack[--top];
        const double lower = std::max(0.0, length(p - t.ball_center(i)) - t.radius[i]);
        if (lower * lower >= bound_d2()) continue;
        if (t.is_leaf(i)) {
            const Vec3 d = p - t.ball_center(i);
            visit(i, dot(d, d));
            continue;
        }
        const int32_t c0 = t.first_child[i], k = t.child_count[i];
        std::pair<double, int32_t> kids[8];
        for (int32_t c = 0; c < k; ++c) {
            const Vec3 d = p - t.ball_center(c0 + c);
            kids[c] = {dot(d, d), c0 + c};
        }
        std::sort(kids, kids + k, [](const auto &a, const auto &b) { return a.first > b.first; });
        for (int32_t c = 0; c < k; ++c) stack[top++] = kids[c].second;
    }
}

// Radii of the nodes as shading nodes.  The paper says a leaf cannot have
// radius 0 there but leaves its value open.  A shading node stands for the
// shading points whose nearest VPL it holds, i.e. the union of its VPLs'
// Voronoi cells on the surfaces; its ball must hold them, or the visibility
// samples test another place than the one shaded (measured: with leaves of
// half their octree cell, nearly all the light V-WSPD lost was in pairs of the
// leaf and its first ancestors, for points outside those balls).  So a leaf
// gets scale x the distance to its nearest other VPL (the extent of its
// Voronoi cell), and an internal node the ball around its centre that holds
// its children's shading balls.
void compute_shading_radii(Octree &t, double scale, int threads);

// Builds the octree.  pos/nrm/power are n x 3, row major; n >= 1.
Octree build_octree(const double *pos, const float *nrm, const float *power, int32_t n,
                    uint64_t seed);

}  // namespace vwspd
