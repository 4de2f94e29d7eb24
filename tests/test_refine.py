"""Straightening the ascent inside a tube, checked against Dijkstra on the same grid."""

import numpy as np

from neuroplan.service.planning.refine import shortest_in_tube

from .support.oracles import cell_path_length, dijkstra_length


def _detour(occ: np.ndarray, rng) -> np.ndarray:
    """A valid but wasteful 26-connected free path: a random walk biased to the goal."""
    n = occ.shape[0]
    cur, goal = np.array([1, 1, 1]), np.array([n - 2, n - 2, n - 2])
    path = [cur]
    while (cur != goal).any():
        step = np.sign(goal - cur)
        if rng.random() < 0.4:
            step = rng.integers(-1, 2, 3)
        nxt = np.clip(cur + step, 0, n - 1)
        if not occ[tuple(nxt)] and (nxt != cur).any():
            cur = nxt
            path.append(cur)
    return np.array(path)


def test_tube_path_is_free_connected_never_longer_and_optimal_with_a_wide_tube():
    rng = np.random.default_rng(8)
    widths = np.array([0.05, 0.03, 0.04])
    for _ in range(10):
        n = 12
        occ = rng.random((n, n, n)) < 0.15
        occ[1, 1, 1] = occ[n - 2, n - 2, n - 2] = False
        try:
            path = _detour(occ, rng)
        except Exception:
            continue
        if len(path) > 400:
            continue
        before = cell_path_length(path, widths)
        for radius in (1, 2, 20):
            out = shortest_in_tube(occ, path, widths, radius)
            assert (out[0] == path[0]).all() and (out[-1] == path[-1]).all()
            assert not occ[tuple(out.T)].any()
            assert np.abs(np.diff(out, axis=0)).max() <= 1
            assert cell_path_length(out, widths) <= before + 1e-12
        optimum = dijkstra_length(occ, widths, path[0], path[-1])
        assert abs(cell_path_length(out, widths) - optimum) < 1e-9  # the tube covers the grid
