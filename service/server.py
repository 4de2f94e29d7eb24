"""``neuroplan serve``: the long-running replanning service.

One loop owns the planner. Each turn drains every queued message (applied together), runs a
tick of field iterations, publishes what changed, and blocks on the queue once the field has
converged, so an idle service uses no CPU.
"""

from __future__ import annotations

import json
import logging
import queue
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


def load_planner_settings(path: str | None) -> dict:
    """Planner settings file (JSON): cells, arch, sphere_margin, params {a, b, ...}."""
    if not path:
        return {}
    try:
        settings = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read planner config {path}: {exc}") from exc
    unknown = set(settings) - {"cells", "arch", "sphere_margin", "params", "tick_iterations",
                               "plan_timeout_s"}
    if unknown:
        raise ValueError(f"planner config {path}: unknown settings {sorted(unknown)}")
    return settings


def serve(opts: ServeOptions, stop: threading.Event | None = None) -> int:
    from .core import ServiceCore
    from .planner import FieldParams, Planner
    from .transport import StartupError, ZenohTransport, session_config

    stop = stop or threading.Event()
    try:
        settings = load_planner_settings(opts.config)
        params = FieldParams(**settings.get("params", {}))
        t0 = time.perf_counter()
        planner = Planner(opts.robot, cells=settings.get("cells", 64), params=params,
                          arch=settings.get("arch", "cpu"),
                          sphere_margin=settings.get("sphere_margin", 0.01))
    except (ValueError, TypeError) as exc:
        log.error("bad configuration: %s", exc)
        return EXIT_CONFIG
    log.info("compiling kernels (cached after the first start) ...")
    log.info("kernels ready in %.1f s", planner.warm_up())
    listen = opts.listen or ([] if opts.connect or opts.zenoh_config else
                             [proto.DEFAULT_ENDPOINT])
    inbox: queue.Queue = queue.Queue()
    try:
        transport = ZenohTransport(opts.robot, session_config(listen, opts.connect,
                                                              opts.zenoh_config, opts.mode),
                                   inbox)
    except StartupError as exc:
        log.error("%s", exc)
        return EXIT_STARTUP
    core = ServiceCore(planner, opts.robot,
                       tick_iterations=settings.get("tick_iterations", 25),
                       plan_timeout_s=settings.get("plan_timeout_s", 5.0))
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    log.info("serving %s on %s (grid %s, %s layout) after %.1f s start-up", opts.robot,
             listen or opts.connect, planner.grid.cells, planner.layout, time.perf_counter() - t0)
    publish = transport.publish
    for name, payload in core.tick():
        publish(name, payload)
    try:
        while not stop.is_set():
            batch = []
            try:
                batch.append(inbox.get(timeout=0.2 if core.idle else 0.0))
                while True:
                    batch.append(inbox.get_nowait())
            except queue.Empty:
                pass
            outputs = []
            for msg in batch:
                if msg.kind == "sample":
                    outputs += core.handle_sample(msg.key, msg.payload)
                else:
                    outputs += _answer(core, transport, msg)
            if not core.idle or batch:
                outputs += core.tick()
            else:
                outputs += core.status_outputs()
            for name, payload in outputs:
                publish(name, payload)
    finally:
        transport.close()
        planner.close()
        log.info("stopped")
    return EXIT_OK


def _answer(core, transport, msg) -> list:
    keys = proto.Keys(core.robot_id)
    reply = lambda ok, payload, q=msg.query: transport.reply(q, ok, payload)  # noqa: E731
    if msg.key == keys.plan:
        return core.query_plan(msg.payload, reply)
    answers = {keys.world: core.query_world, keys.config: core.query_config,
               keys.cspace: core.query_cspace}
    fn = answers.get(msg.key)
    if fn is None:
        reply(False, {"code": "invalid", "detail": f"no queryable {msg.key}"})
    else:
        reply(True, fn())
    return []
