"""The arm's clearance from itself in one configuration, and how fast a motion can close it.

Two kinds of pair: pairs of covering spheres (a held object against the arm, or every pair when
no mesh geometry is at hand), and pairs of the robot's links measured on their meshes
(robot.link_distance) wherever their spheres come within ``NEAR``, the spheres' gap being the
lower bound elsewhere. Conservative advancement (planning/sphere_model.py) needs, for each, a
bound on how fast a straight joint motion closes it: the sum of the two spheres' speeds for a
sphere pair; for a link pair, the speed of the outer link's points relative to the inner one,
through the joints between them only (those above both turn the pair rigidly), each point
within its sphere's radius of a centre the chain's axis distances bound (service/robot/
chain.py). A link pair steps by the longer of what its measured gap and what its sphere pairs
certify.
"""

from __future__ import annotations

import numpy as np

from neuroplan.service.robot.chain import PlanningChain
from neuroplan.service.robot.link_distance import LinkDistances

NEAR = 0.03  # metres: link pairs whose spheres come closer than this are measured on meshes


class SelfGaps:
    """``pairs``: (P, 2) the chain's sphere indices checked against each other, lower segment
    first (SelfPairs.sphere_pairs); ``meshes``: where robot link pairs are measured, those in
    ``unresolved`` (whose spheres nearly always overlap) always."""

    def __init__(
        self,
        chain: PlanningChain,
        pairs: np.ndarray,
        meshes: LinkDistances | None,
        unresolved: tuple[tuple[str, str], ...] = (),
    ):
        self.chain, self.meshes = chain, meshes
        links = chain.sphere_link
        names = [(links[a], links[b]) for a, b in pairs]
        measured = np.array(
            [meshes is not None and meshes.has(a) and meshes.has(b) for a, b in names],
            dtype=bool,
        ).reshape(-1)
        self.spheres = pairs[~measured]
        seg = {name: chain.link_segment[name][0] for name in chain.link_segment}
        always = {
            (a, b) if seg[a] <= seg[b] else (b, a)
            for a, b in unresolved
            if meshes is not None and all(meshes.has(n) and n in seg for n in (a, b))
        }
        self.link_pairs = sorted({n for n, m in zip(names, measured, strict=True) if m} | always)
        # each measured sphere pair's link pair, for the spheres' lower bound
        self._members = pairs[measured]
        self._member_of = np.array(
            [self.link_pairs.index(n) for n, m in zip(names, measured, strict=True) if m],
            dtype=int,
        )
        self.radius = chain.sphere_radius - chain.sphere_margin  # as they cover the links
        sphere_link = np.array(links)
        self._outer = [np.flatnonzero(sphere_link == b) for _, b in self.link_pairs]
        # the joints between each link pair: they move the outer link but not the inner
        self._between = [
            np.arange(chain.dof)[(np.arange(chain.dof) >= seg[a]) & (np.arange(chain.dof) < seg[b])]
            for a, b in self.link_pairs
        ]

    @property
    def empty(self) -> bool:
        return not len(self.spheres) and not self.link_pairs

    def names(self) -> list[tuple[str, str]]:
        """Each gap's (inner, outer) links, in the order ``gaps`` gives them."""
        links = self.chain.sphere_link
        return [(links[a], links[b]) for a, b in self.spheres] + list(self.link_pairs)

    def _sphere_gaps(self, centres: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        a, b = pairs[:, 0], pairs[:, 1]
        gap = np.linalg.norm(centres[a] - centres[b], axis=1)
        return gap - self.radius[a] - self.radius[b]

    def gaps(self, q: np.ndarray, centres: np.ndarray) -> np.ndarray:
        """(G,) metres between each sphere pair, then each link pair (negative: they overlap)."""
        out = self._sphere_gaps(centres, self.spheres)
        if not self.link_pairs:
            return out
        # the spheres' lower bound where they have one (an unresolved pair's is not)
        bound = np.full(len(self.link_pairs), -np.inf)
        bound[np.unique(self._member_of)] = np.inf
        np.minimum.at(bound, self._member_of, self._sphere_gaps(centres, self._members))
        near = np.flatnonzero(bound < NEAR)
        if near.size:
            assert self.meshes is not None
            measured = self.meshes.between(
                self.chain.full_configuration(q), [self.link_pairs[i] for i in near], NEAR
            )
            bound[near] = np.maximum(bound[near], measured)
        return np.concatenate([out, bound])

    def steps(
        self, gaps: np.ndarray, centres: np.ndarray, axis_distances: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """(G,) how far along the motion ``u`` (radians per joint, in units of it) each of the
        ``gaps`` at its current point (``centres``, the chain's (S, K) ``axis_distances``)
        certainly stays open: a gap over the speed it can close at; for a link pair the longer
        of its measured gap's step and the shortest of its sphere pairs'."""
        speed = axis_distances @ np.abs(u)
        n = len(self.spheres)
        out = _step(gaps[:n], speed[self.spheres[:, 0]] + speed[self.spheres[:, 1]])
        if not self.link_pairs:
            return out
        relative = [
            float(
                np.max(
                    (axis_distances[np.ix_(outer, between)] + self.radius[outer, None])
                    @ np.abs(u[between])
                )
            )
            if between.size
            else 0.0
            for outer, between in zip(self._outer, self._between, strict=True)
        ]
        a, b = self._members[:, 0], self._members[:, 1]
        member = _step(self._sphere_gaps(centres, self._members), speed[a] + speed[b])
        spheres = np.zeros(len(self.link_pairs))
        spheres[np.unique(self._member_of)] = np.inf
        np.minimum.at(spheres, self._member_of, member)
        return np.concatenate([out, np.maximum(_step(gaps[n:], np.array(relative)), spheres)])


def _step(gap: np.ndarray, closing: np.ndarray) -> np.ndarray:
    """How far a gap closing at most at ``closing`` stays open (none when it is not)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(gap <= 0, 0.0, np.where(closing > 0, gap / closing, np.inf))
