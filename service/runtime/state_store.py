"""The world and the goal on disk (``--state-dir``), so that a restarted service goes on.

The loop saves after applying a turn's inputs and before publishing or answering anything that
names the new world version, so a version anyone has seen is on disk. It writes only when the
world version or the goal changed, once per turn however many changes it applied. Each write is
atomic: a temporary file in the same folder, fsync, rename over the old one, fsync of the
folder. A crash leaves the old file or the new one, never a torn one.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable
from pathlib import Path

log = logging.getLogger(__name__)

STATE_FILE = "state.json"
FORMAT = 1


class StateError(RuntimeError):
    """The saved state cannot be read: the service refuses to start rather than forget it."""


class StateStore:
    def __init__(self, directory: str | Path):
        self.dir = Path(directory)
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StateError(f"cannot create the state directory {self.dir}: {exc}") from exc
        self.path = self.dir / STATE_FILE
        self.writes = 0

    def load(self) -> dict | None:
        """The saved state, or None on a first start."""
        if not self.path.exists():
            return None
        try:
            saved = json.loads(self.path.read_text())
        except (OSError, ValueError) as exc:
            raise StateError(
                f"cannot read {self.path}: {exc}; move it away to start with an empty world"
            ) from exc
        if (
            not isinstance(saved, dict)
            or saved.get("format") != FORMAT
            or not isinstance(saved.get("obstacles"), dict)
            or not isinstance(saved.get("world_version"), int)
        ):
            raise StateError(f"{self.path} is not a neuroplan state file (format {FORMAT})")
        return saved

    def save(self, state: dict) -> None:
        """Replace the file with ``state``; the caller writes only when it changed."""
        tmp = self.path.with_suffix(".tmp")
        with open(tmp, "w") as f:
            f.write(json.dumps({"format": FORMAT, **state}, sort_keys=True))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        fd = os.open(self.dir, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        self.writes += 1


class ChangeWriter:
    """Saves the state whenever it changed since the last save: at most one write per change,
    none for a turn that changed nothing. ``key_of`` is cheap and changes exactly when
    ``state_of`` does."""

    def __init__(
        self, store: StateStore, key_of: Callable[[], tuple], state_of: Callable[[], dict]
    ) -> None:
        self.store = store
        self.key_of, self.state_of = key_of, state_of
        self._saved = key_of()

    def __call__(self) -> None:
        key = self.key_of()
        if key != self._saved:
            self.store.save(self.state_of())
            self._saved = key
