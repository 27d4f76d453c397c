#include "visibility.hpp"

#include <algorithm>
#include <iterator>
#include <numeric>

namespace vwspd {

VisibilityBuilder::VisibilityBuilder(const Octree &tree, const PairSet &pairs, int spv,
                                     uint64_t seed, double ray_eps, size_t begin, size_t end)
    : t_(tree), pairs_(pairs), spv_(spv), seed_(seed), eps_(ray_eps), begin_(begin) {
    const size_t n = end - begin;
    if (spv_ <= 0) {
        accepted_.assign(n, 1);  // spv = 0: the pure geometric WSPD
        return;
    }
    accepted_.assign(n, 0);
    active_.resize(n);
    std::iota(active_.begin(), active_.end(), begin);
}

bool VisibilityBuilder::sample(size_t d, int k, Vec3 &origin, Vec3 &dir, double &tfar,
                               bool &visible, bool &drop) const {
    const size_t i = d / 2;
    const int32_t shade = (d & 1) ? pairs_.b[i] : pairs_.a[i];
    const int32_t light = (d & 1) ? pairs_.a[i] : pairs_.b[i];
    const HotNode &lh = t_.hot[size_t(light)];
    const Vec3 x = load3(lh.rep_pos), nx = load3(lh.rep_nrm);
    const Vec3 c = t_.ball_center(shade);
    const double radius = t_.shading_radius(shade);
    const Vec3 toward = x - c;
    const double dist = length(toward);
    visible = drop = false;
    if (k == 0 && t_.is_leaf(shade) && dist <= radius) {
        visible = true;  // rep(B) inside the ball of a leaf shading node
        return false;
    }
    if (dot(nx, c - x) <= -radius) {
        drop = true;  // the whole ball lies behind rep(B)'s surface: no sample can see it
        return false;
    }
    const Vec3 w = dist > 0 ? toward * (1.0 / dist) : Vec3(0, 0, 1);
    Vec3 h = c + w * radius;  // k = 0: the pole facing rep(B)
    if (k > 0) {
        Vec3 u, v;
        frame(w, u, v);
        const int m = spv_ - 1, j = k - 1;
        const double z = 1.0 - (j + 0.5) / m;  // cosine to the pole: equal-area strata
        const double s = std::sqrt(std::max(0.0, 1.0 - z * z));
        const double turn = j * 0.6180339887498949 + uniform01(seed_, d, 0x5eed);
        const double phi = 2.0 * M_PI * (turn - std::floor(turn));
        h = c + (u * (s * std::cos(phi)) + v * (s * std::sin(phi)) + w * z) * radius;
    }
    if (dot(nx, h - x) <= 0) return false;  // behind the representative's surface
    origin = x + nx * eps_;
    const Vec3 seg = h - origin;
    const double len = length(seg);
    if (len <= 2 * eps_) {
        visible = true;
        return false;
    }
    dir = seg * (1.0 / len);
    tfar = len - eps_;  // h may lie on a surface: stop short of it
    return true;
}

bool VisibilityBuilder::next_round(RayBatch &out) {
    out.org.clear();
    out.dir.clear();
    out.tfar.clear();
    pending_.clear();
    while (round_ < spv_ && !active_.empty()) {
        out.org.reserve(3 * active_.size());
        out.dir.reserve(3 * active_.size());
        out.tfar.reserve(active_.size());
        std::vector<size_t> still;
        for (size_t d : active_) {
            Vec3 o, dir;
            double tfar;
            bool visible, drop;
            if (sample(d, round_, o, dir, tfar, visible, drop)) {
                out.org.insert(out.org.end(), {float(o.x), float(o.y), float(o.z)});
                out.dir.insert(out.dir.end(), {float(dir.x), float(dir.y), float(dir.z)});
                out.tfar.push_back(float(tfar));
                pending_.push_back(d);
            } else if (visible) {
                accepted_[d - begin_] = 1;
            } else if (!drop && round_ + 1 < spv_) {
                still.push_back(d);
            }
        }
        active_.swap(still);
        ++round_;
        if (!pending_.empty()) return true;
    }
    active_.clear();
    return false;
}

void VisibilityBuilder::consume(const uint8_t *occluded, size_t count) {
    if (count != pending_.size())
        throw InputError("consume() needs one occlusion flag per ray of the last round (" +
                         std::to_string(pending_.size()) + "), got " + std::to_string(count));
    rays_cast_ += count;
    const bool last = round_ >= spv_;
    std::vector<size_t> retry;
    for (size_t k = 0; k < count; ++k) {
        const size_t d = pending_[k];
        if (!occluded[k])
            accepted_[d - begin_] = 1;
        else if (!last)
            retry.push_back(d);  // try its next sample in the next round
    }
    pending_.clear();
    // Both lists ascend: merging keeps the ray order reproducible.
    std::vector<size_t> merged;
    merged.reserve(active_.size() + retry.size());
    std::merge(active_.begin(), active_.end(), retry.begin(), retry.end(), std::back_inserter(merged));
    active_.swap(merged);
}

}  // namespace vwspd
