"""The bounded inbox and the state store on their own (no Zenoh, no planner)."""

import json
import threading
import time

import pytest

from neuroplan.service.runtime.inbox import Inbox, Query
from neuroplan.service.runtime.limits import Limits
from neuroplan.service.runtime.state_store import ChangeWriter, StateError, StateStore

WORLD, OBST = "np/world", "np/obstacles/"


def pairs(samples) -> list[tuple]:
    return [(w.key, w.payload) for w in samples]


def test_last_write_per_key_wins_in_order_of_last_writes():
    box = Inbox(Limits(rate_hz=1e6), WORLD, OBST)
    for k in range(1000):
        box.put_sample(f"{OBST}{k % 3}", str(k).encode())
    box.put_sample("np/goal", b"g")
    samples, queries, notices = box.take(0)
    assert pairs(samples) == [
        (f"{OBST}1", b"997"),
        (f"{OBST}2", b"998"),
        (f"{OBST}0", b"999"),
        ("np/goal", b"g"),
    ]
    assert box.coalesced == 997 and not queries and not notices


def test_every_write_is_handed_over_or_settled_with_its_ref():
    """Outcomes: the write the loop gets carries its sender's ref; a write superseded before
    the loop took it is settled as coalesced, an oversized one as rejected, each once."""
    box = Inbox(Limits(rate_hz=1e6, max_payload_bytes=10), WORLD, OBST)
    box.put_sample(f"{OBST}a", b"1", ("c1", 0))
    box.put_sample(f"{OBST}a", b"2", ("c1", 1))
    box.put_sample(f"{OBST}b", b"x" * 11, ("c1", 2))
    box.put_sample(f"{OBST}c", b"3", ("c1", 3))
    box.put_sample(WORLD, b"w", ("c1", 4))  # supersedes the waiting obstacle c
    samples, _, notices = box.take(0)
    assert [(w.key, w.ref) for w in samples] == [(WORLD, "c1/4")]
    settled = {(s.ref, s.outcome, s.code) for s in box.settled()}
    assert settled == {
        ("c1/0", "coalesced", None),
        ("c1/1", "coalesced", None),  # the world replaced obstacle a's newest write too
        ("c1/2", "rejected", "too_large"),
        ("c1/3", "coalesced", None),
    }
    assert [n.code for n in notices] == ["too_large"]
    assert box.settled() == []


def test_world_supersedes_waiting_obstacle_writes_but_not_later_ones():
    box = Inbox(Limits(rate_hz=1e6), WORLD, OBST)
    box.put_sample(f"{OBST}a", b"1")
    box.put_sample(WORLD, b"w")
    box.put_sample(f"{OBST}b", None)  # a DELETE after the world
    samples, _, _ = box.take(0)
    assert pairs(samples) == [(WORLD, b"w"), (f"{OBST}b", None)]


def test_rate_limit_coalesces_reports_once_and_keeps_the_latest():
    box = Inbox(Limits(rate_hz=20), WORLD, OBST)
    key = f"{OBST}x"
    box.put_sample(key, b"0")
    assert pairs(box.take(0)[0]) == [(key, b"0")]
    for k in range(1, 50):
        box.put_sample(key, str(k).encode())
    samples, _, notices = box.take(0)
    assert pairs(samples) == []  # held: taken less than 1/20 s ago
    assert [n.code for n in notices] == ["rate_limited"] and notices[0].key == key
    samples, _, notices = box.take(1.0)  # released when its period is over
    assert pairs(samples) == [(key, b"49")] and notices == []


def test_a_waiting_world_holds_back_writes_after_it():
    box = Inbox(Limits(rate_hz=20), WORLD, OBST)
    box.put_sample(WORLD, b"w0")
    box.take(0)
    box.put_sample(WORLD, b"w1")
    box.put_sample(f"{OBST}a", b"1")
    samples, _, _ = box.take(0)
    assert pairs(samples) == []
    assert pairs(box.take(1.0)[0]) == [(WORLD, b"w1"), (f"{OBST}a", b"1")]


def test_a_query_waits_for_the_writes_that_arrived_before_it_only():
    box = Inbox(Limits(rate_hz=20), WORLD, OBST)
    key = f"{OBST}x"
    box.put_sample(key, b"0")
    box.take(0)
    early = Query("np/world", None, "early")
    assert box.put_query(early)
    box.put_sample(key, b"1")  # rate-limited: held for a period
    late = Query("np/world", None, "late")
    assert box.put_query(late)
    box.put_sample(key, b"2")  # coalesced with 1: still older than the late query
    samples, queries, _ = box.take(0)
    assert pairs(samples) == [] and queries == [early]  # the early one is not held back
    samples, queries, _ = box.take(1.0)
    assert pairs(samples) == [(key, b"2")] and queries == [late]  # answered after the write


def test_numbered_messages_are_taken_in_their_senders_order():
    """The obstacle PUT sent after a world PUT arrives first (another Zenoh thread): it must
    not be superseded, and the query sent last must see both."""
    box = Inbox(Limits(rate_hz=1e6), WORLD, OBST)
    query = Query("np/world", None, "q")
    assert box.put_query(query, ("c", 2))
    box.put_sample(f"{OBST}a", b"1", ("c", 1))
    assert box.take(0) == ([], [], [])  # both wait for message 0
    box.put_sample(WORLD, b"w", ("c", 0))
    samples, queries, _ = box.take(0)
    assert pairs(samples) == [(WORLD, b"w"), (f"{OBST}a", b"1")] and queries == [query]


def test_a_lost_numbered_message_delays_the_next_ones_briefly():
    box = Inbox(Limits(rate_hz=1e6), WORLD, OBST)
    box.put_sample("np/goal", b"g", ("c", 1))  # message 0 was refused on the way
    t0 = time.monotonic()
    samples, _, _ = box.take(5.0)
    assert pairs(samples) == [("np/goal", b"g")] and 0.2 < time.monotonic() - t0 < 2.0


def test_limits_bound_memory_and_name_the_problem():
    box = Inbox(
        Limits(max_payload_bytes=100, max_obstacles=4, rate_hz=1e6, max_pending_queries=2),
        WORLD,
        OBST,
    )
    box.put_sample(f"{OBST}big", b"x" * 101)
    for k in range(50):
        box.put_sample(f"{OBST}{k}", b"{}")
    assert box.put_query(Query("np/plan", None, None))
    assert box.put_query(Query("np/plan", None, None))
    assert not box.put_query(Query("np/plan", None, None))
    samples, queries, notices = box.take(0)
    assert len(samples) == 4 + 8 and len(queries) == 2
    assert notices[0].code == "too_large" and "101 bytes" in notices[0].detail
    assert sum(n.code == "too_large" for n in notices) == 1 + 50 - 12


def test_take_wakes_on_a_write_from_another_thread():
    box = Inbox(Limits(), WORLD, OBST)
    threading.Timer(0.1, box.put_sample, ("np/goal", b"g")).start()
    t0 = time.monotonic()
    samples, _, _ = box.take(5.0)
    assert pairs(samples) == [("np/goal", b"g")] and time.monotonic() - t0 < 2.0


@pytest.mark.parametrize(
    "bad", [{"max_obstacles": 0}, {"rate_hz": "fast"}, {"bogus": 1}, {"max_points": True}]
)
def test_limit_settings_are_checked(bad):
    with pytest.raises(ValueError, match="limits"):
        Limits.from_settings(bad)


class _Core:
    """What ``_persist`` reads of the service core."""

    def __init__(self):
        self.version, self.goal = 0, None

    def persistent_key(self):
        return (self.version, self.goal, None)

    def persistent_state(self):
        return {"world_version": self.version, "obstacles": {}, "goal": self.goal, "goal_id": None}


def test_state_is_written_once_per_change(tmp_path):
    store, core = StateStore(tmp_path), _Core()
    persist = ChangeWriter(store, core.persistent_key, core.persistent_state)
    persist()
    assert store.writes == 0  # nothing changed since start-up
    for version in (1, 1, 1, 2):  # a turn that changed nothing writes nothing
        core.version = version
        persist()
    core.goal = [0.1, 0.2, 0.3]
    persist()
    assert store.writes == 3
    assert StateStore(tmp_path).load()["goal"] == [0.1, 0.2, 0.3]


def test_state_store_round_trip_and_refuses_a_corrupt_file(tmp_path):
    store = StateStore(tmp_path / "state")
    assert store.load() is None
    state = {
        "world_version": 7,
        "obstacles": {"a": {"shape": "sphere", "center": [0, 0, 1], "radius": 0.1}},
        "goal": [0.1, 0.2, 0.3],
        "goal_id": "g",
    }
    store.save(state)
    loaded = StateStore(tmp_path / "state").load()
    assert {k: v for k, v in loaded.items() if k != "format"} == state
    assert not list((tmp_path / "state").glob("*.tmp"))
    (tmp_path / "state" / "state.json").write_text('{"world_version": ')
    with pytest.raises(StateError, match="cannot read"):
        StateStore(tmp_path / "state").load()
    (tmp_path / "state" / "state.json").write_text(json.dumps({"obstacles": []}))
    with pytest.raises(StateError, match="not a neuroplan state file"):
        StateStore(tmp_path / "state").load()
