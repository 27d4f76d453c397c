// Small value types and helpers shared by the V-WSPD kernels.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

namespace vwspd {

struct Vec3 {
    double x = 0, y = 0, z = 0;
    Vec3() = default;
    Vec3(double x_, double y_, double z_) : x(x_), y(y_), z(z_) {}
    Vec3 operator+(const Vec3 &o) const { return {x + o.x, y + o.y, z + o.z}; }
    Vec3 operator-(const Vec3 &o) const { return {x - o.x, y - o.y, z - o.z}; }
    Vec3 operator*(double s) const { return {x * s, y * s, z * s}; }
};

inline double dot(const Vec3 &a, const Vec3 &b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline double length(const Vec3 &a) { return std::sqrt(dot(a, a)); }
inline Vec3 cross(const Vec3 &a, const Vec3 &b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline Vec3 load3(const double *p) { return {p[0], p[1], p[2]}; }
inline Vec3 load3(const float *p) { return {p[0], p[1], p[2]}; }

// An orthonormal frame around w (Duff et al. 2017, branchless).
inline void frame(const Vec3 &w, Vec3 &t, Vec3 &b) {
    const double s = std::copysign(1.0, w.z);
    const double a = -1.0 / (s + w.z);
    const double c = w.x * w.y * a;
    t = {1.0 + s * w.x * w.x * a, s * c, -s * w.x};
    b = {c, s + w.y * w.y * a, -w.y};
}

// Counter-based random numbers: the value depends only on (seed, key, index),
// never on the order in which threads ask, so results are reproducible.
inline uint64_t mix64(uint64_t z) {
    z += 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}
inline double uniform01(uint64_t seed, uint64_t key, uint64_t index = 0) {
    const uint64_t h = mix64(seed ^ mix64(key ^ mix64(index + 0x632be59bd9b4e019ull)));
    return double(h >> 11) * 0x1.0p-53;
}

// Raised as ValueError on the Python side.
struct InputError : std::invalid_argument {
    using std::invalid_argument::invalid_argument;
};

// Runs work() on `threads` threads (this one included) and joins them all,
// also when starting a thread fails (then the work runs on fewer threads).
template <class Work>
void run_parallel(int threads, Work &&work) {
    const int cap = 4 * int(std::max(1u, std::thread::hardware_concurrency()));
    threads = std::clamp(threads, 1, cap);
    std::vector<std::thread> pool;
    try {
        for (int k = 1; k < threads; ++k) pool.emplace_back(work);
    } catch (const std::system_error &) {
        // fewer threads, same result: the work is shared through a counter
    }
    struct Join {
        std::vector<std::thread> &p;
        ~Join() {
            for (auto &t : p) t.join();
        }
    } join{pool};
    work();
}

}  // namespace vwspd
