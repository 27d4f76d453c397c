#include "visibility.hpp"

#include <algorithm>
#include <numeric>

namespace vwspd {

VisibilityBuilder::VisibilityBuilder(const Octree &tree, const PairSet &pairs, int spv,
                                     uint64_t seed, double ray_eps)
    : t_(tree), pairs_(pairs), spv_(spv), seed_(seed), eps_(ray_eps) {
    const size_t dirs = 2 * pairs.size();
    if (spv_ <= 0) {
        accepted_.assign(dirs, 1);  // spv = 0: the pure geometric WSPD
        return;
    }
    accepted_.assign(dirs, 0);
    active_.resize(dirs);
    std::iota(active_.begin(), active_.end(), size_t(0));
}

bool VisibilityBuilder::sample(size_t d, int k, Vec3 &origin, Vec3 &dir, double &tfar,
                               bool &visible) const {
    const size_t i = d / 2;
    const int32_t shade = (d & 1) ? pairs_.b[i] : pairs_.a[i];
    const int32_t light = (d & 1) ? pairs_.a[i] : pairs_.b[i];
    const int32_t r = t_.rep[light];
    const Vec3 x = t_.vpl_pos(r), nx = t_.vpl_nrm(r);
    const Vec3 c = t_.ball_center(shade);
    const double radius = t_.shading_radius(shade);
    const Vec3 toward = x - c;
    const double dist = length(toward);
    visible = false;
    if (k == 0 && t_.is_leaf(shade) && dist <= radius) {
        visible = true;  // rep(B) inside the ball of a leaf shading node
        return false;
    }
    Vec3 h = c;
    if (k > 0) {
        const Vec3 w = dist > 0 ? toward * (1.0 / dist) : Vec3(0, 0, 1);
        Vec3 u, v;
        frame(w, u, v);
        const int m = spv_ - 1, j = k - 1;
        const double z = 1.0 - (j + 0.5) / m;  // cos of the angle to the pole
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
    out.clear();
    pending_.clear();
    while (round_ < spv_ && !active_.empty()) {
        std::vector<size_t> still;
        for (size_t d : active_) {
            Vec3 o, dir;
            double tfar;
            bool visible;
            if (sample(d, round_, o, dir, tfar, visible)) {
                out.push(o, dir, tfar);
                pending_.push_back(d);
            } else if (visible) {
                accepted_[d] = 1;
            } else if (round_ + 1 < spv_) {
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
    for (size_t k = 0; k < count; ++k) {
        const size_t d = pending_[k];
        if (!occluded[k])
            accepted_[d] = 1;
        else if (!last)
            active_.push_back(d);  // try its next sample in the next round
    }
    pending_.clear();
    std::sort(active_.begin(), active_.end());  // keep the ray order reproducible
}

}  // namespace vwspd
