"""The planner's collision model for one world: the spheres covering the arm against the
obstacles, and straight joint-space motions certified collision-free in it.

A motion is certified by conservative advancement: at x, a step of t along u moves sphere s by
at most t sum_j r_sj(x) |u_j| (``PlanningChain.axis_distances``), so stepping by its clearance
over that rate can never touch an obstacle. Exact ends' joins (planning/ends.py), crossings
(planning/crossing.py) and the standing path's checks all certify their segments here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuroplan.service.cspace.obstacles import Obstacle, distance_function
from neuroplan.service.planning.self_gaps import SelfGaps
from neuroplan.service.robot.chain import PlanningChain
from neuroplan.service.robot.link_distance import LinkDistances
from neuroplan.service.robot.self_collision import SelfPairs, fixed_link_spheres

MIN_CLEARANCE = 1e-4  # metres: closer than this counts as touching (advancement would crawl)
MAX_STEPS = 4000


@dataclass(frozen=True)
class Contact:
    link: str
    obstacle: str  # an obstacle id, or the arm's own link it hits (``own``)
    depth: float  # metres the sphere (margin included) reaches into the obstacle
    own: bool = False

    def describe(self) -> str:
        into = f"link {self.obstacle}" if self.own else f"obstacle {self.obstacle!r}"
        return f"link {self.link} reaches {self.depth * 1e3:.1f} mm into {into}"


class SphereModel:
    """The planner's collision model for one world: its spheres against its obstacles."""

    def __init__(
        self,
        chain: PlanningChain,
        obstacles: dict[str, Obstacle],
        shrink: float = 0.0,
        allowed_contacts: dict[str, set[str]] | None = None,
        own: SelfPairs | None = None,
        meshes: LinkDistances | None = None,
    ):
        """``own``: the arm's link pairs checked against each other (its robot links on
        ``meshes`` where given); the links no joint moves count as obstacles (``own`` set)
        for the spheres checked against them."""
        self.chain = chain
        self.ids = list(obstacles)
        self.prims = [obstacles[k].primitives for k in self.ids]
        self.distance = [obstacles[k].distance for k in self.ids]
        self.own = [False] * len(self.ids)
        links = np.array(chain.sphere_link)
        allowed = {k: np.isin(links, list(v)) for k, v in (allowed_contacts or {}).items()}
        ignored = [allowed.get(k, np.zeros(len(links), dtype=bool)) for k in self.ids]
        pairs = np.empty((0, 2), dtype=np.int32)
        unresolved: tuple[tuple[str, str], ...] = ()
        if own is not None:
            pairs, unresolved = own.sphere_pairs(chain), own.unresolved
            for link in sorted(set(chain.fixed_link)):
                checked = own.against_fixed(chain, link)
                if checked.any():
                    self.ids.append(link)
                    self.prims.append(fixed_link_spheres(chain, link))
                    self.distance.append(distance_function(self.prims[-1]))
                    self.own.append(True)
                    ignored.append(~checked)
        self.own_gaps = SelfGaps(chain, pairs, meshes, unresolved)
        self.radius = chain.sphere_radius - shrink
        self.clearance = chain.sphere_margin - shrink  # metres beyond the covering spheres
        # (S, obstacles): the pairs whose contact is allowed never count
        self.ignored = np.array(ignored).T.reshape(len(links), len(self.ids))

    @property
    def empty(self) -> bool:
        return not self.prims and self.own_gaps.empty

    def distances(self, q: np.ndarray) -> np.ndarray:
        """(S, obstacles) signed distances from the sphere centres, less their radii."""
        return self._distances(self.chain.sphere_centers(q))

    def _distances(self, centres: np.ndarray) -> np.ndarray:
        out = np.empty((len(centres), len(self.prims)))
        for k, distance in enumerate(self.distance):
            out[:, k] = distance(centres) - self.radius
        out[self.ignored] = np.inf
        return out

    def contact(self, q: np.ndarray) -> Contact | None:
        """The deepest contact at q, or None when q is collision-free in this model."""
        if self.empty:
            return None
        centres = self.chain.sphere_centers(q)
        links = self.chain.sphere_link
        found = None
        if self.prims:
            d = self._distances(centres)
            s, k = np.unravel_index(int(np.argmin(d)), d.shape)
            if d[s, k] <= 0:
                found = Contact(links[s], self.ids[k], float(-d[s, k]), self.own[k])
        if not self.own_gaps.empty:
            gaps = self.own_gaps.gaps(q, centres)
            p = int(np.argmin(gaps))
            if gaps[p] <= 0 and (found is None or -gaps[p] > found.depth):
                inner, outer = self.own_gaps.names()[p]
                found = Contact(outer, inner, float(-gaps[p]), True)
        return found

    def clear_at(self, qs: np.ndarray) -> bool:
        """Whether every configuration of ``qs`` is clear of the obstacles (the arm's own
        pairs aside), with one distance query an obstacle for all of them: a cheap refusal
        before ``segment_free`` certifies the motion through them."""
        centres = np.stack([self.chain.sphere_centers(q) for q in qs])  # (n, S, 3)
        for k, distance in enumerate(self.distance):
            d = distance(centres) - self.radius
            if np.any((d <= 0) & ~self.ignored[:, k]):
                return False
        return True

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight motion from a to b is collision-free, certified: each step
        advances by what the smallest clearance allows under the axis-distance bound (a pair
        of the arm's own spheres closes at most at the sum of their speeds)."""
        if self.empty:
            return True
        u = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
        t = 0.0
        for _ in range(MAX_STEPS):
            x = a + t * u
            centres = self.chain.sphere_centers(x)
            clearance = self._distances(centres).min(axis=1, initial=np.inf)
            levers = self.chain.axis_distances(x)
            speed = levers @ np.abs(u)  # metres per unit t, per sphere
            gaps = self.own_gaps.gaps(x, centres)
            if min(clearance.min(), gaps.min(initial=np.inf)) <= MIN_CLEARANCE:
                return False
            with np.errstate(divide="ignore"):
                step = min(
                    np.where(speed > 0, clearance / speed, np.inf).min(),
                    self.own_gaps.steps(gaps, centres, levers, u).min(initial=np.inf),
                )
            t += step
            if t >= 1.0:
                return True
        return False
