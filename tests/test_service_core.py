"""The service's pure core on its own: wire bytes decoded by ``WireDecoder`` into commands,
``ServiceCore`` deciding, its publications and replies collected by a stand-in transport (no
process, no Zenoh). The planner is real: a small PUMA grid."""

from __future__ import annotations

import inspect
import json

import numpy as np
import pytest

from neuroplan.clients import protocol as proto
from neuroplan.service.cspace.occupancy import CSpace
from neuroplan.service.planning import errors
from neuroplan.service.planning.planner import Planner
from neuroplan.service.runtime import messages
from neuroplan.service.runtime.commands import (
    ClearGoal,
    ClearState,
    PlanQuery,
    PutObstacle,
    WorldQuery,
    put_runs,
)
from neuroplan.service.runtime.core import ServiceCore
from neuroplan.service.runtime.limits import Limits
from neuroplan.service.runtime.wire_errors import WIRE_CODES, wire_error
from neuroplan.service.zenoh_adapter.decode import WireDecoder

CELLS = (11, 9, 7)  # the field tests' grid: its kernels are compiled once
KEYS = proto.Keys("puma560")
GOAL = [2.0, -0.6, 1.0]
OTHER_GOAL = [-2.0, -0.4, 0.8]
START = [0.0, 0.0, 0.0]


class Transport:
    """What the Zenoh adapter does for the loop, in memory: bytes in through the decoder,
    publications and replies kept as they would be encoded."""

    def __init__(self, core: ServiceCore):
        self.core = core
        self.decoder = WireDecoder(KEYS, core.planner.dof, core.limits)
        self.published: list[tuple[str, dict]] = []
        self.replies: list[tuple[bool, dict]] = []

    def put(self, key: str, payload: dict | None, ref: str | None = None) -> list:
        data = None if payload is None else json.dumps(payload).encode()
        try:
            command = self.decoder.input(key, data)
        except proto.ProtocolError as exc:
            return self.send(self.core.rejected(key, ref, exc.code, exc.detail))
        return self.send(self.core.apply(command, key, ref))

    def get(self, key: str, payload: dict | None = None) -> list:
        query = self.decoder.query(key, None if payload is None else json.dumps(payload).encode())
        return self.send(self.core.answer(query, self.reply, key))

    def reply(self, ok: bool, message: messages.Message) -> None:
        self.replies.append((ok, json.loads(messages.encode(message))))

    def tick(self) -> list:
        return self.send(self.core.tick())

    def send(self, outputs: list) -> list:
        """Encode every output as the wire would, and return them decoded."""
        out = [(stream, json.loads(messages.encode(m))) for stream, m in outputs]
        self.published += out
        return out

    def stream(self, name: str) -> list[dict]:
        return [m for s, m in self.published if s == name]


@pytest.fixture
def core():
    planner = Planner("puma560", cells=CELLS)
    try:
        yield ServiceCore(
            planner,
            "puma560",
            tick_iterations=1,
            plan_timeout_s=60.0,
            status_period_s=3600.0,
            limits=Limits(),
        )
    finally:
        planner.close()


def tick_until(t: Transport, done, limit: int = 2000) -> int:
    for n in range(limit):
        if done():
            return n
        t.tick()
    raise AssertionError(f"not done after {limit} ticks")


def test_a_goal_and_a_state_give_a_path_from_the_state_to_the_goal(core):
    t = Transport(core)
    (ok,) = [m for s, m in t.put(KEYS.goal, {"q": GOAL, "id": "g1"}, "c/0") if s == "outcomes"]
    assert ok == {
        "key": KEYS.goal,
        "ref": "c/0",
        "outcome": "accepted",
        "world_version": 0,
        "code": None,
        "detail": None,
    }
    t.put(KEYS.state, {"q": START})
    tick_until(t, lambda: t.stream("path"))
    path = t.stream("path")[0]
    assert path["goal_id"] == "g1" and path["seq"] == 1 and path["world_version"] == 0
    np.testing.assert_allclose(path["waypoints"][0], START)
    np.testing.assert_allclose(path["waypoints"][-1], GOAL)
    assert path["trajectory"]["q"][-1] == pytest.approx(GOAL)
    assert path["clearance"] == 0.01  # an empty world: the margin everywhere
    tick_until(t, lambda: t.stream("status") and t.stream("status")[-1]["state"] == "converged")
    assert "reason" not in t.stream("status")[-1]  # only while something blocks the arm


def test_a_change_away_from_the_path_gets_the_kept_path_at_once_and_its_cells_next(core):
    """The path message for the changed world comes in the same tick, with the path and the
    timing it had (not timed again); the tick after counts the change's cells."""
    t = Transport(core)
    t.put(KEYS.goal, {"q": GOAL})
    t.put(KEYS.state, {"q": START})
    tick_until(t, lambda: t.stream("status") and t.stream("status")[-1]["state"] == "converged")
    before = t.stream("path")[-1]
    timed, untimed = [], core.planner.trajectory
    core.planner.trajectory = lambda *a, **k: timed.append(a) or untimed(*a, **k)
    away = {"shape": "sphere", "center": [0.0, 0.0, 3.0], "radius": 0.1}  # beyond reach
    t.put(KEYS.obstacle("away"), away)
    assert core.planner.cspace.pending
    t.tick()
    after = t.stream("path")[-1]
    assert after["world_version"] == before["world_version"] + 1 and after["seq"] > before["seq"]
    assert after["waypoints"] == before["waypoints"]
    assert after["trajectory"] == before["trajectory"] and not timed
    t.tick()
    assert not core.planner.cspace.pending and "away" in core.planner.cspace.obstacles


def test_a_refused_write_changes_nothing_and_names_what_was_wrong(core):
    t = Transport(core)
    t.put(KEYS.goal, {"q": GOAL})
    out = t.put(KEYS.goal, {"q": [9.0, 0.0, 0.0]}, "c/1")
    events = [m for s, m in out if s == "events"]
    (outcome,) = [m for s, m in out if s == "outcomes"]
    assert outcome["outcome"] == "rejected" and outcome["code"] == "out_of_range"
    assert events[0]["code"] == "out_of_range" and events[0]["key"] == KEYS.goal
    np.testing.assert_allclose(core.planner.goal, GOAL)
    out = t.put(KEYS.obstacle("ball"), {"shape": "sphere", "center": [0.5, 0, 0.5]}, "c/2")
    (outcome,) = [m for s, m in out if s == "outcomes"]
    assert (outcome["code"], outcome["detail"]) == ("invalid", "radius: missing")
    assert core.planner.world_version == 0 and not core.planner.cspace.obstacles


def test_a_plan_query_to_its_own_goal_lets_the_loop_go_on(core):
    """The query plans a tick at a time on the lent field: meanwhile writes are applied and
    answered, a goal sent meanwhile becomes the live goal afterwards, and the reply ends at
    the query's goal."""
    t = Transport(core)
    t.put(KEYS.goal, {"q": GOAL, "id": "live"})
    t.put(KEYS.state, {"q": START})
    tick_until(t, lambda: t.stream("path"))
    t.get(KEYS.plan, {"start": START, "goal": OTHER_GOAL})
    assert not t.replies  # one iteration per tick: not there yet
    out = t.put(KEYS.obstacle("far"), {"shape": "sphere", "center": [3, 3, 3], "radius": 0.1})
    assert [m["outcome"] for s, m in out if s == "outcomes"] == ["accepted"]
    newer = [1.5, -0.5, 1.2]
    t.put(KEYS.goal, {"q": newer, "id": "newer"})
    np.testing.assert_allclose(core.live_goal, newer)
    paths_before = len(t.stream("path"))
    tick_until(t, lambda: t.replies)
    ok, reply = t.replies[0]
    assert ok and reply["goal_id"] is None
    np.testing.assert_allclose(reply["waypoints"][-1], OTHER_GOAL)
    assert len(t.stream("path")) == paths_before  # nothing published from the lent field
    np.testing.assert_allclose(core.planner.goal, newer)  # the field is the live goal's again
    tick_until(t, lambda: t.stream("path")[-1]["goal_id"] == "newer")
    np.testing.assert_allclose(t.stream("path")[-1]["waypoints"][-1], newer)


def test_a_plan_query_for_the_live_goal_waits_while_the_field_is_lent(core):
    t = Transport(core)
    t.put(KEYS.goal, {"q": GOAL})
    t.get(KEYS.plan, {"start": START, "goal": OTHER_GOAL})
    t.get(KEYS.plan, {"start": START})
    tick_until(t, lambda: len(t.replies) == 2)
    ends = [r["waypoints"][-1] for ok, r in t.replies if ok]
    np.testing.assert_allclose(ends, [OTHER_GOAL, GOAL])


def test_obstacle_puts_taken_together_are_one_change_with_an_outcome_each(core):
    """Obstacle PUTs the loop takes together are rasterized in one batch and change the
    field once; each is checked on its own (the one past the obstacle limit is refused and
    changes nothing) and its outcome names the version it makes."""
    t = Transport(core)
    t.put(KEYS.goal, {"q": GOAL})
    t.put(KEYS.obstacle("x"), {"shape": "sphere", "center": [3, 3, 3], "radius": 0.1})
    core.limits = Limits(max_obstacles=3)
    balls = {
        k: {"shape": "sphere", "center": c, "radius": 0.1}
        for k, c in (("x", [0.5, 0, 0.5]), ("a", [0.3, 0.3, 0.6]), ("b", [0, 0.5, 0.4]))
    }
    balls["c"] = {"shape": "sphere", "center": [0.3, -0.4, 0.6], "radius": 0.1}
    puts = [
        (t.decoder.input(KEYS.obstacle(k), json.dumps(o).encode()), KEYS.obstacle(k), f"c/{n}")
        for n, (k, o) in enumerate(balls.items())
    ]
    batches = []
    raster = core.planner.cspace.raster
    inner = raster.rasterize_many
    raster.rasterize_many = lambda batch: batches.append(len(batch)) or inner(batch)
    out = t.send(core.apply_puts(puts))
    outcomes = {m["ref"]: m for s, m in out if s == "outcomes"}
    assert [
        (outcomes[f"c/{n}"]["outcome"], outcomes[f"c/{n}"]["world_version"]) for n in range(3)
    ] == [
        ("accepted", 2),
        ("accepted", 3),
        ("accepted", 4),
    ]
    assert (outcomes["c/3"]["outcome"], outcomes["c/3"]["code"]) == ("rejected", "too_large")
    assert batches == [3] and core.planner.world_version == 4
    assert set(core.planner.cspace.obstacles) == {"x", "a", "b"}
    fresh = CSpace(core.planner.cspace.chain, core.planner.grid)
    fresh.replace_all({k: balls[k] for k in ("x", "a", "b")})
    np.testing.assert_array_equal(core.planner.occupied, fresh.occupied)

    def refused(obstacles):
        raise errors.InvalidObstacle("shape", "refused here")

    core.planner.put_obstacles = refused  # the batch fails: each is tried alone, and says so
    out = t.send(core.apply_puts(puts[1:3]))
    assert [(m["ref"], m["outcome"]) for s, m in out if s == "outcomes"] == [
        ("c/1", "rejected"),
        ("c/2", "rejected"),
    ]
    assert core.planner.world_version == 4


def test_consecutive_obstacle_puts_of_distinct_ids_run_together():
    ball = {"shape": "sphere", "center": [0.5, 0, 0.5], "radius": 0.1}
    decoder = WireDecoder(KEYS, 3, Limits())
    put = {k: decoder.input(KEYS.obstacle(k), json.dumps(ball).encode()) for k in "abc"}
    assert isinstance(put["a"], PutObstacle)
    inputs = [(put["a"], 0), (put["b"], 1), (put["a"], 2), (ClearState(), 3), (put["c"], 4)]
    assert [[n for _, n in run] for run in put_runs(inputs)] == [[0, 1], [2], [3], [4]]


def test_queries_are_answered_from_the_core(core):
    t = Transport(core)
    core.answer(WorldQuery(), t.reply, KEYS.world)
    assert t.replies[-1] == (True, {"world_version": 0, "obstacles": {}, "attached": {}})
    t.get(KEYS.config)
    config = t.replies[-1][1]
    assert config["cells"] == list(CELLS) and config["robot"] == "puma560"
    assert (config["sphere_margin"], config["min_clearance"]) == (0.01, 0.002)
    t.get(KEYS.cspace)
    assert t.replies[-1][1]["shape"] == list(CELLS)
    out = core.answer(PlanQuery(tuple(START)), t.reply, KEYS.plan)
    assert t.replies[-1] == (
        False,
        {"code": "no_goal", "detail": "no goal is set and the query names none"},
    )
    assert [m.code for s, m in out if s == "events"] == ["no_goal"]


def test_the_decoder_turns_bad_bytes_into_named_protocol_errors():
    decoder = WireDecoder(KEYS, 3, Limits(max_points=10))
    cases = {
        (KEYS.goal, b"{"): "invalid",
        (KEYS.goal, b'{"q": [1, 2]}'): "invalid",
        (KEYS.state, b'{"q": [0, 0, 0], "qdd": [0, 0, 0]}'): "invalid",
        (KEYS.world, b'{"obstacles": {"a": {"shape": "sphere"}}}'): "invalid",
        (KEYS.obstacles + "/a*b", b"{}"): "invalid",
        (KEYS.world, None): "invalid",
        (
            KEYS.obstacle("p"),
            json.dumps({"shape": "points", "points": [[0, 0, 0]] * 11}).encode(),
        ): "invalid",
    }
    for (key, payload), code in cases.items():
        with pytest.raises(proto.ProtocolError) as err:
            decoder.input(key, payload)
        assert err.value.code == code, (key, payload)
    with pytest.raises(proto.ProtocolError, match=r"obstacles\.a\.center: missing"):
        decoder.input(KEYS.world, b'{"obstacles": {"a": {"shape": "sphere"}}}')
    assert isinstance(decoder.input(KEYS.goal, None), ClearGoal)


def test_every_planning_error_has_a_wire_code():
    kinds = [
        c
        for _, c in inspect.getmembers(errors, inspect.isclass)
        if issubclass(c, errors.PlanningError) and c is not errors.PlanningError
    ]
    assert set(kinds) == set(WIRE_CODES)
    assert set(WIRE_CODES.values()) <= set(proto.ERROR_CODES)
    err = wire_error(errors.GoalInCollision("goal [..] collides"))
    assert (err.code, err.detail) == ("goal_in_collision", "goal [..] collides")


def test_a_tick_ends_at_its_time_budget_so_inputs_are_looked_at_again(core):
    """With ``tick_s`` spent after the first iteration, a tick runs one iteration of its 1,000
    (the loop then takes what arrived meanwhile); without it, all of them or until valid."""
    core.tick_iterations, core.tick_s = 1000, 1e-9
    core.plans.tick_iterations, core.plans.tick_s = 1000, 1e-9
    t = Transport(core)
    t.put(KEYS.goal, {"q": GOAL})
    t.put(KEYS.state, {"q": START})
    before = core.planner.iterations
    t.tick()
    assert core.planner.iterations - before == 1
    core.tick_s = 60.0
    t.tick()
    assert core.planner.iterations - before > 2
