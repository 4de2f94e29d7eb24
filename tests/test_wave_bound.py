"""The cold wave's bound (kernels/field/wave_bound.py): never later than the wave could matter,
against every cell; a bounded cold plan computes fewer blocks for the same first path."""

from dataclasses import replace

import numpy as np
import pytest

from neuroplan.kernels.field.wave_bound import cheb_to_blocks, focal_bounds, refill_bounds
from neuroplan.service import FieldParams, Planner


def _per_block(values: np.ndarray, nb: tuple[int, ...], block: int) -> np.ndarray:
    split = values.reshape([n for b in nb for n in (b, block)])
    return split.min(axis=tuple(range(1, 2 * len(nb), 2)))


def test_block_distances_and_bounds_against_every_cell():
    rng = np.random.default_rng(3)
    nb, block = (5, 4, 6), 4
    padded = tuple(n * block for n in nb)
    cells = np.indices(padded).reshape(3, -1).T
    for _ in range(6):
        targets = rng.integers(0, padded, (int(rng.integers(1, 6)), 3))
        start = rng.integers(0, padded)
        to_goal = np.abs(cells[:, None] - targets[None]).max(axis=2).min(axis=1)
        to_start = np.abs(cells - start).max(axis=1)
        np.testing.assert_array_equal(
            cheb_to_blocks(targets, nb, block), _per_block(to_goal.reshape(padded), nb, block)
        )
        # the fewest iterations in which the goal's wave reaches the start through each block
        through = _per_block((to_goal + to_start).reshape(padded), nb, block)
        direct = int(np.abs(targets - start).max(axis=1).min())
        for slack in (0, 4):
            bound = focal_bounds(targets, start, nb, block, slack)
            assert np.all(bound <= through)
            assert np.all(bound[through <= direct + slack] == 0)
            assert (bound > 0).any()
        # a refill's: a block is held until the age reaches its nearest cell's distance from
        # the start, unless that is within the start's reach plus the slack
        away = _per_block(to_start.reshape(padded), nb, block)
        reach = int(rng.integers(0, 6))
        held = refill_bounds(start, nb, block, reach, 3)
        np.testing.assert_array_equal(held, np.where(away <= reach + 3, 0, away))


def test_a_bounded_cold_plan_computes_fewer_blocks_for_the_same_path(puma):
    rng = np.random.default_rng(12)
    occ = rng.random((32, 32, 32)) < 0.06
    start_cell, goal_cell = (4, 5, 6), (27, 25, 22)
    occ[start_cell] = occ[goal_cell] = False
    runs = {}
    with Planner(chain=puma, cells=32) as p:
        p.load_occupancy(occ)
        p.set_goal(p.grid.centre(goal_cell))
        for slack in (None, 4):
            p.params = replace(p.params, cold_wave_slack=slack)
            p.restart()
            before = int(p.field.blocks_computed[None])
            r = p.plan(p.grid.centre(start_cell))
            runs[slack] = r, int(p.field.blocks_computed[None]) - before
    (free, n_free), (bounded, n_bounded) = runs[None], runs[4]
    assert free.reached and bounded.reached
    assert bounded.iterations_to_valid == free.iterations_to_valid
    np.testing.assert_array_equal(bounded.cells, free.cells)
    assert n_bounded < 0.8 * n_free


@pytest.mark.parametrize("name", ["cold_wave_slack", "warm_refill_slack"])
@pytest.mark.parametrize("slack", [-1, 2.5, "4"])
def test_a_bad_slack_is_refused(name, slack):
    with pytest.raises(ValueError, match=name):
        FieldParams(**{name: slack})


def test_targets_set_on_a_field_just_reset_seed_the_same_bounded_wave(puma):
    """A warm change that restarts cold and then re-anchors the goal (``Planner._retarget``)
    sets the targets after the reset: the wave must be the cold start's, bound included."""
    rng = np.random.default_rng(5)
    occ = rng.random((32, 32, 32)) < 0.06
    start_cell, goal_cell = (4, 5, 6), (27, 25, 22)
    occ[start_cell] = occ[goal_cell] = False
    with Planner(chain=puma, cells=32) as p:
        p.load_occupancy(occ)
        f, runs = p.field, []
        for target_first in (True, False):
            if target_first:
                f.set_target(goal_cell)
                f.reset()
            else:
                f.reset()
                f.set_target(goal_cell)
            before = int(f.blocks_computed[None])
            for _ in range(30):
                f.aim(start_cell, 4)
                f.step(p.params.mu1)
            runs.append((int(f.blocks_computed[None]) - before, f.encoded().copy()))
    (blocks_a, field_a), (blocks_b, field_b) = runs
    assert blocks_b == blocks_a
    np.testing.assert_array_equal(field_b, field_a)
