"""The service under a burst of obstacle updates from several publishers, with and without
``--state-dir`` (in the same run), on the default 64^3 grid.

    python -m benchmarks.bench_load [--cells 64] [--publishers 3] [--rate 2000] [--seconds 10]

Reports what was sent, how many world versions the service applied, how regularly status kept
coming, how much its memory grew, how long until the world equalled the last write of every id,
and the time to a valid path for that world.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from tests.support.load import burst
from tests.support.service_proc import free_port, start_service, stop, wait_alive

from .common import print_table, write_json


def one_run(label: str, extra: list[str], args, tmp: Path) -> dict:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = start_service(tmp, port, extra=extra, settings={"cells": args.cells})
    try:
        wait_alive(proc, endpoint, timeout=300)
        return {
            "service": label,
            **burst(endpoint, proc.pid, args.publishers, args.rate, args.seconds),
        }
    finally:
        stop(proc, timeout=60)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--publishers", type=int, default=3)
    ap.add_argument("--rate", type=float, default=2000.0, help="puts per second per publisher")
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rows = [
            one_run("in memory", [], args, Path(tmp)),
            one_run("--state-dir", ["--state-dir", f"{tmp}/state"], args, Path(tmp)),
        ]
    print_table(
        f"{args.publishers} publishers x {args.rate:g} obstacle puts/s for "
        f"{args.seconds:g} s ({args.cells}^3)",
        rows,
    )
    write_json("load", {"rows": rows, **vars(args)})


if __name__ == "__main__":
    main()
