"""
The numpy engine: its build (:mod:`.label_setting`) and its queries, vectorised.

A query explores the DAG of optimal labels breadth first, one numpy batch
per frontier, along the successor hints; counts the paths exactly in
vectorised multi-digit integers, band by band (labels whose
``f1 // min_step`` agree never depend on each other); and walks one route
per root along first edges, all routes at once (without the DAG when only
routes are asked: along the hints' lowest bits).
"""

import numpy as np

from . import label_setting
from .common import Answer, count_bits, Dag
from .interface import Engine
from .successors import ASTRAY, find_labels, FIRST_MOVE, successor_masks
from ..errors import CorruptDatabase

__all__ = ['NumpyEngine', 'count_paths', 'explore', 'find_labels', 'label_routes', 'walk']


class NumpyEngine(Engine):
    """The numpy kernels: needs nothing but numpy."""

    name = 'numpy'

    def build(self, graph, watch, threads=1):
        return label_setting.build(graph, watch)

    def successors(self, offsets, columns, graph, cells=None, out=None):
        return successor_masks(offsets, columns, graph, cells, out)

    def explore(self, offsets, columns, successors, graph, root_ids, root_cells):
        return explore(offsets, columns, successors, graph, root_ids, root_cells)

    def answer(self, offsets, columns, successors, graph, root_ids, root_cells, *,
               counts=False, route_roots=None, coverage=False):
        # Routes along the hints (the DAG's first edges), counts and coverage from the DAG.
        got = Answer(None, None, None)
        if counts or coverage or route_roots is None:
            got = super().answer(offsets, columns, successors, graph, root_ids, root_cells,
                                 counts=counts, coverage=coverage)
        if route_roots is None:
            return got
        lead = np.asarray(route_roots, dtype=np.int64)
        return Answer(got.counts, label_routes(offsets, columns, successors, graph,
                                               np.asarray(root_ids)[lead],
                                               np.asarray(root_cells)[lead]), got.coverage)

    def count(self, dag, graph, nodes):
        return count_paths(dag, graph, nodes)

    def routes(self, dag, graph, nodes):
        return walk(dag, graph, nodes)


def explore(offsets, columns, successors, graph, root_ids, root_cells):
    """Return the :class:`~.common.Dag` of optimal labels below the roots (breadth first)."""
    g = graph
    visited = np.zeros(columns.shape[1], dtype=bool)
    root_ids = np.asarray(root_ids, dtype=np.int64)
    visited[root_ids] = True
    node_ids, node_cells = [root_ids], [np.asarray(root_cells, dtype=np.int64)]
    e_src, e_dst, e_move = [], [], []
    f_ids, f_cells = node_ids[0], node_cells[0]
    while len(f_ids):
        src, move, dst, dst_cells = _successors(offsets, columns, successors, g, f_ids,
                                                f_cells)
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


def _successors(offsets, columns, successors, g, ids, cells_p):
    """Return ``(src, move, dst, dst_cells)`` for every DAG edge out of the labels ``ids``."""
    bits = successors[ids]
    qi, move = np.nonzero((bits[:, None] >> np.arange(8, dtype=np.uint8)) & 1)
    ids, cells_p = ids[qi], cells_p[qi]
    vals = columns[:, ids].astype(np.int64)
    to = cells_p + g.offset[move]
    found = find_labels(offsets, columns, g.to_flat(to), vals[0] - g.step[move],
                        vals[1:] - g.cost[:, cells_p])
    if (found < 0).any():   # hints that no build writes (a crafted file)
        raise CorruptDatabase(ASTRAY)
    return ids, move, found, to


def label_routes(offsets, columns, successors, graph, root_ids, root_cells):
    """
    Return the route from each root label along its hints' lowest bits, as (L, 2) cells.

    The same routes as the first edges of the DAG (see :func:`walk`), all
    walked at once, one numpy batch per move.
    """
    g = graph
    lab = np.asarray(root_ids, dtype=np.int64).copy()
    cell = np.asarray(root_cells, dtype=np.int64).copy()
    steps, alive = [cell.copy()], np.ones(len(lab), dtype=bool)
    # A route visits each free cell once at most (more: hints that no build writes).
    most = int(np.count_nonzero(g.free))
    while True:
        move = FIRST_MOVE[successors[lab]]
        alive &= move < 8
        if not alive.any():
            break
        if len(steps) > most:
            raise CorruptDatabase(ASTRAY)
        at = np.flatnonzero(alive)
        d = move[at]
        to = cell[at] + g.offset[d]
        lab[at] = find_labels(offsets, columns, g.to_flat(to),
                              columns[0, lab[at]].astype(np.int64) - g.step[d],
                              columns[1:, lab[at]].astype(np.int64) - g.cost[:, cell[at]])
        if (lab[at] < 0).any():
            raise CorruptDatabase(ASTRAY)
        cell[at] = to
        steps.append(np.where(alive, cell, -1))
    path = np.stack(steps)
    routes = []
    for i in range(len(lab)):
        cells = path[:, i]
        cells = g.to_flat(cells[cells >= 0])
        routes.append(np.stack(np.divmod(cells, g.width), axis=1))
    return routes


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
