"""Shortening the field's path inside a tube around it.

Greedy ascent follows the activity gradient, which picks the route (the way around each
obstacle) but not always the shortest line along it: measured on random box worlds, up to 12%
longer than the grid's optimum. The shortest 3^K-1-connected path among the free cells within
``radius`` cells of the ascent keeps the field's route and straightens it. The ascent itself
lies in the tube, so the result is never longer; every cell of it is free.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra


def shortest_in_tube(
    occupied: np.ndarray, cells: np.ndarray, widths: np.ndarray, radius: int = 2
) -> np.ndarray:
    """The shortest free cell path from ``cells[0]`` to ``cells[-1]`` within ``radius``
    (Chebyshev) of ``cells``; ``cells`` itself when it is already the shortest."""
    cells = np.asarray(cells, dtype=np.int64)
    if len(cells) < 3 or radius < 1:
        return cells
    shape = np.array(occupied.shape)
    K = len(shape)
    lo = np.maximum(cells.min(axis=0) - radius, 0)
    hi = np.minimum(cells.max(axis=0) + radius + 1, shape)
    box = tuple(hi - lo)
    on_path = np.zeros(box, dtype=bool)
    on_path[tuple((cells - lo).T)] = True
    tube = ndimage.binary_dilation(on_path, structure=np.ones((2 * radius + 1,) * K, dtype=bool))
    sub = occupied[tuple(slice(a, b) for a, b in zip(lo, hi, strict=True))]
    tube &= ~sub
    tube[tuple((cells - lo).T)] = True  # the ascent's own cells are free by construction
    index = np.full(box, -1, dtype=np.int64)
    nodes = np.argwhere(tube)
    index[tuple(nodes.T)] = np.arange(len(nodes))
    rows, cols, data = [], [], []
    for off in itertools.product((-1, 0, 1), repeat=K):
        if not any(off):
            continue
        nb = nodes + np.array(off)
        ok = np.all((nb >= 0) & (nb < np.array(box)), axis=1)
        j = np.full(len(nodes), -1)
        j[ok] = index[tuple(nb[ok].T)]
        ok = j >= 0
        rows.append(np.flatnonzero(ok))
        cols.append(j[ok])
        data.append(np.full(ok.sum(), float(np.linalg.norm(np.array(off) * widths))))
    graph = coo_matrix(
        (np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
        shape=(len(nodes), len(nodes)),
    ).tocsr()
    s, g = index[tuple(cells[0] - lo)], index[tuple(cells[-1] - lo)]
    dist, pred = dijkstra(graph, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return cells
    out = [g]
    while out[-1] != s:
        out.append(pred[out[-1]])
    refined = nodes[out[::-1]] + lo
    old = float(np.linalg.norm(np.diff(cells, axis=0) * widths, axis=1).sum())
    return refined if dist[g] < old - 1e-12 else cells
