"""Property-based bad input against the real service process: it stays up, nothing changes,
and every bad message gets its own ``events`` error (and queries an error reply)."""

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from neuroplan.clients import PlannerClient, PlannerError

from .support.scenarios import SMALL_SPHERE as KEEP
from .support.service_proc import free_port, service_output, start_service, stop, wait_alive

pytestmark = pytest.mark.slow  # runs the service (or the demo) as a process

MAX_PAYLOAD = 65536


@pytest.fixture(scope="module")
def fuzzed(tmp_path_factory):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = start_service(
        tmp_path_factory.mktemp("fuzz"),
        port,
        settings={"limits": {"max_payload_bytes": MAX_PAYLOAD, "rate_hz": 1e6}},
    )
    wait_alive(proc, endpoint)
    with PlannerClient(connect=[endpoint], timeout=5.0) as c:
        c.set_world({"keep": KEEP})
        c.set_goal([0.5, 0.2, 0.1])
        events = c.subscribe("events")
        before = c.world()
        assert before["obstacles"] == {"keep": KEEP}
        yield c, events, before, proc
    assert proc.poll() is None, service_output(proc)
    assert stop(proc) == 0


# ---------------------------------------------------------------------- payload strategies
json_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.text(max_size=8),
    st.floats(allow_nan=False, allow_infinity=False),
)
json_value = st.recursive(
    json_leaf,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
not_an_object = json_value.filter(lambda v: not isinstance(v, dict))


def _dump(v) -> bytes:
    return json.dumps(v).encode()


garbage = st.binary(min_size=1, max_size=64).map(lambda b: b"\xff" + b)  # never UTF-8 JSON
huge = st.integers(MAX_PAYLOAD, 2 * MAX_PAYLOAD).map(
    lambda n: b'{"q": [' + b"0," * (n // 2) + b"0]}"
)
nested = st.integers(2_000, 60_000).map(lambda n: b"[" * n + b"]" * n)
non_finite = st.sampled_from([b"NaN", b"Infinity", b"-Infinity"])
bad_number = st.one_of(
    st.floats(min_value=7.0, max_value=1e300), st.floats(max_value=-7.0, min_value=-1e300)
)


def _is_vector3(v) -> bool:
    return isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) for x in v)


not_a_vector3 = json_value.filter(lambda v: not _is_vector3(v))
bad_joints = st.one_of(
    not_a_vector3,
    st.lists(bad_number, min_size=3, max_size=3),  # far outside the joint ranges
    st.lists(st.floats(-1, 1), min_size=0, max_size=2),
    st.lists(st.floats(-1, 1), min_size=4, max_size=6),
)


joints_with_nan = st.tuples(non_finite, st.integers(0, 2)).map(
    lambda t: (
        '{"q": [' + ", ".join(t[0].decode() if i == t[1] else "0.1" for i in range(3)) + "]}"
    ).encode()
)
bad_joints_message = st.one_of(  # for goal and state alike
    st.fixed_dictionaries({"q": bad_joints}).map(_dump),
    joints_with_nan,
    st.fixed_dictionaries({"q": st.just([0.1, 0.1, 0.1]), "bogus": json_value}).map(_dump),
    st.dictionaries(
        st.text(max_size=5).filter(lambda k: k not in ("q", "id")), json_value, max_size=3
    ).map(_dump),
)


shape_name = st.text(max_size=10).filter(
    lambda s: s not in ("box", "sphere", "capsule", "plane", "points", "voxels")
)
coords = st.lists(st.floats(-2, 2), min_size=3, max_size=3)
bad_obstacle = st.one_of(
    st.fixed_dictionaries({"shape": shape_name, "center": coords}),
    st.fixed_dictionaries(
        {
            "shape": st.just("sphere"),
            "center": coords,
            "radius": st.one_of(
                st.floats(max_value=0), st.text(), st.floats(min_value=1e4, max_value=1e300)
            ),
        }
    ),
    st.fixed_dictionaries(
        {
            "shape": st.just("box"),
            "center": coords,
            "half_extents": st.lists(st.floats(-1, 0), min_size=3, max_size=3),
        }
    ),
    st.fixed_dictionaries(
        {
            "shape": st.just("sphere"),
            "radius": st.just(0.1),
            "center": st.lists(bad_number.map(lambda x: x * 1e3), min_size=3, max_size=3),
        }
    ),
    st.fixed_dictionaries(
        {"shape": st.just("sphere"), "center": coords, "radius": st.just(0.1), "colour": json_value}
    ),
    st.fixed_dictionaries(
        {
            "shape": st.just("points"),
            "radius": st.just(0.05),
            "points": st.lists(st.lists(st.floats(-1, 1), max_size=2), min_size=1, max_size=3),
        }
    ),
    st.fixed_dictionaries(
        {"shape": st.just("capsule"), "p0": coords, "p1": not_a_vector3, "radius": st.just(0.05)}
    ),
)
common_bad = st.one_of(garbage, huge, nested, non_finite, not_an_object.map(_dump))

CASES = {
    "goal": st.one_of(common_bad, bad_joints_message),
    "state": st.one_of(common_bad, bad_joints_message),
    "obstacles/fuzz": st.one_of(common_bad, bad_obstacle.map(_dump)),
    "world": st.one_of(
        common_bad,
        st.fixed_dictionaries({"obstacles": not_an_object}).map(_dump),
        st.fixed_dictionaries(
            {"obstacles": st.fixed_dictionaries({"ok": st.just(KEEP), "bad": bad_obstacle})}
        ).map(_dump),
        st.fixed_dictionaries({"obstacles": st.just({}), "extra": json_value}).map(_dump),
    ),
}


def _check_event(events, key: str) -> dict:
    e = events.next(timeout=10)
    assert e["key"] == key, e
    assert e["code"] in ("invalid", "out_of_range", "too_large") and e["detail"]
    return e


@pytest.mark.parametrize("suffix", list(CASES))
def test_bad_input_on_every_key_changes_nothing(fuzzed, suffix):
    client, events, before, proc = fuzzed
    key = f"neuroplan/puma560/{suffix}"
    count = {"n": 0}

    @settings(
        max_examples=500,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(CASES[suffix])
    def one(payload):
        client.session.put(key, payload)
        _check_event(events, key)
        count["n"] += 1

    one()
    assert count["n"] >= 500
    assert proc.poll() is None, service_output(proc)
    assert client.world() == before


plan_requests = st.one_of(
    common_bad,
    st.fixed_dictionaries({"start": bad_joints}).map(_dump),
    st.fixed_dictionaries({"start": st.just([0.0, 0.0, 0.0]), "goal": bad_joints}).map(_dump),
    st.fixed_dictionaries({"start": st.just([0.0, 0.0, 0.0]), "why": json_value}).map(_dump),
)


def test_bad_plan_queries_get_error_replies_and_events(fuzzed):
    client, events, before, _ = fuzzed
    key = "neuroplan/puma560/plan"

    @settings(
        max_examples=300,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(plan_requests)
    def one(payload):
        replies = list(client.session.get(key, payload=payload, timeout=10))
        assert len(replies) == 1 and replies[0].err is not None
        body = json.loads(replies[0].err.payload.to_bytes())
        assert body["code"] in ("invalid", "out_of_range", "too_large")
        _check_event(events, key)

    one()
    assert client.world() == before
    # still planning normally afterwards
    r = client.plan([0.0, 0.0, 0.0], timeout=10)
    assert math.isclose(r["waypoints"][-1][0], 0.5)
    with pytest.raises(PlannerError):
        client.plan([0.0, 0.0, 99.0])
