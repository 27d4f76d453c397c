// Python bindings of the V-WSPD kernels.  Every array is checked here (shape,
// finiteness, index ranges) and a bad one raises ValueError; the kernels
// behind this file trust their inputs.  Every heavy call releases the GIL.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <atomic>
#include <memory>
#include <optional>
#include <mutex>
#include <shared_mutex>
#include <thread>

#include "cuts.hpp"
#include "octree.hpp"
#include "visibility.hpp"
#include "wspd.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace vwspd;

template <class T>
using In = nb::ndarray<const T, nb::c_contig, nb::device::cpu>;
template <class T>
using Out = nb::ndarray<nb::numpy, T>;

namespace {

template <class T>
Out<T> to_numpy(std::vector<T> &&v, std::initializer_list<size_t> shape) {
    auto *heap = new std::vector<T>(std::move(v));
    nb::capsule owner(heap, [](void *p) noexcept { delete static_cast<std::vector<T> *>(p); });
    return Out<T>(heap->data(), shape, owner);
}

// A view of the first rows of a buffer's storage.  The view keeps the
// storage alive, but its values are those of the last call that filled the
// buffer: the next call on the same buffer overwrites them (it is scratch
// space; copy what must outlive the tile).  Writable, because embreex's
// Cython signatures refuse read-only arrays.
template <class T>
Out<T> view_numpy(const std::shared_ptr<T[]> &v, std::initializer_list<size_t> shape) {
    auto *keep = new std::shared_ptr<T[]>(v);
    nb::capsule owner(keep, [](void *p) noexcept { delete static_cast<std::shared_ptr<T[]> *>(p); });
    return Out<T>(v.get(), shape, owner);
}

template <class T>
Out<T> copy_numpy(const std::vector<T> &v, std::initializer_list<size_t> shape) {
    return to_numpy(std::vector<T>(v), shape);
}

// Rows of an (n, 3) array; raises unless it is exactly that.
template <class T>
size_t rows3(const In<T> &a, const char *name) {
    if (a.ndim() != 2 || a.shape(1) != 3)
        throw InputError(std::string(name) + " must have shape (n, 3)");
    return a.shape(0);
}

// Coordinates and powers beyond this overflow the squared distances and the
// summed intensities; no scene needs them (float32 rays lose all precision
// long before).
constexpr double kMaxMagnitude = 1e30;

template <class T>
void check_finite(const T *p, size_t count, const char *name) {
    for (size_t i = 0; i < count; ++i) {
        if (!std::isfinite(p[i]))
            throw InputError(std::string(name) + " contains NaN or Inf (element " +
                             std::to_string(i) + ")");
        if (std::abs(double(p[i])) > kMaxMagnitude)
            throw InputError(std::string(name) + " has a value beyond 1e30 (element " +
                             std::to_string(i) + ")");
    }
}

void check_unit(const float *n, size_t rows, const char *name) {
    check_finite(n, 3 * rows, name);
    for (size_t i = 0; i < rows; ++i) {
        const double l = length(load3(n + 3 * i));
        if (std::abs(l - 1.0) > 1e-3)
            throw InputError(std::string(name) + " must be unit vectors (row " +
                             std::to_string(i) + " has length " + std::to_string(l) + ")");
    }
}

void check_eps(double epsilon) {
    if (!(epsilon > 0 && epsilon <= 1))
        throw InputError("epsilon must be in (0, 1], got " + std::to_string(epsilon));
}

int thread_count(int threads) {
    if (threads > 0) return threads;  // run_parallel caps it
    return int(std::max(1u, std::thread::hardware_concurrency()));
}

constexpr int kMaxSpv = 4096;

// Marks an object busy for the duration of a call; a second thread gets an error.
struct BusyGuard {
    std::atomic<bool> &flag;
    BusyGuard(std::atomic<bool> &f, const char *what) : flag(f) {
        if (flag.exchange(true))
            throw InputError(std::string(what) + " is in use by another thread: give each thread its own");
    }
    ~BusyGuard() { flag = false; }
};

ShadeParams shade_params(double epsilon, double ray_eps, double clamp) {
    if (!(ray_eps >= 0 && std::isfinite(ray_eps))) throw InputError("ray_eps must be finite and >= 0");
    if (!(clamp >= 0 && std::isfinite(clamp))) throw InputError("clamp_distance must be finite and >= 0");
    return {epsilon, ray_eps, clamp};
}

struct Points {
    const double *p;
    const float *n;
    int32_t m;
};

Points shading_points(const In<double> &p, const In<float> &n) {
    const size_t m = rows3(p, "points");
    if (rows3(n, "normals") != m) throw InputError("points and normals must have the same length");
    if (m > size_t(INT32_MAX)) throw InputError("too many shading points in one call");
    check_finite(p.data(), 3 * m, "points");
    check_unit(n.data(), m, "normals");
    return {p.data(), n.data(), int32_t(m)};
}

// (origins, directions, tfar, contributions, point index) of the buffer's rays.
nb::tuple rays_to_python(const ShadowRays &r) {
    const size_t k = r.size();  // the storage may be longer: the shapes say k
    return nb::make_tuple(view_numpy(r.org, {k, 3}), view_numpy(r.dir, {k, 3}),
                          view_numpy(r.tfar, {k}), view_numpy(r.contrib, {k, 3}),
                          view_numpy(r.point, {k}));
}

}  // namespace

// Checks the VPL arrays that an octree is built over; returns their count.
size_t check_vpls(const In<double> &pos, const In<float> &nrm, const In<float> &power) {
    const size_t n = rows3(pos, "positions");
    if (n == 0) throw InputError("no VPLs: the structure needs at least one");
    if (n >= size_t(INT32_MAX) / 2) throw InputError("too many VPLs for one structure");
    if (rows3(nrm, "normals") != n || rows3(power, "power") != n)
        throw InputError("positions, normals and power must have the same length");
    check_finite(pos.data(), 3 * n, "positions");
    check_unit(nrm.data(), n, "normals");
    check_finite(power.data(), 3 * n, "power");
    for (size_t i = 0; i < 3 * n; ++i)
        if (power.data()[i] < 0) throw InputError("power must be >= 0");
    return n;
}

// FNV-1a over the arrays that node ids refer to: two trees with the same
// value number their nodes alike, so saved pairs stay valid on them.
template <class T>
void fnv(uint64_t &h, const std::vector<T> &v) {
    const auto *b = reinterpret_cast<const unsigned char *>(v.data());
    for (size_t i = 0; i < v.size() * sizeof(T); ++i) h = (h ^ b[i]) * 0x100000001b3ull;
}

uint64_t topology_hash(const Octree &t) {
    uint64_t h = 0xcbf29ce484222325ull;
    fnv(h, t.parent);
    fnv(h, t.begin);
    fnv(h, t.end);
    fnv(h, t.rep);
    fnv(h, t.order);
    return h;
}

// Checks saved pairs against a tree (offsets[0] and offsets[k] already
// checked): every pair must be one the WSPD could have made, B a node
// disjoint from A (neither holds the other) and well separated from it
// unless both are leaves (near-coincident buckets).  Returns the error of
// the lowest failing node, "" when all hold.
std::string check_saved_pairs(const Octree &t, const int64_t *off, const int32_t *tgt, double eps,
                              int threads) {
    const size_t k = size_t(t.nodes());
    constexpr size_t kChunk = 4096;
    std::atomic<size_t> next{0};
    std::mutex m;
    size_t worst = SIZE_MAX;
    std::string error;
    auto fail = [&](size_t a, std::string msg) {
        std::lock_guard lock(m);
        if (a < worst) worst = a, error = std::move(msg);
    };
    run_parallel(threads, [&] {
        for (size_t lo; (lo = next.fetch_add(kChunk)) < k;) {
            for (size_t a = lo; a < std::min(k, lo + kChunk); ++a) {
                if (off[a] < 0 || off[a + 1] < off[a] || off[a + 1] > off[k]) {
                    fail(a, "pair offsets must not decrease (node " + std::to_string(a) + ")");
                    break;
                }
                const int32_t ia = int32_t(a);
                for (int64_t j = off[a]; j < off[a + 1]; ++j) {
                    const int32_t b = tgt[j];
                    if (b < 0 || size_t(b) >= k) {
                        fail(a, "pair target " + std::to_string(j) + " is not a node");
                        break;
                    }
                    const bool disjoint = t.end[ia] <= t.begin[b] || t.end[b] <= t.begin[ia];
                    const bool leaves = t.is_leaf(ia) && t.is_leaf(b);
                    if (!disjoint || !(leaves || well_separated(t, ia, b, eps))) {
                        fail(a, "pair " + std::to_string(j) + " (" + std::to_string(a) + ", " +
                                    std::to_string(b) + ") is not a well-separated pair of this tree");
                        break;
                    }
                }
            }
        }
    });
    return error;
}

// The built structure: octree, candidate ws-pairs, and pairs(A) once decided.
struct Structure {
    Octree tree;
    PairSet candidates;
    PairsCSR pairs;
    double epsilon = 0.25;
    bool has_pairs = false;
    bool candidates_released = false;
    std::atomic<int> visibility_users{0};  // live Visibility objects reading the candidates
    // Readers (rendering, visibility rounds) share it; set_pairs,
    // prepare_visibility and release_candidates take it alone.  Always taken
    // with the GIL released.
    mutable std::shared_mutex mutex;

    void require_pairs() const {
        if (!has_pairs) throw InputError("the structure has no pairs yet: call set_pairs() first");
    }
};

// The visibility wavefront over the directions [begin, end) of a structure's
// candidates.  While one lives, the candidates cannot be released.
class Visibility {
public:
    Visibility(Structure &s, int spv, uint64_t seed, double ray_eps, size_t begin, size_t end)
        : s_(s) {
        if (spv < 0 || spv > kMaxSpv) throw InputError("spv must be in [0, 4096]");
        if (s.candidates_released) throw InputError("the candidates were released: build a new structure");
        if (!(ray_eps >= 0 && std::isfinite(ray_eps))) throw InputError("ray_eps must be finite and >= 0");
        const size_t dirs = 2 * s.candidates.size();
        if (end == size_t(-1)) end = dirs;
        if (begin > end || end > dirs)
            throw InputError("the direction range must lie in [0, " + std::to_string(dirs) + "]");
        if (spv > 0 && s.tree.shade_radius.empty())
            throw InputError("call Structure.prepare_visibility() before building visibility");
        b_ = std::make_unique<VisibilityBuilder>(s.tree, s.candidates, spv, seed, ray_eps, begin, end);
        ++s_.visibility_users;
    }
    ~Visibility() { --s_.visibility_users; }
    VisibilityBuilder &builder() { return *b_; }
    Structure &structure() { return s_; }
    std::atomic<bool> busy{false};

private:
    Structure &s_;
    std::unique_ptr<VisibilityBuilder> b_;
};

NB_MODULE(vwspd_native, m) {
    m.doc() = "V-WSPD kernels: compressed octree, WSPD, visibility wavefront, cuts.";

    nb::class_<Structure>(m, "Structure")
        .def_static(
            "build",
            [](In<double> pos, In<float> nrm, In<float> power, double epsilon, uint64_t seed,
               int threads) {
                const size_t n = check_vpls(pos, nrm, power);
                check_eps(epsilon);
                auto *s = new Structure();
                try {
                    nb::gil_scoped_release release;
                    s->epsilon = epsilon;
                    s->tree = build_octree(pos.data(), nrm.data(), power.data(), int32_t(n), seed);
                    s->candidates = wspd_pairs(s->tree, epsilon, thread_count(threads));
                } catch (...) {
                    delete s;
                    throw;
                }
                return s;
            },
            "positions"_a, "normals"_a, "power"_a, "epsilon"_a, "seed"_a = 0, "threads"_a = 0,
            nb::rv_policy::take_ownership,
            "Compressed octree over the VPLs and the candidate ws-pairs (Algorithm 1).")
        .def_static(
            "from_pairs",
            [](In<double> pos, In<float> nrm, In<float> power, double epsilon, uint64_t seed,
               In<int64_t> offsets, In<int32_t> targets, int threads) {
                const size_t n = check_vpls(pos, nrm, power);
                check_eps(epsilon);
                if (offsets.ndim() != 1 || targets.ndim() != 1)
                    throw InputError("pair offsets and targets must be 1-D arrays");
                auto s = std::make_unique<Structure>();
                {
                    nb::gil_scoped_release release;
                    s->epsilon = epsilon;
                    s->tree = build_octree(pos.data(), nrm.data(), power.data(), int32_t(n), seed);
                }
                const Octree &t = s->tree;
                const size_t k = size_t(t.nodes()), m = targets.shape(0);
                const int64_t *off = offsets.data();
                const int32_t *tgt = targets.data();
                if (offsets.shape(0) != k + 1)
                    throw InputError("pair offsets must have one entry per node plus one (" +
                                     std::to_string(k + 1) + "), got " +
                                     std::to_string(offsets.shape(0)));
                if (off[0] != 0 || off[k] != int64_t(m))
                    throw InputError("pair offsets must start at 0 and end at the number of targets");
                std::string error;
                {
                    nb::gil_scoped_release release;
                    error = check_saved_pairs(t, off, tgt, epsilon, thread_count(threads));
                    if (error.empty()) {
                        s->pairs.offsets.assign(off, off + k + 1);
                        s->pairs.targets.assign(tgt, tgt + m);
                        s->has_pairs = true;
                        s->candidates_released = true;
                    }
                }
                if (!error.empty()) throw InputError(error);
                return s.release();
            },
            "positions"_a, "normals"_a, "power"_a, "epsilon"_a, "seed"_a, "pair_offsets"_a.noconvert(),
            "pair_targets"_a.noconvert(), "threads"_a = 0, nb::rv_policy::take_ownership,
            "A structure from saved pairs: the octree is rebuilt from the VPLs (it is "
            "deterministic, so node ids match the saved ones when topology_hash does), and "
            "every pair is checked to be a well-separated pair of that tree.")
        .def(
            "pair_arrays",
            [](const Structure &s) {
                s.require_pairs();
                return nb::make_tuple(copy_numpy(s.pairs.offsets, {s.pairs.offsets.size()}),
                                      copy_numpy(s.pairs.targets, {s.pairs.targets.size()}));
            },
            "Copies of pairs(A) as CSR: (offsets per node + 1, target nodes).")
        .def_prop_ro("topology_hash", [](const Structure &s) { return topology_hash(s.tree); },
                     "Hash of the node numbering (parents, ranges, representatives, VPL order).")
        .def(
            "set_pairs",
            [](Structure &s, std::optional<In<uint8_t>> accepted) {
                nb::gil_scoped_release release;
                std::unique_lock lock(s.mutex);
                if (s.candidates_released)
                    throw InputError("the candidates were released: set_pairs() must come before");
                const uint8_t *acc = nullptr;
                if (accepted) {
                    if (accepted->ndim() != 1 || accepted->shape(0) != 2 * s.candidates.size())
                        throw InputError("accepted must hold two flags per candidate pair");
                    acc = accepted->data();
                }
                s.pairs = directed_pairs(s.tree.nodes(), s.candidates, acc);
                s.has_pairs = true;
            },
            "accepted"_a.none().noconvert(),
            "Decides pairs(A) from the candidates: None keeps both directions of every "
            "candidate (geometric WSPD), else two flags per candidate.")
        .def(
            "prepare_visibility",
            [](Structure &s, double leaf_scale, int threads) {
                if (!(leaf_scale > 0 && std::isfinite(leaf_scale)))
                    throw InputError("leaf_scale must be finite and > 0");
                nb::gil_scoped_release release;
                std::unique_lock lock(s.mutex);
                if (s.visibility_users)
                    throw InputError("a Visibility step is reading the shading radii");
                compute_shading_radii(s.tree, leaf_scale, thread_count(threads));
            },
            "leaf_scale"_a = 1.0, "threads"_a = 0,
            "Shading radii of the nodes for the visibility step: a leaf gets leaf_scale "
            "times the distance to its nearest other VPL.")
        .def("release_candidates",
             [](Structure &s) {
                 nb::gil_scoped_release release;
                 std::unique_lock lock(s.mutex);
                 if (s.visibility_users)
                     throw InputError("a Visibility step still reads the candidates");
                 s.candidates = PairSet();
                 s.candidates_released = true;
             })
        .def_prop_ro("vpl_count", [](const Structure &s) { return s.tree.n; })
        .def_prop_ro("node_count", [](const Structure &s) { return s.tree.nodes(); })
        .def_prop_ro("candidate_count", [](const Structure &s) { return s.candidates.size(); })
        .def_prop_ro("pair_count", [](const Structure &s) { return s.pairs.targets.size(); })
        .def_prop_ro("epsilon", [](const Structure &s) { return s.epsilon; })
        .def_prop_ro("nbytes",
                     [](const Structure &s) {
                         return s.tree.bytes() + s.pairs.bytes() + s.candidates.size() * 8;
                     })
        .def(
            "arrays",
            [](const Structure &s) {
                const Octree &t = s.tree;
                const size_t n = size_t(t.n), k = size_t(t.nodes());
                nb::dict d;
                d["positions"] = copy_numpy(t.pos, {n, 3});
                d["normals"] = copy_numpy(t.nrm, {n, 3});
                d["power"] = copy_numpy(t.power, {n, 3});
                d["order"] = copy_numpy(t.order, {n});
                d["leaf_of"] = copy_numpy(t.leaf_of, {n});
                d["parent"] = copy_numpy(t.parent, {k});
                d["first_child"] = copy_numpy(t.first_child, {k});
                d["child_count"] = copy_numpy(t.child_count, {k});
                d["begin"] = copy_numpy(t.begin, {k});
                d["end"] = copy_numpy(t.end, {k});
                d["rep"] = copy_numpy(t.rep, {k});
                d["box_min"] = copy_numpy(t.box_min, {k, 3});
                d["box_max"] = copy_numpy(t.box_max, {k, 3});
                d["center"] = copy_numpy(t.center, {k, 3});
                d["radius"] = copy_numpy(t.radius, {k});
                d["intensity"] = copy_numpy(t.intensity, {k, 3});
                std::vector<double> shading(k);
                for (size_t i = 0; i < k; ++i) shading[i] = t.shading_radius(int32_t(i));
                d["shading_radius"] = to_numpy(std::move(shading), {k});
                d["candidates_a"] = copy_numpy(s.candidates.a, {s.candidates.size()});
                d["candidates_b"] = copy_numpy(s.candidates.b, {s.candidates.size()});
                d["pair_offsets"] = copy_numpy(s.pairs.offsets, {s.pairs.offsets.size()});
                d["pair_targets"] = copy_numpy(s.pairs.targets, {s.pairs.targets.size()});
                d["cube"] = t.cube;
                return d;
            },
            "Copies of every array of the structure (nodes breadth first, VPLs in "
            "Morton order).")
        .def(
            "cuts",
            [](const Structure &s, In<double> points, In<float> normals) {
                s.require_pairs();
                const Points pts = shading_points(points, normals);
                std::vector<int64_t> offsets(size_t(pts.m) + 1, 0);
                std::vector<int32_t> nodes;
                {
                    nb::gil_scoped_release release;
                    std::shared_lock lock(s.mutex);
                    std::vector<int32_t> stack;
                    for (int32_t i = 0; i < pts.m; ++i) {
                        extract_cut(s.tree, s.pairs, load3(pts.p + 3 * size_t(i)),
                                    load3(pts.n + 3 * size_t(i)), s.epsilon, stack,
                                    [&](int32_t c, const HotNode &) { nodes.push_back(c); });
                        offsets[size_t(i) + 1] = int64_t(nodes.size());
                    }
                }
                const size_t k = nodes.size();
                return nb::make_tuple(to_numpy(std::move(offsets), {size_t(pts.m) + 1}),
                                      to_numpy(std::move(nodes), {k}));
            },
            "points"_a, "normals"_a, "zeta_p of every point, as CSR (offsets, node ids).")
        .def(
            "cut_rays",
            [](const Structure &s, In<double> points, In<float> normals, double ray_eps,
               double clamp_distance, ShadowRays *buffer) {
                s.require_pairs();
                const Points pts = shading_points(points, normals);
                const ShadeParams sp = shade_params(s.epsilon, ray_eps, clamp_distance);
                ShadowRays local;
                ShadowRays &rays = buffer ? *buffer : local;
                BusyGuard busy(rays.busy, "this RayBuffer");
                std::vector<int32_t> clusters(size_t(pts.m));
                {
                    nb::gil_scoped_release release;
                    std::shared_lock lock(s.mutex);
                    cut_rays(s.tree, s.pairs, pts.p, pts.n, pts.m, sp, rays, clusters.data());
                }
                nb::tuple r = rays_to_python(rays);
                return nb::make_tuple(r[0], r[1], r[2], r[3], r[4],
                                      to_numpy(std::move(clusters), {size_t(pts.m)}));
            },
            "points"_a, "normals"_a, "ray_eps"_a, "clamp_distance"_a, "buffer"_a.none() = nb::none(),
            "Shadow rays of zeta_p for every point: (origins, directions, tfar, "
            "contributions, point index, clusters per point).  With a RayBuffer the "
            "arrays are views of its storage, reused by the next call on it.");

    nb::class_<ShadowRays>(m, "RayBuffer", "Scratch storage for the shadow rays of one worker thread.")
        .def(nb::init<>())
        .def_prop_ro("capacity", [](const ShadowRays &r) { return r.capacity; });

    nb::class_<Visibility>(m, "Visibility")
        .def(nb::init<Structure &, int, uint64_t, double, size_t, size_t>(), "structure"_a, "spv"_a,
             "seed"_a = 0, "ray_eps"_a, "begin"_a = 0, "end"_a = size_t(-1), nb::keep_alive<1, 2>(),
             "The visibility wavefront of §4.2 over the structure's candidates.")
        .def("next_round",
             [](Visibility &v) -> nb::object {
                 BusyGuard busy(v.busy, "this Visibility");
                 RayBatch batch;
                 bool more;
                 {
                     nb::gil_scoped_release release;
                     std::shared_lock lock(v.structure().mutex);
                     more = v.builder().next_round(batch);
                 }
                 if (!more) return nb::none();
                 const size_t k = batch.size();
                 return nb::make_tuple(to_numpy(std::move(batch.org), {k, 3}),
                                       to_numpy(std::move(batch.dir), {k, 3}),
                                       to_numpy(std::move(batch.tfar), {k}));
             })
        .def("consume",
             [](Visibility &v, In<uint8_t> occluded) {
                 if (occluded.ndim() != 1) throw InputError("occluded must be one-dimensional");
                 BusyGuard busy(v.busy, "this Visibility");
                 nb::gil_scoped_release release;
                 v.builder().consume(occluded.data(), occluded.shape(0));
             },
             "occluded"_a.noconvert())
        .def("accepted",
             [](Visibility &v) {
                 BusyGuard busy(v.busy, "this Visibility");
                 const auto &a = v.builder().accepted();
                 return copy_numpy(a, {a.size()});
             })
        .def_prop_ro("rays_cast", [](Visibility &v) { return v.builder().rays_cast(); })
        .def_prop_ro("rounds", [](Visibility &v) { return v.builder().rounds(); });

    m.def(
        "naive_rays",
        [](In<double> vpos, In<float> vnrm, In<float> vpow, In<double> points, In<float> normals,
           double ray_eps, double clamp_distance, ShadowRays *buffer) {
            const size_t n = rows3(vpos, "vpl positions");
            if (rows3(vnrm, "vpl normals") != n || rows3(vpow, "vpl power") != n)
                throw InputError("vpl positions, normals and power must have the same length");
            check_finite(vpos.data(), 3 * n, "vpl positions");
            check_unit(vnrm.data(), n, "vpl normals");
            check_finite(vpow.data(), 3 * n, "vpl power");
            const Points pts = shading_points(points, normals);
            const ShadeParams sp = shade_params(1.0, ray_eps, clamp_distance);
            if (n > size_t(INT32_MAX)) throw InputError("too many VPLs for one call");
            ShadowRays local;
            ShadowRays &rays = buffer ? *buffer : local;
            BusyGuard busy(rays.busy, "this RayBuffer");
            {
                nb::gil_scoped_release release;
                naive_rays(vpos.data(), vnrm.data(), vpow.data(), int32_t(n), pts.p, pts.n, pts.m,
                           sp, rays);
            }
            return rays_to_python(rays);
        },
        "vpl_positions"_a, "vpl_normals"_a, "vpl_power"_a, "points"_a, "normals"_a, "ray_eps"_a,
        "clamp_distance"_a, "buffer"_a.none() = nb::none(),
        "Shadow rays from every point to every VPL (the reference).");

    m.def(
        "accumulate",
        [](In<int32_t> point, In<float> contrib, In<uint8_t> occluded, size_t m) {
            const size_t k = rows3(contrib, "contributions");
            if (point.ndim() != 1 || point.shape(0) != k || occluded.ndim() != 1 ||
                occluded.shape(0) != k)
                throw InputError("point, contributions and occluded must have the same length");
            if (m > size_t(INT32_MAX)) throw InputError("count must be below 2^31");
            std::vector<double> out;
            {
                nb::gil_scoped_release release;
                for (size_t i = 0; i < k; ++i)
                    if (point.data()[i] < 0 || size_t(point.data()[i]) >= m)
                        throw InputError("point index out of range at ray " + std::to_string(i));
                out.assign(3 * m, 0.0);
                accumulate(point.data(), contrib.data(), occluded.data(), k, out.data());
            }
            return to_numpy(std::move(out), {m, 3});
        },
        "point"_a.noconvert(), "contributions"_a, "occluded"_a.noconvert(), "count"_a,
        "Sums the unoccluded contributions per point: an (count, 3) float64 array.");
}
