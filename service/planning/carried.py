"""The joints a path moves, split into those on the field's grid and those carried along.

A 64^7 grid cannot be held, so the field spans 2-4 of the path's joints and the others are
carried: the field's cells are made conservative for the carried joints anywhere within an
interval, the *basis* (``CarryBasis``). A basis of zero width holds them at one value (no false
occupancy at all): at the goal's values the carried joints turn at the start, at the start's
values they turn at the end, and each turn is one of the certified joins of an exact end
(planning/ends.py; which basis when: planning/basis.py). A basis spanning start and goal would
let them move along the whole path, in proportion to its progress, at the price of the grown
spheres (``bench_carried`` measures it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuroplan.service.robot.chain import PlanningChain, build_chain
from neuroplan.service.robot.urdf import RobotModelError

GRID_JOINTS_DEFAULT = 3  # how many joints the service puts on the grid when it chooses


@dataclass(frozen=True)
class CarryBasis:
    """The interval (radians, one entry per carried joint) the field's cells hold for."""

    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def at(cls, values: np.ndarray) -> CarryBasis:
        v = np.asarray(values, dtype=float)
        return cls(v.copy(), v.copy())

    @classmethod
    def spanning(cls, a: np.ndarray, b: np.ndarray) -> CarryBasis:
        return cls(np.minimum(a, b), np.maximum(a, b))

    def clamp(self, values: np.ndarray) -> np.ndarray:
        return np.clip(values, self.lower, self.upper)

    def same(self, other: CarryBasis | None) -> bool:
        return (
            other is not None
            and np.array_equal(self.lower, other.lower)
            and np.array_equal(self.upper, other.upper)
        )

    @property
    def fixed(self) -> np.ndarray:
        """Per carried joint: held at one value (its blends must not move it)."""
        return self.upper - self.lower <= 0


class CarriedJoints:
    """Index arithmetic between the path's joints (the full ``chain``) and the grid's, and the
    field's chain for a basis."""

    def __init__(self, chain: PlanningChain, grid_joints: tuple[str, ...] | None = None):
        self.chain = chain
        names = list(chain.planned)
        grid = tuple(grid_joints) if grid_joints is not None else choose_grid_joints(chain)
        unknown = [g for g in grid if g not in names]
        if unknown:
            raise RobotModelError(f"grid_joints {unknown} are not in joints {names}")
        if not 2 <= len(grid) <= 4 and len(grid) != len(names):
            raise RobotModelError(f"grid_joints lists {len(grid)} joints: put 2-4 on the grid")
        if grid[0] != names[0]:
            raise RobotModelError(
                f"grid_joints must start with the first of the path's joints, {names[0]!r}: "
                "a carried joint nearest the base would move links no grid joint moves"
            )
        self.grid_index = np.array(sorted(names.index(g) for g in grid), dtype=int)
        if [names[i] for i in self.grid_index] != list(grid):
            raise RobotModelError(f"list grid_joints from the base outwards: {grid}")
        self.carried_index = np.array(
            [i for i in range(len(names)) if i not in set(self.grid_index)], dtype=int
        )
        self.grid_joints = grid
        self.carried_joints = tuple(names[i] for i in self.carried_index)

    @property
    def any(self) -> bool:
        return self.carried_index.size > 0

    def middle_basis(self) -> CarryBasis | None:
        """The carried joints held at the middle of their ranges (until a goal is set)."""
        c = self.chain
        return CarryBasis.at(self.carried_part((c.lower + c.upper) / 2)) if self.any else None

    def grid_part(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(q, dtype=float)[..., self.grid_index]

    def carried_part(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(q, dtype=float)[..., self.carried_index]

    def compose(self, grid_q: np.ndarray, carried_q: np.ndarray) -> np.ndarray:
        grid_q = np.asarray(grid_q, dtype=float)
        out = np.empty((*grid_q.shape[:-1], len(self.chain.planned)))
        out[..., self.grid_index] = grid_q
        out[..., self.carried_index] = carried_q
        return out

    def field_chain(self, basis: CarryBasis | None) -> PlanningChain:
        """The chain the field's cells are rasterized for: grid joints planned, carried ones
        over ``basis`` (held at the chain's held values when there are none)."""
        c = self.chain
        if not self.any:
            return c
        assert basis is not None
        carried = {
            name: (float(lo), float(hi))
            for name, lo, hi in zip(self.carried_joints, basis.lower, basis.upper, strict=True)
        }
        return build_chain(
            c.robot,
            planned=list(self.grid_joints),
            held=c.held,
            sphere_margin=c.sphere_margin,
            carried=carried,
            attached=c.attached,
        )

    def lift(self, grid_waypoints: np.ndarray, c_from: np.ndarray, c_to: np.ndarray) -> np.ndarray:
        """Grid waypoints as the path's: the carried joints move from ``c_from`` to ``c_to``
        in proportion to the length travelled on the grid (all at once over a path of one
        point)."""
        w = np.asarray(grid_waypoints, dtype=float)
        if not self.any:
            return w
        steps = np.linalg.norm(np.diff(w, axis=0), axis=1)
        travelled = np.concatenate([[0.0], np.cumsum(steps)])
        share = travelled / travelled[-1] if travelled[-1] > 0 else np.ones(len(w))
        carried = c_from + share[:, None] * (np.asarray(c_to) - np.asarray(c_from))
        return self.compose(w, carried)

    def half_widths(self, grid_half: np.ndarray, basis: CarryBasis | None) -> np.ndarray:
        """How far a trajectory's corner blend may stray per joint: half a cell on the grid;
        nothing for a carried joint held at one value (its turns are certified as straight
        motions), anything within an interval basis."""
        if not self.any:
            return grid_half
        assert basis is not None
        return self.compose(grid_half, np.where(basis.fixed, 0.0, np.inf))


def choose_grid_joints(chain: PlanningChain) -> tuple[str, ...]:
    """All of the path's joints when they are few; else the first and the others that swing
    the arm furthest: those whose axes the distal spheres lie farthest from in the URDF's zero
    pose (clamped into the limits), where a roll about a link's own axis moves little and is
    carried."""
    names = list(chain.planned)
    if len(names) <= GRID_JOINTS_DEFAULT:
        return tuple(names)
    home = np.clip(0.0, chain.lower, chain.upper)
    reach = chain.axis_distances(home).max(axis=0)
    others = sorted(range(1, len(names)), key=lambda j: -reach[j])[: GRID_JOINTS_DEFAULT - 1]
    return tuple(names[j] for j in sorted([0, *others]))
