"""``PlannerClient``: talk to a running neuroplan service over Zenoh (no Taichi, no PyBullet).

Its errors are in ``errors``, the queue ``subscribe`` returns in ``stream``."""

from __future__ import annotations

import json
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np
import zenoh

from . import protocol as proto
from .errors import OutcomeTimeout, PlannerError, PlannerUnavailable, SeveralServices
from .session import session_config
from .stream import Stream

__all__ = [
    "OutcomeTimeout",
    "PlannerClient",
    "PlannerError",
    "PlannerUnavailable",
    "SeveralServices",
    "Stream",
]


ALIVE_ANY = "neuroplan/*/alive"


def services(session: zenoh.Session, timeout: float = 0.5) -> list[str]:
    """The robot ids of the neuroplan services this session sees (their ``alive`` tokens)."""
    found = set()
    for reply in session.liveliness().get(ALIVE_ANY, timeout=timeout):
        if reply.ok is not None:
            parts = str(reply.ok.key_expr).split("/")
            if len(parts) == 3:
                found.add(parts[1])
    return sorted(found)


def client_config(
    connect: list[str] | None, listen: list[str] | None = None, config_file: str | None = None
) -> zenoh.Config:
    """The default endpoint when neither endpoints nor a config file say where the service is."""
    if not connect and not config_file:
        connect = [proto.DEFAULT_ENDPOINT]
    return session_config(listen=listen or (), connect=connect or (), config_file=config_file)


MAX_ROUTES = 256


class PlannerClient:
    def __init__(
        self,
        robot: str | None = proto.DEFAULT_ROBOT,
        connect: list[str] | None = None,
        listen: list[str] | None = None,
        zenoh_config: str | None = None,
        timeout: float = 5.0,
        find_within: float | None = None,
    ):
        """``robot`` None: the only service there is (``PlannerUnavailable`` when none
        answers within ``find_within``, by default ``timeout``; ``SeveralServices`` when more
        than one does)."""
        self.timeout = timeout
        self.session = zenoh.open(client_config(connect, listen, zenoh_config))
        if robot is None:
            try:
                robot = self._only_service(timeout if find_within is None else find_within)
            except PlannerError:
                self.session.close()
                raise
        self.robot = robot
        self.keys = proto.Keys(robot)
        self._subs: list = []
        self._routes: OrderedDict[tuple, Any] = OrderedDict()
        self._routes_lock = threading.Lock()
        self._source = str(self.session.zid())
        self._sent = 0  # messages to the service so far: the next one's number
        self._send_lock = threading.Lock()
        # Outcomes of this client's writes: declared before any write, so the service knows
        # the subscriber by the time a write (sent after the declaration) reaches it.
        self._outcomes: dict[str, dict | None] = {}  # ref -> outcome; None while waited for
        self._outcome_cond = threading.Condition()
        self._subs.append(self.session.declare_subscriber(self.keys.outcomes, self._on_outcome))

    def _only_service(self, within: float) -> str:
        deadline = time.monotonic() + within
        while True:
            found = services(self.session, timeout=min(1.0, within))
            if len(found) == 1:
                return found[0]
            if found:
                raise SeveralServices(found)
            if time.monotonic() > deadline:
                raise PlannerUnavailable(f"no neuroplan service answers (waited {within:g} s)")

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._subs.clear()
        for r in self._routes.values():
            r.undeclare()
        self._routes.clear()
        self.session.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ routes
    def _matched(self, route: tuple, declare: Callable[[], Any], what: str, timeout: float):
        """A publisher or querier the service is known to match, so nothing goes nowhere.

        A Zenoh put or get reaches only the subscribers and queryables this session already
        knows of, and a fresh session learns the service's asynchronously: a put right after
        opening (each CLI command does that) could be dropped silently, a get could find no
        one. Waiting for the match turns that into delivery, or into ``PlannerUnavailable``
        when no service is there. Publishers are kept (one per obstacle id, the most recent
        ``MAX_ROUTES``), since declaring one per message would cost a round of declarations."""
        with self._routes_lock:  # a client may be shared by threads (a writer, a reader)
            entity = self._routes.pop(route, None)
            if entity is None:
                entity = declare()
            self._routes[route] = entity
            while len(self._routes) > MAX_ROUTES:
                self._routes.popitem(last=False)[1].undeclare()
        deadline = time.monotonic() + timeout
        while not entity.matching_status.matching:
            if time.monotonic() > deadline:
                raise PlannerUnavailable(
                    f"no neuroplan service {what} (waited {timeout:g} s){self._others()}"
                )
            time.sleep(0.005)
        return entity

    def _others(self) -> str:
        """A hint naming the services that do answer, when this client's robot is not one."""
        found = [r for r in services(self.session) if r != self.robot]
        if not found:
            return ""
        return f"; services found: {', '.join(found)} (use --robot {found[0]})"

    # ------------------------------------------------------------------ inputs
    def _publisher(self, key: str) -> zenoh.Publisher:
        return self._matched(
            ("put", key),
            lambda: self.session.declare_publisher(key, encoding=zenoh.Encoding.APPLICATION_JSON),
            f"subscribes to {key}",
            self.timeout,
        )

    def _numbered(self, send: Callable[[bytes], Any]) -> Any:
        """Send with this client's next number (``protocol.pack_order``), numbers in the
        order the messages leave, whichever threads send them."""
        with self._send_lock:
            order = proto.pack_order(self._source, self._sent)
            self._sent += 1
            return send(order)

    def _on_outcome(self, sample: zenoh.Sample) -> None:
        raw = sample.payload.to_bytes()
        if self._source.encode() not in raw:  # another sender's: not worth decoding
            return
        try:
            msg = json.loads(raw)
        except ValueError:
            return
        with self._outcome_cond:
            if msg.get("ref") in self._outcomes:  # only the writes someone waits for
                self._outcomes[msg["ref"]] = msg
                self._outcome_cond.notify_all()

    def _send(self, key: str, payload: dict | None, wait: bool) -> dict | None:
        """A PUT (payload) or DELETE (None) numbered in this client's order; with ``wait`` the
        service's outcome for it: returned when accepted or coalesced (a later write to the
        key superseded it), raised as ``PlannerError`` with the protocol code when rejected,
        ``PlannerUnavailable`` when none comes within the timeout."""
        pub = self._publisher(key)
        body = None if payload is None else proto.encode(payload)

        def send(order: bytes) -> str:
            ref = order.decode()
            if wait:
                with self._outcome_cond:
                    self._outcomes[ref] = None
            if body is None:
                pub.delete(attachment=order)
            else:
                pub.put(body, attachment=order)
            return ref

        ref = self._numbered(send)
        if not wait:
            return None
        deadline = time.monotonic() + self.timeout
        with self._outcome_cond:
            while self._outcomes[ref] is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    del self._outcomes[ref]
                    raise OutcomeTimeout(
                        f"sent {key}, but the service has not said what became of it within "
                        f"{self.timeout:g} s: it may still apply it (see the world's version, "
                        "or wait longer with --timeout)"
                    )
                self._outcome_cond.wait(left)
            outcome = self._outcomes.pop(ref)
        assert outcome is not None
        if outcome["outcome"] == "rejected":
            raise PlannerError(outcome.get("code") or "invalid", outcome.get("detail") or "")
        return outcome

    def set_goal(self, q, goal_id: str | None = None, *, wait: bool = True) -> dict | None:
        """Set the target; with ``wait`` (the default) returns the service's outcome, and
        raises ``PlannerError`` if it rejected the goal (out of range, in collision). Every
        sending method takes ``wait=False`` to fire and forget, for high rates."""
        msg: dict[str, Any] = {"q": [float(v) for v in q]}
        if goal_id is not None:
            msg["id"] = goal_id
        return self._send(self.keys.goal, msg, wait)

    def set_goal_pose(
        self,
        link: str,
        position,
        quat=None,
        tolerance: dict[str, float] | None = None,
        goal_id: str | None = None,
        *,
        wait: bool = True,
    ) -> dict | None:
        """A goal as a pose of ``link``: origin at ``position`` (m), orientation ``quat`` (x, y,
        z, w) if given, within ``tolerance`` {"position": m, "angle": rad} (5 mm, 0.05 rad)."""
        msg = proto.pose_goal(link, position, quat, tolerance, goal_id)
        return self._send(self.keys.goal, msg, wait)

    def clear_goal(self, *, wait: bool = True) -> dict | None:
        return self._send(self.keys.goal, None, wait)

    def report_state(self, q, qd=None, *, wait: bool = True) -> dict | None:
        """The arm's configuration, and its joint velocities when known (rad/s): a path
        planned from it then starts at that velocity along the path."""
        msg: dict[str, Any] = {"q": [float(v) for v in q]}
        if qd is not None:
            msg["qd"] = [float(v) for v in qd]
        return self._send(self.keys.state, msg, wait)

    def put_obstacle(self, obstacle_id: str, obstacle: dict, *, wait: bool = True) -> dict | None:
        return self._send(self.keys.obstacle(obstacle_id), obstacle, wait)

    def remove_obstacle(self, obstacle_id: str, *, wait: bool = True) -> dict | None:
        return self._send(self.keys.obstacle(obstacle_id), None, wait)

    def set_world(self, obstacles: dict[str, dict], *, wait: bool = True) -> dict | None:
        return self._send(self.keys.world, {"obstacles": obstacles}, wait)

    def attach(
        self,
        object_id: str,
        link: str,
        shape: dict,
        *,
        allowed_contacts: list[str] | None = None,
        wait: bool = True,
    ) -> dict | None:
        """The arm holds ``shape`` (an obstacle's fields in ``link``'s frame) from now on; an
        obstacle ``object_id`` leaves the world while it is held."""
        msg = {"link": link, **shape}
        if allowed_contacts:
            msg["allowed_contacts"] = list(allowed_contacts)
        return self._send(self.keys.attachment(object_id), msg, wait)

    def detach(self, object_id: str, *, wait: bool = True) -> dict | None:
        """The arm lets go: the object becomes obstacle ``object_id`` where the arm's last
        reported state holds it."""
        return self._send(self.keys.attachment(object_id), None, wait)

    # ------------------------------------------------------------------ queries
    def _get(self, key: str, payload: dict | None = None, timeout: float | None = None) -> dict:
        timeout = self.timeout if timeout is None else timeout
        querier = self._matched(
            ("get", key, timeout),
            lambda: self.session.declare_querier(key, timeout=timeout),
            f"answers on {key}",
            timeout,
        )
        body = None if payload is None else proto.encode(payload)
        replies = self._numbered(lambda order: querier.get(payload=body, attachment=order))
        for reply in replies:
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
            err = reply.err.payload.to_bytes()
            try:
                body = json.loads(err)
                raise PlannerError(body.get("code", "invalid"), body.get("detail", ""))
            except ValueError:
                text = err.decode(errors="replace")
                if "timeout" in text.lower():
                    raise PlannerError("timeout", f"{key}: {text}") from None
                raise PlannerError("invalid", text) from None
        raise PlannerUnavailable(f"no neuroplan service answered on {key}")

    def plan(
        self, start, goal=None, timeout: float | None = None, goal_pose: dict | None = None
    ) -> dict:
        """A path from ``start`` to ``goal`` (joint values), to ``goal_pose`` (``{"link",
        "position", "quat"?}``, or ``{"pose": .., "tolerance": ..}``), or to the live goal."""
        req: dict[str, Any] = {"start": [float(v) for v in start]}
        if goal is not None:
            req["goal"] = [float(v) for v in goal]
        elif goal_pose is not None:
            req["goal"] = goal_pose if "pose" in goal_pose else {"pose": goal_pose}
        return self._get(self.keys.plan, req, timeout)

    def world(self) -> dict:
        return self._get(self.keys.world)

    def config(self) -> dict:
        return self._get(self.keys.config)

    def cspace(self) -> tuple[np.ndarray, int]:
        """The occupancy grid (bool, C order) and the world version it is for."""
        msg = self._get(self.keys.cspace)
        return proto.unpack_occupancy(msg["occupied"], msg["shape"]), msg["world_version"]

    def alive(self, timeout: float = 1.0) -> bool:
        return any(
            r.ok is not None
            for r in self.session.liveliness().get(self.keys.alive, timeout=timeout)
        )

    # ------------------------------------------------------------------ outputs
    def on(self, stream: str, callback: Callable[[dict], None]):
        """Call ``callback(payload)`` for each message of ``path``, ``status`` or ``events``;
        returns the subscriber (undeclared on close, or earlier with ``.undeclare()``)."""
        if stream not in proto.STREAMS:
            raise ValueError(f"stream must be one of {', '.join(proto.STREAMS)}")
        sub = self.session.declare_subscriber(
            getattr(self.keys, stream), lambda s: callback(json.loads(s.payload.to_bytes()))
        )
        self._subs.append(sub)
        return sub

    def subscribe(self, stream: str) -> Stream:
        """A queue of one output stream; subscribe before acting so no message is missed.

        Declarations travel asynchronously; a liveliness round trip to the service after
        declaring makes sure the service knows the subscriber before this returns."""
        s = Stream(self, stream)
        self.alive(timeout=1.0)
        return s
