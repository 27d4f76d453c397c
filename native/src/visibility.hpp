// The visibility step of the V-WSPD (paper §4.2), as a wavefront.
//
// Every candidate ws-pair {A, B} is checked in both directions: A as the
// shading node and B as the light node, then the reverse.  A direction is kept
// when rep(B) sees at least one of spv points h_k of the shading ball of A
// (centre c, radius r: Octree::shading_radius):
//   h_0     the point of the ball nearest rep(B), reached by the ray from
//           rep(B) toward the centre: the paper's "direct visibility between
//           rep(B) and b(A)".  (Aiming at the centre itself was measured to
//           reject more pairs wrongly: the centre of a cluster on a curved or
//           folded surface often lies inside the geometry.)
//   h_1..   spv - 1 points stratified over the hemisphere of b(A) facing rep(B)
//           (spherical Fibonacci, nearest the pole first, with a seeded
//           rotation per direction).
// Round k emits the rays of sample k for every direction still undecided, so
// a direction accepted at its first visible sample costs no more rays (early
// exit).  A sample behind rep(B)'s surface gets no ray and counts as unseen:
// the representative sends no light there (and a direction whose whole ball
// is behind it is rejected at once).  A leaf shading node is accepted
// without a ray when rep(B) lies inside its ball (§4.2).
//
// One builder handles the directions [begin, end): separate ranges are
// independent, so callers run several builders on several threads, each
// through all its rounds.
#pragma once

#include <cstdint>
#include <vector>

#include "octree.hpp"
#include "wspd.hpp"

namespace vwspd {

struct RayBatch {
    std::vector<float> org, dir, tfar;  // org and dir: 3 per ray
    size_t size() const { return tfar.size(); }
};

class VisibilityBuilder {
public:
    // Directions d in [begin, end) of the 2 * pairs.size(): d = 2i is "a[i]
    // shades, b[i] lights", d = 2i + 1 the reverse.  The tree's shading radii
    // must be computed (compute_shading_radii) when spv > 0.
    VisibilityBuilder(const Octree &tree, const PairSet &pairs, int spv, uint64_t seed,
                      double ray_eps, size_t begin, size_t end);

    // Fills out with the rays of the next round; false when every direction
    // is decided (then out is empty).
    bool next_round(RayBatch &out);
    // occluded[i] != 0 for the i-th ray of the last round.
    void consume(const uint8_t *occluded, size_t count);

    // One flag per direction of [begin, end).
    const std::vector<uint8_t> &accepted() const { return accepted_; }
    size_t rays_cast() const { return rays_cast_; }
    int rounds() const { return round_; }

private:
    // Sample k of direction d; false when it needs no ray, with visible
    // telling the outcome (drop: no later sample can succeed either).
    bool sample(size_t d, int k, Vec3 &origin, Vec3 &dir, double &tfar, bool &visible,
                bool &drop) const;

    const Octree &t_;
    const PairSet &pairs_;
    int spv_;
    uint64_t seed_;
    double eps_;
    size_t begin_;
    int round_ = 0;
    std::vector<uint8_t> accepted_;
    std::vector<size_t> active_;   // undecided directions, ascending
    std::vector<size_t> pending_;  // the direction of each ray in flight, ascending
    size_t rays_cast_ = 0;
};

}  // namespace vwspd
