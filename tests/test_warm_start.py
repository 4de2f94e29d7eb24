import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from neuroplan.clients.scenarios import seed_crossing, seed_scenario
from neuroplan.kernels.field.wave_bound import cheb_to_blocks
from neuroplan.service import FieldParams, Planner
from neuroplan.service.cspace.obstacles import parse_obstacle
from neuroplan.service.planning.warm_start import DECISION_SAMPLES
from neuroplan.service.sim.arm import follow
from neuroplan.service.view.bullet_world import BulletWorld

from .support.oracles import cell_path_length, random_world
from .support.scenarios import SMALL_SPHERE, WALL


@pytest.fixture(scope="module")
def seed_pair(puma):
    # warm_max_stale=1 and no refill check: always refill warm, to test the invalidation
    # itself on a big change
    warm = Planner(
        chain=puma,
        cells=64,
        params=FieldParams(warm_start=True, warm_max_stale=1.0, warm_refill_check=False),
    )
    cold = Planner(chain=puma, cells=64, params=FieldParams(warm_start=False))
    yield warm, cold
    warm.close()
    cold.close()


def test_wall_across_the_path_warm_beats_cold_and_converges_to_the_same_path(seed_pair):
    sc = seed_scenario(False)
    results = {}
    for name, p in zip(("warm", "cold"), seed_pair, strict=True):
        p.set_world({})
        p.set_goal(sc.goal)
        before = p.plan(sc.start, until="converged")
        p.put_obstacle("wall", WALL)
        assert any(p.occupied[tuple(c)] for c in before.cells), "the wall must cut the path"
        first = p.plan(sc.start)
        last = p.plan(sc.start, until="converged")
        assert first.reached and last.reached and last.converged
        for r in (first, last):
            assert not any(p.occupied[tuple(c)] for c in r.cells)
        results[name] = (first, last)
        if name == "warm":
            assert p.warm.last_invalidated > 0
    (wf, wl), (cf, cl) = results["warm"], results["cold"]
    assert wf.iterations_to_valid < cf.iterations_to_valid
    assert wl.length <= cl.length * 1.01


def _stale_cases(warm, sc) -> list[dict]:
    """Changes that stale from under 1% to over half of the seed field: the wall, an obstacle
    off the path, and two spheres on the flange's way (the field is left converged, empty)."""
    warm.set_world({})
    warm.set_goal(sc.goal)
    path = warm.plan(sc.start, until="converged").waypoints
    off_path = SMALL_SPHERE
    return [WALL, off_path] + [
        {
            "shape": "sphere",
            "radius": r,
            "center": warm.chain.link_frames(path[i])["flange"][:3, 3].tolist(),
        }
        for i, r in zip((len(path) // 3, len(path) // 2), (0.05, 0.12), strict=True)
    ]


def test_search_pointer_jumping_and_the_numbered_forest_reset_the_same_cells(seed_pair):
    """The one-thread walk down the ascent forest (CPU default), parallel pointer jumping (GPU
    default) and the subtrees of the forest numbered once the field converged are three
    algorithms for one set; each is the others' oracle. Over the limit, all leave the field
    untouched."""
    warm, _ = seed_pair
    sc = seed_scenario(False)
    obstacles = _stale_cases(warm, sc)
    shares = []
    # The search's memo epochs wrap during this test: every cell stamped as if computed at
    # the epoch the wrap restarts from, so a wrap that kept old stamps would reuse parents
    # that pointer jumping has since overwritten, and reset other cells than it.
    warm.field.invalidation.parent_epoch.fill(1)
    warm.field.invalidation.epoch = 2**31 - 4
    for o in obstacles:
        roots = warm.cspace.raster.rasterize(parse_obstacle(o).primitives)
        if warm.grid.flat(warm.goal_cell) in set(roots.tolist()):
            continue  # covers the goal: not a case for this check
        resets = {}
        for method in ("search", "jump", "forest"):
            warm.restart()
            warm.plan(sc.start, until="converged")  # deterministic: the same field each time
            assert warm.field.forest_current  # numbered once converged
            before = warm.field.encoded()
            n = warm.field.invalidate(roots, method=method)
            after = warm.field.encoded()
            resets[method] = (n, (before != 0) & (after == 0))
            assert np.array_equal(after[~resets[method][1]], before[~resets[method][1]])
            if n > 1000:  # a limit below the share: refused, nothing reset
                warm.restart()
                warm.plan(sc.start, until="converged")
                before = warm.field.encoded()
                assert warm.field.invalidate(roots, limit=n // 2, method=method) is None
                np.testing.assert_array_equal(warm.field.encoded(), before)
        (n_s, reset_s), (n_j, reset_j), (n_f, reset_f) = resets.values()
        assert n_s == n_j == n_f and np.array_equal(reset_s, reset_j)
        assert np.array_equal(reset_s, reset_f)
        shares.append(n_s / warm.grid.size)
    warm.restart()
    assert len(shares) >= 3 and max(shares) > 0.3 and min(shares) < 0.05, shares


def test_the_numbered_forest_holds_only_while_the_activity_stands_still(seed_pair):
    """A converged field numbers its ascent forest; any iteration or reset makes the numbering
    stale, so the decision samples again and an explicit "forest" invalidation is refused,
    changing nothing."""
    warm, _ = seed_pair
    sc = seed_scenario(False)
    warm.set_world({})
    warm.set_goal(sc.goal)
    warm.plan(sc.start, until="converged")
    roots = warm.cspace.raster.rasterize(parse_obstacle(WALL).primitives)
    assert warm.field.forest_current
    warm.field.step(warm.mu)  # an iteration of its own (the planner numbers what converged)
    assert not warm.field.forest_current
    before = warm.field.encoded()
    with pytest.raises(ValueError, match="changed since"):
        warm.field.invalidate(roots, method="forest")
    np.testing.assert_array_equal(warm.field.encoded(), before)
    share = warm.field.predict_stale_share(roots, samples=256)
    assert warm.field.last_reached_share == warm.field.sampling.last_reached_share
    warm.field.index_forest()
    assert warm.field.forest_current
    assert abs(warm.field.predict_stale_share(roots) - share) < 0.15  # the sample's error
    warm.restart()
    assert not warm.field.forest_current


def test_predicted_stale_share_matches_the_invalidation(seed_pair):
    """The warm-or-cold decision samples ascent chains instead of invalidating first; the
    sample must estimate the share of the reached cells the invalidation then resets (1024
    samples: sd <= 1.6%), and the sequential sample the planner draws (batches of 128, up to
    DECISION_SAMPLES, until the estimate is 2.5 sd from the share decided on) must side with
    the invalidation wherever that is clear of it."""
    warm, _ = seed_pair
    sc = seed_scenario(False)
    obstacles = _stale_cases(warm, sc)
    shares = []
    for k, o in enumerate(obstacles):
        roots = warm.cspace.raster.rasterize(parse_obstacle(o).primitives)
        if warm.grid.flat(warm.goal_cell) in set(roots.tolist()):
            continue  # covers the goal: not a case for this check
        warm.set_world({})
        warm.plan(sc.start, until="converged")
        reached = int((warm.field.encoded() > 0).sum())
        sampling = warm.field.sampling  # the converged field's forest would answer exactly
        full = sampling.predict_stale_share(roots)
        sides = {
            t: sampling.predict_stale_share(roots, samples=DECISION_SAMPLES, decide_at=t) > t
            for t in (0.1, 0.3, 0.5)
        }
        exact = warm.field.predict_stale_share(roots)
        assert warm.field.last_reached_share == reached / warm.grid.size
        warm.put_obstacle(f"o{k}", o)
        warm.finish_change()  # warm_max_stale=1: always invalidates
        actual = warm.warm.last_invalidated / reached
        shares.append((full, actual))
        assert abs(full - actual) < 0.065, (k, shares[-1])
        # the roots no activity had reached are reset too, and counted only there
        assert exact <= actual < exact + 0.01
        for t, above in sides.items():
            if abs(actual - t) > 0.08:
                assert above == (actual > t), (k, t, actual)
    actual = [a for _, a in shares]
    assert len(shares) >= 3 and max(actual) > 0.3 and min(actual) < 0.05


def test_big_change_restarts_cold_without_invalidating(seed_pair):
    warm, _ = seed_pair
    rule = warm.params
    warm.params = replace(rule, warm_max_stale=0.35)  # a share the wall passes
    try:
        sc = seed_scenario(False)
        warm.set_world({})
        warm.set_goal(sc.goal)
        warm.plan(sc.start, until="converged")
        warm.put_obstacle("wall", WALL)
        warm.finish_change()
        assert (
            warm.warm.last_predicted_stale > warm.params.warm_max_stale
            and warm.warm.last_restarted_cold
        )
        assert warm.warm.last_invalidated == 0 and warm.iterations == 0  # restarted, none reset
        r = warm.plan(sc.start)
        assert r.reached and not any(warm.occupied[tuple(c)] for c in r.cells)
    finally:
        warm.params = rule


def around(blocks: np.ndarray) -> np.ndarray:
    """The blocks within one block of a flagged one."""
    padded = np.pad(blocks, 1)
    out = np.zeros_like(blocks)
    for o in np.ndindex(*(3,) * blocks.ndim):
        out |= padded[tuple(slice(d, d + n) for d, n in zip(o, blocks.shape, strict=True))]
    return out


def test_refill_cost_inputs_match_numpy_and_decide_the_restart(seed_pair):
    """The refill estimate's two inputs against NumPy on the field right after an
    invalidation (the blocks next to a pending one, both within the change's focus; the
    Chebyshev distance from the start to the nearest cell with activity), and the rule
    itself: restart cold exactly when the estimate exceeds the last cold start's blocks,
    which the planner recorded."""
    warm, _ = seed_pair
    sc = seed_scenario(False)
    start = warm.grid.cell_of(sc.start)
    rule = warm.params
    warm.params = replace(rule, warm_refill_check=True)
    try:
        for cold_blocks, restarts in ((10**9, False), (1, True)):
            warm.set_world({})
            warm.set_goal(sc.goal)
            warm.plan(sc.start, until="converged")
            warm.warm.cold_blocks_to_valid = cold_blocks
            warm.put_obstacle("wall", WALL)
            warm.finish_change()
            assert warm.warm.last_invalidated > 0 and warm.warm.last_restarted_cold == restarts
            if not restarts:  # the field as the estimate saw it: focused on the change
                assert warm.field.focusing
                pend = warm.field.state.pend.to_numpy().astype(bool)
                in_focus = warm.field.state.focus.to_numpy().astype(bool)
                scheduled = around(pend & in_focus) & in_focus
                assert scheduled.any() and not in_focus.all()
                # the refill's bound, set since, lets in those near the start
                let_in = in_focus & (warm.field.state.bound.to_numpy() == 0)
                near = around(pend & let_in) & let_in
                assert warm.field.scheduled_blocks() == near.sum() < scheduled.sum()
                assert (warm.field.state.pend.to_numpy().astype(bool) == pend).all()  # left so
                reached = np.argwhere(warm.field.encoded() > 0)
                distance = np.abs(reached - np.array(start)).max(axis=1).min()
                assert distance > 1, "the wall must leave the start stale"
                assert warm.field.reach_distance(start, 40) == distance
                assert warm.field.reach_distance(start, distance - 1) == distance  # none
                # each refill iteration: the scheduled blocks the bound lets in meanwhile
                ix = warm.field.index
                away = cheb_to_blocks(np.array(start)[None] + 1, ix.nb, ix.block)
                within = scheduled & (away <= distance + warm.params.warm_refill_slack)
                assert warm.warm.last_refill_estimate == (distance - 1) * within.sum()
            b0 = int(warm.field.blocks_computed[None])
            r = warm.plan(sc.start)
            assert r.reached and not any(warm.occupied[tuple(c)] for c in r.cells)
            if restarts:  # a cold start, whose cost the planner records for the next time
                assert warm.warm.cold_blocks_to_valid == int(warm.field.blocks_computed[None]) - b0
    finally:
        warm.params = rule


def test_removed_wall_gives_a_path_at_once_then_the_short_one(seed_pair):
    warm, _ = seed_pair
    sc = seed_scenario(False)
    warm.set_world({"wall": WALL})
    warm.set_goal(sc.goal)
    detour = warm.plan(sc.start, until="converged")
    warm.remove_obstacle("wall")
    at_once = warm.plan(sc.start)
    assert at_once.iterations_to_valid == 0
    final = warm.plan(sc.start, until="converged")
    assert final.length < detour.length * 0.97


def test_random_change_sequences_converge_like_a_cold_field(puma):
    """Invalidation correctness: after any change the converged warm field plans as well as a
    field started from zero on the same world."""
    rng = np.random.default_rng(13)
    cells = 24
    with (
        Planner(chain=puma, cells=cells) as warm,
        Planner(chain=puma, cells=cells, params=FieldParams(warm_start=False)) as cold,
    ):
        world = random_world(rng, 5)
        for p in (warm, cold):
            p.set_world(world)
        free = np.argwhere(~warm.occupied)
        start, goal = (warm.grid.centre(c) for c in free[rng.choice(len(free), 2, replace=False)])
        compared = 0
        for _step in range(10):
            key = f"o{rng.integers(0, 7)}"
            if key in world and rng.uniform() < 0.3:
                del world[key]
                ops = [("remove", key)]
            else:
                world[key] = random_world(rng, 1)["o0"]
                ops = [("put", key, world[key])]
            for p in (warm, cold):
                for op in ops:
                    p.remove_obstacle(op[1]) if op[0] == "remove" else p.put_obstacle(*op[1:])
            if warm.occupied[warm.grid.cell_of(start)] or warm.occupied[warm.grid.cell_of(goal)]:
                continue
            for p in (warm, cold):
                p.set_goal(goal)
            try:
                rw = warm.plan(start, until="converged")
            except Exception as exc:  # unreachable must agree too
                with pytest.raises(type(exc)):
                    cold.plan(start)
                continue
            rc = cold.plan(start, until="converged")
            assert rw.world_version == rc.world_version == warm.world_version
            lw = cell_path_length(rw.cells, warm.grid.widths)
            lc = cell_path_length(rc.cells, cold.grid.widths)
            assert lw <= lc * 1.01 + 1e-12
            assert not any(warm.occupied[tuple(c)] for c in rw.cells)
            compared += 1
        assert compared >= 5


def test_every_path_names_its_world_version_and_avoids_known_obstacles(puma):
    with Planner(chain=puma, cells=24) as p:
        sc = seed_scenario(False)
        p.set_goal(sc.goal)
        versions = []
        for k in range(6):
            p.put_obstacle(
                "s", {"shape": "sphere", "center": [0.5 - 0.1 * k, -0.6, 1.3], "radius": 0.04}
            )
            r = p.plan(sc.start)
            assert r.world_version == p.world_version
            assert not any(p.occupied[tuple(c)] for c in r.cells)
            np.testing.assert_allclose(r.goal, sc.goal)
            versions.append(r.world_version)
        assert versions == sorted(versions) and len(set(versions)) == 6


def test_arm_follows_replanned_paths_past_a_moving_obstacle(puma):
    sc = seed_scenario(False)
    track = seed_crossing()
    with Planner(chain=puma, cells=64) as p, BulletWorld(puma) as bullet:
        p.set_goal(sc.goal)
        original = p.plan(sc.start, until="converged")
        result = follow(p, sc.start, sc.goal, track, bullet=bullet, dt=0.1)
        assert result.reached
        assert result.collisions == 0
        # the obstacle really crossed the original way
        assert any(p.occupied[tuple(c)] for c in original.cells)
        assert len({s.world_version for s in result.steps}) > 10


@pytest.mark.parametrize("layout", ["dense", "sparse"])
def test_a_reused_field_replans_as_a_fresh_one(puma, layout):
    """Planners reuse released fields (a new one compiles its kernels): nothing the last user
    left in one (memo epochs, flags, block activations, the predictor's draws) may change what
    the next planner computes, step for step."""
    from neuroplan.service.cspace.grid import Grid
    from neuroplan.service.planning.field_pool import POOL, pool_key

    if layout == "sparse" and not os.environ.get("NEUROPLAN_OWN_PROCESS"):
        # In a process of its own: Taichi 1.7 corrupts its heap once one process has built
        # many sparse fields of different shapes (a plain loop of planners reproduces it),
        # which the whole suite does before it gets here.
        test = f"{__file__}::test_a_reused_field_replans_as_a_fresh_one[sparse]"
        env = {**os.environ, "NEUROPLAN_OWN_PROCESS": "1"}
        run = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", test],
            env=env,
            capture_output=True,
            text=True,
        )
        assert run.returncode == 0, run.stdout[-3000:]
        return
    rng = np.random.default_rng(29)
    world = random_world(rng, 5)
    extra = random_world(np.random.default_rng(30), 3)
    params = FieldParams(layout=layout)

    def session() -> list:
        with Planner(chain=puma, cells=24, params=params) as p:
            p.set_world(world)
            free = np.argwhere(~p.occupied)
            start, goal = (p.grid.centre(c) for c in free[[3, len(free) - 4]])
            p.set_goal(goal)
            seen = []
            for change in ("none", "put", "remove", "goal"):
                if change == "put":
                    p.put_obstacle("extra", extra["o0"])
                elif change == "remove":
                    p.remove_obstacle("extra")
                elif change == "goal":  # one cell: the field is kept
                    moved = [np.array(p.goal_cell) + o for o in ([0, -1, 0], [-1, 0, 0])]
                    p.set_goal(p.grid.centre(next(c for c in moved if not p.occupied[tuple(c)])))
                blocks = int(p.field.blocks_computed[None])
                r = p.plan(start, until="converged")
                seen.append(
                    (
                        change,
                        r.cells.tolist(),
                        r.iterations,
                        r.iterations_to_valid,
                        p.warm.last_restarted_cold,
                        p.warm.last_predicted_stale,
                        int(p.field.blocks_computed[None]) - blocks,
                        p.field.encoded().tobytes(),
                    )
                )
            return seen

    key = pool_key(Grid.for_chain(puma, 24).cells, layout, params.block)
    kept = POOL.pop(key, [])
    try:
        fresh = session()
        # the same field, used on another world and left mid-plan
        with Planner(chain=puma, cells=24, params=params) as other:
            other.set_world(extra)
            free = np.argwhere(~other.occupied)
            other.set_goal(other.grid.centre(free[-1]))
            other.plan(other.grid.centre(free[0]))
            other.put_obstacle("w", world["o1"])
            other.step(5)
        assert len(POOL[key]) == 1
        reused = session()
    finally:
        POOL.setdefault(key, []).extend(kept)
    assert [s[0] for s in reused] == ["none", "put", "remove", "goal"]
    for a, b in zip(fresh, reused, strict=True):
        assert a == b, f"after '{a[0]}' the reused field differs"


@pytest.mark.parametrize("layout", ["dense", "sparse"])
def test_a_goal_moved_where_no_activity_reached_still_plans(planar, layout):
    """A goal message followed at once by one a cell or two away, across a block boundary:
    the field keeps (a warm goal move), and the new target's block must be computed although
    no activity reached it. It was not: the field stayed at 0 and plans said unreachable."""
    with (
        Planner(chain=planar, cells=(32, 32), params=FieldParams(layout=layout)) as p,
        Planner(
            chain=planar, cells=(32, 32), params=FieldParams(layout=layout, warm_start=False)
        ) as cold,
    ):
        start = p.grid.centre((2, 2))
        for first, second in (((10, 10), (11, 10)), ((14, 14), (15, 15)), ((15, 15), (16, 16))):
            p.set_goal(p.grid.centre(first))
            p.set_goal(p.grid.centre(second))
            r = p.plan(start)
            assert r.reached, (first, second)
            assert tuple(r.cells[-1]) == second
            cold.set_goal(cold.grid.centre(second))
            assert r.iterations_to_valid <= cold.plan(start).iterations_to_valid + 2


def test_a_focused_refill_computes_only_the_change_and_converges_to_the_same_field(puma):
    """After a wall across the converged seed path, the focused refill (warm_focus) computes
    only the blocks the change zeroed or touched or the refill reached, and fewer blocks to
    the valid path than the unfocused one; the blocks it left waiting compute once the path
    is valid, and both fields converge to the same activity and path."""
    sc = seed_scenario(False)
    fields, paths, blocks = {}, {}, {}
    for focus in (True, False):
        params = FieldParams(warm_max_stale=1.0, warm_refill_check=False, warm_focus=focus)
        with Planner(chain=puma, cells=32, params=params) as p:
            p.set_goal(sc.goal)
            p.plan(sc.start, until="converged")
            assert p.field.scheduled_blocks() > 0, "the field must still be converging"
            b0 = int(p.field.blocks_computed[None])
            p.put_obstacle("wall", WALL)
            p.finish_change()
            assert p.field.focusing == focus and p.warm.last_invalidated > 0
            while not p.path_from(sc.start).reached:
                waiting = p.field.state.pend.to_numpy().astype(bool)
                in_focus = p.field.state.focus.to_numpy().astype(bool)
                p.step()
                if focus:
                    assert p.field.last_step_blocks <= in_focus.sum() < in_focus.size
                    # a waiting block outside the focus keeps waiting
                    still = p.field.state.pend.to_numpy().astype(bool)
                    assert still[waiting & ~in_focus].all()
            blocks[focus] = int(p.field.blocks_computed[None]) - b0
            first = p.plan(sc.start)
            assert first.reached and not p.field.focusing  # released at the valid path
            for _ in range(5000):  # to converge_tol: nothing left to compute
                if p.step() < p.params.converge_tol:
                    break
            last = p.path_from(sc.start)
            assert p.last_delta < p.params.converge_tol and last.reached
            fields[focus], paths[focus] = p.field.encoded(), last.cells
    assert blocks[True] < blocks[False]
    positive = fields[False] > 0
    assert ((fields[True] > 0) == positive).all()
    # equal to what the active set's quiet tolerance leaves (blocks stop computing under it)
    assert np.abs(fields[True] - fields[False])[positive].max() < 1e-3
    assert np.array_equal(paths[True], paths[False])


def test_the_refill_bound_computes_near_the_start_first_and_converges_to_the_same_field(puma):
    """With ``warm_refill_slack``, a focused refill after a wall across the converged seed
    path holds the blocks farther from the start than its age (beyond the slack): fewer blocks
    to a valid path than the focus alone, and, once the bound is gone with the focus, the same
    converged field and path."""
    sc = seed_scenario(False)
    fields, paths, blocks = {}, {}, {}
    for slack in (2, None):
        params = FieldParams(warm_max_stale=1.0, warm_refill_check=False, warm_refill_slack=slack)
        with Planner(chain=puma, cells=32, params=params) as p:
            p.set_goal(sc.goal)
            p.plan(sc.start, until="converged")
            b0 = int(p.field.blocks_computed[None])
            p.put_obstacle("wall", WALL)
            first = p.plan(sc.start)
            assert first.reached and not p.field.focusing
            assert not any(p.occupied[tuple(c)] for c in first.cells)
            blocks[slack] = int(p.field.blocks_computed[None]) - b0
            assert not p.field.state.bound.to_numpy().any()  # every block let in
            for _ in range(5000):
                if p.step() < p.params.converge_tol:
                    break
            last = p.path_from(sc.start)
            assert last.reached
            fields[slack], paths[slack] = p.field.encoded(), last.cells
    assert blocks[2] < blocks[None]
    positive = fields[None] > 0
    assert ((fields[2] > 0) == positive).all()
    assert np.abs(fields[2] - fields[None])[positive].max() < 1e-3
    assert np.array_equal(paths[2], paths[None])


def test_deferred_changes_invalidate_as_each_change_at_once(puma):
    """Changes whose invalidation waited are invalidated as one: every cell any of them
    occupied a root. No iteration in between, that resets exactly the cells invalidating each
    change at once resets (the stale cells of a union of roots are the union of each's)."""
    sc = seed_scenario(False)
    params = FieldParams(warm_max_stale=1.0, warm_refill_check=False)
    fields, reset = [], []
    for at_once in (True, False):
        with Planner(chain=puma, cells=32, params=params) as p:
            p.set_goal(sc.goal)
            p.plan(sc.start, until="converged")
            n = 0
            for k, o in (("small", SMALL_SPHERE), ("wall", WALL)):
                p.put_obstacle(k, o)
                if at_once:
                    p.finish_change()
                    n += p.warm.last_invalidated
            assert p.warm.deferred != at_once
            p.finish_change()
            fields.append(p.field.encoded())
            reset.append(n if at_once else p.warm.last_invalidated)
    assert np.array_equal(fields[0], fields[1])
    assert reset[0] == reset[1] > 0


def test_a_change_that_leaves_the_ascent_clear_answers_before_its_invalidation(puma):
    """A plan whose start's ascent a change left clear answers at once, the field untouched,
    with the path the invalidated field gives; the next iteration invalidates first. A change
    across the ascent is invalidated before the plan reads the field."""
    sc = seed_scenario(False)
    with Planner(chain=puma, cells=32, params=FieldParams(warm_max_stale=1.0)) as p:
        p.set_goal(sc.goal)
        p.plan(sc.start, until="converged")
        p.put_obstacle("small", SMALL_SPHERE)  # off the path
        p.cspace.settle()  # its cells counted (not waiting for the answer: test_standing.py)
        before = p.field.encoded()
        r = p.plan(sc.start)
        assert r.reached and r.iterations_to_valid == 0 and p.warm.deferred
        assert not any(p.occupied[tuple(c)] for c in r.cells)
        assert np.array_equal(p.field.encoded(), before)
        p.finish_change()
        assert p.warm.last_invalidated > 0 and not p.warm.last_restarted_cold
        assert np.array_equal(p.path_from(sc.start).cells, r.cells)
        p.step()
        p.plan(sc.start, until="converged")
        p.put_obstacle("wall", WALL)
        assert not p.field.chain_is_clear(p.start_cell(sc.start))
        r = p.plan(sc.start)
        assert r.reached and r.iterations_to_valid > 0 and not p.warm.deferred
        assert not any(p.occupied[tuple(c)] for c in r.cells)
