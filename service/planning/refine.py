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
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from neuroplan.service.cspace.grid import unique_cells


def shortest_in_tube(
    occupied: np.ndarray, cells: np.ndarray, widths: np.ndarray, radius: int = 2
) -> np.ndarray:
    """The shortest free cell path from ``cells[0]`` to ``cells[-1]`` within ``radius``
    (Chebyshev) of ``cells``; ``cells`` itself when it is already the shortest. The tube's
    cells are gathered around the path itself, not over its bounding box, which for a path
    across the grid is most of the grid."""
    cells = np.asarray(cells, dtype=np.int64)
    if len(cells) < 3 or radius < 1:
        return cells
    shape = np.array(occupied.shape)
    K = len(shape)
    ball = np.array(list(itertools.product(range(-radius, radius + 1), repeat=K)))
    around = (cells[:, None, :] + ball[None]).reshape(-1, K)
    around = around[np.all((around >= 0) & (around < shape), axis=1)]
    flat = unique_cells(np.ravel_multi_index(tuple(around.T), occupied.shape))
    on_path = np.ravel_multi_index(tuple(cells.T), occupied.shape)
    # the ascent's own cells are free by construction
    flat = flat[~occupied.reshape(-1)[flat] | np.isin(flat, on_path)]
    found = shortest_among(flat, occupied.shape, widths, on_path[0], on_path[-1])
    if found is None:
        return cells
    refined, length = found
    old = float(np.linalg.norm(np.diff(cells, axis=0) * widths, axis=1).sum())
    return refined if length < old - 1e-12 else cells


def shortest_among(
    flat: np.ndarray, shape: tuple[int, ...], widths: np.ndarray, source: int, target: int
) -> tuple[np.ndarray, float] | None:
    """The shortest 3^K-1-connected path (joint-space lengths) from cell ``source`` to cell
    ``target`` through the cells ``flat`` (sorted flat indices of a grid of ``shape``, both
    ends among them): its cells and length, or None when they are not connected."""
    dims = np.array(shape)
    K = len(dims)
    nodes = np.column_stack(np.unravel_index(flat, shape))
    # each node's index at its cell of the grid padded by one cell a side: neighbours are
    # then fixed flat offsets, and the padding (-1) ends the cells at the grid's edge
    padded = tuple(dims + 2)
    at = np.ravel_multi_index(tuple((nodes + 1).T), padded)
    index = np.full(int(np.prod(padded)), -1, dtype=np.int64)
    index[at] = np.arange(len(nodes))
    offsets = np.array([o for o in itertools.product((-1, 0, 1), repeat=K) if any(o)])
    steps = np.ravel_multi_index(tuple((offsets + 1).T), padded) - np.ravel_multi_index(
        (1,) * K, padded
    )
    lengths = [float(np.linalg.norm(o * widths)) for o in offsets]
    rows, cols, data = [], [], []
    for step, length in zip(steps, lengths, strict=True):
        j = index[at + step]
        hit = np.flatnonzero(j >= 0)
        rows.append(hit)
        cols.append(j[hit])
        data.append(np.full(hit.size, length))
    graph = coo_matrix(
        (np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))),
        shape=(len(nodes), len(nodes)),
    ).tocsr()
    s, g = np.searchsorted(flat, [source, target])
    dist, pred = dijkstra(graph, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return None
    out = [g]
    while out[-1] != s:
        out.append(pred[out[-1]])
    return nodes[out[::-1]], float(dist[g])
