"""What a planner costs to build: the first in a process, a second alive beside it, and one
built after another was closed (the field pool's case).

    python -m benchmarks.bench_startup [--cells 64]
"""

from __future__ import annotations

import argparse
import time

from neuroplan.service import Planner
from neuroplan.service.planning.warm_up import warm_up

from .common import print_table, write_json


def timed(cells: int) -> tuple[Planner, dict]:
    t0 = time.perf_counter()
    p = Planner("puma560", cells=cells)
    t1 = time.perf_counter()
    warm_up(p)
    return p, {"init_s": t1 - t0, "warm_up_s": time.perf_counter() - t1}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    args = ap.parse_args()
    first, a = timed(args.cells)
    second, b = timed(args.cells)  # a new field beside the first: its kernels compile again
    second.close()
    third, c = timed(args.cells)  # takes the released field
    rows = [
        {"planner": "first in the process", **a},
        {"planner": "second, beside the first", **b},
        {"planner": "third, after the second closed", **c},
    ]
    print_table(f"building a {args.cells}^3 PUMA planner", rows)
    write_json("startup", {"args": vars(args), "rows": rows})
    first.close()
    third.close()


if __name__ == "__main__":
    main()
