"""``neuroplan serve``: the long-running replanning service.

One loop owns the planner. Each turn drains every queued message (applied together), runs a
tick of field iterations, publishes what changed, and blocks on the queue once the field has
converged, so an idle service uses no CPU.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack
from functools import partial

from neuroplan.clients import protocol as proto
from neuroplan.service.planning.warm_up import warm_up
from neuroplan.service.runtime import messages
from neuroplan.service.runtime.commands import PutObstacle, put_runs
from neuroplan.service.runtime.inbox import Write
from neuroplan.service.runtime.settings import ServeSettings
from neuroplan.service.runtime.wire_errors import error_reply

log = logging.getLogger("neuroplan.serve")

EXIT_OK, EXIT_STARTUP, EXIT_CONFIG = 0, 2, 3


class StartFailed(Exception):
    """Start-up cannot go on; ``exit_code`` says why (EXIT_STARTUP or EXIT_CONFIG)."""

    def __init__(self, exit_code: int, message: str):
        super().__init__(message)
        self.exit_code = exit_code


class Server:
    """Start-up, the loop and shutdown of one service process.

    Whatever start-up opened is closed once, in reverse order, however the run ends; signal
    handlers installed for the run are restored after it."""

    def __init__(self, settings: ServeSettings, stop: threading.Event | None = None):
        self.settings = settings
        self.stop = stop or threading.Event()

    def run(self) -> int:
        with ExitStack() as resources:
            self._handle_signals(resources)
            try:
                self._start(resources)
            except StartFailed as exc:
                log.error("%s", exc)
                return exc.exit_code
            self._loop()
        log.info("stopped")
        return EXIT_OK

    # ------------------------------------------------------------------ start-up
    def _handle_signals(self, resources: ExitStack) -> None:
        """From the first moment: a stop during start-up (compiling, opening the view) ends
        cleanly once start-up is done, instead of killing the process mid-way."""
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous = signal.signal(sig, lambda *_: self.stop.set())
            resources.callback(signal.signal, sig, previous)

    def _start(self, resources: ExitStack) -> None:
        from neuroplan.service.runtime.core import ServiceCore
        from neuroplan.service.runtime.inbox import Inbox
        from neuroplan.service.zenoh_adapter.decode import WireDecoder

        s = self.settings
        t0 = time.perf_counter()
        try:
            planner = s.planner.build()
        except (ValueError, TypeError) as exc:
            raise StartFailed(EXIT_CONFIG, f"bad configuration: {exc}") from None
        resources.callback(planner.close)
        log.info("compiling kernels (cached after the first start) ...")
        log.info("kernels ready in %.1f s", warm_up(planner))
        self.planner = planner
        self.robot_id = s.robot_id or planner.chain.robot.name
        if not proto.valid_robot_id(self.robot_id):
            raise StartFailed(
                EXIT_CONFIG,
                f"robot id {self.robot_id!r} cannot be a key chunk: use letters, digits, '_', "
                "'-' or '.' (--robot-id)",
            )
        self.core = ServiceCore.from_settings(planner, s, self.robot_id)
        resources.callback(self.core.poses.close)  # its inverse kinematics' PyBullet client
        self.store = self._restore_state()
        keys = proto.Keys(self.robot_id)
        self.decoder = WireDecoder(keys, planner.dof, s.limits)
        self.inbox = Inbox(s.limits, keys.world, keys.obstacles + "/")
        self.transport = self._open_transport()
        resources.callback(self.transport.close)
        self.view = self._open_view()
        if self.view is not None:
            resources.callback(self.view.close)
        where = s.endpoints or s.connect or f"the endpoints of {s.zenoh_config}"
        log.info(
            "serving %s as %s on %s (grid %s, %s layout) after %.1f s start-up",
            s.robot,
            self.robot_id,
            where,
            planner.grid.cells,
            planner.layout,
            time.perf_counter() - t0,
        )

    def _restore_state(self):
        """The saved world and goal, before the session opens: nobody sees an older world."""
        from neuroplan.service.runtime import snapshot
        from neuroplan.service.runtime.state_store import StateError, StateStore

        if not self.settings.state_dir:
            return None
        try:
            store = StateStore(self.settings.state_dir)
            saved = store.load()
            if saved is not None:
                snapshot.restore(self.core, saved)
                log.info(
                    "restored world v%d (%d obstacles) and goal %s from %s",
                    self.planner.world_version,
                    len(self.planner.cspace.obstacles),
                    saved.get("goal"),
                    store.path,
                )
        except (StateError, ValueError, KeyError, TypeError) as exc:
            raise StartFailed(EXIT_CONFIG, f"state directory: {exc}") from None
        return store

    def _open_transport(self):
        from neuroplan.service.zenoh_adapter.transport import StartupError, ZenohTransport

        s = self.settings
        try:
            return ZenohTransport(
                self.robot_id,
                self.inbox,
                listen=s.endpoints,
                connect=s.connect,
                config_file=s.zenoh_config,
                mode=s.mode,
            )
        except StartupError as exc:
            raise StartFailed(EXIT_STARTUP, str(exc)) from None

    def _open_view(self):
        """Rerun streaming and PyBullet playback, when asked for (off by default: headless)."""
        from neuroplan.service.view.live_view import LiveView, ViewError

        vs = self.settings.view
        if not vs.enabled:
            return None
        key = proto.Keys(self.robot_id).path

        def report(contact) -> None:
            detail = (
                f"safety monitor: PyBullet finds path seq {contact.seq} (world "
                f"v{contact.world_version}) touching {', '.join(contact.obstacles)} "
                f"{contact.t:.2f} s into playback at q = {[round(v, 4) for v in contact.q]} rad"
            )
            self.transport.publish(*self.core.event(key, "contact", detail))

        try:
            p = self.planner
            view = LiveView(
                p.chain, p.grid, vs, report, grid_index=p.carried.grid_index.tolist(), own=p.own
            )
        except ViewError as exc:
            raise StartFailed(EXIT_STARTUP, str(exc)) from None
        if vs.save:
            log.info("recording to %s (open it with: rerun %s)", vs.save, vs.save)
        if view.viewer_url:
            log.info(
                "Rerun web viewer at %s (native viewer: rerun %s)", view.viewer_url, view.grpc_uri
            )
        return view

    # ------------------------------------------------------------------ the loop
    def _loop(self) -> None:
        from neuroplan.service.runtime import snapshot
        from neuroplan.service.runtime.state_store import ChangeWriter

        core, inbox = self.core, self.inbox
        persist: Callable[[], None] = lambda: None  # noqa: E731
        if self.store is not None:
            persist = ChangeWriter(
                self.store,
                partial(snapshot.persistent_key, core),
                partial(snapshot.persistent_state, core),
            )
        outputs = core.tick()
        while True:
            for channel, message in outputs:
                self.transport.publish(channel, message)
            if self.view is not None:
                self.view.observe(self.planner, outputs)
            if self.stop.is_set():
                return
            samples, queries, notices = inbox.take(0.2 if core.idle else 0.0)
            outputs = [core.event(n.key, n.code, n.detail) for n in notices]
            outputs += [
                core.outcome(s.key, s.ref, s.outcome, s.code, s.detail)
                for s in inbox.settled()
                # a coalesced write without a ref is one nobody could tell apart: under a burst
                # from plain publishers they would flood the outcomes key for no reader
                if s.ref is not None or s.outcome != "coalesced"
            ]
            outputs += self._inputs(samples)
            persist()  # before anything, an accepted outcome first, names the version
            for q in queries:
                outputs += self._guarded(q.key, partial(self._query, q))
            if not core.idle or samples or queries:
                outputs += core.tick()
            else:
                outputs += core.status_outputs()

    def _inputs(self, samples: list[Write]) -> list:
        """The writes taken together, in order: consecutive obstacle PUTs as one change
        (``ServiceCore.apply_puts``), one at a time again if that fails unforeseen."""
        decoded: list = []
        for w in samples:
            try:
                decoded.append((self.decoder.input(w.key, w.payload), w))
            except proto.ProtocolError as exc:
                decoded.append((exc, w))
        out = []
        for run in put_runs(decoded):
            if len(run) > 1:
                try:
                    puts = [(c, w.key, w.ref) for c, w in run if isinstance(c, PutObstacle)]
                    out += self.core.apply_puts(puts)
                    continue
                except Exception:
                    log.exception("obstacle PUTs together failed; applying them one at a time")
            for command, w in run:
                out += self._guarded(w.key, partial(self._input, command, w), write=w)
        return out

    def _input(self, command, write: Write) -> list:
        """One decoded write (or the ProtocolError its decoding raised) carried out."""
        if isinstance(command, proto.ProtocolError):
            return self.core.rejected(write.key, write.ref, command.code, command.detail)
        return self.core.apply(command, write.key, write.ref)

    def _query(self, msg) -> list:
        def reply(ok: bool, message: messages.Message, handle=msg.handle) -> None:
            self.transport.reply(handle, ok, message, msg.key)

        try:
            query = self.decoder.query(msg.key, msg.payload)
        except proto.ProtocolError as exc:
            reply(False, error_reply(exc))
            return [self.core.event(msg.key, exc.code, exc.detail)]
        return self.core.answer(query, reply, msg.key)

    def _guarded(self, key: str, handle: Callable[[], list], write: Write | None = None) -> list:
        """An input the checks did not foresee must not stop the service: log it with its
        traceback, report it (a write with its outcome), go on."""
        try:
            return handle()
        except Exception as exc:
            log.exception("unexpected error handling %s", key)
            detail = f"could not be handled: {type(exc).__name__}: {exc}"
            if write is None:
                return [self.core.event(key, "invalid", detail)]
            return self.core.rejected(key, write.ref, "invalid", detail)
