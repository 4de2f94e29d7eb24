"""Obstacles of the world, as the wire protocol describes them (the README's protocol section).

Parsing validates everything a message can get wrong and names the field, so that a bad message
is rejected before it can touch the planner's state.
"""

from __future__ import annotations

import base64
import binascii
import difflib
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from neuroplan.service.planning.errors import InvalidObstacle
from neuroplan.service.robot.geometry import quat_matrix

SDF_BLOCK = 2_000_000  # point-sphere distances computed at once (memory, not speed)
TREE_FROM = 64  # spheres of one radius from which a k-d tree answers distances
BIN_FROM = 256  # points from which a cloud is rasterized through its distance field
# a distance field's voxels: its transform's time grows with them, so coarser voxels beyond
MAX_FIELD_VOXELS = 1 << 18
MIN_VOXEL = 0.005  # metres
MAX_VOXEL_GRID = 1 << 24  # voxels a ``voxels`` obstacle's grid may span

SHAPES = ("box", "sphere", "capsule", "plane", "points", "voxels")
SHAPE_FIELDS = {
    "box": {"center", "half_extents", "quat"},
    "sphere": {"center", "radius"},
    "capsule": {"p0", "p1", "radius"},
    "plane": {"point", "normal"},
    "points": {"points", "points_f32", "radius"},
    "voxels": {"origin", "resolution", "dims", "occupancy"},
}

# Primitive codes shared with kernels/occupancy.py (one row of PRIMITIVE_WIDTH floats each).
PRIM_SPHERE, PRIM_CAPSULE, PRIM_BOX, PRIM_PLANE, PRIM_FIELD = 1, 2, 3, 4, 5
PRIMITIVE_WIDTH = 16
DEFAULT_MAX_POINTS = 20_000
# Metres. An arm's world is a room, not the solar system: larger values are typos or garbage
# (and squared distances would overflow the rasterizer's floats).
MAX_COORDINATE = 1000.0


def _vector(msg: dict, key: str, n: int = 3) -> np.ndarray:
    if key not in msg:
        raise InvalidObstacle(key, "missing")
    value = msg[key]
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise InvalidObstacle(key, f"expected a list of {n} numbers")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InvalidObstacle(key, f"expected numbers, got {type(v).__name__}")
        if not math.isfinite(v):
            raise InvalidObstacle(key, "values must be finite")
        if abs(v) > MAX_COORDINATE:
            raise InvalidObstacle(key, f"|value| must be at most {MAX_COORDINATE:g} m")
        out.append(float(v))
    return np.array(out)


def _positive(msg: dict, key: str) -> float:
    if key not in msg:
        raise InvalidObstacle(key, "missing")
    v = msg[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InvalidObstacle(key, "expected a finite number")
    if v <= 0:
        raise InvalidObstacle(key, "must be > 0")
    if v > MAX_COORDINATE:
        raise InvalidObstacle(key, f"must be at most {MAX_COORDINATE:g} m")
    return float(v)


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: its wire form and the primitives the rasterizer tests."""

    shape: str
    message: dict
    primitives: np.ndarray  # (P, PRIMITIVE_WIDTH)
    # what the rasterizer tests instead, when cheaper and never nearer than the primitives (a
    # cloud's distance field) and the values it indexes; None: the primitives themselves
    coarse: np.ndarray | None = None
    field: np.ndarray | None = None

    def to_message(self) -> dict:
        return dict(self.message)

    @cached_property
    def distance(self) -> Callable[[np.ndarray], np.ndarray]:
        """The primitives' signed distance as a function of points (``distance_function``),
        built once: every check of every plan in this world asks it."""
        return distance_function(self.primitives)

    def within(self, points: np.ndarray, limits: np.ndarray) -> np.ndarray:
        """Whether each of the points (n, 3) lies within its limit (n,) of the obstacle
        (its signed distance at most that)."""
        if isinstance(self.distance, CloudDistance):
            return self.distance.within(points, limits)
        return self.distance(points) <= limits

    @property
    def raster_primitives(self) -> np.ndarray:
        return self.primitives if self.coarse is None else self.coarse


def _row(code: int, *values: float) -> np.ndarray:
    row = np.zeros(PRIMITIVE_WIDTH)
    row[0] = code
    row[1 : 1 + len(values)] = values
    return row


def parse_obstacle(msg: object, max_points: int = DEFAULT_MAX_POINTS) -> Obstacle:
    """Validate one obstacle message and build its primitives."""
    if not isinstance(msg, dict):
        raise InvalidObstacle("obstacle", f"expected a JSON object, got {type(msg).__name__}")
    shape = msg.get("shape")
    if "shape" not in msg:
        raise InvalidObstacle("shape", f"missing; expected one of {', '.join(SHAPES)}")
    if shape not in SHAPES:
        raise InvalidObstacle(
            "shape",
            f"unknown shape {shape!r}{_did_you_mean(shape, SHAPES)}; expected one of "
            f"{', '.join(SHAPES)}",
        )
    # A typo makes a field unknown and another missing: the unknown one is named first.
    unknown = sorted(set(msg) - SHAPE_FIELDS[shape] - {"shape"})
    if unknown:
        hint = _did_you_mean(unknown[0], SHAPE_FIELDS[shape])
        raise InvalidObstacle(unknown[0], f"unknown field for a {shape}{hint}")
    if shape == "box":
        centre = _vector(msg, "center")
        half = _vector(msg, "half_extents")
        if np.any(half <= 0):
            raise InvalidObstacle("half_extents", "every half extent must be > 0")
        quat = _vector(msg, "quat", 4) if "quat" in msg else np.array([0.0, 0.0, 0.0, 1.0])
        norm = np.linalg.norm(quat)
        if norm < 1e-9:
            raise InvalidObstacle("quat", "zero quaternion")
        quat = quat / norm
        R = quat_matrix(quat)
        clean = {
            "shape": "box",
            "center": centre.tolist(),
            "half_extents": half.tolist(),
            "quat": quat.tolist(),
        }
        prims = _row(PRIM_BOX, *centre, *R.ravel(), *half)[None]
    elif shape == "sphere":
        centre = _vector(msg, "center")
        r = _positive(msg, "radius")
        clean = {"shape": "sphere", "center": centre.tolist(), "radius": r}
        prims = _row(PRIM_SPHERE, *centre, r)[None]
    elif shape == "capsule":
        p0, p1 = _vector(msg, "p0"), _vector(msg, "p1")
        r = _positive(msg, "radius")
        clean = {"shape": "capsule", "p0": p0.tolist(), "p1": p1.tolist(), "radius": r}
        prims = _row(PRIM_CAPSULE, *p0, *p1, r)[None]
    elif shape == "plane":
        point = _vector(msg, "point")
        normal = _vector(msg, "normal")
        norm = np.linalg.norm(normal)
        if norm < 1e-9:
            raise InvalidObstacle("normal", "zero normal")
        normal = normal / norm
        clean = {"shape": "plane", "point": point.tolist(), "normal": normal.tolist()}
        prims = _row(PRIM_PLANE, *point, *normal)[None]
    elif shape == "voxels":
        return _voxels(msg, max_points)
    else:  # points
        r = _positive(msg, "radius")
        arr = _cloud(msg, max_points)
        clean = {"shape": "points", "points": arr.tolist(), "radius": r}
        field = distance_field(arr, r, r / 2)
        return Obstacle(shape, clean, _spheres(arr, r), *(field or ()))
    return Obstacle(shape, clean, prims)


def _spheres(centres: np.ndarray, radius: float) -> np.ndarray:
    prims = np.zeros((len(centres), PRIMITIVE_WIDTH))
    prims[:, 0] = PRIM_SPHERE
    prims[:, 1:4] = centres
    prims[:, 4] = radius
    return prims


def _cloud(msg: dict, max_points: int) -> np.ndarray:
    """A cloud's points: ``points`` as a JSON list, or ``points_f32`` as base64 of
    little-endian float32 x, y, z (what a depth camera's driver hands over, a sixth the size)."""
    if ("points" in msg) == ("points_f32" in msg):
        raise InvalidObstacle("points", "give either points or points_f32")
    if "points_f32" in msg:
        try:
            raw = base64.b64decode(msg["points_f32"], validate=True)
        except (TypeError, ValueError, binascii.Error):
            raise InvalidObstacle("points_f32", "expected base64 text") from None
        if not raw or len(raw) % 12:
            raise InvalidObstacle(
                "points_f32", f"{len(raw)} bytes: expected 12 (x, y, z float32) a point"
            )
        arr = np.frombuffer(raw, dtype="<f4").reshape(-1, 3).astype(float)
        where = "points_f32"
    else:
        pts = msg["points"]
        if not isinstance(pts, list) or not pts:
            raise InvalidObstacle("points", "expected a non-empty list of [x, y, z]")
        if len(pts) > max_points:
            raise InvalidObstacle("points", f"{len(pts)} points exceed the limit of {max_points}")
        arr = np.empty((len(pts), 3))
        for i, p in enumerate(pts):
            arr[i] = _vector({f"points[{i}]": p}, f"points[{i}]")
        where = "points"
    if len(arr) > max_points:
        raise InvalidObstacle(where, f"{len(arr)} points exceed the limit of {max_points}")
    bad = ~np.all(np.isfinite(arr) & (np.abs(arr) <= MAX_COORDINATE), axis=1)
    if bad.any():
        raise InvalidObstacle(
            f"{where}[{int(np.argmax(bad))}]",
            f"values must be finite, at most {MAX_COORDINATE:g} m",
        )
    return arr


def _voxels(msg: dict, max_points: int) -> Obstacle:
    """An occupancy grid slice (an octomap or nvblox layer): ``origin`` (the corner of voxel
    [0, 0, 0]), ``resolution`` (metres a voxel), ``dims`` and ``occupancy`` (base64 of
    numpy.packbits over the dims, C order, as the ``cspace`` query packs its cells). Each
    occupied voxel is covered by the sphere around its cube."""
    origin = _vector(msg, "origin")
    resolution = _positive(msg, "resolution")
    dims = msg.get("dims")
    if (
        not isinstance(dims, list)
        or len(dims) != 3
        or not all(isinstance(d, int) and not isinstance(d, bool) and d > 0 for d in dims)
    ):
        raise InvalidObstacle("dims", "expected three positive integers")
    if math.prod(dims) > MAX_VOXEL_GRID:
        raise InvalidObstacle("dims", f"{math.prod(dims)} voxels exceed {MAX_VOXEL_GRID}")
    try:
        raw = base64.b64decode(msg.get("occupancy", ""), validate=True)
    except (TypeError, ValueError, binascii.Error):
        raise InvalidObstacle("occupancy", "expected base64 of packed bits") from None
    n = math.prod(dims)
    if len(raw) != -(-n // 8):
        raise InvalidObstacle(
            "occupancy", f"{len(raw)} bytes for {n} voxels: expected {-(-n // 8)}"
        )
    cells = np.unpackbits(np.frombuffer(raw, dtype=np.uint8))[:n].reshape(dims)
    occupied = np.argwhere(cells)
    if len(occupied) > max_points:
        raise InvalidObstacle(
            "occupancy", f"{len(occupied)} occupied voxels exceed the limit of {max_points}"
        )
    centres = origin + (occupied + 0.5) * resolution
    radius = resolution * math.sqrt(3) / 2
    clean = {
        "shape": "voxels",
        "origin": origin.tolist(),
        "resolution": resolution,
        "dims": list(dims),
        "occupancy": base64.b64encode(raw).decode(),
    }
    field = distance_field(centres, radius, resolution)
    return Obstacle("voxels", clean, _spheres(centres, radius), *(field or ()))


def distance_field(
    centres: np.ndarray, radius: float, edge: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """A cloud of balls (``radius`` about ``centres``) as one distance-field primitive and its
    values, or None for clouds too small to gain: the balls' centres binned into voxels of
    ``edge`` (wider where the cloud's box would need more than MAX_FIELD_VOXELS), and per voxel
    the Euclidean distance to the nearest occupied one. The kernel turns that into a lower
    bound of the distance to the balls (kernels/occupancy.py), so the cells stay conservative,
    with one look-up a test however many points the cloud has; the bound loses at most about
    two voxel diagonals against the exact distance, which is why a cloud's voxels are half
    its radius where the budget allows."""
    if len(centres) < BIN_FROM:
        return None
    from scipy import ndimage

    edge = max(edge, MIN_VOXEL)
    lower = centres.min(axis=0) - edge / 2
    while True:
        dims = np.floor((centres.max(axis=0) - lower) / edge).astype(np.int64) + 1
        if np.prod(dims) <= MAX_FIELD_VOXELS:
            break
        edge *= 1.25
    index = np.minimum(np.floor((centres - lower) / edge).astype(np.int64), dims - 1)
    occupied = np.zeros(dims, dtype=bool)
    occupied[tuple(index.T)] = True
    values = ndimage.distance_transform_edt(~occupied, sampling=edge)
    offset = np.linalg.norm(centres - (lower + (index + 0.5) * edge), axis=1).max()
    row = np.zeros((1, PRIMITIVE_WIDTH))
    row[0, :11] = [PRIM_FIELD, *lower, edge, *dims, radius + offset + 1e-9, 0, radius]
    return row, values.reshape(-1)


def _did_you_mean(word, known) -> str:
    """``protocol.did_you_mean``'s twin: the planning library imports nothing of clients."""
    close = difflib.get_close_matches(str(word), sorted(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def primitive_sdf(prims: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Signed distance from points p (..., 3) to the union of primitives (NumPy reference)."""
    p = np.asarray(p, dtype=float)
    prims = np.asarray(prims, dtype=float).reshape(-1, PRIMITIVE_WIDTH)
    spheres = prims[:, 0] == PRIM_SPHERE
    best = _spheres_sdf(prims[spheres, 1:4], prims[spheres, 4], p)
    for row in prims[~spheres]:
        code = int(row[0])
        if code == PRIM_CAPSULE:
            a, b, r = row[1:4], row[4:7], row[7]
            ba = b - a
            denom = float(ba @ ba)
            h = np.zeros(p.shape[:-1]) if denom == 0 else np.clip(((p - a) @ ba) / denom, 0, 1)
            d = np.linalg.norm(p - a - h[..., None] * ba, axis=-1) - r
        elif code == PRIM_BOX:
            R = row[4:13].reshape(3, 3)
            q = (p - row[1:4]) @ R
            e = np.abs(q) - row[13:16]
            d = np.linalg.norm(np.maximum(e, 0), axis=-1) + np.minimum(e.max(axis=-1), 0)
        elif code == PRIM_PLANE:
            d = (p - row[1:4]) @ row[4:7]
        else:
            raise ValueError(f"no NumPy distance for primitive code {code}")
        best = np.minimum(best, d)
    return best


def _spheres_sdf(centres: np.ndarray, radii: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The union of spheres' signed distance at points p (..., 3), spheres taken a block at a
    time (a point cloud's thousands in one array operation, not a Python loop per point)."""
    flat = p.reshape(-1, 3)
    best = np.full(len(flat), np.inf)
    block = max(1, SDF_BLOCK // max(len(flat), 1))
    for k in range(0, len(radii), block):
        c, r = centres[k : k + block], radii[k : k + block]
        d = np.linalg.norm(flat[:, None, :] - c[None], axis=-1) - r[None]
        best = np.minimum(best, d.min(axis=1))
    return best.reshape(p.shape[:-1])


def distance_function(prims: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """The union's signed distance as a function of points (..., 3); for a point cloud (many
    spheres of one radius) through a k-d tree built once (``CloudDistance``), so a query costs
    a logarithm of the points, not their number."""
    prims = np.asarray(prims, dtype=float).reshape(-1, PRIMITIVE_WIDTH)
    cloud = (
        len(prims) >= TREE_FROM and np.all(prims[:, 0] == PRIM_SPHERE) and np.ptp(prims[:, 4]) == 0
    )
    if not cloud:
        return lambda p: primitive_sdf(prims, p)
    return CloudDistance(prims[:, 1:4], float(prims[0, 4]))


class CloudDistance:
    """Distances to balls of one radius about many centres, through a k-d tree."""

    def __init__(self, centres: np.ndarray, radius: float):
        from scipy.spatial import cKDTree

        self.tree, self.radius = cKDTree(centres), radius

    def __call__(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        nearest, _ = self.tree.query(p.reshape(-1, 3))
        return (nearest - self.radius).reshape(p.shape[:-1])

    def within(self, p: np.ndarray, limits: np.ndarray) -> np.ndarray:
        """Whether each of the points (n, 3) lies within its limit (n,) of the balls: a search
        that stops at the largest limit, on every core."""
        bound = float(np.max(limits, initial=0.0)) + self.radius
        nearest, _ = self.tree.query(p, distance_upper_bound=bound * (1 + 1e-12), workers=-1)
        return nearest - self.radius <= limits
