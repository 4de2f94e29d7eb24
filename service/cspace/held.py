"""Held objects as the protocol gives them (``attached/<id>``): parsed, covered by spheres, and
put back into the world where the arm lets go.

The geometry is an obstacle's (``cspace.obstacles``) in the frame of the link that holds it. A
held object must be bounded and rigid: boxes, spheres, capsules and point sets (one sphere a
point). A plane has no outside to hold and a voxel map is the world's frame, so both are refused.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from neuroplan.service.cspace.obstacles import parse_obstacle
from neuroplan.service.planning.errors import InvalidObstacle
from neuroplan.service.robot.attached import Attached
from neuroplan.service.robot.geometry import Capsule, quat_matrix
from neuroplan.service.robot.spheres import shape_spheres

HELD_SHAPES = ("box", "sphere", "capsule", "points")
MAX_HELD_POINTS = 512  # one sphere a point rides on the chain: every cell test pays for them
BOX_SPLIT = 2  # sub-boxes across a held box's shortest side: spheres standing less proud of it


def parse_attached(oid: str, msg: object, max_points: int = MAX_HELD_POINTS) -> Attached:
    """Validate an ``attached/<id>`` PUT: ``link``, optional ``allowed_contacts`` (links) and
    the obstacle's fields in that link's frame. Which links exist is the planner's to check."""
    if not isinstance(msg, dict):
        raise InvalidObstacle("attached", f"expected a JSON object, got {type(msg).__name__}")
    body = dict(msg)
    link = body.pop("link", None)
    if not isinstance(link, str) or not link:
        raise InvalidObstacle("link", "missing; the name of the link that holds the object")
    allowed = body.pop("allowed_contacts", [])
    if not isinstance(allowed, list) or not all(isinstance(x, str) for x in allowed):
        raise InvalidObstacle("allowed_contacts", "expected a list of link names")
    if body.get("shape") in ("plane", "voxels"):
        raise InvalidObstacle(
            "shape", f"a held object is one of {', '.join(HELD_SHAPES)}, not a {body['shape']}"
        )
    obstacle = parse_obstacle(body, max_points)
    centres, radii = covering(obstacle.message)
    return Attached(oid, link, obstacle.message, centres, radii, tuple(dict.fromkeys(allowed)))


def covering(m: dict) -> tuple[np.ndarray, np.ndarray]:
    """Spheres containing the whole object (centres in its message's frame, radii)."""
    if m["shape"] == "sphere":
        spheres = [(np.asarray(m["center"]), m["radius"])]
    elif m["shape"] == "points":
        spheres = [(np.asarray(p), m["radius"]) for p in m["points"]]
    elif m["shape"] == "box":
        half = np.asarray(m["half_extents"])
        split = np.maximum(1, np.ceil(BOX_SPLIT * half / half.min()).astype(int))
        R, c = quat_matrix(m["quat"]), np.asarray(m["center"])
        sub = 2 * half / split
        spheres = [
            (R @ centre + c, r)
            for centre, r in (
                (-half + (np.array(idx) + 0.5) * sub, float(np.linalg.norm(sub) / 2))
                for idx in np.ndindex(*split)
            )
        ]
    else:  # capsule: spheres along its axis
        p0, p1 = np.asarray(m["p0"]), np.asarray(m["p1"])
        length = float(np.linalg.norm(p1 - p0))
        if length < 1e-9:
            spheres = [(p0, m["radius"])]
        else:
            R = _rotation_from_z((p1 - p0) / length)
            local = shape_spheres(Capsule(m["radius"], length))
            spheres = [(R @ centre + (p0 + p1) / 2, r) for centre, r in local]
    centres = np.array([c for c, _ in spheres], dtype=float).reshape(-1, 3)
    return centres, np.array([float(r) for _, r in spheres])


def placed(held: Attached, link_pose: np.ndarray) -> dict:
    """The held object's obstacle message in the world frame, its link at ``link_pose``."""
    R, t = link_pose[:3, :3], link_pose[:3, 3]
    m = dict(held.message)

    def point(p) -> list[float]:
        return (R @ np.asarray(p) + t).tolist()

    if m["shape"] in ("box", "sphere"):
        m["center"] = point(m["center"])
    if m["shape"] == "box":
        m["quat"] = Rotation.from_matrix(R @ quat_matrix(m["quat"])).as_quat().tolist()
    elif m["shape"] == "capsule":
        m["p0"], m["p1"] = point(m["p0"]), point(m["p1"])
    elif m["shape"] == "points":
        m["points"] = (np.asarray(m["points"]) @ R.T + t).tolist()
    return m


def _rotation_from_z(z: np.ndarray) -> np.ndarray:
    """A rotation taking the z axis onto the unit vector z."""
    rot, _ = Rotation.align_vectors([z], [[0.0, 0.0, 1.0]])
    return rot.as_matrix()
