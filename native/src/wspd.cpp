#include "wspd.hpp"

#include <atomic>
#include <thread>
#include <utility>

namespace vwspd {
namespace {

void check_pair(const Octree &t, int32_t a0, int32_t b0, double eps,
                std::vector<std::pair<int32_t, int32_t>> &stack, PairSet &out) {
    stack.clear();
    stack.emplace_back(a0, b0);
    while (!stack.empty()) {
        const auto [a, b] = stack.back();
        stack.pop_back();
        const bool la = t.is_leaf(a), lb = t.is_leaf(b);
        if ((la && lb) || well_separated(t, a, b, eps)) {
            out.a.push_back(a);
            out.b.push_back(b);
            continue;
        }
        // Refine the node with the larger radius (a leaf cannot be refined).
        const bool split_a = lb || (!la && t.radius[a] >= t.radius[b]);
        const int32_t big = split_a ? a : b, other = split_a ? b : a;
        const int32_t c0 = t.first_child[big], c1 = c0 + t.child_count[big];
        for (int32_t c = c1 - 1; c >= c0; --c)
            stack.emplace_back(split_a ? c : other, split_a ? other : c);
    }
}

}  // namespace

PairSet wspd_pairs(const Octree &t, double eps, int threads) {
    // The tasks of Algorithm 1 (lines 6-9): every pair of siblings.  Breadth
    // first order puts the big top-level tasks first, which balances threads.
    std::vector<std::pair<int32_t, int32_t>> tasks;
    for (int32_t i = 0; i < t.nodes(); ++i) {
        const int32_t c0 = t.first_child[i], k = t.child_count[i];
        for (int32_t x = 0; x < k; ++x)
            for (int32_t y = 0; y < x; ++y) tasks.emplace_back(c0 + x, c0 + y);
    }
    constexpr size_t kBlock = 64;
    const size_t blocks = (tasks.size() + kBlock - 1) / kBlock;
    std::vector<PairSet> parts(blocks);
    std::atomic<size_t> next{0};
    auto work = [&] {
        std::vector<std::pair<int32_t, int32_t>> stack;
        for (size_t blk; (blk = next.fetch_add(1)) < blocks;) {
            const size_t lo = blk * kBlock, hi = std::min(tasks.size(), lo + kBlock);
            for (size_t k = lo; k < hi; ++k)
                check_pair(t, tasks[k].first, tasks[k].second, eps, stack, parts[blk]);
        }
    };
    run_parallel(int(std::min<size_t>(size_t(std::max(threads, 1)), std::max<size_t>(blocks, 1))), work);

    // Concatenate in block order: the result does not depend on the threads.
    PairSet out;
    size_t total = 0;
    for (const auto &p : parts) total += p.size();
    out.a.reserve(total);
    out.b.reserve(total);
    for (auto &p : parts) {
        out.a.insert(out.a.end(), p.a.begin(), p.a.end());
        out.b.insert(out.b.end(), p.b.begin(), p.b.end());
        PairSet().a.swap(p.a);
        PairSet().b.swap(p.b);
    }
    return out;
}

PairsCSR directed_pairs(int32_t nodes, const PairSet &pairs, const uint8_t *accept) {
    PairsCSR csr;
    csr.offsets.assign(size_t(nodes) + 1, 0);
    const size_t m = pairs.size();
    auto keep = [&](size_t i, int dir) { return !accept || accept[2 * i + dir]; };
    for (size_t i = 0; i < m; ++i) {
        if (keep(i, 0)) ++csr.offsets[size_t(pairs.a[i]) + 1];
        if (keep(i, 1)) ++csr.offsets[size_t(pairs.b[i]) + 1];
    }
    for (int32_t i = 0; i < nodes; ++i) csr.offsets[i + 1] += csr.offsets[i];
    csr.targets.resize(size_t(csr.offsets[nodes]));
    std::vector<int64_t> fill(csr.offsets.begin(), csr.offsets.end() - 1);
    for (size_t i = 0; i < m; ++i) {
        if (keep(i, 0)) csr.targets[size_t(fill[pairs.a[i]]++)] = pairs.b[i];
        if (keep(i, 1)) csr.targets[size_t(fill[pairs.b[i]]++)] = pairs.a[i];
    }
    return csr;
}

}  // namespace vwspd
