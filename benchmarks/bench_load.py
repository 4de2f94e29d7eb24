"""The service under a burst of obstacle updates from several publishers, with and without
``--state-dir`` (in the same run), on the default 64^3 grid.

    python -m benchmarks.bench_load [--cells 64] [--publishers 3] [--rate 2000] [--seconds 10]

Reports what was sent, how many world versions the service applied, how regularly status kept
coming, how much its memory grew, how long until the world equalled the last write of every id,
and the time to a valid path for that world.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from neuroplan.clients import PlannerClient
from tests.support.load import burst

from .common import print_table, write_json


def one_run(label: str, extra: list[str], args, tmp: Path, port: int) -> dict:
    endpoint = f"tcp/127.0.0.1:{port}"
    cfg = tmp / "planner.json"
    cfg.write_text(json.dumps({"cells": args.cells}))
    log = open(tmp / f"service-{label}.log", "w")  # noqa: SIM115
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "neuroplan.clients.cli",
            "--log-level",
            "WARNING",
            "serve",
            "--listen",
            endpoint,
            "--config",
            str(cfg),
            *extra,
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        with PlannerClient(connect=[endpoint], timeout=10) as c:
            deadline = time.time() + 300
            while not c.alive(timeout=0.5):
                if time.time() > deadline:
                    raise SystemExit("service did not start")
        return {
            "service": label,
            **burst(endpoint, proc.pid, args.publishers, args.rate, args.seconds),
        }
    finally:
        proc.terminate()
        proc.wait(timeout=60)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--publishers", type=int, default=3)
    ap.add_argument("--rate", type=float, default=2000.0, help="puts per second per publisher")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--port", type=int, default=17521)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rows = [
            one_run("in memory", [], args, Path(tmp), args.port),
            one_run("--state-dir", ["--state-dir", f"{tmp}/state"], args, Path(tmp), args.port),
        ]
    print_table(
        f"{args.publishers} publishers x {args.rate:g} obstacle puts/s for "
        f"{args.seconds:g} s ({args.cells}^3)",
        rows,
    )
    write_json("load", {"rows": rows, **vars(args)})


if __name__ == "__main__":
    main()
