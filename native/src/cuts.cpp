#include "cuts.hpp"

#include <algorithm>
#include <limits>

namespace vwspd {
namespace {

void push_ray(ShadowRays &out, const Vec3 &p, const Vec3 &np, const Vec3 &dir, double dist,
              double eps, const double c[3], int32_t point) {
    // Leave both surfaces by eps: the origin along the shading normal, the end
    // short of the light by the same amount.
    const Vec3 o = p + np * eps;
    out.org.insert(out.org.end(), {float(o.x), float(o.y), float(o.z)});
    out.dir.insert(out.dir.end(), {float(dir.x), float(dir.y), float(dir.z)});
    out.tfar.push_back(float(std::max(dist - 2 * eps, 0.0)));
    out.contrib.insert(out.contrib.end(), {float(c[0]), float(c[1]), float(c[2])});
    out.point.push_back(point);
}

}  // namespace

bool contribution(const Vec3 &p, const Vec3 &np, const Vec3 &x, const Vec3 &nx,
                  const float *intensity, double clamp, double out[3], Vec3 &dir,
                  double &dist) {
    const Vec3 v = x - p;
    const double d2 = dot(v, v);
    if (!(d2 > 0)) return false;
    dist = std::sqrt(d2);
    dir = v * (1.0 / dist);
    const double cos_p = dot(np, dir), cos_x = -dot(nx, dir);
    if (cos_p <= 0 || cos_x <= 0) return false;
    const double g = cos_p * cos_x / (M_PI * M_PI * std::max(d2, clamp * clamp));
    for (int k = 0; k < 3; ++k) out[k] = g * intensity[k];
    return out[0] > 0 || out[1] > 0 || out[2] > 0;
}

int32_t nearest_leaf(const Octree &t, const Vec3 &p, const Vec3 &np) {
    int32_t best[2] = {-1, -1};  // [0] facing np, [1] any
    double best_d2[2] = {std::numeric_limits<double>::infinity(),
                         std::numeric_limits<double>::infinity()};
    int32_t stack[8 * (kMortonLevels + 2)];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
        const int32_t i = stack[--top];
        const double lower = std::max(0.0, length(p - t.ball_center(i)) - t.radius[i]);
        // A facing VPL is looked for up to 4x the distance of the nearest one.
        if (lower * lower >= std::min(best_d2[0], 16.0 * best_d2[1])) continue;
        if (t.is_leaf(i)) {
            const Vec3 d = p - t.ball_center(i);
            const double d2 = dot(d, d);
            const bool facing = dot(t.vpl_nrm(t.rep[i]), np) > 0;
            if (facing && d2 < best_d2[0]) best_d2[0] = d2, best[0] = i;
            if (d2 < best_d2[1]) best_d2[1] = d2, best[1] = i;
            continue;
        }
        // Push the children farthest first, so the nearest is searched first.
        const int32_t c0 = t.first_child[i], k = t.child_count[i];
        std::pair<double, int32_t> kids[8];
        for (int32_t c = 0; c < k; ++c) {
            const Vec3 d = p - t.ball_center(c0 + c);
            kids[c] = {dot(d, d), c0 + c};
        }
        std::sort(kids, kids + k, [](auto &a, auto &b) { return a.first > b.first; });
        for (int32_t c = 0; c < k; ++c) stack[top++] = kids[c].second;
    }
    return best[0] >= 0 ? best[0] : best[1];
}

void extract_cut(const Octree &t, const PairsCSR &pairs, const Vec3 &p, const Vec3 &np,
                 double epsilon, std::vector<int32_t> &stack, std::vector<int32_t> &out) {
    out.clear();
    stack.clear();
    const int32_t leaf = nearest_leaf(t, p, np);
    const Vec3 s = t.ball_center(leaf);
    const double d_ps = length(p - s);
    out.push_back(leaf);  // zeta_s covers S \ {s}: s itself (its bucket) is ours
    for (int32_t a = leaf; a >= 0; a = t.parent[a])
        for (int64_t k = pairs.offsets[a]; k < pairs.offsets[a + 1]; ++k)
            stack.push_back(pairs.targets[size_t(k)]);
    while (!stack.empty()) {
        const int32_t c = stack.back();
        stack.pop_back();
        const Vec3 cc = t.ball_center(c);
        const double r = t.radius[c];
        const bool far_from_s = length(s - cc) - r >= d_ps;
        const bool separated = epsilon * (length(p - cc) - r) > r;
        if (t.is_leaf(c) || (far_from_s && separated)) {
            out.push_back(c);
            continue;
        }
        const int32_t c0 = t.first_child[c];
        for (int32_t k = t.child_count[c] - 1; k >= 0; --k) stack.push_back(c0 + k);
    }
}

void cut_rays(const Octree &t, const PairsCSR &pairs, const double *p, const float *np,
              int32_t m, const ShadeParams &sp, ShadowRays &out, int32_t *clusters) {
    std::vector<int32_t> stack, cut;
    for (int32_t i = 0; i < m; ++i) {
        const Vec3 x = load3(p + 3 * size_t(i)), n = load3(np + 3 * size_t(i));
        extract_cut(t, pairs, x, n, sp.epsilon, stack, cut);
        clusters[i] = int32_t(cut.size());
        for (int32_t c : cut) {
            const int32_t r = t.rep[c];
            double val[3], dist;
            Vec3 dir;
            if (contribution(x, n, t.vpl_pos(r), t.vpl_nrm(r), &t.intensity[3 * size_t(c)],
                             sp.clamp_distance, val, dir, dist))
                push_ray(out, x, n, dir, dist, sp.ray_eps, val, i);
        }
    }
}

void naive_rays(const double *vpos, const float *vnrm, const float *vpow, int32_t n,
                const double *p, const float *np, int32_t m, const ShadeParams &sp,
                ShadowRays &out) {
    for (int32_t i = 0; i < m; ++i) {
        const Vec3 x = load3(p + 3 * size_t(i)), nx = load3(np + 3 * size_t(i));
        for (int32_t s = 0; s < n; ++s) {
            double val[3], dist;
            Vec3 dir;
            if (contribution(x, nx, load3(vpos + 3 * size_t(s)), load3(vnrm + 3 * size_t(s)),
                             vpow + 3 * size_t(s), sp.clamp_distance, val, dir, dist))
                push_ray(out, x, nx, dir, dist, sp.ray_eps, val, i);
        }
    }
}

void accumulate(const ShadowRays &rays, const uint8_t *occluded, double *out) {
    for (size_t k = 0; k < rays.size(); ++k) {
        if (occluded[k]) continue;
        double *o = out + 3 * size_t(rays.point[k]);
        for (int c = 0; c < 3; ++c) o[c] += rays.contrib[3 * k + c];
    }
}

}  // namespace vwspd
