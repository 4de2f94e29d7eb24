"""Putting each client's messages back in the order it sent them.

The service's subscriptions and queryables each deliver on a thread of their own, so a world
PUT, the obstacle PUT after it and the query after both may reach the inbox in any order. A
client that numbers its messages (``protocol.pack_order``) gets them handed over in its order;
a message waits at most ``hold_s`` for an earlier one, which may have been lost on the way or
refused before it got here. Messages without a number pass straight through.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Generic, TypeVar

Item = TypeVar("Item")


@dataclass
class _Sender(Generic[Item]):
    expected: int = 0  # a client counts from 0; a sender seen first mid-count waits hold_s once
    held: dict[int, tuple[float, Item]] = field(default_factory=dict)  # seq -> (arrived, item)


class Resequencer(Generic[Item]):
    """Not thread-safe: the inbox calls it under its own lock."""

    def __init__(self, hold_s: float = 0.25, max_senders: int = 256, max_held: int = 1024):
        self.hold_s = hold_s
        self.max_senders = max_senders
        self.max_held = max_held  # over all senders: beyond it a sender's gaps are given up
        self._senders: OrderedDict[str, _Sender[Item]] = OrderedDict()
        self._held = 0
        self.gaps_given_up = 0

    def arrive(self, order: tuple[str, int] | None, item: Item, now: float) -> list[Item]:
        """The items to hand over now, in their senders' order (``item`` among them or not)."""
        if order is None:
            return [item]
        source, seq = order
        sender = self._senders.pop(source, None) or _Sender()
        self._senders[source] = sender  # most recently heard last
        ready: list[Item] = []
        while len(self._senders) > self.max_senders:  # the longest silent one goes
            ready += self._give_up(self._senders.popitem(last=False)[1], everything=True)
        if seq < sender.expected:  # after its gap was given up: late, hand it over as it is
            return [*ready, item]
        self._held += seq not in sender.held
        sender.held[seq] = (now, item)
        if self._held > self.max_held:
            return ready + self._give_up(sender, everything=True)
        return ready + self._drain(sender)

    def expired(self, now: float) -> list[Item]:
        """Held items whose wait is over, handed over with what they were waiting behind."""
        ready: list[Item] = []
        if not self._held:
            return ready
        for sender in self._senders.values():
            while sender.held and min(t for t, _ in sender.held.values()) <= now - self.hold_s:
                ready += self._give_up(sender)
        return ready

    def next_expiry(self) -> float | None:
        if not self._held:
            return None
        times = [t for s in self._senders.values() for t, _ in s.held.values()]
        return min(times) + self.hold_s if times else None

    def held(self) -> list[Item]:
        if not self._held:
            return []
        return [item for s in self._senders.values() for _, item in s.held.values()]

    def _drain(self, sender: _Sender[Item]) -> list[Item]:
        ready = []
        while sender.expected in sender.held:
            ready.append(sender.held.pop(sender.expected)[1])
            sender.expected += 1
            self._held -= 1
        return ready

    def _give_up(self, sender: _Sender[Item], everything: bool = False) -> list[Item]:
        """Skip the gap before the first held item (all gaps with ``everything``)."""
        ready = []
        while sender.held:
            self.gaps_given_up += 1
            sender.expected = min(sender.held)
            ready += self._drain(sender)
            if not everything:
                break
        return ready
