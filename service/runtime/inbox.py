"""What the Zenoh callbacks hand to the planning loop, bounded whatever the network sends.

Inputs are last-writer-wins per key (an obstacle id, the goal, the state, the world), so a key
written again before the loop took it keeps only its newest payload: nothing that decides the
final world is lost, and memory is bounded by the number of keys, itself bounded. A world PUT
supersedes obstacle writes still waiting. Each key is handed over at most ``rate_hz`` times a
second; faster writes are coalesced, and the loop is told once per second per key so it can say
so on ``events``. Queries wait in a bounded FIFO, each until every write that arrived before it
has been handed over (at most one rate period). Numbered messages are first put back in their
sender's order (``Resequencer``): a client that PUTs and then asks sees its PUT.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Any, NamedTuple

from neuroplan.clients.protocol import order_ref
from neuroplan.service.runtime.limits import Limits
from neuroplan.service.runtime.resequencer import Resequencer

Order = tuple[str, int] | None  # (sender, seq) from the message's attachment, if it has one


@dataclass(frozen=True)
class Notice:
    """Something the loop must report on ``events`` although no input reached it."""

    key: str
    code: str
    detail: str


class Write(NamedTuple):
    """One PUT (payload) or DELETE (None) handed to the loop; ``ref`` is the sender's order
    attachment, echoed in the write's outcome."""

    key: str
    payload: bytes | None
    ref: str | None = None


@dataclass(frozen=True)
class Settled:
    """A write the inbox settled itself, never handing it to the loop: ``rejected`` (too
    large, too many keys) or ``coalesced`` (a later write to its key superseded it)."""

    key: str
    ref: str | None
    outcome: str
    code: str | None = None
    detail: str | None = None


@dataclass
class Query:
    key: str
    payload: bytes | None
    handle: Any  # the transport's query object
    after: int = 0  # how many writes had arrived before it (set by the inbox)


class Inbox:
    def __init__(self, limits: Limits, world_key: str, obstacles_prefix: str):
        self.limits = limits
        self.world_key = world_key
        self.obstacles_prefix = obstacles_prefix
        self._cond = threading.Condition()
        self._pending: OrderedDict[str, tuple[bytes | None, str | None]] = OrderedDict()
        self._settled: list[Settled] = []
        self._arrived = 0  # writes accepted so far: their sequence numbers
        self._oldest: dict[str, int] = {}  # per pending key, its oldest write not handed over
        self._queries: deque[Query] = deque()
        self._order: Resequencer[tuple[str, Any, Any]] = Resequencer()
        self._notices: list[Notice] = []
        self._last_taken: dict[str, float] = {}
        self._window_start = time.monotonic()
        self._window_counts: dict[str, int] = {}
        self._reported: set[str] = set()
        self.coalesced = 0
        # keys the loop may be holding at once: every obstacle id plus a few fixed keys
        self._max_keys = limits.max_obstacles + 8

    # ------------------------------------------------------------------ producers (any thread)
    def put_sample(self, key: str, payload: bytes | None, order: Order = None) -> None:
        with self._cond:
            self._arrive(order, ("sample", key, (payload, order_ref(order))))
            self._cond.notify()

    def put_query(self, query: Query, order: Order = None) -> bool:
        """False when too many queries wait: the caller answers ``busy`` at once."""
        with self._cond:
            held = sum(kind == "query" for kind, _, _ in self._order.held())
            if len(self._queries) + held >= self.limits.max_pending_queries:
                self._arrive(order, ("skip", None, None))
                return False
            self._arrive(order, ("query", query, None))
            self._cond.notify()
            return True

    def skip(self, order: Order) -> None:
        """A numbered message the transport refused: later ones need not wait for it."""
        with self._cond:
            self._arrive(order, ("skip", None, None))
            self._cond.notify()

    def notice(self, notice: Notice) -> None:
        with self._cond:
            self._notices.append(notice)
            self._cond.notify()

    # ------------------------------------------------------------------ under the lock
    def _arrive(self, order: Order, item: tuple[str, Any, Any]) -> None:
        for ready in self._order.arrive(order, item, time.monotonic()):
            self._admit(ready)

    def _admit(self, item: tuple[str, Any, Any]) -> None:
        kind, a, b = item
        if kind == "sample":
            self._admit_sample(a, *b)
        elif kind == "query":
            a.after = self._arrived
            self._queries.append(a)

    def _admit_sample(self, key: str, payload: bytes | None, ref: str | None) -> None:
        now = time.monotonic()
        self._count(key, now)
        if payload is not None and len(payload) > self.limits.max_payload_bytes:
            self._reject(
                key,
                ref,
                f"payload of {len(payload)} bytes exceeds the limit of "
                f"{self.limits.max_payload_bytes}",
            )
        elif key not in self._pending and len(self._pending) >= self._max_keys:
            self._reject(
                key, ref, f"more than {self._max_keys} input keys waiting; this write was dropped"
            )
        else:
            if key == self.world_key:  # the whole world is replaced: drop what it replaces
                for k in [k for k in self._pending if k.startswith(self.obstacles_prefix)]:
                    self._supersede(k)
                    del self._oldest[k]
            if key in self._pending:
                self._supersede(key)  # re-inserted at the end: order of last writes
            self._pending[key] = (payload, ref)
            self._oldest.setdefault(key, self._arrived)
            self._arrived += 1

    def _reject(self, key: str, ref: str | None, detail: str) -> None:
        self._notices.append(Notice(key, "too_large", detail))
        self._settled.append(Settled(key, ref, "rejected", "too_large", detail))

    def _supersede(self, key: str) -> None:
        _, ref = self._pending.pop(key)
        self.coalesced += 1
        self._settled.append(Settled(key, ref, "coalesced"))

    def settled(self) -> list[Settled]:
        """The writes settled here since the last call (their outcomes are the loop's to
        publish)."""
        with self._cond:
            out, self._settled = self._settled, []
        return out

    def _count(self, key: str, now: float) -> None:
        if now - self._window_start >= 1.0:
            self._window_start, self._window_counts, self._reported = now, {}, set()
        if key not in self._window_counts and len(self._window_counts) >= self._max_keys:
            return
        n = self._window_counts.get(key, 0) + 1
        self._window_counts[key] = n
        if n > self.limits.rate_hz and key not in self._reported:
            self._reported.add(key)
            self._notices.append(
                Notice(
                    key,
                    "rate_limited",
                    f"more than "
                    f"{self.limits.rate_hz:g} writes per second; they are "
                    "coalesced and the latest one is applied",
                )
            )

    # ------------------------------------------------------------------ the loop
    def take(self, timeout: float) -> tuple[list[Write], list[Query], list[Notice]]:
        """Everything ready now, waiting up to ``timeout`` s for something to be."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                now = time.monotonic()
                for item in self._order.expired(now):
                    self._admit(item)
                samples, next_ready = self._ready(now)
                taken = {w.key for w in samples}
                waiting = min(
                    (n for k, n in self._oldest.items() if k not in taken), default=self._arrived
                )
                answerable = 0  # queries are FIFO and their ``after`` never decreases
                while (
                    answerable < len(self._queries) and self._queries[answerable].after <= waiting
                ):
                    answerable += 1
                if samples or answerable or self._notices:
                    break
                wait = deadline - now
                for at in (next_ready, self._order.next_expiry()):
                    if at is not None:
                        wait = min(wait, at - now)
                if wait <= 0:
                    break
                self._cond.wait(wait)
            for w in samples:
                del self._pending[w.key]
                del self._oldest[w.key]
                self._last_taken[w.key] = now
            if len(self._last_taken) > 2 * self._max_keys:  # forget keys idle for a while
                self._last_taken = {
                    k: t for k, t in self._last_taken.items() if now - t < 1.0 / self.limits.rate_hz
                }
            queries = [self._queries.popleft() for _ in range(answerable)]
            notices, self._notices = self._notices, []
        return samples, queries, notices

    def _ready(self, now: float) -> tuple[list[Write], float | None]:
        period = 1.0 / self.limits.rate_hz
        ready: list[Write] = []
        next_ready = None
        for key, (payload, ref) in self._pending.items():
            at = self._last_taken.get(key, -1e9) + period
            if at <= now:
                ready.append(Write(key, payload, ref))
                continue
            if next_ready is None or at < next_ready:
                next_ready = at
            if key == self.world_key:
                break  # writes after a waiting world must not be applied before it
        return ready, next_ready
