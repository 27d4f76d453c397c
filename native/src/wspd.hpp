// Geometric Well-Separated Pair Decomposition over the octree (paper §3, Algorithm 1).
#pragma once

#include <cstdint>
#include <vector>

#include "octree.hpp"

namespace vwspd {

// Unordered candidate ws-pairs {a[i], b[i]}, in a deterministic order.
struct PairSet {
    std::vector<int32_t> a, b;
    size_t size() const { return a.size(); }
};

// pairs(A) of every node A, in CSR form: the light nodes B paired with the
// shading node A are targets[offsets[A] .. offsets[A + 1]).
struct PairsCSR {
    std::vector<int64_t> offsets;  // nodes + 1
    std::vector<int32_t> targets;
    size_t bytes() const { return offsets.size() * 8 + targets.size() * 4; }
};

// d(A, B) > max(r(A), r(B)) / eps, with d the distance between the balls.
inline bool well_separated(const Octree &t, int32_t a, int32_t b, double eps) {
    const double d = length(t.ball_center(a) - t.ball_center(b)) - t.radius[a] - t.radius[b];
    return eps * d > std::max(t.radius[a], t.radius[b]);
}

// Algorithm 1: checkPair on every pair of siblings.  checkPair(A, B) emits
// {A, B} when they are well separated, else recurses into the children of the
// larger one.  Two leaves that are not well separated (only possible for
// buckets of near-coincident VPLs, whose radius is not 0) are emitted as they
// are: they cannot be split, and their error is bounded by their tiny size.
PairSet wspd_pairs(const Octree &t, double eps, int threads);

// Turns the accepted directions of the candidates into pairs(A).  accept has
// two entries per candidate i: [2i] "a shades, b lights", [2i+1] the reverse.
// A null accept keeps every direction (the pure geometric WSPD).
PairsCSR directed_pairs(int32_t nodes, const PairSet &pairs, const uint8_t *accept);

}  // namespace vwspd
