"""Serial-chain robots read from URDF, and their forward kinematics in NumPy.

The kernels never see a robot by name: everything robot-specific is read here from the URDF and
reduced (``PlanningChain``) to a handful of arrays the Taichi code consumes.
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
    Sphere,
    axis_rotation,
    transform,
)


class RobotModelError(ValueError):
    """The URDF cannot be used as a serial chain (names the offending element)."""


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
    kind: str  # "revolute", "continuous" or "fixed"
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
    """A serial chain: ``joints`` in order from the root link to the tip."""

    name: str
    root: str
    joints: list[Joint]
    collisions: list[Collision]
    urdf: str
    links: list[str] = field(default_factory=list)

    @property
    def movable_joints(self) -> list[Joint]:
        return [j for j in self.joints if j.movable]

    def link_frames(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World pose of every link for values of all movable joints, in chain order."""
        movable = self.movable_joints
        q = np.asarray(q, dtype=float)
        if q.shape != (len(movable),):
            raise ValueError(f"expected {len(movable)} joint values, got shape {q.shape}")
        values = {j.name: v for j, v in zip(movable, q, strict=True)}
        frames = {self.root: np.eye(4)}
        for j in self.joints:
            T = frames[j.parent] @ j.origin
            if j.movable:
                T = T @ axis_rotation(j.axis, values[j.name])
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


def _shape(geom: ET.Element, where: str):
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
    except TypeError as exc:
        raise RobotModelError(f"{where}: <{tag}> lacks a size attribute") from exc
    raise RobotModelError(
        f"{where}: geometry <{tag}> is not supported (use cylinder, capsule, sphere or box)"
    )


def parse_urdf(text: str) -> Robot:
    """Read a serial-chain URDF: joint origins, axes, limits and collision geometry."""
    try:
        root_el = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotModelError(f"URDF is not valid XML: {exc}") from exc
    if root_el.tag != "robot":
        raise RobotModelError("URDF root element must be <robot>")
    links = [_required(el, "name", "a <link>") for el in root_el.findall("link")]
    collisions: list[Collision] = []
    for el in root_el.findall("link"):
        name = _required(el, "name", "a <link>")
        for i, col in enumerate(el.findall("collision")):
            where = f"link {name!r} collision {i}"
            geom = col.find("geometry")
            if geom is None:
                raise RobotModelError(f"{where}: missing <geometry>")
            origin = _origin(col.find("origin"), where)
            collisions.append(Collision(name, origin, _shape(geom, where)))

    by_parent: dict[str, Joint] = {}
    children: set[str] = set()
    for el in root_el.findall("joint"):
        name = _required(el, "name", "a <joint>")
        where = f"joint {name!r}"
        kind = _required(el, "type", where)
        if kind not in ("revolute", "continuous", "fixed"):
            raise RobotModelError(
                f"{where}: type {kind!r} is not supported (revolute, continuous, fixed)"
            )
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
        limit = el.find("limit")
        lower, upper = -np.pi, np.pi
        if limit is not None and kind == "revolute":
            lower = float(limit.get("lower", -np.pi))
            upper = float(limit.get("upper", np.pi))
        velocity = None
        if limit is not None and limit.get("velocity") is not None:
            velocity = _number(limit, "velocity", f"{where} <limit>")
        if parent in by_parent:
            raise RobotModelError(
                f"{where}: link {parent!r} has two child joints; only serial chains are supported"
            )
        by_parent[parent] = Joint(
            name,
            kind,
            parent,
            child,
            _origin(el.find("origin"), where),
            axis / (norm if norm else 1.0),
            lower,
            upper,
            velocity if velocity is not None and velocity > 0 else None,
        )
        children.add(child)

    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise RobotModelError(f"URDF must have exactly one root link, found {roots}")
    chain: list[Joint] = []
    link = roots[0]
    while link in by_parent:
        chain.append(by_parent[link])
        link = by_parent[link].child
    return Robot(root_el.get("name") or "robot", roots[0], chain, collisions, text, links)


BUILTIN_ROBOTS = ("puma560", "planar2")


def builtin_urdf(robot_id: str) -> str:
    if robot_id not in BUILTIN_ROBOTS:
        raise RobotModelError(f"unknown robot {robot_id!r}; built in: {', '.join(BUILTIN_ROBOTS)}")
    models = resources.files("neuroplan.service.robot").joinpath("models")
    return models.joinpath(f"{robot_id}.urdf").read_text()


def load_robot(robot: str | Path) -> Robot:
    """A built-in robot id (``puma560``, ``planar2``) or a path to a URDF file."""
    if isinstance(robot, str) and robot in BUILTIN_ROBOTS:
        return parse_urdf(builtin_urdf(robot))
    path = Path(robot)
    if not path.is_file():
        raise RobotModelError(
            f"robot {robot!r} is neither built in ({', '.join(BUILTIN_ROBOTS)}) nor a URDF file"
        )
    return parse_urdf(path.read_text())
