"""
The numpy engine: its build (:mod:`.label_setting`) and its queries, vectorised.

A query explores the DAG of optimal labels breadth first, one numpy batch
per frontier; counts the paths band by band (labels whose ``f1 //
min_step`` agree never depend on each other); and walks one route per root
along first edges, all routes at once.
"""

import numpy as np

from . import label_setting
from .common import Dag, exact_counts, lex_less
from .interface import Engine

__all__ = ['NumpyEngine', 'count_paths', 'explore', 'find_labels', 'walk']


class NumpyEngine(Engine):
    """The numpy kernels: needs nothing but numpy."""

    name = 'numpy'

    def build(self, graph, watch, threads=1):
        return label_setting.build(graph, watch)

    def explore(self, offsets, columns, graph, root_ids, root_cells):
        return explore(offsets, columns, graph, root_ids, root_cells)

    def count(self, dag, graph, nodes):
        return count_paths(dag, graph, nodes)

    def routes(self, dag, graph, nodes):
        return walk(dag, graph, nodes)


def explore(offsets, columns, graph, root_ids, root_cells):
    """Return the :class:`~.common.Dag` of optimal labels below the roots (breadth first)."""
    g = graph
    visited = np.zeros(columns.shape[1], dtype=bool)
    root_ids = np.asarray(root_ids, dtype=np.int64)
    visited[root_ids] = True
    node_ids, node_cells = [root_ids], [np.asarray(root_cells, dtype=np.int64)]
    e_src, e_dst, e_move = [], [], []
    f_ids, f_cells = node_ids[0], node_cells[0]
    while len(f_ids):
        src, move, dst, dst_cells = _successors(offsets, columns, g, f_ids, f_cells)
        e_src.append(src)
        e_dst.append(dst)
        e_move.append(move)
        fresh = ~visited[dst]
        f_ids, first = np.unique(dst[fresh], return_index=True)
        f_cells = dst_cells[fresh][first]
        visited[f_ids] = True
        node_ids.append(f_ids)
        node_cells.append(f_cells)
    ids = np.concatenate(node_ids)
    cells = np.concatenate(node_cells)
    # Decreasing f1, then increasing label id: the order of every engine.
    order = np.lexsort((ids, -columns[0, ids].astype(np.int64)))
    ids, cells = ids[order], cells[order]
    by_id = np.argsort(ids)
    sorted_ids = ids[by_id]

    def node_of(labels):
        return by_id[np.searchsorted(sorted_ids, labels)]

    src = node_of(np.concatenate(e_src))
    dst = node_of(np.concatenate(e_dst))
    move = np.concatenate(e_move)
    edges = np.lexsort((move, src))
    edge_start = np.zeros(len(ids) + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=len(ids)), out=edge_start[1:])
    return Dag(ids, columns[0, ids].astype(np.int64), cells, edge_start,
               dst[edges].astype(np.int64), node_of(root_ids))


def _successors(offsets, columns, g, ids, cells_p):
    """Return ``(src, move, dst, dst_cells)`` for every DAG edge out of the labels ``ids``."""
    keep = ~g.is_goal[cells_p]
    ids, cells_p = ids[keep], cells_p[keep]
    vals = columns[:, ids].astype(np.int64)
    rest = vals[1:] - g.cost[:, cells_p]
    nb = cells_p[:, None] + g.offset
    f1 = vals[0][:, None] - g.step
    ok = g.free[nb] & (f1 >= 0) & (rest >= 0).all(axis=0)[:, None]
    qi, move = np.nonzero(ok)
    to = nb[qi, move]
    found = find_labels(offsets, columns, g.to_flat(to), f1[qi, move], rest[:, qi])
    hit = found >= 0
    return ids[qi[hit]], move[hit], found[hit], to[hit]


def find_labels(offsets, columns, cells, f1, rest):
    """
    Return the index of label ``(f1, *rest)`` in each flat cell, or -1 where it is absent.

    The numpy twin of the compiled ``_find``: a binary search in the
    lexicographically sorted labels of each cell, all searches at once.
    """
    last = columns.shape[1] - 1
    lo = offsets[cells]
    end = offsets[cells + 1]
    hi = end.copy()
    target = np.vstack([f1[None, :], rest])
    general = columns.shape[0] > 2
    while True:
        active = lo < hi
        if not active.any():
            break
        mid = (lo + hi) >> 1
        at = np.minimum(mid, last)
        if general:
            less = lex_less(columns[:, at], target)
        else:
            # Two objectives: f1 is unique among the labels of a cell.
            less = columns[0, at] < f1
        lo = np.where(active & less, mid + 1, lo)
        hi = np.where(active & ~less, mid, hi)
    at = np.minimum(lo, last)
    match = (lo < end) & (columns[:, at] == target).all(axis=0)
    return np.where(match, lo, -1)


def _bands(dag, graph):
    """
    Yield ``(a, b)``: node ranges whose ``f1 // min_step`` agree, the goal side first.

    An edge lowers f1 by a step length, so the nodes of one band never
    depend on each other, and nodes are in decreasing f1: bands are ranges.
    """
    band = dag.node_f1 // min(graph.straight, graph.diagonal)
    cuts = np.flatnonzero(band[1:] != band[:-1]) + 1
    bounds = np.r_[0, cuts, dag.num_nodes]
    for k in range(len(bounds) - 2, -1, -1):
        yield int(bounds[k]), int(bounds[k + 1])


def count_paths(dag, graph, nodes):
    """
    Return the exact path counts of ``nodes`` (Python ints).

    Counts go in int64 with a float64 shadow; if the shadow shows that int64
    may have overflowed, the count is redone with Python integers.
    """
    at_goal = graph.is_goal[dag.node_cells]
    counts = at_goal.astype(np.int64)
    shadow = at_goal.astype(np.float64)
    start, dst = dag.edge_start, dag.edge_dst
    for a, b in _bands(dag, graph):
        inner = np.flatnonzero(start[a + 1:b + 1] > start[a:b]) + a
        if len(inner) == 0:
            continue
        e0 = start[a]
        seg = start[inner] - e0
        succ = dst[e0:start[b]]
        counts[inner] = np.add.reduceat(counts[succ], seg)
        shadow[inner] = np.add.reduceat(shadow[succ], seg)
    if shadow.max(initial=0.0) >= 2.0 ** 62:
        exact = exact_counts(dag, at_goal)
        return [exact[i] for i in np.asarray(nodes).tolist()]
    return counts[nodes].tolist()


def walk(dag, graph, nodes):
    """Follow, from each of ``nodes``, the first edge of every node to a goal."""
    deg = np.diff(dag.edge_start)
    nxt = np.full(dag.num_nodes, -1, dtype=np.int64)
    has = deg > 0
    nxt[has] = dag.edge_dst[dag.edge_start[:-1][has]]
    cur = np.asarray(nodes, dtype=np.int64).copy()
    steps = [cur]
    while True:
        after = nxt[cur]
        moving = after >= 0
        if not moving.any():
            break
        cur = np.where(moving, after, cur)
        steps.append(cur)
    path = np.stack(steps)
    lengths = 1 + (np.diff(path, axis=0) != 0).sum(axis=0) if len(steps) > 1 \
        else np.ones(len(cur), dtype=np.int64)
    flat = graph.to_flat(dag.node_cells)
    routes = []
    for i, n in enumerate(lengths.tolist()):
        cells = flat[path[:n, i]]
        routes.append(np.stack(np.divmod(cells, graph.width), axis=1))
    return routes
