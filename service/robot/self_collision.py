"""Which of the arm's own links can hit each other, the way MoveIt's setup assistant decides.

Once the forearm and wrist move, the arm can reach itself. Links joined by one joint (parent and
child) always touch at the joint and are never checked, nor links that no joint moves apart; of
the others, the pairs that never touch in a sample of random configurations, and those that
touch in nearly all of them (by construction, like a gripper's fingers), are disabled, decided
on the URDF's own geometry (PyBullet) as the assistant decides on the meshes. Our covering
spheres would otherwise refuse configurations for contacts the links cannot make. The rest are
checked by the occupancy, the exact ends' checks and the PyBullet oracle alike, with the spheres
as they cover the links (without the clearance the planner keeps from obstacles: MoveIt pads
nothing either). Sampling a robot takes seconds, so the result is cached on disk by the robot,
its path joints and held values.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, replace

import numpy as np

from neuroplan.service.robot.attached import holding_pairs
from neuroplan.service.robot.chain import PlanningChain
from neuroplan.service.robot.link_distance import TOLERANCE, LinkDistances
from neuroplan.service.robot.spheres import cache_dir

log = logging.getLogger(__name__)

SAMPLES = 3000  # random configurations per robot
ALWAYS = 0.95  # a pair touching in at least this share of them is disabled
SPHERE_SAMPLES = 500  # of them, for whether the covering spheres can tell a pair apart
PAIRS_VERSION = 4  # bumped when the rule changes: older cached results are then ignored


@dataclass(frozen=True)
class SelfPairs:
    """The link pairs the planner checks against each other; those it cannot (``unresolved``:
    its spheres of the two overlap in nearly every configuration, though the links do not
    touch), which only the PyBullet oracle checks; and how often the arm touched itself in the
    sample (the share of configurations with a contact of either)."""

    pairs: tuple[tuple[str, str], ...]
    contact_share: float
    unresolved: tuple[tuple[str, str], ...] = ()

    @property
    def real(self) -> tuple[tuple[str, str], ...]:
        """Every pair the links' own geometry can bring into contact: what the oracle checks."""
        return self.pairs + self.unresolved

    def sphere_pairs(self, chain: PlanningChain) -> np.ndarray:
        """(P, 2) indices of the chain's moving spheres, lower segment first, of the pairs (a
        chain with carried joints folded in may hold both links of a pair on one segment)."""
        checked = {frozenset(p) for p in self.pairs}
        links = chain.sphere_link
        out = [
            (a, b)
            for a in range(len(links))
            for b in range(a + 1, len(links))
            if frozenset((links[a], links[b])) in checked
        ]  # spheres are sorted by segment: a's is never after b's
        return np.array(out, dtype=np.int32).reshape(-1, 2)

    def against_fixed(self, chain: PlanningChain, fixed_link: str) -> np.ndarray:
        """(S,) the moving spheres checked against one of the links no joint moves."""
        checked = {b for a, b in self.pairs if a == fixed_link} | {
            a for a, b in self.pairs if b == fixed_link
        }
        return np.array([link in checked for link in chain.sphere_link], dtype=bool)


def with_held(own: SelfPairs | None, chain: PlanningChain) -> SelfPairs | None:
    """The arm's own pairs (None: the arm is not checked against itself) and those the
    objects ``chain`` holds add (``holding_pairs``): a held box must not hit the forearm even
    where the arm's links are not checked against each other."""
    if not chain.attached:
        return own
    segment = {a.link: chain.link_segment[a.link][0] for a in chain.attached}
    segment.update({link: chain.link_segment[link][0] for link in chain.robot_links})
    segment.update({link: 0 for link in chain.fixed_link})
    base = own if own is not None else SelfPairs((), 0.0)
    return replace(base, pairs=base.pairs + holding_pairs(chain.attached, segment))


def fixed_link_spheres(chain: PlanningChain, link: str) -> np.ndarray:
    """(n, PRIMITIVE_WIDTH) the spheres of a link no joint moves, as obstacle primitives,
    less the planner's margin (the moving spheres keep theirs: one margin between the two)."""
    from neuroplan.service.cspace.obstacles import PRIM_SPHERE, PRIMITIVE_WIDTH

    mine = [i for i, name in enumerate(chain.fixed_link) if name == link]
    rows = np.zeros((len(mine), PRIMITIVE_WIDTH))
    rows[:, 0] = PRIM_SPHERE
    rows[:, 1:4] = chain.fixed_center[mine]
    rows[:, 4] = chain.fixed_radius[mine] - 2 * chain.sphere_margin
    return rows


def self_pairs(chain: PlanningChain, samples: int = SAMPLES) -> SelfPairs:
    """The pairs to check for ``chain`` (every joint a path moves), from the cache when it
    has them."""
    key = hashlib.sha256(
        json.dumps(
            [
                PAIRS_VERSION,
                chain.robot.urdf,
                list(chain.planned),
                sorted(chain.held.items()),
                chain.sphere_margin,
                samples,
                np.round(chain.sphere_radius, 6).tolist(),  # which pairs spheres tell apart
            ]
        ).encode()
    ).hexdigest()[:32]
    path = cache_dir() / f"self-{key}.json"
    if path.is_file():
        try:
            data = json.loads(path.read_text())
            return SelfPairs(
                tuple(tuple(p) for p in data["pairs"]),
                data["contact_share"],
                tuple(tuple(p) for p in data["unresolved"]),
            )
        except (OSError, ValueError, KeyError):
            log.warning("ignoring unreadable self-collision cache %s", path)
    result = _sample(chain, samples)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result.__dict__))
    except OSError as exc:
        log.warning("cannot cache the self-collision pairs in %s: %s", path, exc)
    return result


def _segments(chain: PlanningChain) -> dict[str, int]:
    """Each link with spheres and the segment (path joints above it) that moves it."""
    out = {link: chain.link_segment[link][0] for link in chain.robot_links}
    out.update({link: 0 for link in chain.fixed_link})
    return out


def _sample(chain: PlanningChain, samples: int) -> SelfPairs:
    segment = _segments(chain)
    links = sorted(segment, key=lambda name: (segment[name], name))
    candidates = [
        (a, b) for i, a in enumerate(links) for b in links[i + 1 :] if segment[b] - segment[a] > 1
    ]
    if not candidates:
        return SelfPairs((), 0.0)
    rng = np.random.default_rng(0)
    qs = rng.uniform(chain.lower, chain.upper, (samples, chain.dof))
    share = _touching(chain, candidates, qs)
    real = share.mean(axis=0)
    spheres = _sphere_touching(chain, candidates, qs[:SPHERE_SAMPLES]).mean(axis=0)
    keep = (real > 0) & (real < ALWAYS)
    unresolved = keep & (spheres >= ALWAYS)
    checked = keep & ~unresolved

    def pick(mask: np.ndarray) -> tuple[tuple[str, str], ...]:
        return tuple(p for p, k in zip(candidates, mask, strict=True) if k)

    contact = float(share[:, keep].any(axis=1).mean()) if keep.any() else 0.0
    log.info(
        "self-collision: %d link pairs checked, %d never touch, %d nearly always; the arm "
        "touches itself in %.0f%% of %d random configurations",
        int(keep.sum()),
        int((real == 0).sum()),
        int((real >= ALWAYS).sum()),
        100 * contact,
        samples,
    )
    if unresolved.any():
        log.warning(
            "self-collision: the covering spheres of %s overlap in nearly every configuration: "
            "the planner cannot check these pairs (PyBullet's checks still count them)",
            ", ".join(f"{a} and {b}" for a, b in pick(unresolved)),
        )
    return SelfPairs(pick(checked), contact, pick(unresolved))


def _sphere_touching(chain: PlanningChain, pairs: list[tuple[str, str]], qs) -> np.ndarray:
    """(configurations, pairs): where the covering spheres (without the margin) of each pair
    overlap."""
    names = list(chain.sphere_link) + list(chain.fixed_link)
    radius = np.concatenate([chain.sphere_radius, chain.fixed_radius]) - chain.sphere_margin
    index = {n: np.flatnonzero([m == n for m in names]) for pair in pairs for n in pair}
    out = np.zeros((len(qs), len(pairs)), dtype=bool)
    for n, q in enumerate(qs):
        centres = np.vstack([chain.sphere_centers(q), chain.fixed_center])
        for k, (a, b) in enumerate(pairs):
            ia, ib = index[a], index[b]
            gap = np.linalg.norm(centres[ia][:, None] - centres[ib][None], axis=2)
            out[n, k] = bool(np.any(gap <= radius[ia][:, None] + radius[ib][None]))
    return out


def _touching(chain: PlanningChain, pairs: list[tuple[str, str]], qs) -> np.ndarray:
    """(samples, pairs): which link pairs touch in random configurations, on the URDF's own
    geometry (PyBullet), as the setup assistant decides on the robot's meshes."""
    meshes = LinkDistances(chain.robot)
    try:
        return np.array(
            [meshes.between(chain.full_configuration(q), pairs, 0.0) + TOLERANCE < 0 for q in qs]
        ).reshape(len(qs), len(pairs))
    finally:
        meshes.close()
