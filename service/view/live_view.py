"""The running service, mirrored into Rerun and replayed in PyBullet, beside the planning loop.

The loop only hands over snapshots (``world``, ``path``, ``activity``, ``status``); a separate,
lower-priority process owns the Rerun stream and the PyBullet world. A thread would share the
interpreter lock with the loop: measured, it made replanning 20% slower on 2 cores. Each path is
played back along its interpolated motion on the ``playback`` timeline; PyBullet checks every
frame against the URDF geometry, an independent safety monitor whose findings come back through
``on_contact`` (the service turns them into ``events``). Paths superseded by a newer one already
queued are logged but not played: the arm follows the newest.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import queue
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np

from neuroplan.service.cspace.grid import Grid
from neuroplan.service.cspace.held import parse_attached
from neuroplan.service.robot.attached import Attached
from neuroplan.service.robot.chain import PlanningChain
from neuroplan.service.robot.self_collision import SelfPairs
from neuroplan.service.runtime.messages import Message, as_dict
from neuroplan.service.view.playback import ArmPlayback, Contact
from neuroplan.service.view.settings import ViewSettings

log = logging.getLogger(__name__)

ACTIVITY_PERIOD_S = 0.5
WORLD_PERIOD_S = 0.1
START_TIMEOUT_S = 60.0
_STOP = ("stop",)


class ViewError(RuntimeError):
    """The view could not start (a port taken, an unwritable file, ...)."""


class LiveView:
    def __init__(
        self,
        chain: PlanningChain,
        grid: Grid,
        settings: ViewSettings,
        on_contact: Callable[[Contact], None] | None = None,
        grid_index: Sequence[int] | None = None,
        own: SelfPairs | None = None,
    ):
        """``grid_index``: which of the chain's joints the grid spans; ``own``: the arm's
        link pairs the playback's contact monitor checks against each other."""
        self.settings = settings
        self.on_contact = on_contact
        ctx = mp.get_context("spawn")  # never fork a process that runs Taichi's threads
        self._inbox = ctx.Queue()
        self._outbox = ctx.Queue()
        self._proc = ctx.Process(
            target=_worker_main,
            name="neuroplan-view",
            daemon=True,
            args=(chain, grid, grid_index, own, settings, self._inbox, self._outbox, os.getpid()),
        )
        self._proc.start()
        kind, detail = "error", f"no answer in {START_TIMEOUT_S} s"
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            try:
                kind, detail = self._outbox.get(timeout=0.2)
                break
            except queue.Empty:
                if not self._proc.is_alive():
                    kind, detail = "error", f"its process exited with {self._proc.exitcode}"
                    break
        if kind != "ready":
            self._proc.join(5)
            raise ViewError(f"the Rerun view did not start: {detail}")
        self.grpc_uri = detail
        self.viewer_url = f"http://localhost:{settings.web_port}/?url={detail}" if detail else None
        self._seen_version = -1
        self._world_t = self._activity_t = 0.0
        self._reader = threading.Thread(
            target=self._read_contacts, name="neuroplan-view-out", daemon=True
        )
        self._reader.start()

    # ------------------------------------------------------------------ called by the loop
    def observe(self, planner, outputs: list[tuple[str, Message]]) -> None:
        """After each loop turn: snapshot what changed (cheap copies) and hand it over. The
        occupancy goes only on a new world version; the field slice at most twice a second
        (and for every converged path), read through a kernel that copies one plane. The view
        process must keep up with the loop, or its queue would grow without bound."""
        now = time.monotonic()
        has_path = any(name == "path" for name, _ in outputs)
        if planner.world_version != self._seen_version and (
            has_path or now - self._world_t >= WORLD_PERIOD_S
        ):
            # at most ten world snapshots a second (the occupancy is the big log), but always
            # the world a published path was planned in; a burst's last world goes next turn
            self._seen_version, self._world_t = planner.world_version, now
            self.world(
                planner.world_version,
                {k: o.to_message() for k, o in planner.cspace.obstacles.items()},
                {k: a.to_message() for k, a in planner.attached.items()},
                planner.occupied,
            )
        for name, message in outputs:
            if name not in ("path", "status"):
                continue
            payload = as_dict(message)
            if name == "path":
                self.path(payload)
                if payload["converged"] or now - self._activity_t > ACTIVITY_PERIOD_S:
                    self._activity_t = now
                    i = planner.grid.cell_of(planner.carried.grid_part(payload["start"]))[0]
                    self.activity(
                        planner.field.encoded_slice(i), planner.floor, i, planner.iterations
                    )
            elif name == "status":
                self.status(payload)

    def world(
        self, version: int, obstacles: dict[str, dict], attached: dict[str, dict], occupied
    ) -> None:
        """``attached``: what the arm holds, as the ``world`` query lists it."""
        packed = np.packbits(occupied)
        self._inbox.put(("world", version, obstacles, attached, packed, occupied.shape))

    def path(self, payload: dict) -> None:
        self._inbox.put(("path", payload))

    def activity(
        self, encoded_slice: np.ndarray, floor: float, q1_index: int, iteration: int
    ) -> None:
        self._inbox.put(("activity", encoded_slice, floor, q1_index, iteration))

    def status(self, payload: dict) -> None:
        self._inbox.put(("status", payload))

    def close(self, timeout: float = 60.0) -> None:
        """Finish what is queued, then finish the recording."""
        self._inbox.put(_STOP)
        self._proc.join(timeout)
        if self._proc.is_alive():
            log.warning("the Rerun view did not finish in %.0f s; stopping it", timeout)
            self._proc.terminate()
        self._outbox.put(_STOP)
        self._reader.join(5)

    def _read_contacts(self) -> None:
        while True:
            item = self._outbox.get()
            if item == _STOP:
                return
            if item[0] == "contact" and self.on_contact is not None:
                self.on_contact(item[1])


# ---------------------------------------------------------------------- the view process
def _worker_main(
    chain, grid, grid_index, own, settings: ViewSettings, inbox, outbox, service_pid: int
) -> None:
    with contextlib.suppress(OSError):
        os.nice(10)  # planning first when the cores are busy
    try:
        worker = _ViewWorker(chain, grid, grid_index, own, settings, outbox)
    except Exception as exc:
        outbox.put(("error", f"{type(exc).__name__}: {exc}"))
        return
    outbox.put(("ready", worker.grpc_uri))
    try:
        worker.run(inbox, service_pid)
    finally:
        worker.close()


class _ViewWorker:
    def __init__(
        self,
        chain: PlanningChain,
        grid: Grid,
        grid_index: Sequence[int] | None,
        own: SelfPairs | None,
        settings: ViewSettings,
        outbox,
    ):
        import rerun as rr

        from neuroplan.service.view.rerun_log import RerunView

        self.settings, self.outbox = settings, outbox
        sinks: list[rr.FileSink | rr.GrpcServerSink] = (
            [rr.FileSink(settings.save)] if settings.save else []
        )
        self.grpc_uri = None
        if settings.serve:
            server = rr.GrpcServerSink(
                port=settings.grpc_port, server_memory_limit=settings.server_memory_limit
            )
            sinks.append(server)
            # it binds every interface; a browser on this host (or a published container
            # port) reaches it as localhost
            self.grpc_uri = server.uri.replace("0.0.0.0", "localhost")
        self.view = RerunView(
            chain, grid, sinks=sinks, app="neuroplan-serve", grid_index=grid_index
        )
        if settings.serve:
            rr.serve_web_viewer(
                web_port=settings.web_port, open_browser=False, connect_to=self.grpc_uri
            )
        self.bullet = None
        self.arm: ArmPlayback | None = None
        if settings.playback:
            from neuroplan.service.view.bullet_world import BulletWorld

            self.bullet = BulletWorld(chain, own=own)
            self.arm = ArmPlayback(
                self.view, self.bullet, settings.speed, settings.dt, self._contact
            )
        self._mirror: dict[str, dict] = {}
        self._held: dict[str, dict] = {}
        self._clock0 = time.monotonic()

    def _mirror_bullet(self, obstacles: dict[str, dict], attached: dict[str, Attached]) -> None:
        """PyBullet's world as the planner's: what changed is put, removed, held or let go."""
        assert self.bullet is not None
        for oid in set(self._mirror) - set(obstacles):
            self.bullet.remove(oid)
        for oid, o in obstacles.items():
            if self._mirror.get(oid) != o:
                self.bullet.put(oid, o)
        for oid in set(self._held) - set(attached):
            self.bullet.detach(oid)
        for oid, a in attached.items():
            if self._held.get(oid) != a.to_message():
                self.bullet.attach(a)
        self._mirror = dict(obstacles)
        self._held = {k: a.to_message() for k, a in attached.items()}

    def _now(self) -> float:
        """Playback seconds: the view's own clock, so the timeline runs in real time."""
        return time.monotonic() - self._clock0

    def _contact(self, contact: Contact) -> None:
        log.error("safety monitor: path seq %s touches %s", contact.seq, contact.obstacles)
        self.outbox.put(("contact", contact))

    def close(self) -> None:
        if self.arm is not None:
            self.arm.finish()
        if self.bullet is not None:
            self.bullet.close()
        self.view.close()

    def run(self, inbox, service_pid: int) -> None:
        """Until told to stop, or until the service is gone: its pid comes from the service
        itself, since it may be killed before this process gets here (then getppid() is
        already the reaper's)."""
        while True:
            if self.arm is not None:
                self.arm.advance(self._now())
            try:
                items = [inbox.get(timeout=self.settings.dt if self.arm is not None else 1.0)]
            except queue.Empty:
                if os.getppid() != service_pid:  # killed: do not linger on its ports
                    return
                continue
            while True:
                try:
                    items.append(inbox.get_nowait())
                except queue.Empty:
                    break
            last_path = max((i for i, it in enumerate(items) if it[0] == "path"), default=-1)
            for i, item in enumerate(items):
                if item == _STOP:
                    return
                try:
                    self._handle(item, play=i == last_path)
                except Exception:  # a viewer problem must never take the service down
                    log.exception("Rerun/PyBullet view failed on %s", item[0])

    def _handle(self, item: tuple, play: bool) -> None:
        kind = item[0]
        v = self.view
        v.cursor = max(v.cursor, self._now())
        if kind == "world":
            _, version, obstacles, attached, packed, shape = item
            occupied = np.unpackbits(packed, count=int(np.prod(shape))).reshape(shape) > 0
            held = {k: parse_attached(k, m) for k, m in attached.items()}
            v.obstacles(obstacles, version)
            v.held({k: a.to_message() for k, a in held.items()}, version)
            v.cspace(occupied, version)
            if self.bullet is not None:
                self._mirror_bullet(obstacles, held)
        elif kind == "path":
            p = item[1]
            waypoints = np.asarray(p["waypoints"], dtype=float)
            since_change = p.get("iterations_since_change", p["iterations"])
            v.path(waypoints, p["world_version"], since_change, p["planned_ms"])
            if p.get("goal_pose"):
                v.goal_pose(p["goal_pose"], np.asarray(p["goal"]), p["world_version"])
            if play and self.arm is not None:
                self.arm.follow(p, self._now())
        elif kind == "activity":
            _, s, floor, q1_index, iteration = item
            v.activity_slice(s, floor, iteration, q1_index)
        elif kind == "status":
            v.status(item[1])
