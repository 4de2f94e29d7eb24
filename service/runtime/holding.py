"""Picking and placing: what ``attached/<id>`` writes do to the planner, checked before anything
changes (a rejected write leaves the world, what the arm holds and the cells as they were)."""

from __future__ import annotations

from neuroplan.clients.protocol import ProtocolError
from neuroplan.service.cspace.held import placed
from neuroplan.service.cspace.obstacles import Obstacle, parse_obstacle
from neuroplan.service.planning.planner import Planner
from neuroplan.service.robot.attached import Attached
from neuroplan.service.robot.urdf import RobotModelError


def attach(p: Planner, held: Attached, max_attached: int) -> None:
    """The arm holds ``held`` (replacing what it held under that id); an obstacle of that id
    leaves the world in the same change. The links it may touch are its message's and the
    settings' ``allowed_contacts`` for its id."""
    links = p.chain.link_segment
    unknown = [x for x in (held.link, *held.allowed) if x not in links]
    if unknown:
        raise ProtocolError(
            "unknown_link",
            f"{p.chain.robot.name} has no link {unknown[0]!r} (links: {', '.join(links)})",
        )
    if held.id not in p.attached and len(p.attached) >= max_attached:
        raise ProtocolError("too_large", f"the arm already holds {max_attached} objects")
    allowed = (*held.allowed, *sorted(p.cspace.allowed_contacts.get(held.id, ())))
    held = Attached(held.id, held.link, held.message, held.centres, held.radii, allowed)
    world = None
    if held.id in p.cspace.obstacles:  # picked from the world
        world = {k: o for k, o in p.cspace.obstacles.items() if k != held.id}
    try:
        p.hold((*(a for k, a in p.attached.items() if k != held.id), held), world)
    except RobotModelError as exc:
        raise ProtocolError("invalid", str(exc)) from None


def detach(p: Planner, object_id: str, state, max_obstacles: int, max_points: int) -> str | None:
    """The arm lets go of ``object_id``: it goes back into the world as obstacle
    ``object_id`` where ``state`` (the arm's last, None: unknown) holds it, or is dropped
    when no state is known; returns what the outcome should say about that."""
    held = p.attached.get(object_id)
    if held is None:
        raise ProtocolError("unknown_attached", f"the arm holds no object {object_id!r}")
    rest = tuple(a for k, a in p.attached.items() if k != object_id)
    if state is None:
        p.hold(rest)
        return (
            f"no state of the arm is known: {object_id!r} was dropped, not put back into the world"
        )
    world: dict[str, Obstacle] = dict(p.cspace.obstacles)
    if object_id not in world and len(world) >= max_obstacles:
        raise ProtocolError(
            "too_large", f"the world already holds {len(world)} obstacles: nowhere to place it"
        )
    world[object_id] = parse_obstacle(
        placed(held, p.chain.link_frames(state)[held.link]), max_points
    )
    p.hold(rest, world)
    return None


def without_held(
    p: Planner, obstacles: dict[str, Obstacle]
) -> tuple[dict[str, Obstacle], list[str]]:
    """A world to set, less the objects the arm holds (they are not obstacles while held)."""
    left_out = sorted(set(obstacles) & set(p.attached))
    return {k: o for k, o in obstacles.items() if k not in left_out}, left_out
