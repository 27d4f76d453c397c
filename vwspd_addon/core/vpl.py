"""VPLs by light tracing (Keller's instant radiosity).

Light paths leave every light and emissive triangle in proportion to its
flux, bounce diffusely (cosine sampling, Russian roulette on the albedo) and
leave a VPL at every diffuse hit. A VPL stores the flux reflected there,
Phi * albedo: as a light it has radiant intensity Phi * albedo / pi * cos.
Together the VPLs carry all light that has bounced at least once, which is
what the Diffuse Indirect pass shows; light straight from the emitters is
Diffuse Direct and is left out.
"""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from .errors import InputError
from .lights import around_normals
from .rays import RayService
from .scene import Scene

MAX_BOUNCES = 64


@dataclasses.dataclass
class VPLSet:
    positions: np.ndarray  # (n, 3) float64
    normals: np.ndarray    # (n, 3) float32, unit, on the side the light came from
    power: np.ndarray      # (n, 3) float32, flux times albedo (W)
    bounce: np.ndarray     # (n,) uint8, 0 for a first hit from an emitter
    paths: int             # light paths traced

    def __len__(self) -> int:
        return len(self.power)


class Emitters:
    """Every light and emissive triangle, sampled in proportion to its flux."""

    def __init__(self, scene: Scene):
        lo, hi = scene.bounds
        self.center, self.radius = 0.5 * (lo + hi), max(0.5 * float(np.linalg.norm(hi - lo)), 1e-30)
        self.lights = [l for l in scene.lights if l.power_weight() > 0]
        flux = [l.flux(self.radius) for l in self.lights]
        self.tri = None
        if scene.emission is not None:
            tri_flux = 2 * np.pi * scene.areas[:, None] * scene.emission  # both sides
            keep = np.flatnonzero(tri_flux.sum(axis=1) > 0)
            self.tri, self.tri_flux = keep, tri_flux[keep]
            w = self.tri_flux.sum(axis=1)
            self.tri_cdf = np.cumsum(w) / w.sum()
            flux.append(self.tri_flux.sum(axis=0))
        self.flux = np.array(flux, dtype=np.float64).reshape(-1, 3)
        w = self.flux.sum(axis=1)
        if not w.sum() > 0:
            raise InputError("every light of the scene has zero power: give one a power above 0")
        self.prob = w / w.sum()
        self.scene = scene

    def sample(self, count: int, rng: np.random.Generator):
        """Origins, directions, and RGB flux per path for one path each (the
        caller divides by the number of paths)."""
        which = rng.choice(len(self.prob), size=count, p=self.prob)
        o = np.empty((count, 3))
        d = np.empty((count, 3))
        flux = np.empty((count, 3))
        for k in range(len(self.prob)):
            idx = np.flatnonzero(which == k)
            if len(idx) == 0:
                continue
            if k < len(self.lights):
                ok, dk, wk = self.lights[k].sample(len(idx), rng, self.center, self.radius)
                fk = np.outer(wk, self.flux[k])
            else:
                ok, dk, fk = self._sample_triangles(len(idx), rng)
            o[idx], d[idx], flux[idx] = ok, dk, fk / self.prob[k]
        return o, d, flux

    def _sample_triangles(self, count: int, rng: np.random.Generator):
        pick = np.minimum(np.searchsorted(self.tri_cdf, rng.random(count), side="right"), len(self.tri) - 1)
        tri = self.tri[pick]
        su, v = np.sqrt(rng.random(count)), rng.random(count)
        b1, b2 = su * (1 - v), su * v  # uniform on the triangle
        p = self.scene.surface_points(tri, b1, b2)
        n = self.scene.face_normals[tri] * np.where(rng.random(count) < 0.5, 1.0, -1.0)[:, None]
        u1, u2 = rng.random(count), rng.random(count)
        d = around_normals(n, np.sqrt(1.0 - u1), 2 * np.pi * u2)
        w = self.tri_flux[pick].sum(axis=1)
        total = self.tri_flux.sum(axis=1).sum()
        # flux of the chosen triangle over its probability, per colour
        f = self.tri_flux[pick] / (w / total)[:, None]
        return p + n * self.scene.ray_eps, d, f


def trace_vpls(scene: Scene, rays: RayService, count: int, seed: int = 0, progress=None) -> VPLSet:
    """At least count VPLs (whole paths are kept, so slightly more), or fewer
    when the scene reflects too little light to make them (then a warning)."""
    if count < 1:
        raise InputError(f"--vpls must be at least 1, got {count}")
    rng = np.random.default_rng(seed)
    emitters = Emitters(scene)
    eps = scene.ray_eps
    chunks: list[tuple] = []
    # A small first batch measures VPLs per path; later batches aim at the rest.
    made, paths, batch = 0, 0, min(max(count // 8, 1024), 1 << 16)
    max_paths = 64 * count + 65536
    while made < count and paths < max_paths:
        o, d, flux = emitters.sample(batch, rng)
        paths += batch
        for bounce in range(MAX_BOUNCES):
            prim, t, u, v = rays.intersect(o, d)
            hit = prim >= 0
            if not hit.any():
                break
            prim, u, v = prim[hit], u[hit].astype(np.float64), v[hit].astype(np.float64)
            d, flux = d[hit], flux[hit]
            p = scene.surface_points(prim, u, v)
            ng = scene.face_normals[prim]
            ns = scene.shading_normals(prim, u, v)
            # Both normals face the side the light arrives from.
            ng = np.where((np.einsum("ij,ij->i", ng, d) > 0)[:, None], -ng, ng)
            ns = np.where((np.einsum("ij,ij->i", ns, ng) < 0)[:, None], -ns, ns)
            rho = scene.albedo_at(prim, u, v).astype(np.float64)  # textures looked up by UV
            reflected = flux * rho
            lit = reflected.sum(axis=1) > 0
            chunks.append((p[lit], ns[lit].astype(np.float32), reflected[lit].astype(np.float32),
                           np.full(int(lit.sum()), min(bounce, 255), np.uint8)))
            made += int(lit.sum())
            # Russian roulette on the largest albedo channel.
            q = rho.max(axis=1)
            alive = rng.random(len(q)) < q
            if not alive.any():
                break
            ns, ng, p = ns[alive], ng[alive], p[alive]
            flux = reflected[alive] / q[alive, None]
            u1, u2 = rng.random(len(ns)), rng.random(len(ns))
            d = around_normals(ns, np.sqrt(1.0 - u1), 2 * np.pi * u2)
            # A direction below the true surface (possible with shading normals) ends the path.
            up = np.einsum("ij,ij->i", d, ng) > 0
            d, flux, p, ng = d[up], flux[up], p[up], ng[up]
            o = p + ng * eps
        if progress:
            progress("tracing VPLs", min(made / count, 1.0))
        if made == 0 and paths >= 8 * batch:
            break
        if made:
            per_path = made / paths
            batch = int(min(max((count - made) / per_path, 256), 1 << 18))
    if made < count:
        warnings.warn(f"the scene reflects too little light for {count} VPLs: made {made} from {paths} light paths"
                      + (" (is every albedo 0?)" if made == 0 else ""), stacklevel=2)
    if made == 0:
        return VPLSet(np.zeros((0, 3)), np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32),
                      np.zeros(0, np.uint8), paths)
    pos, nrm, pw, bn = (np.concatenate([c[k] for c in chunks]) for k in range(4))
    pw = (pw / paths).astype(np.float32)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return VPLSet(pos, nrm.astype(np.float32), pw, bn, paths)
