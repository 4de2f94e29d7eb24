"""One output stream of a service as a queue: what ``PlannerClient.subscribe`` returns."""

from __future__ import annotations

import queue
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

from .errors import PlannerError

if TYPE_CHECKING:
    from .client import PlannerClient


class Stream:
    """Messages of one output stream, in arrival order."""

    def __init__(self, client: PlannerClient, name: str):
        self._client = client
        self._queue: queue.Queue = queue.Queue()
        self._sub = client.on(name, self._queue.put)
        self.name = name

    def next(self, timeout: float = 10.0) -> dict:
        try:
            return self._queue.get(timeout=timeout)
        except queue.Empty:
            raise PlannerError("timeout", f"no {self.name} message in {timeout} s") from None

    def wait(self, predicate: Callable[[dict], bool], timeout: float = 10.0) -> dict:
        """The first message satisfying ``predicate`` within ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise PlannerError("timeout", f"no matching {self.name} message in {timeout} s")
            msg = self.next(left)
            if predicate(msg):
                return msg

    def __iter__(self) -> Iterator[dict]:
        while True:
            yield self._queue.get()

    def close(self) -> None:
        if self._sub in self._client._subs:
            self._sub.undeclare()
            self._client._subs.remove(self._sub)
