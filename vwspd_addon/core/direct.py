"""Direct light from the scene's lamps, in the convention of Cycles' Diffuse
Direct pass (irradiance / pi, no albedo): the light that the first-bounce
VPLs receive, computed straight from the emitter model of core/lights.py.
The bake does not use it; it exists to check that model against Cycles,
light kind by light kind."""
from __future__ import annotations

import math

import numpy as np

from .lights import Light
from .rays import RayService


def _visible(rays: RayService, p, n, x, eps):
    d = x - p
    dist = np.linalg.norm(d, axis=1)
    w = d / dist[:, None]
    occl = rays.occluded(p + n * eps, w, np.maximum(dist - 2 * eps, 0))
    return w, dist, occl == 0


def direct_pass(lights: list[Light], rays: RayService, points: np.ndarray, normals: np.ndarray, ray_eps: float,
                area_samples: int = 256, seed: int = 0, scene=None) -> np.ndarray:
    """(m, 3) Diffuse Direct values at the points (normals facing the lit
    side); with a scene, its emissive triangles too (radiance on both sides)."""
    p = np.asarray(points, np.float64)
    n = np.asarray(normals, np.float64)
    out = np.zeros((len(p), 3))
    rng = np.random.default_rng(seed)
    if scene is not None and scene.emission is not None:
        out += _emissive(scene, rays, p, n, ray_eps, area_samples, rng)
    for light in lights:
        light.validate()
        colour = np.asarray(light.color, np.float64)
        if light.kind == "SUN":
            to_light = -light.axis
            cos_p = np.maximum(n @ to_light, 0)
            _, _, vis = _visible(rays, p, n, p + to_light * 1e6 * max(1.0, float(np.abs(p).max())), ray_eps)
            out += (light.power * cos_p * vis / math.pi)[:, None] * colour
            continue
        if light.kind in ("POINT", "SPOT"):
            x = np.broadcast_to(light.origin, p.shape)
            w, dist, vis = _visible(rays, p, n, x, ray_eps)
            intensity = np.full(len(p), light.power / (4 * math.pi))
            if light.kind == "SPOT":
                cos_a = -(w @ light.axis)
                cos_half = math.cos(0.5 * light.spot_size)
                smooth = (1 - cos_half) * light.spot_blend
                inside = cos_a > cos_half
                if smooth > 0:
                    t = np.clip((cos_a - cos_half) / smooth, 0, 1)
                    intensity = intensity * np.where(inside, t * t * (3 - 2 * t), 0)
                else:
                    intensity = intensity * inside
            cos_p = np.maximum(np.einsum("ij,ij->i", n, w), 0)
            out += (intensity * cos_p * vis / (math.pi * dist**2))[:, None] * colour
            continue
        # AREA: radiance P / (pi A) over the shape, integrated by stratified sampling.
        local = light._area_points(rng, area_samples)
        world = local @ light.matrix[:3, :3].T + light.origin
        sx = light.size
        sy = light.size if light.shape in ("SQUARE", "DISK") else light.size_y
        scale = np.linalg.norm(light.matrix[:3, :2], axis=0)
        area = sx * sy * scale[0] * scale[1] * (math.pi / 4 if light.shape in ("DISK", "ELLIPSE") else 1.0)
        radiance = light.power / (math.pi * area)
        acc = np.zeros(len(p))
        for x in world:
            w, dist, vis = _visible(rays, p, n, np.broadcast_to(x, p.shape), ray_eps)
            cos_p = np.maximum(np.einsum("ij,ij->i", n, w), 0)
            cos_l = np.maximum(-(w @ light.axis), 0)
            acc += cos_p * cos_l * vis / dist**2
        out += (radiance * area / area_samples * acc / math.pi)[:, None] * colour
    return out


def _emissive(scene, rays, p, n, eps, samples, rng):
    """Emissive triangles, sampled by area: E = sum L |cos_l| cos_p / d^2 A / N."""
    tri = np.flatnonzero(scene.emission.sum(axis=1) > 0)
    area = scene.areas[tri]
    pick = tri[np.minimum(np.searchsorted(np.cumsum(area) / area.sum(), rng.random(samples)), len(tri) - 1)]
    su, v = np.sqrt(rng.random(samples)), rng.random(samples)
    xs = scene.surface_points(pick, su * (1 - v), su * v)
    ng = scene.face_normals[pick]
    acc = np.zeros((len(p), 3))
    for x, nl, k in zip(xs, ng, pick):
        w, dist, vis = _visible(rays, p, n, np.broadcast_to(x, p.shape), eps)
        cos_p = np.maximum(np.einsum("ij,ij->i", n, w), 0)
        cos_l = np.abs(w @ nl)
        acc += ((cos_p * cos_l * vis / dist**2)[:, None]) * scene.emission[k]
    return acc * area.sum() / samples / math.pi
