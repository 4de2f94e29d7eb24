"""Robots read from URDF (a tree of links: the planned joints form one chain of it), and their
forward kinematics in NumPy.

The kernels never see a robot by name: everything robot-specific is read here from the URDF and
reduced (``PlanningChain``) to a handful of arrays the Taichi code consumes. Mesh files are
resolved here (relative to the URDF's folder, ``package://`` against it and a search path), so
an unusable robot fails at load time naming the file and element.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from neuroplan.service.robot.geometry import (
    Box,
    Capsule,
    Collision,
    Cylinder,
    Mesh,
    Sphere,
    joint_motion,
    transform,
)

JOINT_KINDS = ("revolute", "continuous", "prismatic", "fixed")


class RobotModelError(ValueError):
    """The URDF cannot be used (names the file or the offending element)."""


def _required(el, name: str, where: str) -> str:
    """An attribute the URDF must give, or an error naming the element."""
    value = None if el is None else el.get(name)
    if value is None:
        raise RobotModelError(f"{where}: missing {name!r}")
    return value


def _number(el, name: str, where: str) -> float:
    text = _required(el, name, where)
    try:
        return float(text)
    except ValueError:
        raise RobotModelError(f"{where}: {name}={text!r} is not a number") from None


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # "revolute", "continuous", "prismatic" or "fixed"
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    velocity: float | None = None  # the URDF's <limit velocity>, rad/s (m/s prismatic)

    @property
    def movable(self) -> bool:
        return self.kind != "fixed"


@dataclass
class Robot:
    """A tree of links: ``joints`` in an order where every parent comes before its children."""

    name: str
    root: str
    joints: list[Joint]
    collisions: list[Collision]
    urdf: str
    links: list[str] = field(default_factory=list)
    path: str | None = None  # the URDF file, when read from one (its meshes live beside it)

    @property
    def movable_joints(self) -> list[Joint]:
        return [j for j in self.joints if j.movable]

    def link_frames(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World pose of every link for values of all movable joints, in ``joints`` order."""
        movable = self.movable_joints
        q = np.asarray(q, dtype=float)
        if q.shape != (len(movable),):
            raise ValueError(f"expected {len(movable)} joint values, got shape {q.shape}")
        values = {j.name: v for j, v in zip(movable, q, strict=True)}
        frames = {self.root: np.eye(4)}
        for j in self.joints:
            T = frames[j.parent] @ j.origin
            if j.movable:
                T = T @ joint_motion(j.kind, j.axis, values[j.name])
            frames[j.child] = T
        return frames


def _floats(text: str | None, n: int, default: float, where: str) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError as exc:
        raise RobotModelError(f"{where}: not numbers: {text!r}") from exc
    if values.shape != (n,):
        raise RobotModelError(f"{where}: expected {n} numbers, got {text!r}")
    return values


def _origin(el: ET.Element | None, where: str) -> np.ndarray:
    if el is None:
        return np.eye(4)
    xyz = _floats(el.get("xyz"), 3, 0.0, f"{where} origin xyz")
    rpy = _floats(el.get("rpy"), 3, 0.0, f"{where} origin rpy")
    return transform(xyz, rpy)


def _mesh_path(filename: str, base: Path | None, search: tuple[Path, ...], where: str) -> str:
    """A mesh reference as a file: relative to the URDF's folder, or ``package://NAME/rest``
    found as NAME/rest or rest under that folder, its parents or a search-path folder."""
    rest = filename
    if filename.startswith("package://"):
        rest = filename[len("package://") :]
    elif filename.startswith("file://"):
        rest = filename[len("file://") :]
    tail = Path(rest)
    roots = []
    if base is not None:
        roots += [base, *base.parents]
    roots += list(search)
    tries = [tail] if tail.is_absolute() else [r / tail for r in roots]
    if filename.startswith("package://") and len(tail.parts) > 1:
        tries += [r / Path(*tail.parts[1:]) for r in roots]
    for t in tries:
        if t.is_file():
            return str(t.resolve())
    looked = ", ".join(str(r) for r in roots) or "nowhere (no URDF folder, no search path)"
    raise RobotModelError(f"{where}: mesh file {filename!r} not found (looked in {looked})")


def _shape(geom: ET.Element, where: str, base: Path | None = None, search: tuple[Path, ...] = ()):
    child = next(iter(geom), None)
    if child is None:
        raise RobotModelError(f"{where}: empty <geometry>")
    tag = child.tag
    try:
        if tag == "cylinder":
            return Cylinder(_number(child, "radius", where), _number(child, "length", where))
        if tag == "capsule":
            return Capsule(_number(child, "radius", where), _number(child, "length", where))
        if tag == "sphere":
            return Sphere(_number(child, "radius", where))
        if tag == "box":
            size = _floats(child.get("size"), 3, 0.0, f"{where} box size")
            return Box((float(size[0]), float(size[1]), float(size[2])))
        if tag == "mesh":
            path = _mesh_path(_required(child, "filename", f"{where} <mesh>"), base, search, where)
            sx, sy, sz = _floats(child.get("scale"), 3, 1.0, f"{where} mesh scale")
            return Mesh(path, (float(sx), float(sy), float(sz)))
    except TypeError as exc:
        raise RobotModelError(f"{where}: <{tag}> lacks a size attribute") from exc
    raise RobotModelError(
        f"{where}: geometry <{tag}> is not supported (use cylinder, capsule, sphere, box or mesh)"
    )


def parse_urdf(
    text: str, path: str | Path | None = None, search_path: tuple[str | Path, ...] = ()
) -> Robot:
    """Read a URDF tree: joint origins, axes, limits and collision geometry. ``path`` is the
    file it came from (meshes are resolved against its folder and ``search_path``)."""
    base = None if path is None else Path(path).resolve().parent
    search = tuple(Path(p) for p in search_path)
    try:
        root_el = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotModelError(f"URDF is not valid XML: {exc}") from exc
    if root_el.tag != "robot":
        raise RobotModelError("URDF root element must be <robot>")
    links = [_required(el, "name", "a <link>") for el in root_el.findall("link")]
    collisions = [c for el in root_el.findall("link") for c in _collisions(el, base, search)]
    by_parent: dict[str, list[Joint]] = {}
    children: set[str] = set()
    for el in root_el.findall("joint"):
        joint = _joint(el)
        if joint.child in children:
            raise RobotModelError(
                f"joint {joint.name!r}: link {joint.child!r} has two parent joints"
            )
        by_parent.setdefault(joint.parent, []).append(joint)
        children.add(joint.child)
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise RobotModelError(f"URDF must have exactly one root link, found {roots}")
    joints: list[Joint] = []  # breadth first from the root: parents before children
    frontier = [roots[0]]
    while frontier:
        link = frontier.pop(0)
        for j in by_parent.get(link, []):
            joints.append(j)
            frontier.append(j.child)
    name = root_el.get("name") or "robot"
    return Robot(
        name, roots[0], joints, collisions, text, links, None if path is None else str(path)
    )


def _collisions(link_el, base: Path | None, search: tuple[Path, ...]) -> list[Collision]:
    name = _required(link_el, "name", "a <link>")
    out = []
    for i, col in enumerate(link_el.findall("collision")):
        where = f"link {name!r} collision {i}"
        geom = col.find("geometry")
        if geom is None:
            raise RobotModelError(f"{where}: missing <geometry>")
        origin = _origin(col.find("origin"), where)
        out.append(Collision(name, origin, _shape(geom, where, base, search)))
    return out


def _joint(el) -> Joint:
    name = _required(el, "name", "a <joint>")
    where = f"joint {name!r}"
    kind = _required(el, "type", where)
    if kind not in JOINT_KINDS:
        raise RobotModelError(f"{where}: type {kind!r} is not supported ({', '.join(JOINT_KINDS)})")
    parent = _required(el.find("parent"), "link", f"{where} <parent>")
    child = _required(el.find("child"), "link", f"{where} <child>")
    axis_el = el.find("axis")
    if axis_el is None:
        axis = np.array([1.0, 0.0, 0.0])  # URDF's default axis
    else:
        axis = _floats(axis_el.get("xyz"), 3, 0.0, f"{where} axis")
    norm = np.linalg.norm(axis)
    if kind != "fixed" and norm == 0:
        raise RobotModelError(f"{where}: zero axis")
    lower, upper, velocity = _limits(el.find("limit"), kind, where)
    return Joint(
        name,
        kind,
        parent,
        child,
        _origin(el.find("origin"), where),
        axis / (norm if norm else 1.0),
        lower,
        upper,
        velocity,
    )


def _limits(limit, kind: str, where: str) -> tuple[float, float, float | None]:
    """Lower and upper position (-pi..pi where the URDF gives none) and the velocity limit."""
    if kind == "prismatic" and (
        limit is None or limit.get("lower") is None or limit.get("upper") is None
    ):
        raise RobotModelError(f"{where}: a prismatic joint needs <limit lower upper>")
    lower, upper = -np.pi, np.pi
    if limit is not None and kind in ("revolute", "prismatic"):
        if "lower" in limit.attrib:
            lower = _number(limit, "lower", f"{where} <limit>")
        if "upper" in limit.attrib:
            upper = _number(limit, "upper", f"{where} <limit>")
    velocity = None
    if limit is not None and limit.get("velocity") is not None:
        velocity = _number(limit, "velocity", f"{where} <limit>")
    return lower, upper, velocity if velocity is not None and velocity > 0 else None


BUILTIN_ROBOTS = ("puma560", "planar2")
DEFAULT_ROBOT = "puma560"  # the seed's arm


def builtin_urdf(robot_id: str) -> str:
    if robot_id not in BUILTIN_ROBOTS:
        raise RobotModelError(f"unknown robot {robot_id!r}; built in: {', '.join(BUILTIN_ROBOTS)}")
    models = resources.files("neuroplan.service.robot").joinpath("models")
    return models.joinpath(f"{robot_id}.urdf").read_text()


def load_robot(robot: str | Path, search_path: tuple[str | Path, ...] = ()) -> Robot:
    """A built-in robot id (``puma560``, ``planar2``) or a path to a URDF file; meshes are
    looked up beside it and in ``search_path``."""
    if isinstance(robot, str) and robot in BUILTIN_ROBOTS:
        return parse_urdf(builtin_urdf(robot))
    path = Path(robot)
    if not path.is_file():
        raise RobotModelError(
            f"robot {robot!r} is neither built in ({', '.join(BUILTIN_ROBOTS)}) nor a URDF file"
        )
    return parse_urdf(path.read_text(), path.resolve(), search_path)
