"""Spheres that cover a link's collision geometry, the collision model the rasterizer uses.

Covering is exact before the margin: every point of the primitive, or of a mesh's convex hull
(what PyBullet collides with), lies inside some sphere of the set (proved per shape below and
checked by sampling in the tests). Mesh coverings are cached on disk by file content. The
margin then adds a clearance the planner keeps from obstacles.
"""

from __future__ import annotations

import hashlib
import itertools
import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuroplan.service.robot.geometry import Box, Capsule, Collision, Cylinder, Mesh, Sphere

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LinkSphere:
    link: str
    center: np.ndarray  # in the link's frame
    radius: float


def _axis_spheres(radius: float, length: float, caps: bool) -> list[tuple[np.ndarray, float]]:
    """Centres on the z axis, spaced s apart: each sphere of radius sqrt(r^2 + (s/2)^2) contains
    the whole slab of the cylinder within s/2 of its centre, so together they cover it."""
    n = max(1, math.ceil(length / radius))
    s = length / n
    R = math.sqrt(radius**2 + (s / 2) ** 2)
    out = [(np.array([0.0, 0.0, -length / 2 + (k + 0.5) * s]), R) for k in range(n)]
    if caps:
        out += [(np.array([0.0, 0.0, z]), radius) for z in (-length / 2, length / 2)]
    return out


def _box_spheres(size: tuple[float, float, float]) -> list[tuple[np.ndarray, float]]:
    """Split the box into near-cubic sub-boxes, one circumscribed sphere each."""
    size_arr = np.asarray(size, dtype=float)
    edge = max(size_arr.min(), 1e-6)
    counts = np.maximum(1, np.ceil(size_arr / edge).astype(int))
    sub = size_arr / counts
    R = float(np.linalg.norm(sub) / 2)
    out = []
    for idx in np.ndindex(*counts):
        centre = -size_arr / 2 + (np.array(idx) + 0.5) * sub
        out.append((centre, R))
    return out


def shape_spheres(shape) -> list[tuple[np.ndarray, float]]:
    if isinstance(shape, Sphere):
        return [(np.zeros(3), shape.radius)]
    if isinstance(shape, Cylinder):
        return _axis_spheres(shape.radius, shape.length, caps=False)
    if isinstance(shape, Capsule):
        return _axis_spheres(shape.radius, shape.length, caps=True)
    if isinstance(shape, Box):
        return _box_spheres(shape.size)
    if isinstance(shape, Mesh):
        cover = mesh_covering(shape)
        return list(zip(cover.centres, cover.radii.tolist(), strict=True))
    raise TypeError(f"no sphere covering for {shape!r}")


def cover_collisions(collisions: list[Collision], margin: float) -> list[LinkSphere]:
    """Spheres covering every collision primitive, each grown by ``margin`` metres."""
    if margin < 0:
        raise ValueError("margin must be >= 0")
    spheres = []
    for col in collisions:
        try:
            covering = shape_spheres(col.shape)
        except ValueError as exc:
            raise ValueError(f"link {col.link!r} collision: {exc}") from None
        for centre, radius in covering:
            c = col.origin[:3, :3] @ centre + col.origin[:3, 3]
            spheres.append(LinkSphere(col.link, c, radius + margin))
    return spheres


# Mesh coverings ------------------------------------------------------------------------------

COVERING_VERSION = 2  # bumped when the covering changes: older cached coverings are then ignored


def cache_dir() -> Path:
    """Where coverings are kept between runs: ``$NEUROPLAN_CACHE_DIR``, else the user cache."""
    env = os.environ.get("NEUROPLAN_CACHE_DIR")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return (base if env else base / "neuroplan") / "coverings"


@dataclass(frozen=True)
class MeshCovering:
    centres: np.ndarray  # (n, 3) in the mesh's frame
    radii: np.ndarray  # (n,)
    tightness: float  # volume covered by the spheres / volume of the convex hull
    cached: bool


def _hull(mesh: Mesh):
    import trimesh

    try:
        loaded = trimesh.load(mesh.path, force="mesh")
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise ValueError(f"mesh {mesh.path!r} cannot be read: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh) or loaded.vertices.shape[0] < 4:
        raise ValueError(f"mesh {mesh.path!r} has fewer than 4 vertices")
    loaded.apply_scale(np.asarray(mesh.scale, dtype=float))
    return loaded.convex_hull


def _enclosing_centre(points: np.ndarray, iterations: int = 1000) -> np.ndarray:
    """Nearly the centre of the smallest ball around the points (Badoiu and Clarkson: step
    towards the farthest point by 1/(i+1)); any centre gives an enclosing ball once its
    radius is the farthest point's distance, this one a smaller ball than the box's centre."""
    c = (points.min(axis=0) + points.max(axis=0)) / 2
    for i in range(1, iterations + 1):
        far = points[int(np.argmax(np.linalg.norm(points - c, axis=1)))]
        c = c + (far - c) / (i + 1)
    return c


def _slab_spheres(hull) -> list[tuple[np.ndarray, float]]:
    """Slabs across the hull's longest principal axis, each as wide as half the cross-section:
    a slab of a convex hull is convex, so a ball around the slab's vertices (those of the hull
    inside it and where its edges cross the two cut planes) contains all of it; the nearly
    smallest such ball, which stands less proud of the link than one about the slab's box."""
    v = hull.vertices
    centre = v.mean(axis=0)
    _, _, axes = np.linalg.svd(v - centre, full_matrices=False)
    proj = (v - centre) @ axes.T
    lo, hi = proj.min(axis=0), proj.max(axis=0)
    length, half_section = hi[0] - lo[0], max(hi[1] - lo[1], hi[2] - lo[2]) / 2
    n = max(1, math.ceil(length / max(half_section, 1e-6)))
    cuts = lo[0] + np.linspace(0.0, length, n + 1)
    t = proj[:, 0]
    edges = hull.edges_unique
    ta, tb = t[edges[:, 0]], t[edges[:, 1]]
    out = []
    for a, b in itertools.pairwise(cuts):
        pts = [v[(t >= a) & (t <= b)]]
        for plane in (a, b):  # where the hull's edges cross the slab's faces
            cross = (np.minimum(ta, tb) < plane) & (np.maximum(ta, tb) > plane)
            e = edges[cross]
            w = ((plane - t[e[:, 0]]) / (t[e[:, 1]] - t[e[:, 0]]))[:, None]
            pts.append(v[e[:, 0]] + w * (v[e[:, 1]] - v[e[:, 0]]))
        slab = np.vstack(pts)
        if len(slab) == 0:
            continue
        c = _enclosing_centre(slab)
        out.append((c, float(np.linalg.norm(slab - c, axis=1).max()) + 1e-9))
    return out


def _union_volume(centres: np.ndarray, radii: np.ndarray, samples: int = 40_000) -> float:
    rng = np.random.default_rng(0)
    lo = (centres - radii[:, None]).min(axis=0)
    hi = (centres + radii[:, None]).max(axis=0)
    pts = rng.uniform(lo, hi, (samples, 3))
    inside = np.zeros(samples, dtype=bool)
    for c, r in zip(centres, radii, strict=True):
        inside |= np.linalg.norm(pts - c, axis=1) <= r
    return float(inside.mean() * np.prod(hi - lo))


def mesh_covering(mesh: Mesh) -> MeshCovering:
    """Spheres containing the mesh's convex hull (what PyBullet collides with), from the cache
    when the same file and scale were covered before."""
    digest = hashlib.sha256(Path(mesh.path).read_bytes())
    digest.update(repr((mesh.scale, COVERING_VERSION)).encode())
    cached = cache_dir() / f"{digest.hexdigest()[:32]}.npz"
    if cached.is_file():
        try:
            with np.load(cached) as data:
                return MeshCovering(
                    data["centres"], data["radii"], float(data["tightness"]), cached=True
                )
        except (OSError, KeyError, ValueError):
            log.warning("ignoring unreadable covering cache %s", cached)
    t0 = time.perf_counter()
    hull = _hull(mesh)
    spheres = _slab_spheres(hull)
    centres = np.array([c for c, _ in spheres]).reshape(-1, 3)
    radii = np.array([r for _, r in spheres])
    tightness = _union_volume(centres, radii) / max(float(hull.volume), 1e-12)
    log.info(
        "covered %s with %d spheres (covered / hull volume %.2f) in %.2f s",
        Path(mesh.path).name,
        len(radii),
        tightness,
        time.perf_counter() - t0,
    )
    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_suffix(".tmp.npz")
        np.savez(tmp, centres=centres, radii=radii, tightness=tightness)
        tmp.replace(cached)
    except OSError as exc:
        log.warning("covering not cached (%s): %s", cached, exc)
    return MeshCovering(centres, radii, tightness, cached=False)
