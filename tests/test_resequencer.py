"""Each client's numbered messages handed over in its order (no Zenoh: the ordering alone)."""

import pytest

from neuroplan.clients.protocol import pack_order, parse_order
from neuroplan.service.runtime.resequencer import Resequencer


def test_out_of_order_messages_come_out_in_the_senders_order():
    r = Resequencer(hold_s=0.25)
    assert r.arrive(("a", 1), "a1", 0.0) == []  # waits for a0
    assert r.arrive(("b", 0), "b0", 0.0) == ["b0"]  # other senders are not held up
    assert r.arrive(None, "plain", 0.0) == ["plain"]  # unnumbered: straight through
    assert r.arrive(("a", 2), "a2", 0.0) == []
    assert r.arrive(("a", 0), "a0", 0.01) == ["a0", "a1", "a2"]
    assert r.held() == [] and r.next_expiry() is None


def test_a_lost_message_holds_the_later_ones_for_hold_s_only():
    r = Resequencer(hold_s=0.25)
    assert r.arrive(("a", 0), "a0", 0.0) == ["a0"]
    assert r.arrive(("a", 2), "a2", 1.0) == []  # a1 never comes
    assert r.arrive(("a", 4), "a4", 1.1) == []
    assert r.next_expiry() == pytest.approx(1.25)
    assert r.expired(1.2) == []
    assert r.expired(1.26) == ["a2"]  # the gap before a2 is given up ...
    assert r.expired(1.3) == []  # ... and a4's own wait started at 1.1
    assert r.expired(1.36) == ["a4"]
    assert r.arrive(("a", 1), "a1", 2.0) == ["a1"]  # late: handed over as it is
    assert r.arrive(("a", 5), "a5", 2.0) == ["a5"]
    assert r.gaps_given_up == 2


def test_bounds_on_senders_and_held_messages():
    r = Resequencer(hold_s=10.0, max_senders=2, max_held=3)
    assert r.arrive(("a", 1), "a1", 0.0) == []
    assert r.arrive(("b", 0), "b0", 0.0) == ["b0"]
    assert r.arrive(("c", 0), "c0", 0.0) == ["a1", "c0"]  # a is forgotten, its wait ends
    assert r.arrive(("c", 2), "c2", 0.0) == []
    assert r.arrive(("c", 4), "c4", 0.0) == []
    assert r.arrive(("b", 2), "b2", 0.0) == []
    assert r.arrive(("b", 3), "b3", 0.0) == ["b2", "b3"]  # over max_held: b's gap given up
    assert sorted(r.held()) == ["c2", "c4"]


@pytest.mark.parametrize(
    "attachment",
    [
        None,
        b"",
        b"nosep",
        b"a/",
        b"/3",
        b"a/-1",
        b"a/x",
        "a/\u00b2".encode(),
        b"\xff\xfe/1",
        b"a/" + b"9" * 200,
    ],
)
def test_attachments_that_are_not_an_order_are_ignored(attachment):
    assert parse_order(attachment) is None


def test_order_round_trip():
    assert parse_order(pack_order("5f3a/x", 17)) == ("5f3a/x", 17)
