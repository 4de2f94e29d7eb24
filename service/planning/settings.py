"""The planner's settings: the seed's model parameters, how the field is held, and the grid.

Each default is written here once; the service's ``--config`` file, the demo and the library
all build their planners from these objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

from neuroplan.service.cspace.grid import DEFAULT_CELLS
from neuroplan.service.robot.chain import DEFAULT_SPHERE_MARGIN, PlanningChain, build_chain
from neuroplan.service.robot.urdf import DEFAULT_ROBOT, load_robot

if TYPE_CHECKING:
    from neuroplan.service.planning.planner import Planner

# Both layouts compute the same blocks and hold the same field; dense reads a cell without a
# pointer lookup, and benchmarks/bench_field.py finds it the faster one on CPUs
# (docs/performance.md).
AUTO_LAYOUT = "dense"


@dataclass(frozen=True)
class FieldParams:
    """Model parameters (seed defaults) and how the field is held."""

    a: float = 10.0
    b: float = 1.0
    c: float = 1.0
    E: float = 100.0
    mu1: float = 0.03
    d_mu: float = 0.001
    unit: str = "deg"  # unit of the distances in the weights 1/|d_ij|: "deg" or "rad"
    layout: str = "auto"  # "sparse", "dense" or "auto" (AUTO_LAYOUT)
    block: int = 4
    converge_tol: float = 1e-7  # largest change of log-activity per iteration at convergence
    warm_start: bool = True  # keep the field across changes, invalidating only what went stale
    active_set: bool = True  # skip blocks whose neighbourhood changed less than quiet_tol
    quiet_tol: float = 1e-5  # log-activity change under which a block counts as settled
    refine_radius: int = 2  # straighten the ascent within this many cells of it (0: off)
    # The convergence phase ends once the path from the start has not changed for this many
    # iterations (0: only at converge_tol): what the field still changes after that is far
    # from the path.
    settle_iterations: int = 30
    # Restart cold when a change would invalidate more than this share of the cells the field
    # has reached: refilling most of a field warm costs more than a cold wave (with the focused
    # refill the break-even moved up: docs/performance.md, bench_phases).
    warm_max_stale: float = 0.6
    # Also restart cold when the refill is predicted to compute more blocks than the last
    # cold start did (warm_start.WarmStart.refill_costs_more).
    warm_refill_check: bool = True
    # After a change to a field that had its path, compute only around the change until the
    # path is valid again (warm_start.WarmStart.changing); the rest of the field waits.
    warm_focus: bool = True
    # While it is focused, the refill computes a block farther than this many cells beyond
    # the start's distance to the reached cells only once its age reaches the block's own
    # distance from the start (kernels/field/wave_bound.py); None: every block in the focus.
    warm_refill_slack: int | None = 4
    # Goal moves up to this many cells (Chebyshev) keep the field; farther ones restart cold.
    warm_goal_cells: int = 2
    # A cold wave computes only the blocks that could pass it on to the start by its age,
    # those within this many cells of the ends' own distance at once (kernels/field/
    # wave_bound.py); None: every block the wave reaches.
    cold_wave_slack: int | None = 4

    def __post_init__(self) -> None:
        for name in ("a", "b", "c", "E", "mu1", "d_mu"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("cold_wave_slack", "warm_refill_slack"):
            slack = getattr(self, name)
            if slack is not None and not (isinstance(slack, int) and slack >= 0):
                raise ValueError(f"{name} must be None or an int >= 0, not {slack!r}")
        if self.unit not in ("deg", "rad"):
            raise ValueError("unit must be 'deg' or 'rad'")
        if self.layout not in ("auto", "sparse", "dense"):
            raise ValueError("layout must be 'auto', 'sparse' or 'dense'")

    @property
    def resolved_layout(self) -> str:
        return AUTO_LAYOUT if self.layout == "auto" else self.layout


@dataclass(frozen=True)
class PlannerSettings:
    """Everything a ``Planner`` is built from."""

    robot: str = DEFAULT_ROBOT  # a built-in robot id or a URDF path
    cells: int | tuple[int, ...] = DEFAULT_CELLS  # per planned joint
    arch: str | None = None  # Taichi arch; None: the one already running, else cpu
    sphere_margin: float = DEFAULT_SPHERE_MARGIN  # metres added to every covering sphere
    # metres a path still keeps where it passes closer than the margin: an end that lies that
    # close, a crossing no path with the margin has (planning/ends.py); None: its default,
    # the margin itself: never closer
    min_clearance: float | None = None
    params: FieldParams = field(default_factory=FieldParams)
    # per planned joint {"velocity": v, "acceleration": a}, either optional: overrides the
    # URDF's velocity limit and the default acceleration (planning.trajectory)
    joint_limits: dict[str, dict[str, float]] = field(default_factory=dict)
    # every joint a path moves, from the base outwards (None: the robot's first movable ones,
    # up to three), and the value (radians, metres) of every other movable joint (default 0
    # clamped into limits)
    joints: tuple[str, ...] | None = None
    # the 2-4 of ``joints`` on the field's grid (None: chosen, planning.carried); the others
    # are carried along the path
    grid_joints: tuple[str, ...] | None = None
    # check the arm's own links against each other (robot.self_collision); None: when a path
    # moves more than three joints (the forearm and wrist then move, and can reach the arm)
    self_collision: bool | None = None
    hold: dict[str, float] = field(default_factory=dict)
    # obstacle id -> links it may touch (MoveIt's allowed collisions); links that no planned
    # joint moves are always allowed, and a contact with them is reported on ``events``
    allowed_contacts: dict[str, list[str]] = field(default_factory=dict)
    search_path: tuple[str, ...] = ()  # folders where mesh files and package:// are looked up

    def chain(self) -> PlanningChain:
        """The robot, its planned joints and held values, as the planner's kernels see it."""
        return build_chain(
            load_robot(self.robot, self.search_path),
            planned=None if self.joints is None else list(self.joints),
            held=self.hold,
            sphere_margin=self.sphere_margin,
        )

    def build(self) -> Planner:
        """The planner these settings describe."""
        from neuroplan.service.planning.planner import Planner

        return Planner(
            self.robot,
            cells=self.cells,
            params=self.params,
            arch=self.arch,
            chain=self.chain(),
            joint_limits=self.joint_limits,
            allowed_contacts=self.allowed_contacts,
            grid_joints=self.grid_joints,
            self_collision=self.self_collision,
            min_clearance=self.min_clearance,
        )

    @classmethod
    def from_dict(cls, values: dict[str, Any], where: str = "planner settings") -> PlannerSettings:
        """From the ``--config`` file's keys (``params`` a nested object); unknown keys and
        wrong values raise ``ValueError`` naming them."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"{where}: unknown settings {unknown}")
        kwargs = dict(values)
        params = kwargs.pop("params", {})
        if not isinstance(params, dict):
            raise ValueError(f"{where}: params must be an object")
        unknown = sorted(set(params) - {f.name for f in fields(FieldParams)})
        if unknown:
            raise ValueError(f"{where}: unknown params {unknown}")
        for key in ("joints", "grid_joints", "search_path"):
            if kwargs.get(key) is not None:
                if not isinstance(kwargs[key], list | tuple) or not all(
                    isinstance(v, str) for v in kwargs[key]
                ):
                    raise ValueError(f"{where}: {key} must be a list of names")
                kwargs[key] = tuple(kwargs[key])
        for key in ("hold", "allowed_contacts"):
            if not isinstance(kwargs.get(key, {}), dict):
                raise ValueError(f"{where}: {key} must be an object")
        return cls(params=FieldParams(**params), **kwargs)
