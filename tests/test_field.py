import numpy as np
import pytest

from neuroplan.clients.scenarios import seed_scenario
from neuroplan.service import (
    FieldParams,
    GoalInCollision,
    OutOfRange,
    Planner,
    StartInCollision,
    Unreachable,
)
from neuroplan.service.planning.connectivity import LABEL_AFTER, label_after
from neuroplan.service.planning.seed_rules import adapt_mu
from neuroplan.service.view.bullet_world import BulletWorld

from .support.oracles import cell_path_length, dijkstra_length
from .support.reference_field import decode, numpy_step


def _random_cells(rng, shape, density):
    occ = rng.uniform(size=shape) < density
    return occ


@pytest.mark.parametrize("update", ["block-linear", "exact"])
@pytest.mark.parametrize("layout", ["dense", "sparse"])
@pytest.mark.parametrize("robot, cells", [("planar2", (23, 17)), ("puma560", (11, 9, 7))])
def test_update_equals_numpy(robot, cells, layout, update):
    rng = np.random.default_rng(len(cells))
    # The active set is off: with mu changing every iteration it would (rightly) leave the
    # negative activity of quiet obstacle cells behind, and this test checks every cell.
    with Planner(robot, cells=cells, params=FieldParams(layout=layout, active_set=False)) as p:
        if update == "exact":  # a fast range of 0 sends every block with a spread the exact way
            fp = p.params
            p.field.configure(
                p.widths_unit, fp.a, fp.b, fp.c, fp.E, p.floor, quiet=-1.0, fast_range=0.0
            )
        for trial in range(3):
            occ = _random_cells(rng, cells, 0.15)
            goal_cell = tuple(rng.integers(0, c) for c in cells)
            occ[goal_cell] = False
            p.load_occupancy(occ)
            p.set_goal(p.grid.centre(goal_cell))
            x = np.zeros(cells)
            for it in range(12):
                mu = 0.02 + 0.003 * ((it * 7 + trial) % 5)
                p.mu = mu
                p.step()
                x = numpy_step(x, occ, goal_cell, p.widths_unit, mu)
                got = decode(p.field.encoded(), p.floor)
                pos = x > 0
                assert np.array_equal(got > 0, pos), f"support differs at iteration {it}"
                np.testing.assert_allclose(got[pos], x[pos], rtol=1e-10)
                if layout == "dense":  # every cell, obstacles' negative activity included
                    np.testing.assert_allclose(got, x, rtol=1e-10, atol=1e-14)


def test_sparse_and_dense_give_the_same_field():
    rng = np.random.default_rng(5)
    cells = (11, 9, 7)
    occ = _random_cells(rng, cells, 0.2)
    occ[3, 4, 5] = False
    occ[0, 0, 0] = False
    young, fields, reached = [], [], []
    for layout in ("dense", "sparse"):
        with Planner("puma560", cells=cells, params=FieldParams(layout=layout)) as p:
            p.load_occupancy(occ)
            p.set_goal(p.grid.centre((3, 4, 5)))
            p.step(3)
            young.append(p.field.encoded())
            reached.append((p.field.active_blocks(), p.field.index.n_blocks))
            p.step(57)
            fields.append(p.field.encoded())
            for i in (0, 3, cells[0] - 1):  # the Rerun view's one-plane copy
                np.testing.assert_array_equal(p.field.encoded_slice(i), fields[-1][i])
    # Both compute the blocks the wave has reached and no others, so every cell is the same,
    # bit for bit, obstacle cells' negative activity included.
    assert reached[0] == reached[1] and 1 < reached[0][0] < reached[0][1]
    np.testing.assert_array_equal(young[1], young[0])
    dense, sparse = fields
    assert np.count_nonzero(dense > 0) > 300 and np.count_nonzero(dense < 0) > 10
    np.testing.assert_array_equal(sparse, dense)


@pytest.mark.parametrize("layout", ["dense", "sparse"])
def test_device_schedule_computes_the_same_field(layout):
    """A GPU runs the step with a worker per block and every flag pass in parallel, and resets
    stale cells by pointer jumping. No GPU here, but that schedule runs on the CPU's threads
    too, in parallel: it must give the host schedule's field bit for bit, iteration by
    iteration, and the same invalidation. The host field is a used one, reset: a cold start
    is a fresh field."""
    from neuroplan.kernels.field import ActivityField

    rng = np.random.default_rng(11)
    cells = (11, 9, 7)  # the other tests' grid: the host kernels are compiled already
    occ = _random_cells(rng, cells, 0.12)
    goal, start = (8, 6, 5), (1, 1, 1)
    occ[goal] = occ[start] = False
    with Planner("puma560", cells=cells, params=FieldParams(layout=layout)) as p:
        p.load_occupancy(occ)
        p.set_goal(p.grid.centre(goal))
        fp = p.params
        device = ActivityField(cells, layout=layout, block=fp.block, schedule="device")
        assert (p.field.schedule, device.schedule) == ("host", "device")
        assert device.stencil.n_workers == device.index.n_blocks
        assert not device.active_set.serial_schedule
        device.configure(p.widths_unit, fp.a, fp.b, fp.c, fp.E, p.floor, quiet=fp.quiet_tol)
        device.set_occupancy(occ)
        device.set_target(goal)
        device.reset()
        # A used field: its reset must leave nothing of that use (it once kept the sparse
        # blocks the last step had asked to activate).
        p.step(15)
        p.field.reset()
        host_blocks = int(p.field.blocks_computed[None])  # a pooled field counts from its start
        for it in range(70):
            mu = 0.02 + 0.002 * (it % 7)
            assert p.field.step(mu) == device.step(mu)
            if it % 10 == 9:
                np.testing.assert_array_equal(device.encoded(), p.field.encoded())
        assert int(device.blocks_computed[None]) == int(p.field.blocks_computed[None]) - host_blocks
        assert device.active_blocks() == p.field.active_blocks()
        np.testing.assert_array_equal(device.ascend(start), p.field.ascend(start))
        wall = np.flatnonzero(~occ & (np.indices(cells)[1] == 4))  # between start and goal
        for f in (p.field, device):
            f.set_cells(wall, 1)
        n_host, n_device = p.field.invalidate(wall), device.invalidate(wall)
        assert n_host == n_device > 50
        np.testing.assert_array_equal(device.encoded(), p.field.encoded())


def test_sparse_touches_only_the_reached_region():
    with Planner("puma560", cells=64, params=FieldParams(layout="sparse")) as p:
        p.set_goal(p.grid.centre((32, 32, 32)))
        p.step(3)
        total = p.field.index.n_blocks
        assert 1 < p.field.active_blocks() <= 27 < total


def test_a_cold_wave_spreads_a_ring_an_iteration_and_the_ascent_waits_for_it(puma):
    """After t iterations from zero, activity lies within t - 1 cells (Chebyshev) of the
    target: the ascent from a start it cannot have reached stays there, which
    ``ActivityField.ascend_head`` answers without a kernel; it equals the kernel's ascent."""
    from .support.oracles import random_world

    with Planner(chain=puma, cells=32) as p:
        p.set_world(random_world(np.random.default_rng(6), 6))
        free = np.argwhere(~p.occupied)
        p.set_goal(p.grid.centre(free[len(free) // 2]))
        cells = np.indices(p.grid.cells).reshape(3, -1).T
        ring = np.abs(cells - np.array(p.goal_cell)).max(axis=1).reshape(p.grid.cells)
        starts = [tuple(c) for c in free[:: len(free) // 7]]
        for t in range(1, 40):
            p.step(1)
            assert ring[p.field.encoded() > 0].max(initial=0) <= t - 1
            for c in starts:
                n, head = p.field.ascend_head(c)
                m, kernel_head = p.field.ascent.ascend_head(c)
                assert n == m and np.array_equal(head, kernel_head), (t, c)


def test_random_worlds_agree_with_dijkstra_and_pybullet(puma):
    from .support.oracles import random_world

    rng = np.random.default_rng(8)
    found = 0
    with Planner(chain=puma, cells=20) as p, BulletWorld(puma) as bullet:
        for _ in range(8):
            world = random_world(rng, 6)
            p.set_world(world)
            for k in list(bullet.bodies):
                bullet.remove(k)
            for k, v in world.items():
                bullet.put(k, v)
            free = np.argwhere(~p.occupied)
            s_cell, g_cell = free[rng.choice(len(free), 2, replace=False)]
            start, goal = p.grid.centre(s_cell), p.grid.centre(g_cell)
            p.set_goal(goal)
            optimum = dijkstra_length(p.occupied, p.grid.widths, s_cell, g_cell)
            if not np.isfinite(optimum):
                with pytest.raises(Unreachable):
                    p.plan(start)
                continue
            r = p.plan(start, until="converged")
            assert r.reached and r.converged
            assert not any(p.occupied[tuple(c)] for c in r.cells)
            assert np.max(np.abs(np.diff(r.cells, axis=0))) == 1  # touching cells only
            assert cell_path_length(r.cells, p.grid.widths) <= 1.10 * optimum + 1e-9
            assert bullet.path_contacts(r.waypoints) == 0
            found += 1
    assert found >= 4


def test_enclosed_goal_is_reported_unreachable(planar):
    with Planner(chain=planar, cells=(30, 30)) as p:
        occ = np.zeros((30, 30), dtype=bool)
        occ[10:15, 10:15] = True
        occ[11:14, 11:14] = False  # a hollow square around the goal
        p.load_occupancy(occ)
        p.set_goal(p.grid.centre((12, 12)))
        with pytest.raises(Unreachable, match="not connected"):
            p.plan(p.grid.centre((2, 2)))
        # asked once the field had its iterations: past the distance any wave needs
        assert p.iterations == label_after((2, 2), [(12, 12)]) == LABEL_AFTER + 10


def test_a_valid_path_proves_the_ends_connected_without_labelling_the_grid(planar):
    """A replan whose field gives a valid path before ``label_after`` iterations never
    labels the free cells; one that needs longer does, once."""
    with Planner(chain=planar, cells=(30, 30)) as p:
        occ = np.zeros((30, 30), dtype=bool)
        for k, col in enumerate((6, 12, 18, 24)):  # walls the path snakes between
            rows = slice(2, 30) if k % 2 == 0 else slice(0, 28)
            occ[rows, col] = True
        p.load_occupancy(occ)
        start_cell, goal_cell = (15, 2), (15, 27)
        p.set_goal(p.grid.centre(goal_cell))
        start = p.grid.centre(start_cell)
        p.plan(start, until="converged")
        labelled = []
        inner = p.cspace.component_labels
        p.cspace.component_labels = lambda: labelled.append(1) or inner()
        occ[29, 29] = True  # far from the path: the field stays valid
        p.load_occupancy(occ)
        ask_at = label_after(start_cell, [goal_cell])
        r = p.plan(start)
        assert r.reached and r.iterations_since_change < ask_at and not labelled
        p.restart()  # the cold wave snakes for more than that many iterations
        r = p.plan(start)
        assert r.reached and r.iterations_since_change >= ask_at and len(labelled) == 1


def test_serpentine_maze_of_over_1000_cells(planar):
    """Activity falls ~0.06 per cell: plain float64 would underflow long before the end."""
    n = 64
    occ = np.zeros((n, n), dtype=bool)
    for row in range(2, n - 1, 3):
        occ[row, :] = True
        occ[row, (n - 1) if (row // 3) % 2 == 0 else 0] = False  # alternate gap sides
    with Planner(chain=planar, cells=(n, n), params=FieldParams(layout="dense")) as p:
        p.load_occupancy(occ)
        goal_cell, start_cell = (n - 1, 0), (0, 0)
        p.set_goal(p.grid.centre(goal_cell))
        r = p.plan(p.grid.centre(start_cell))
        assert r.reached
        assert len(r.cells) >= 1000
        assert not any(occ[tuple(c)] for c in r.cells)
        s = p.field.encoded()
        on_path = s[tuple(r.cells.T)]
        assert np.all(on_path[1:] > 0)  # the start may be one step ahead of the wave
        # ln x at the start is far below float64's smallest subnormal (ln 5e-324 = -744)
        assert on_path[1] + p.floor < -3000
        optimum = dijkstra_length(occ, p.grid.widths, start_cell, goal_cell)
        assert cell_path_length(r.cells, p.grid.widths) <= 1.05 * optimum


def test_seed_scenario_path_is_collision_free_in_pybullet(puma):
    sc = seed_scenario()
    with Planner(chain=puma, cells=64) as p, BulletWorld(puma) as bullet:
        p.set_world(sc.obstacles)
        for k, v in sc.obstacles.items():
            bullet.put(k, v)
        p.set_goal(sc.goal)
        r = p.plan(sc.start)
        assert r.reached
        np.testing.assert_allclose(r.waypoints[0], sc.start)
        np.testing.assert_allclose(r.waypoints[-1], sc.goal)
        assert bullet.path_contacts(r.waypoints) == 0


def test_start_equals_goal_and_bad_requests(planar):
    with Planner(chain=planar, cells=(16, 16)) as p:
        occ = np.zeros((16, 16), dtype=bool)
        occ[5, 5] = True
        p.load_occupancy(occ)
        q = p.grid.centre((8, 8)) + 0.01
        p.set_goal(q)
        r = p.plan(q)
        assert r.reached and r.length == 0.0
        r = p.plan(q - 0.005)
        assert r.reached and r.length == pytest.approx(0.005 * np.sqrt(2))
        assert len(r.waypoints) == 2  # start and goal share a (convex) cell
        with pytest.raises(StartInCollision):
            p.plan(p.grid.centre((5, 5)))
        with pytest.raises(GoalInCollision):
            p.set_goal(p.grid.centre((5, 5)))
        with pytest.raises(OutOfRange):
            p.plan([10.0, 0.0])
        assert p.goal_cell == (8, 8)  # a rejected goal changes nothing


def test_adaptive_mu_rule_and_bounds(planar):
    with Planner(chain=planar, cells=(16, 16)) as p:
        mu0, d_mu, mu_max = p.mu, p.params.d_mu, p.mu_max
        mu = adapt_mu(mu0, 0.0, d_mu, mu_max)  # sgn(0) = +1: a stuck head raises mu
        assert mu == pytest.approx(mu0 + d_mu)
        mu = adapt_mu(mu, -3.0, d_mu, mu_max)
        assert mu == pytest.approx(mu0 + d_mu - d_mu / 4)
        for _ in range(1000):
            mu = adapt_mu(mu, 0.0, d_mu, mu_max)
        assert mu == pytest.approx(mu_max)
        for _ in range(10_000):
            mu = adapt_mu(mu, -1e-9, d_mu, mu_max)
        assert mu == pytest.approx(d_mu)
        with pytest.raises(ValueError, match="stability"):
            Planner(chain=planar, cells=(16, 16), params=FieldParams(mu1=0.5))


def test_convergence_ends_once_the_path_settles(puma):
    """A path unchanged for settle_iterations ends the convergence phase: fewer iterations
    than converge_tol needs, the same path; any change makes the field unconverged again."""
    sc = seed_scenario(True)
    runs = {}
    for settle in (30, 0):
        with Planner(chain=puma, cells=32, params=FieldParams(settle_iterations=settle)) as p:
            p.set_world(sc.obstacles)
            p.set_goal(sc.goal)
            r = p.plan(sc.start, until="converged")
            assert p.converged
            runs[settle] = (r.iterations, r.cells)
            if settle:
                p.put_obstacle(
                    "blob", {"shape": "sphere", "center": [0.3, 0.5, 1.2], "radius": 0.03}
                )
                assert not p.converged
    assert runs[30][0] < runs[0][0] / 2
    np.testing.assert_array_equal(runs[30][1], runs[0][1])


def _numpy_ascent(s: np.ndarray, occ: np.ndarray, start, target) -> list[tuple[int, ...]]:
    """Greedy ascent over the encoded field: the free neighbour with the most activity above
    the current cell's, the first in offset order on a tie, until the target or a peak."""
    import itertools

    offsets = [o for o in itertools.product((-1, 0, 1), repeat=s.ndim) if any(o)]
    targets = {tuple(target)} if np.ndim(target[0]) == 0 else {tuple(t) for t in target}
    path = [tuple(start)]
    while path[-1] not in targets:
        cur, best, nxt = path[-1], s[path[-1]], None
        for o in offsets:
            J = tuple(c + d for c, d in zip(cur, o, strict=True))
            inside = all(0 <= j < n for j, n in zip(J, s.shape, strict=True))
            if inside and not occ[J] and s[J] > best:
                best, nxt = s[J], J
        if nxt is None:
            break
        path.append(nxt)
    return path


def _stepped_with_numpy(cells, widths, occ, target, layout: str, iterations: int, before=None):
    """A field (every block computed where dense) and NumPy's, stepped alike to ``target``
    (one cell or several; ``before``: a target set first and replaced); (field, floor, x)."""
    from neuroplan.kernels.field import ActivityField, log_floor

    fp = FieldParams()
    field = ActivityField(cells, layout=layout)
    floor = log_floor(cells, widths, fp.a, fp.b, fp.E, fp.d_mu)
    quiet = -1.0 if layout == "dense" else fp.quiet_tol
    field.configure(widths, fp.a, fp.b, fp.c, fp.E, floor, quiet=quiet)
    field.set_occupancy(occ)
    if before is not None:
        field.set_target(before)
    field.set_target(target)
    field.reset()
    x = np.zeros(cells)
    for it in range(iterations):
        mu = 0.01 + 0.002 * (it % 4)
        field.step(mu)
        x = numpy_step(x, occ, target, widths, mu)
    return field, floor, x


def test_a_four_joint_field_equals_numpy_and_ascends_as_numpy_does():
    """The kernels are K-dimensional: four joints on the grid, where the ascent loops over the
    offset table instead of unrolling 80 offsets."""
    from neuroplan.kernels import runtime

    runtime.init()
    cells = (6, 5, 5, 4)
    widths = np.array([14.0, 11.0, 9.0, 16.0])  # degrees
    rng = np.random.default_rng(4)
    occ = _random_cells(rng, cells, 0.15)
    target, start = (4, 3, 1, 2), (0, 0, 4, 0)
    occ[target] = occ[start] = False
    field, floor, x = _stepped_with_numpy(cells, widths, occ, target, "dense", 16)
    assert not field.index.unroll_offsets
    got = decode(field.encoded(), floor)
    np.testing.assert_allclose(got, x, rtol=1e-10, atol=1e-14)
    path = field.ascend(start)
    assert [tuple(c) for c in path] == _numpy_ascent(field.encoded(), occ, start, target)
    assert len(path) > 2 and tuple(path[-1]) == target
    field.destroy()


def test_several_targets_equal_numpy_and_each_start_ascends_to_the_nearer():
    """A pose goal's solutions are targets together: every one gets the input E, and the
    ascent stops at the first it meets."""
    from neuroplan.kernels import runtime

    runtime.init()
    cells = (11, 9, 7)
    widths = np.array([30.0, 20.0, 25.0])
    rng = np.random.default_rng(8)
    occ = _random_cells(rng, cells, 0.1)
    targets = [(1, 1, 1), (9, 7, 5)]
    starts = [(3, 2, 2), (8, 5, 5)]
    for c in targets + starts:
        occ[c] = False
    for layout in ("dense", "sparse"):
        # a single target set before is replaced: the dense field equals NumPy without it
        field, floor, x = _stepped_with_numpy(cells, widths, occ, targets, layout, 40, (5, 4, 3))
        if layout == "dense":  # every cell follows the equation
            np.testing.assert_allclose(decode(field.encoded(), floor), x, rtol=1e-10, atol=1e-14)
        for start, target in zip(starts, targets, strict=True):
            path = field.ascend(start)
            assert [tuple(c) for c in path] == _numpy_ascent(field.encoded(), occ, start, targets)
            assert tuple(path[-1]) == target
        field.destroy()
