// The visibility step of the V-WSPD (paper §4.2), as a wavefront.
//
// Every candidate ws-pair {A, B} is checked in both directions: A as the
// shading node and B as the light node, then the reverse.  A direction is kept
// when rep(B) sees at least one of spv points h_k of b(A):
//   h_0     the centre of b(A) (the paper's "direct visibility between rep(B)
//           and b(A)");
//   h_1..   spv - 1 points stratified (spherical Fibonacci, with a seeded
//           rotation per direction) over the hemisphere of b(A) facing rep(B),
//           nearest the pole first.
// Round k emits the rays of sample k for every direction still undecided, so
// a direction accepted at its first visible sample costs no more rays (early
// exit).  A sample that lies behind rep(B)'s surface gets no ray and counts as
// unseen: the representative emits nothing toward it.  A leaf shading node is
// accepted without a ray when rep(B) lies inside its ball (§4.2), with the
// leaf radius of Octree::shading_radius.
#pragma once

#include <cstdint>
#include <vector>

#include "octree.hpp"
#include "wspd.hpp"

namespace vwspd {

struct RayBatch {
    std::vector<float> org, dir, tfar;  // org and dir: 3 per ray
    size_t size() const { return tfar.size(); }
    void clear() {
        org.clear();
        dir.clear();
        tfar.clear();
    }
    void push(const Vec3 &o, const Vec3 &d, double t) {
        org.insert(org.end(), {float(o.x), float(o.y), float(o.z)});
        dir.insert(dir.end(), {float(d.x), float(d.y), float(d.z)});
        tfar.push_back(float(t));
    }
};

class VisibilityBuilder {
public:
    VisibilityBuilder(const Octree &tree, const PairSet &pairs, int spv, uint64_t seed,
                      double ray_eps);

    // Fills out with the rays of the next round; returns false when every
    // direction is decided (then out is empty).
    bool next_round(RayBatch &out);
    // occluded[i] != 0 for the i-th ray of the last round.
    void consume(const uint8_t *occluded, size_t count);

    // Two flags per candidate: [2i] "a shades, b lights", [2i + 1] the reverse.
    const std::vector<uint8_t> &accepted() const { return accepted_; }
    size_t rays_cast() const { return rays_cast_; }
    int rounds() const { return round_; }
    size_t pending() const { return pending_.size(); }

private:
    // Sample k of the direction d (shading node, light node); false when it
    // needs no ray, with visible telling the outcome.
    bool sample(size_t d, int k, Vec3 &origin, Vec3 &dir, double &tfar, bool &visible) const;

    const Octree &t_;
    const PairSet &pairs_;
    int spv_;
    uint64_t seed_;
    double eps_;
    int round_ = 0;
    std::vector<uint8_t> accepted_;
    std::vector<size_t> active_;   // undecided directions
    std::vector<size_t> pending_;  // the direction of each ray in flight
    size_t rays_cast_ = 0;
};

}  // namespace vwspd
