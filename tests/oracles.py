"""Independent oracles for paths: Dijkstra on the same 3^K-1 grid, PyBullet along a path."""

import itertools

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra


def grid_graph(occupied: np.ndarray, widths: np.ndarray):
    """Free cells joined to their 3^K-1 free neighbours, edge length = centre distance."""
    shape = occupied.shape
    index = np.arange(occupied.size).reshape(shape)
    rows, cols, data = [], [], []
    for off in itertools.product((-1, 0, 1), repeat=len(shape)):
        if not any(off):
            continue
        src = tuple(slice(max(0, -o), n - max(0, o)) for o, n in zip(off, shape, strict=True))
        dst = tuple(slice(max(0, o), n - max(0, -o)) for o, n in zip(off, shape, strict=True))
        ok = ~occupied[src] & ~occupied[dst]
        rows.append(index[src][ok])
        cols.append(index[dst][ok])
        data.append(np.full(ok.sum(), np.linalg.norm(np.array(off) * widths)))
    rows, cols, data = map(np.concatenate, (rows, cols, data))
    return coo_matrix((data, (rows, cols)), shape=(occupied.size, occupied.size)).tocsr()


def dijkstra_length(occupied, widths, start_cell, goal_cell) -> float:
    """Shortest cell-centre path length (radians); inf when unreachable."""
    graph = grid_graph(occupied, widths)
    s = np.ravel_multi_index(tuple(start_cell), occupied.shape)
    g = np.ravel_multi_index(tuple(goal_cell), occupied.shape)
    return float(dijkstra(graph, indices=g)[s])


def cell_path_length(cells: np.ndarray, widths: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(cells, axis=0) * widths, axis=1).sum())
