"""Warm vs cold replanning on the dynamic suite of issue 4, in the same run.

    python -m benchmarks.bench_warm [--random-moves 50] [--repeats 3] [--cases seed,world,random]

Each case starts the planners from the same converged state, applies one change, and
measures iterations, blocks computed (the field's work), wall time and process CPU time to the
first valid path and to convergence, and the converged path length. Every returned path is
checked against the occupancy it names. A control, a second cold planner timed in the same
rotation, shows what ratio this machine's noise alone gives (``control_ratio``: its medians
ran 0.74-1.35 over full runs here). Single changes (random moves
included) are timed ``--repeats`` times in rotating order and reported as medians; the
crossing obstacle's 20 steps run once, each from the field the previous step left, as they
would under a moving obstacle.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from neuroplan.clients.scenarios import crossing_sphere, seed_crossing, seed_scenario
from neuroplan.service import FieldParams, Planner
from neuroplan.service.cspace.obstacles import parse_obstacle
from neuroplan.service.planning.warm_up import warm_up
from tests.support.scenarios import SMALL_SPHERE as OFF_PATH
from tests.support.scenarios import WALL

from .common import print_table, write_json

REPEATS = 3  # for the single-change cases
DECISION = ("pred_stale", "restarted", "decide_ms", "stale", "refill_est", "cold_ref")


def decision(w: Planner) -> dict:
    """The warm planner's decision on the last world change, made now if the plan deferred it
    (after the timings): the predicted stale share (of the reached cells), what the
    invalidation reset (of the reached cells, as pred_stale), or a cold restart when it would
    have reset more than warm_max_stale; the refill's predicted blocks against the last cold
    start's (restart when more). A goal move leaves these blank."""
    w.finish_change()
    return {
        "pred_stale": w.warm.last_predicted_stale,
        "restarted": int(w.warm.last_restarted_cold),
        "decide_ms": w.warm.last_decide_s * 1e3,
        "stale": w.warm.last_invalidated / max(1.0, w.field.last_reached_share * w.grid.size),
        "refill_est": w.warm.last_refill_estimate,
        "cold_ref": w.warm.cold_blocks_to_valid,
    }


class Trio:
    """The warm planner, the cold one, and a control: a second cold planner timed in the same
    rotation, whose ratio to the cold one is what this machine's noise alone produces."""

    def __init__(self, cells: int):
        self.warm = Planner("puma560", cells=cells, params=FieldParams(warm_start=True))
        self.cold = Planner("puma560", cells=cells, params=FieldParams(warm_start=False))
        self.control = Planner("puma560", cells=cells, params=FieldParams(warm_start=False))
        self.planners = {"warm": self.warm, "cold": self.cold, "control": self.control}
        self.each(warm_up)  # as the service does: no step times a compilation
        self.invalid = 0

    def each(self, fn):
        for p in self.planners.values():
            fn(p)

    def settle(self, start):
        self.each(lambda p: p.plan(start, until="converged"))

    def check(self, p: Planner, r) -> None:
        if r.world_version != p.world_version or any(p.occupied[tuple(c)] for c in r.cells):
            self.invalid += 1

    def measure(
        self,
        name: str,
        start,
        change,
        converge: bool = True,
        undo=None,
        repeats: int = 1,
        first: int = 0,
    ) -> dict:
        """Apply ``change`` to the planners and time the first valid path. With ``undo``,
        repeat ``repeats`` times from the same converged state, rotating which planner goes
        first, and report medians: one timing of a ~150 ms plan on this machine is noise.
        Blocks computed to the first path are the field's work, which noise does not touch.
        ``first`` starts the rotation: the crossing's single-run steps pass their index, so
        that every planner goes first (after the others' work has left the caches) as often."""
        row = {"case": name}
        labels = list(self.planners)
        times: dict[str, list[float]] = {k: [] for k in labels}
        cpu: dict[str, list[float]] = {k: [] for k in labels}
        blocks: dict[str, list[int]] = {k: [] for k in labels}
        for rep in range(repeats):
            turn = (rep + first) % 3
            order = labels[turn:] + labels[:turn]
            for label in order:
                p = self.planners[label]
                version = p.world_version
                b0 = int(p.field.blocks_computed[None])
                t0, c0 = time.perf_counter(), time.process_time()
                change(p)
                world_changed = p.world_version != version
                r = p.plan(start)
                times[label].append((time.perf_counter() - t0) * 1e3)
                cpu[label].append((time.process_time() - c0) * 1e3)
                blocks[label].append(int(p.field.blocks_computed[None]) - b0)
                row[f"{label}_it"] = r.iterations_to_valid
                self.check(p, r)
                if rep == repeats - 1 and converge:  # on to convergence, from the change
                    t1 = time.perf_counter()
                    rc = p.plan(start, until="converged")
                    row[f"{label}_conv_ms"] = times[label][-1] + (time.perf_counter() - t1) * 1e3
                    self.check(p, rc)
                    row[f"{label}_conv_it"] = rc.iterations - p.changed_at
                    row[f"{label}_len"] = rc.length
            if rep < repeats - 1:
                self.each(undo)
                self.settle(start)
        for label in labels:
            row[f"{label}_ms"] = statistics.median(times[label])
            row[f"{label}_min_ms"] = min(times[label])  # the least disturbed of the repeats
            # CPU time of the process (all Taichi threads): what the planner itself spent,
            # less disturbed than wall time by whatever else this machine runs
            row[f"{label}_cpu_ms"] = statistics.median(cpu[label])
            row[f"{label}_blocks"] = statistics.median(blocks[label])
        row.update(decision(self.warm) if world_changed else dict.fromkeys(DECISION))
        row["it_ratio"] = row["warm_it"] / max(row["cold_it"], 1)
        row["blocks_ratio"] = row["warm_blocks"] / max(row["cold_blocks"], 1)
        row["ms_ratio"] = row["warm_ms"] / row["cold_ms"]
        row["control_ratio"] = row["control_ms"] / row["cold_ms"]
        row["cpu_ratio"] = row["warm_cpu_ms"] / row["cold_cpu_ms"]
        row["min_ms_ratio"] = row["warm_min_ms"] / row["cold_min_ms"]
        if converge:
            row["conv_ms_ratio"] = row["warm_conv_ms"] / row["cold_conv_ms"]
            row["len_ratio"] = row["warm_len"] / row["cold_len"]
        return row


def dynamic_suite(
    trio: Trio,
    name: str,
    start,
    goal,
    world: dict,
    track,
    wall: dict,
    off_path: dict,
    goal_steps,
    across,
) -> list[dict]:
    """The issue's cases in one world: an obstacle crossing the path in 20 steps, a wall across
    the path, that wall removed, an obstacle off the path, and goal moves (``goal_steps``: one
    cell and ten cells away, then ``across``)."""
    rows = []
    trio.each(lambda p: (p.set_world(world), p.set_goal(goal)))
    trio.settle(start)
    steps = []
    for k in range(21):
        ((oid, obstacle),) = track(k).items()
        steps.append(
            trio.measure(
                "moving",
                start,
                lambda p, i=oid, o=obstacle: p.put_obstacle(i, o),
                converge=False,
                first=k,
            )
        )
    rows.append(_aggregate(f"{name}: obstacle crossing the path (20 steps)", steps))
    trio.each(lambda p: p.remove_obstacle(oid))
    trio.settle(start)
    put_wall, remove_wall = (
        lambda p: p.put_obstacle("wall", wall),
        lambda p: p.remove_obstacle("wall"),
    )
    rows.append(
        trio.measure(
            f"{name}: wall appears across the path",
            start,
            put_wall,
            undo=remove_wall,
            repeats=REPEATS,
        )
    )
    rows.append(
        trio.measure(
            f"{name}: that wall removed", start, remove_wall, undo=put_wall, repeats=REPEATS
        )
    )
    rows.append(
        trio.measure(
            f"{name}: obstacle appears off the path",
            start,
            lambda p: p.put_obstacle("off", off_path),
            undo=lambda p: p.remove_obstacle("off"),
            repeats=REPEATS,
        )
    )
    trio.each(lambda p: p.remove_obstacle("off"))
    for label, target in zip(
        ("goal moved by 1 cell", "goal moved by 10 cells", "goal moved across the space"),
        (*goal_steps, across),
        strict=True,
    ):
        trio.each(lambda p: p.set_goal(goal))
        trio.settle(start)
        rows.append(
            trio.measure(
                f"{name}: {label}",
                start,
                lambda p, t=target: p.set_goal(t),
                undo=lambda p: p.set_goal(goal),
                repeats=REPEATS,
            )
        )
    trio.each(lambda p: p.set_goal(goal))
    return rows


def seed_cases(trio: Trio) -> list[dict]:
    sc = seed_scenario(False)
    grid = trio.warm.grid
    g = np.array(grid.cell_of(sc.goal))
    return dynamic_suite(
        trio,
        "seed",
        np.asarray(sc.start),
        np.asarray(sc.goal),
        {},
        seed_crossing(steps=20),
        WALL,
        OFF_PATH,
        [grid.centre(g + np.array(d)) for d in ((0, 0, -1), (0, 0, -10))],
        np.radians([-120.0, 150.0, -80.0]),
    )


def random_world_cases(trio: Trio) -> list[dict]:
    """The same suite in a world of six random spheres, its obstacles placed from the path the
    planner found there: the wall on the wrist's position half way along it, the off-path
    sphere far from every link along it, the crossing sphere moving onto the wall's place."""
    rng = np.random.default_rng(5)
    sc = seed_scenario(False)
    start, goal = np.asarray(sc.start), np.asarray(sc.goal)
    w = trio.warm
    centres = _random_world(trio, rng, start, goal)
    world = {k: _sphere(v) for k, v in centres.items()}
    w.set_goal(goal)
    path = w.plan(start, until="converged").waypoints
    links = np.concatenate([w.chain.sphere_centers(q) for q in path])
    ends = {w.grid.flat(w.grid.cell_of(start)), w.grid.flat(w.grid.cell_of(goal))}

    def clear_of_ends(obstacle: dict) -> bool:
        return not ends & set(
            w.cspace.raster.rasterize(parse_obstacle(obstacle).primitives).tolist()
        )

    for frac in (0.5, 0.4, 0.6, 0.3, 0.7):
        centre = w.chain.sphere_centers(path[int(frac * (len(path) - 1))])[-1]
        wall = {"shape": "sphere", "center": centre.tolist(), "radius": 0.1}
        if clear_of_ends(wall):
            break
    else:
        raise RuntimeError("every wall along the path covers the start or the goal")
    while True:
        c = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8), rng.uniform(0.2, 1.4)])
        if np.min(np.linalg.norm(links - c, axis=1)) > 0.35:
            off_path = {"shape": "sphere", "center": c.tolist(), "radius": 0.05}
            break
    for d in rng.normal(size=(50, 3)):  # a crossing whose 21 positions leave both ends free
        track = crossing_sphere(centre + 0.5 * d / np.linalg.norm(d), centre, 0.08, 20)
        if all(clear_of_ends(o) for k in range(21) for o in track(k).values()):
            break
    else:
        raise RuntimeError("every crossing drawn covers the start or the goal")
    labels = w.component_labels()
    g = np.array(w.grid.cell_of(goal))
    free = labels == labels[tuple(g)]

    def free_cell(offsets) -> np.ndarray:
        for o in offsets:
            c = g + np.array(o)
            if np.all(c >= 0) and np.all(c < free.shape) and free[tuple(c)]:
                return w.grid.centre(c)
        raise RuntimeError("no free goal cell at that distance")

    steps = [(0, 0, -1), (0, 0, 1), (0, -1, 0), (0, 1, 0), (-1, 0, 0), (1, 0, 0)]
    far = np.argwhere(
        free & (np.abs(np.indices(free.shape) - g[:, None, None, None]).max(axis=0) >= 30)
    )
    across = w.grid.centre(far[rng.integers(len(far))])
    return dynamic_suite(
        trio,
        "random world",
        start,
        goal,
        world,
        track,
        wall,
        off_path,
        [free_cell(steps), free_cell([tuple(10 * v for v in s) for s in steps])],
        across,
    )


def _random_world(trio: Trio, rng, start, goal) -> dict[str, np.ndarray]:
    """Six spheres that leave the start and the goal free, set on every planner."""
    grid = trio.warm.grid
    while True:
        centres = {
            f"r{i}": np.array(
                [rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8), rng.uniform(0.2, 1.4)]
            )
            for i in range(6)
        }
        trio.each(lambda p, c=centres: p.set_world({k: _sphere(v) for k, v in c.items()}))
        occ = trio.warm.occupied
        if not (occ[grid.cell_of(start)] or occ[grid.cell_of(goal)]):
            return centres


def random_moves(trio: Trio, n: int, repeats: int) -> dict:
    rng = np.random.default_rng(3)
    sc = seed_scenario(False)
    start, goal = np.asarray(sc.start), np.asarray(sc.goal)
    centres = _random_world(trio, rng, start, goal)
    trio.each(lambda p: p.set_goal(goal))
    trio.settle(start)
    steps = []
    retried = 0
    while len(steps) < n and retried < 10 * n:
        key = f"r{rng.integers(0, 6)}"
        moved = centres[key] + rng.normal(scale=0.03, size=3)
        try:  # each move from the converged field, so that its repeats start alike
            trio.settle(start)
            steps.append(
                trio.measure(
                    "random",
                    start,
                    lambda p, k=key, c=moved: p.put_obstacle(k, _sphere(c)),
                    converge=False,
                    repeats=repeats,
                    undo=lambda p, k=key, c=centres[key]: p.put_obstacle(k, _sphere(c)),
                )
            )
            centres[key] = moved
        except Exception:  # the move covered the start or the goal: undo it, draw another
            retried += 1
            trio.each(lambda p, k=key: p.put_obstacle(k, _sphere(centres[k])))
            trio.settle(start)
    return _aggregate(
        f"{len(steps)} random small obstacle moves ({retried} redrawn: start or goal covered)",
        steps,
    )


def _sphere(c) -> dict:
    return {"shape": "sphere", "center": list(map(float, c)), "radius": 0.06}


def _aggregate(name: str, steps: list[dict]) -> dict:
    out = {"case": name}
    for k in (
        "warm_it",
        "cold_it",
        "warm_blocks",
        "cold_blocks",
        "warm_ms",
        "cold_ms",
        "control_ms",
        "warm_cpu_ms",
        "cold_cpu_ms",
        "it_ratio",
        "blocks_ratio",
        "ms_ratio",
        "control_ratio",
        "cpu_ratio",
        "min_ms_ratio",
    ):
        out[k] = statistics.median(s[k] for s in steps)
    for k in ("it_ratio", "blocks_ratio", "cpu_ratio", "min_ms_ratio", "control_ratio"):
        out[f"max_{k}"] = max(s[k] for s in steps)
    restarted = [s for s in steps if s["restarted"]]
    out["restarted_steps"] = len(restarted)
    if restarted:  # what deciding cost where the decision was a cold restart
        out["restart_decide_ms"] = [
            round(min(s["decide_ms"] for s in restarted), 1),
            round(max(s["decide_ms"] for s in restarted), 1),
        ]
    worst = max(steps, key=lambda s: s["ms_ratio"])
    out["max_ms_ratio"] = worst["ms_ratio"]
    out["worst_step"] = {
        k: worst[k]
        for k in (
            "warm_it",
            "cold_it",
            "warm_blocks",
            "cold_blocks",
            "warm_ms",
            "cold_ms",
            "control_ms",
            "warm_cpu_ms",
            "cold_cpu_ms",
            "warm_min_ms",
            "cold_min_ms",
            "pred_stale",
            "restarted",
            "stale",
            "decide_ms",
            "refill_est",
            "cold_ref",
        )
    }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--random-moves", type=int, default=50)
    ap.add_argument(
        "--cases",
        default="seed,world,random",
        help="seed (the seed's start and goal, no obstacles), world (the same suite "
        "in a random world), random (small moves); comma-separated",
    )
    ap.add_argument(
        "--repeats",
        type=int,
        default=REPEATS,
        help="timings per random move (alternating order, median)",
    )
    args = ap.parse_args()
    trio = Trio(args.cells)
    trio.each(warm_up)
    sc = seed_scenario(False)
    trio.each(lambda p: p.set_goal(sc.goal))
    for _ in range(2):  # compile every kernel for both buffer orders before measuring
        trio.each(lambda p: p.plan(sc.start, until="converged"))
        trio.each(lambda p: p.put_obstacle("warmup", WALL))
        trio.each(lambda p: p.plan(sc.start))
        trio.each(lambda p: p.step(1))
        trio.each(lambda p: p.remove_obstacle("warmup"))
    rows = seed_cases(trio) if "seed" in args.cases else []
    if "world" in args.cases:
        rows += random_world_cases(trio)
    if "random" in args.cases:
        rows.append(random_moves(trio, args.random_moves, args.repeats))
    print_table(
        f"warm vs cold, seed preset {args.cells}^3 (medians over steps where "
        "a case has several; control: a second cold planner, the noise floor)",
        [{k: v for k, v in r.items() if k != "worst_step"} for r in rows],
    )
    for r in rows:
        if "worst_step" in r:
            print(f"worst step of {r['case']}: {r['worst_step']}")
    ratios = [r["it_ratio"] for r in rows]
    summary = {
        "median_it_ratio": statistics.median(ratios),
        "worst_it_ratio": max(r.get("max_it_ratio", r["it_ratio"]) for r in rows),
        "worst_blocks_ratio": max(r.get("max_blocks_ratio", r["blocks_ratio"]) for r in rows),
        "worst_ms_ratio": max(r.get("max_ms_ratio", r["ms_ratio"]) for r in rows),
        "worst_control_ratio": max(r.get("max_control_ratio", r["control_ratio"]) for r in rows),
        "control_ratio_range": [
            min(r["control_ratio"] for r in rows),
            max(r["control_ratio"] for r in rows),
        ],
        "worst_cpu_ratio": max(r.get("max_cpu_ratio", r["cpu_ratio"]) for r in rows),
        "worst_min_ms_ratio": max(r.get("max_min_ms_ratio", r["min_ms_ratio"]) for r in rows),
        # to convergence: one timing per case (the last repeat), so single-sample noise
        "conv_ms_ratio_range": [
            min(r["conv_ms_ratio"] for r in rows if "conv_ms_ratio" in r),
            max(r["conv_ms_ratio"] for r in rows if "conv_ms_ratio" in r),
        ],
        "worst_len_ratio": max(r.get("len_ratio", 1.0) for r in rows),
        "invalid_paths": trio.invalid,
    }
    for k, v in summary.items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")
    write_json("warm", {"rows": rows, **summary})


if __name__ == "__main__":
    main()
