"""``neuroplan serve``: the long-running replanning service.

One loop owns the planner. Each turn drains every queued message (applied together), runs a
tick of field iterations, publishes what changed, and blocks on the queue once the field has
converged, so an idle service uses no CPU.
"""

from __future__ import annotations

import json
import logging
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from neuroplan.clients import protocol as proto

log = logging.getLogger("neuroplan.serve")

EXIT_OK, EXIT_STARTUP, EXIT_CONFIG = 0, 2, 3


@dataclass
class ServeOptions:
    robot: str = proto.DEFAULT_ROBOT
    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    zenoh_config: str | None = None
    config: str | None = None
    mode: str = "peer"
    rerun_save: str | None = None
    rerun_serve: bool = False
    rerun_grpc_port: int = 9876
    rerun_web_port: int = 9090
    playback: bool = True
    state_dir: str | None = None


def load_planner_settings(path: str | None) -> dict:
    """Planner settings file (JSON): cells, arch, sphere_margin, params {a, b, ...}."""
    if not path:
        return {}
    try:
        settings = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read planner config {path}: {exc}") from exc
    unknown = set(settings) - {
        "cells",
        "arch",
        "sphere_margin",
        "params",
        "tick_iterations",
        "plan_timeout_s",
        "playback_speed",
        "playback_dt",
        "limits",
    }
    if unknown:
        raise ValueError(f"planner config {path}: unknown settings {sorted(unknown)}")
    return settings


def serve(opts: ServeOptions, stop: threading.Event | None = None) -> int:
    from neuroplan.service.planning.planner import FieldParams, Planner
    from neuroplan.service.runtime.core import ServiceCore
    from neuroplan.service.runtime.inbox import Inbox, Limits
    from neuroplan.service.runtime.state_store import StateError, StateStore
    from neuroplan.service.view.live_view import ViewError
    from neuroplan.service.zenoh_adapter.transport import (
        StartupError,
        ZenohTransport,
        session_config,
    )

    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        # From the first moment: a stop during start-up (compiling, opening the view) ends
        # cleanly once start-up is done, instead of killing the process mid-way.
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    try:
        settings = load_planner_settings(opts.config)
        params = FieldParams(**settings.get("params", {}))
        limits = Limits.from_settings(settings.get("limits", {}))
        t0 = time.perf_counter()
        planner = Planner(
            opts.robot,
            cells=settings.get("cells", 64),
            params=params,
            arch=settings.get("arch", "cpu"),
            sphere_margin=settings.get("sphere_margin", 0.01),
        )
    except (ValueError, TypeError) as exc:
        log.error("bad configuration: %s", exc)
        return EXIT_CONFIG
    log.info("compiling kernels (cached after the first start) ...")
    log.info("kernels ready in %.1f s", planner.warm_up())
    core = ServiceCore(
        planner,
        opts.robot,
        tick_iterations=settings.get("tick_iterations", 25),
        plan_timeout_s=settings.get("plan_timeout_s", 5.0),
        limits=limits,
    )
    store = None
    if opts.state_dir:
        try:
            store = StateStore(opts.state_dir)
            saved = store.load()
            if saved is not None:  # before the session opens: nobody sees an older world
                core.restore(saved)
                log.info(
                    "restored world v%d (%d obstacles) and goal %s from %s",
                    planner.world_version,
                    len(planner.cspace.obstacles),
                    saved.get("goal"),
                    store.path,
                )
        except (StateError, ValueError, KeyError, TypeError) as exc:
            log.error("state directory: %s", exc)
            planner.close()
            return EXIT_CONFIG
    listen = opts.listen or ([] if opts.connect or opts.zenoh_config else [proto.DEFAULT_ENDPOINT])
    keys = proto.Keys(opts.robot)
    inbox = Inbox(limits, keys.world, keys.obstacles + "/")
    try:
        transport = ZenohTransport(
            opts.robot,
            session_config(listen, opts.connect, opts.zenoh_config, opts.mode),
            inbox,
            watch_routers=opts.mode == "client",
        )
    except StartupError as exc:
        log.error("%s", exc)
        planner.close()
        return EXIT_STARTUP
    try:
        view = _open_view(opts, settings, planner, transport)
    except ViewError as exc:
        log.error("%s", exc)
        transport.close()
        planner.close()
        return EXIT_STARTUP
    where = listen or opts.connect or f"the endpoints of {opts.zenoh_config}"
    log.info(
        "serving %s on %s (grid %s, %s layout) after %.1f s start-up",
        opts.robot,
        where,
        planner.grid.cells,
        planner.layout,
        time.perf_counter() - t0,
    )
    publish = transport.publish
    saved_key = core.persistent_key()
    outputs = core.tick()
    try:
        while True:
            for name, payload in outputs:
                publish(name, payload)
            if view is not None:
                view.observe(planner, outputs)
            if stop.is_set():
                break
            samples, queries, notices = inbox.take(0.2 if core.idle else 0.0)
            outputs = [core.event(n.key, n.code, n.detail) for n in notices]
            for key, payload in samples:
                outputs += _guarded(core, key, lambda k=key, v=payload: core.handle_sample(k, v))
            saved_key = _persist(store, core, saved_key)  # before anything names the version
            for q in queries:
                outputs += _guarded(core, q.key, lambda q=q: _answer(core, transport, q))
            saved_key = _persist(store, core, saved_key)  # a plan query may set the goal
            if not core.idle or samples or queries:
                outputs += core.tick()
            else:
                outputs += core.status_outputs()
    finally:
        if view is not None:
            view.close()
        transport.close()
        planner.close()
        log.info("stopped")
    return EXIT_OK


def _persist(store, core, saved_key: tuple) -> tuple:
    """Write the state when it changed since the last write (one write per change of turn)."""
    key = core.persistent_key()
    if store is not None and key != saved_key:
        store.save(core.persistent_state())
    return key


def _guarded(core, key: str, handle) -> list:
    """An input the checks did not foresee must not stop the service: log it with its
    traceback, report it, go on."""
    try:
        return handle()
    except Exception as exc:
        log.exception("unexpected error handling %s", key)
        return [core.event(key, "invalid", f"could not be handled: {type(exc).__name__}: {exc}")]


def _open_view(opts: ServeOptions, settings: dict, planner, transport):
    """Rerun streaming and PyBullet playback, when asked for (off by default: headless)."""
    from neuroplan.service.view.live_view import LiveView, ViewSettings

    vs = ViewSettings(
        save=opts.rerun_save,
        serve=opts.rerun_serve,
        grpc_port=opts.rerun_grpc_port,
        web_port=opts.rerun_web_port,
        playback=opts.playback,
        speed=settings.get("playback_speed", 0.6),
        dt=settings.get("playback_dt", 0.05),
    )
    if not vs.enabled:
        return None
    key = proto.Keys(opts.robot).path

    def report(contact) -> None:
        transport.publish(
            "events",
            {
                "key": key,
                "code": "contact",
                "detail": f"safety monitor: PyBullet finds path seq {contact.seq} (world "
                f"v{contact.world_version}) touching {', '.join(contact.obstacles)} "
                f"{contact.t:.2f} s into playback at q = "
                f"{[round(v, 4) for v in contact.q]} rad",
            },
        )

    view = LiveView(planner.chain, planner.grid, vs, on_contact=report)
    if vs.save:
        log.info("recording to %s (open it with: rerun %s)", vs.save, vs.save)
    if view.viewer_url:
        log.info("Rerun web viewer at %s (native viewer: rerun %s)", view.viewer_url, view.grpc_uri)
    return view


def _answer(core, transport, msg) -> list:
    keys = proto.Keys(core.robot_id)
    reply = lambda ok, payload, q=msg.handle: transport.reply(q, ok, payload)  # noqa: E731
    if msg.key == keys.plan:
        return core.query_plan(msg.payload, reply)
    answers = {
        keys.world: core.query_world,
        keys.config: core.query_config,
        keys.cspace: core.query_cspace,
    }
    fn = answers.get(msg.key)
    if fn is None:
        reply(False, {"code": "invalid", "detail": f"no queryable {msg.key}"})
    else:
        reply(True, fn())
    return []
