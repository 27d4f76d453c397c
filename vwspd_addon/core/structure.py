"""Building the view-independent structure: octree, WSPD, and (for V-WSPD)
the visibility wavefront of §4.2 run through the embreex ray service."""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import vwspd_native

from .errors import InputError
from .rays import RayService
from .vpl import VPLSet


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
        vis = vwspd_native.Visibility(s, spv, seed=seed, ray_eps=ray_eps)
        while (batch := vis.next_round()) is not None:
            org, dirs, tfar = batch
            vis.consume(rays.occluded(org, dirs, tfar))
            if progress:
                progress("visibility", min(vis.rounds / spv, 1.0))
        s.set_pairs(vis.accepted())
        stats.visibility_seconds = time.perf_counter() - t1
        stats.visibility_ray_seconds = rays.seconds - ray_t0
        stats.visibility_rays = vis.rays_cast
        stats.visibility_rounds = vis.rounds
        del vis
    s.release_candidates()
    stats.build_seconds = time.perf_counter() - t0
    stats.pairs = s.pair_count
    stats.nodes = s.node_count
    stats.structure_bytes = s.nbytes
    return s, stats
