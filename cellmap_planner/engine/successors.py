"""
Successor hints: per stored label of an exact database, the moves to its successors.

The contract (every build, the queries, database files and an incremental
repair rely on it):

- **Definition.**  Label ``i`` is ``(n, v)``: flat cell ``n``, vector
  ``v = (f1, c_1, ..., c_K)``.  Its hint ``succ[i]`` (uint8) has bit ``d``
  (0..7, the order of :data:`~cellmap_planner.conventions.MOTIONS`) set
  exactly when ``n`` is not a goal cell, the neighbour ``m = n + MOTIONS[d]``
  is a free cell of the map, and ``m`` stores the label
  ``v - dF(n -> m) = (f1 - step_d, c_1 - cost_1(n), ..., c_K - cost_K(n))``:
  the successors of the label in the DAG of optimal paths (Bellman's
  principle).  A goal label has the hint 0 (a path ends at the first goal it
  reaches); every other stored label has at least one bit.
- **Canonical.**  It is a pure function of the label sets (``offsets``,
  ``columns``) and of the problem (map, costs, goals, step lengths): no
  build method, kernel or thread count changes it, and
  ``ParetoDatabase.same_labels`` compares it.  The hints of cell ``n``
  depend only on the labels of ``n`` and of its eight neighbours: when the
  labels of some cells change, the hints of those cells and of their
  neighbours are recomputed with ``engine.successors(offsets, columns,
  graph, cells, out)`` (:meth:`~cellmap_planner.engine.interface.Engine.successors`,
  the one function that computes them; both engines give the same).
- **Routes.**  The route of a label, what ``routes()`` returns, follows at
  every cell the lowest set bit, :data:`FIRST_MOVE` ``[succ[i]]``: the first
  move in motion order to a successor, exactly the first edge of the DAG.
- **Storage.**  One uint8 per label, in label order, beside ``columns``:
  ``ParetoDatabase.successors``; database files since format 2 hold it as
  ``successors`` (format 1 files, without it, are refused as stale).
  Approximate databases (``epsilon > 0``) have none: their ``moves`` say
  the first move of each stored route instead.

This module holds the definition's numpy implementation
(:func:`successor_masks`) and the label search both use
(:func:`find_labels`); the compiled engine computes the same hints in its
two-objective build and with one merge per cell and move otherwise.
"""

import numpy as np

from .common import lex_less

__all__ = ['ASTRAY', 'FIRST_MOVE', 'NO_MOVE', 'find_labels', 'successor_masks']

#: ``FIRST_MOVE[h]``: the lowest set bit of hint ``h`` (the move a route takes), or
#: :data:`NO_MOVE` for 0 (a goal label).
NO_MOVE = 8
FIRST_MOVE = np.array([NO_MOVE] + [(h & -h).bit_length() - 1 for h in range(1, 256)],
                      dtype=np.int64)
#: What a query says when routes along the hints never end (their CorruptDatabase): hints
#: that no build writes, as in a crafted file whose digest matches.
ASTRAY = ('the routes of this database lead to no label or through more cells than the map '
          'holds: its successor hints are not those of its labels (a damaged or crafted file)')
# Labels handled per numpy batch by successor_masks (bounds its memory, and keeps the keys
# a batch searches in cache).
_BATCH_LABELS = 1 << 18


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


def successor_masks(offsets, columns, graph, cells=None, out=None):
    """
    Return the successor hints of the labels of ``cells`` (numpy; see the module docstring).

    Parameters
    ----------
    offsets, columns : ndarray
        The CSR label store.
    graph : GridGraph
        The padded graph of the problem.
    cells : array_like of int, optional
        Flat cells ``row * W + col`` whose labels get their hints (default:
        every cell).
    out : ndarray of uint8, shape (n,), optional
        Where to write them (the hints of other labels are left as they
        are); a new zeroed array by default.

    Returns
    -------
    ndarray of uint8, shape (n,)
        ``out``.

    """
    n = columns.shape[1]
    if out is None:
        out = np.zeros(n, dtype=np.uint8)
    if cells is None:
        cells = np.arange(graph.height * graph.width)
    cells = np.unique(np.asarray(cells, dtype=np.int64))
    sizes = offsets[cells + 1] - offsets[cells]
    cells, sizes = cells[sizes > 0], sizes[sizes > 0]
    ends = np.cumsum(sizes)
    lo = 0
    while lo < len(cells):
        # The next cells holding about _BATCH_LABELS labels (at least one cell).
        hi = max(lo + 1, int(np.searchsorted(ends, (ends[lo - 1] if lo else 0) + _BATCH_LABELS,
                                             side='right')))
        part, counts = cells[lo:hi], sizes[lo:hi]
        ids = np.repeat(offsets[part] - np.cumsum(counts) + counts, counts) \
            + np.arange(int(counts.sum()))
        out[ids] = _masks(offsets, columns, graph, ids, np.repeat(part, counts))
        lo = hi
    return out


def _masks(offsets, columns, graph, ids, flat):
    """Return the hints of the labels ``ids`` of flat cells ``flat``."""
    g = graph
    p = g.to_padded(flat)
    vals = columns[:, ids].astype(np.int64)
    rest = vals[1:] - g.cost[:, p]
    live = ~g.is_goal[p] & (rest >= 0).all(axis=0)
    bits = np.zeros(len(ids), dtype=np.uint8)
    search = _cell_search(offsets, columns, g, flat) if columns.shape[0] == 2 else None
    for d in range(8):
        to = p + g.offset[d]
        f1 = vals[0] - g.step[d]
        sel = np.flatnonzero(live & g.free[to] & (f1 >= 0))
        if search is not None:
            found = search(g.to_flat(to[sel]), f1[sel], rest[0, sel])
        else:
            found = find_labels(offsets, columns, g.to_flat(to[sel]), f1[sel], rest[:, sel])
        bits[sel[found >= 0]] |= np.uint8(1 << d)
    return bits


def _cell_search(offsets, columns, graph, flat):
    """
    Return ``search(cells, f1, f2)``: two objectives, the labels of cells next to ``flat``.

    A two-objective label is ``(cell, f1)`` (f1 is unique in a cell): one
    sorted key ``cell * span + f1`` per label of the rows around the batch's
    cells (where every neighbour of theirs lies), searched with
    ``np.searchsorted``; ``-1`` where the label is absent.
    """
    w = graph.width
    first = max(0, int(flat.min()) - w - 1)
    last = min(graph.height * w, int(flat.max()) + w + 2)
    a, b = int(offsets[first]), int(offsets[last])
    span = int(columns[0, a:b].max(initial=0)) + 1
    cell = np.repeat(np.arange(first, last, dtype=np.int64), np.diff(offsets[first:last + 1]))
    keys = cell * span + columns[0, a:b]
    f2s = columns[1, a:b]

    def search(cells, f1, f2):
        if len(keys) == 0:
            return np.full(len(cells), -1, dtype=np.int64)
        want = cells * span + f1
        at = np.minimum(np.searchsorted(keys, want), len(keys) - 1)
        hit = (keys[at] == want) & (f2s[at] == f2) & (f1 < span)
        return np.where(hit, at + a, -1)
    return search
