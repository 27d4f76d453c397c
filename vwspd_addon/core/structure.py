"""Building the view-independent structure: octree, WSPD, and (for V-WSPD)
the visibility wavefront of §4.2 run through the embreex ray service."""
from __future__ import annotations

import dataclasses
import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import vwspd_native

from .errors import InputError
from .rays import RayService
from .vpl import VPLSet


# A leaf shading node's radius, in distances to its nearest other VPL (see
# compute_shading_radii in native/src/octree.hpp for why and what was measured).
LEAF_SCALE = 1.0
CHUNK = 1 << 20  # directions per visibility job


# Peak bytes per VPL of a bake, from measurements on surface VPL sets (the
# interior and the Cornell box, 10^5 to 2 x 10^6 VPLs: structure 670-820 B,
# candidate pairs and visibility flags during the build up to 300 B, VPL
# arrays and tracing batches 100 B), rounded up. Points filling a volume
# make several times more pairs; VPLs always lie on surfaces.
BYTES_PER_VPL = {"naive": 160, "wspd": 1536, "vwspd": 1536}
FIXED_BYTES = 256 << 20  # the scene, embreex, ray tiles


def estimate_bytes(vpl_count: int, method: str) -> int:
    """Peak memory a bake of vpl_count VPLs is expected to need."""
    return FIXED_BYTES + vpl_count * BYTES_PER_VPL[method]


def default_budget() -> int:
    """80% of this machine's physical memory."""
    try:
        return int(0.8 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 16 << 30


def fits_budget(vpl_count: int, method: str, budget: int | None = None) -> bool:
    return estimate_bytes(vpl_count, method) <= (default_budget() if budget is None else budget)


def check_budget(vpl_count: int, method: str, budget: int | None) -> int:
    """Raises InputError before any work when the bake would not fit."""
    need = estimate_bytes(vpl_count, method)
    budget = default_budget() if budget is None else budget
    if not fits_budget(vpl_count, method, budget):
        raise InputError(f"{vpl_count} VPLs need about {need / 2**30:.1f} GB for {method}, above the memory budget "
                         f"of {budget / 2**30:.1f} GB: lower --vpls or raise --memory-budget")
    return need


@dataclasses.dataclass
class BuildStats:
    build_seconds: float = 0.0
    octree_wspd_seconds: float = 0.0
    visibility_seconds: float = 0.0
    visibility_ray_seconds: float = 0.0
    visibility_rays: int = 0
    visibility_rounds: int = 0
    candidate_pairs: int = 0
    pairs: int = 0
    nodes: int = 0
    structure_bytes: int = 0


def build_structure(vpls: VPLSet, epsilon: float, spv: int, seed: int, rays: RayService, ray_eps: float,
                    progress=None) -> tuple[vwspd_native.Structure, BuildStats]:
    """The WSPD over the VPLs (spv = 0: geometric, every candidate kept in both
    directions) or the V-WSPD (spv >= 1 visibility samples per direction)."""
    if not 0 < epsilon <= 1:
        raise InputError(f"--epsilon must be in (0, 1], got {epsilon}")
    if spv < 0:
        raise InputError(f"--spv must be >= 0, got {spv}")
    if len(vpls) == 0:
        raise InputError("there are no VPLs to build a structure over")
    stats = BuildStats()
    t0 = time.perf_counter()
    s = vwspd_native.Structure.build(vpls.positions, vpls.normals, vpls.power, epsilon, seed=seed,
                                     threads=rays.threads)
    stats.octree_wspd_seconds = time.perf_counter() - t0
    stats.candidate_pairs = s.candidate_count
    if spv == 0:
        s.set_pairs(None)
    else:
        t1 = time.perf_counter()
        ray_t0 = rays.seconds
        s.prepare_visibility(LEAF_SCALE, threads=rays.threads)
        directions = 2 * s.candidate_count
        chunks = [(lo, min(lo + CHUNK, directions)) for lo in range(0, directions, CHUNK)]

        def run(lohi):
            # A chunk of directions goes through all its rounds on one worker:
            # chunks are independent, so the native emission of one overlaps
            # the rays of another.
            vis = vwspd_native.Visibility(s, spv, seed=seed, ray_eps=ray_eps, begin=lohi[0], end=lohi[1])
            while (batch := vis.next_round()) is not None:
                vis.consume(rays.occluded_serial(*batch))
            return vis.accepted(), vis.rays_cast, vis.rounds

        accepted = []
        pool = ThreadPoolExecutor(rays.threads, thread_name_prefix="vwspd-vis")
        try:
            for k, (flags, cast, rounds) in enumerate(pool.map(run, chunks)):
                accepted.append(flags)
                stats.visibility_rays += cast
                stats.visibility_rounds = max(stats.visibility_rounds, rounds)
                if progress:
                    progress("visibility", (k + 1) / len(chunks))  # may raise to cancel
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        s.set_pairs(np.concatenate(accepted) if accepted else np.zeros(0, np.uint8))
        stats.visibility_seconds = time.perf_counter() - t1
        stats.visibility_ray_seconds = rays.seconds - ray_t0
    s.release_candidates()
    stats.build_seconds = time.perf_counter() - t0
    stats.pairs = s.pair_count
    stats.nodes = s.node_count
    stats.structure_bytes = s.nbytes
    return s, stats
