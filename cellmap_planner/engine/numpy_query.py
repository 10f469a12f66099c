"""
The numpy engine: its build (:mod:`.label_setting`) and its queries, vectorised.

A query explores the DAG of optimal labels breadth first, one numpy batch
per frontier; counts the paths exactly in vectorised multi-digit integers,
band by band (labels whose ``f1 // min_step`` agree never depend on each
other); and walks one route per root along first edges, all routes at once.
"""

import numpy as np

from . import label_setting
from .common import count_bits, Dag, lex_less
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


# Digits of the numpy counts: 60 bits held in uint64, so that the sum of up to eight
# digits (one per edge) and a carry cannot overflow before the carries are propagated.
_DIGIT_BITS = 60
_DIGIT_MASK = np.uint64((1 << _DIGIT_BITS) - 1)
_SHIFT = np.uint64(_DIGIT_BITS)


def count_paths(dag, graph, nodes):
    """
    Return the exact path counts of ``nodes`` (Python ints).

    Counts are fixed-width multi-digit unsigned integers, one row of digits
    per node.  A first pass over the bands bounds every count
    (:func:`~.common.count_bits`), which sizes the digits; the second adds,
    for each band, the digits of the first, second, ... successor of its
    nodes (no more digits than the band's bound needs) and propagates the
    carries.  Only the counts of ``nodes`` become Python integers.
    """
    n = dag.num_nodes
    at_goal = graph.is_goal[dag.node_cells]
    degree = np.diff(dag.edge_start)
    # succ[i, t]: the t-th successor of node i, or n (a row of zeros) where it has none.
    succ = np.full((n, max(1, int(degree.max(initial=0)))), n, dtype=np.int64)
    edge_node = np.repeat(np.arange(n), degree)
    succ[edge_node, np.arange(len(edge_node)) - dag.edge_start[edge_node]] = dag.edge_dst
    bits = np.zeros(n + 1, dtype=np.int64)
    bits[:n][at_goal] = 1
    bands = []
    for a, b in _bands(dag, graph):
        inner = np.flatnonzero(degree[a:b]) + a
        if len(inner) == 0:
            continue
        fan = succ[inner, :int(degree[inner].max())]
        top = bits[fan].max(axis=1)
        bits[inner] = count_bits(top, degree[inner], False)
        bands.append((inner, fan, _digits_for(top.max()), _digits_for(bits[inner].max())))
    digits = np.zeros((n + 1, _digits_for(bits.max(initial=1))), dtype=np.uint64)
    digits[:n][at_goal, 0] = 1
    for inner, fan, width_in, width in bands:
        out = np.zeros((len(inner), width), dtype=np.uint64)
        for t in range(fan.shape[1]):
            out[:, :width_in] += digits[fan[:, t], :width_in]
        # Carries, all digits at once: a few rounds (each carry is below 9, then 1).
        while width > 1:
            carry = out[:, :-1] >> _SHIFT
            if not carry.any():
                break
            out[:, :-1] &= _DIGIT_MASK
            out[:, 1:] += carry
        digits[inner, :width] = out
    return [sum(int(d) << (_DIGIT_BITS * k) for k, d in enumerate(row) if d)
            for row in digits[np.asarray(nodes, dtype=np.int64)].tolist()]


def _digits_for(bits):
    """Return the number of digits that hold a count below ``2 ** bits`` (at least 1)."""
    return max(1, -(-int(bits) // _DIGIT_BITS))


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
