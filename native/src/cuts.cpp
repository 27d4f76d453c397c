#include "cuts.hpp"

#include <algorithm>
#include <limits>

namespace vwspd {
void ShadowRays::reserve(size_t n) {
    count = 0;
    if (n <= capacity) return;
    const size_t cap = std::max(n, capacity + capacity / 2);
    if (cap > (size_t(1) << 40)) throw std::length_error("too many shadow rays for one tile");
    // Uninitialised (zero-filling costs as much as the rays); allocated first,
    // so a failed allocation leaves the buffer as it was.
    std::shared_ptr<float[]> o(new float[3 * cap]), d(new float[3 * cap]), tf(new float[cap]),
        c(new float[3 * cap]);
    std::shared_ptr<int32_t[]> pt(new int32_t[cap]);
    org = o;
    dir = d;
    tfar = tf;
    contrib = c;
    point = pt;
    capacity = cap;
}

void ShadowRays::grow() {
    const size_t keep = count;
    std::shared_ptr<float[]> o = org, d = dir, tf = tfar, c = contrib;
    std::shared_ptr<int32_t[]> pt = point;
    reserve(std::max<size_t>(1 << 16, 2 * capacity));  // new storage; the old one is held above
    std::copy_n(o.get(), 3 * keep, org.get());
    std::copy_n(d.get(), 3 * keep, dir.get());
    std::copy_n(tf.get(), keep, tfar.get());
    std::copy_n(c.get(), 3 * keep, contrib.get());
    std::copy_n(pt.get(), keep, point.get());
    count = keep;
}

void ShadowRays::push(const Vec3 &p, const Vec3 &np, const Vec3 &x, const Vec3 &nx, double eps,
                      const double c[3], int32_t pt) {
    // Leave both surfaces by eps along their normals and aim from one offset
    // point to the other.  (Shortening the unoffset segment instead ends the
    // ray behind the light's own surface when the two surfaces face each
    // other at a grazing angle: the VPL then shadows itself.  That lost 4% of
    // the second bounce on the Cornell box, where the tall block's back face
    // and the back wall face each other.)
    const Vec3 o = p + np * eps;
    const Vec3 seg = (x + nx * eps) - o;
    const double len = length(seg);
    const Vec3 d = len > 0 ? seg * (1.0 / len) : np;
    const size_t k = count++;
    float *po = org.get() + 3 * k, *pd = dir.get() + 3 * k, *pc = contrib.get() + 3 * k;
    po[0] = float(o.x), po[1] = float(o.y), po[2] = float(o.z);
    pd[0] = float(d.x), pd[1] = float(d.y), pd[2] = float(d.z);
    pc[0] = float(c[0]), pc[1] = float(c[1]), pc[2] = float(c[2]);
    tfar[k] = float(len);
    point[k] = pt;
}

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
    walk_nearest(
        t, p,
        // A facing VPL is looked for up to 4x the distance of the nearest one.
        [&] { return std::min(best_d2[0], 16.0 * best_d2[1]); },
        [&](int32_t i, double d2) {
            if (dot(t.vpl_nrm(t.rep[i]), np) > 0 && d2 < best_d2[0]) best_d2[0] = d2, best[0] = i;
            if (d2 < best_d2[1]) best_d2[1] = d2, best[1] = i;
        });
    if (best[0] >= 0) return best[0];
    if (best[1] >= 0) return best[1];
    return t.leaf_of[size_t(t.rep[0])];  // not reached for finite, bounded inputs
}

void cut_rays(const Octree &t, const PairsCSR &pairs, const double *p, const float *np,
              int32_t m, const ShadeParams &sp, ShadowRays &out, int32_t *clusters) {
    std::vector<int32_t> stack;
    out.reserve(out.capacity);  // keep the storage of the last tile, grow when needed
    for (int32_t i = 0; i < m; ++i) {
        const Vec3 x = load3(p + 3 * size_t(i)), n = load3(np + 3 * size_t(i));
        int32_t count = 0;
        extract_cut(t, pairs, x, n, sp.epsilon, stack, [&](int32_t, const HotNode &h) {
            ++count;
            double val[3], dist;
            Vec3 dir;
            if (contribution(x, n, load3(h.rep_pos), load3(h.rep_nrm), h.intensity,
                             sp.min_distance(), val, dir, dist)) {
                if (out.count == out.capacity) out.grow();
                out.push(x, n, load3(h.rep_pos), load3(h.rep_nrm), sp.ray_eps, val, i);
            }
        });
        clusters[i] = count;
    }
}

void naive_rays(const double *vpos, const float *vnrm, const float *vpow, int32_t n,
                const double *p, const float *np, int32_t m, const ShadeParams &sp,
                ShadowRays &out) {
    out.reserve(size_t(n) * size_t(m));
    for (int32_t i = 0; i < m; ++i) {
        const Vec3 x = load3(p + 3 * size_t(i)), nx = load3(np + 3 * size_t(i));
        for (int32_t s = 0; s < n; ++s) {
            double val[3], dist;
            Vec3 dir;
            if (contribution(x, nx, load3(vpos + 3 * size_t(s)), load3(vnrm + 3 * size_t(s)),
                             vpow + 3 * size_t(s), sp.min_distance(), val, dir, dist))
                out.push(x, nx, load3(vpos + 3 * size_t(s)), load3(vnrm + 3 * size_t(s)), sp.ray_eps,
                         val, i);
        }
    }
}

void accumulate(const int32_t *point, const float *contrib, const uint8_t *occluded, size_t k,
                double *out) {
    for (size_t i = 0; i < k; ++i) {
        if (occluded[i]) continue;
        double *o = out + 3 * size_t(point[i]);
        for (int c = 0; c < 3; ++c) o[c] += contrib[3 * i + c];
    }
}

}  // namespace vwspd
