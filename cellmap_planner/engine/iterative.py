"""
The paper's stratified cell-mapping update, vectorised with numpy.

``B_0`` holds the trivial path of every goal cell.  ``B_k`` is computed from
``B_{k-1}``: every free non-goal cell ``n`` takes the vectors of its
neighbours ``m``, adds the incremental vector ``dF(n -> m) = (step, cost(n))``
and keeps the non-dominated ones (``dom_chk``), until ``B_k == B_{k-1}``.
``B_k(n)`` is then the Pareto set of the paths of at most ``k`` moves.

Only the vectors that entered ``B_{k-1}`` in the previous round can change a
neighbour: any older vector ``w`` of ``m`` gave ``w + dF`` to ``n`` already,
so that candidate is in ``B_{k-1}(n)`` or dominated by one of its vectors.
Each round therefore merges the new vectors of the previous round into the
sets of the cells next to them, which yields exactly the paper's ``B_k``.
"""

import numpy as np

from .common import storage_dtype
from ..pareto import lex_order, nondominated_sorted_groups

__all__ = ['iterative']


def iterative(g, watch):
    """
    Build the database of graph ``g`` by the stratified update; return ``(offsets, columns)``.

    Same result as :meth:`cellmap_planner.engine.interface.Engine.build`
    (the tests require identical databases); it always runs in numpy.
    """
    num_obj = 1 + g.cost.shape[0]
    # Each round makes the label arrays anew beside the old ones; the last step sorts
    # them (flat cell, order and sorted copies) and writes the database beside them.
    item = 8 + 8 * num_obj
    watch.hold('working arrays', g.size)
    watch.label_bytes = 2 * item
    watch.plan_end(item + 24 + 12 * num_obj)
    cells = g.goals.copy()
    vals = np.zeros((len(cells), num_obj), dtype=np.int64)
    vals[:, 1:] = g.cost[:, cells].T
    new_cells, new_vals = cells, vals
    touched = np.zeros(g.size, dtype=bool)
    while len(new_cells):
        nb = new_cells[:, None] + g.offset
        src, move = np.nonzero(g.receives[nb])
        cand_cells = nb[src, move]
        cand_vals = new_vals[src].copy()
        cand_vals[:, 0] += g.step[move]
        cand_vals[:, 1:] += g.cost[:, cand_cells].T
        # dom_chk on the cells that received candidates: old and new vectors together.
        touched[cand_cells] = True
        old = touched[cells]
        touched[cand_cells] = False
        m_cells = np.concatenate([cells[old], cand_cells])
        m_vals = np.concatenate([vals[old], cand_vals])
        is_new = np.r_[np.zeros(int(old.sum()), dtype=bool), np.ones(len(cand_cells), dtype=bool)]
        # Sorting old before new among equal vectors keeps the old copy of a duplicate.
        order = np.lexsort([is_new] + [m_vals[:, k] for k in range(num_obj - 1, -1, -1)]
                           + [m_cells])
        m_cells, m_vals, is_new = m_cells[order], m_vals[order], is_new[order]
        keep = nondominated_sorted_groups(m_cells, m_vals)
        cells = np.concatenate([cells[~old], m_cells[keep]])
        vals = np.concatenate([vals[~old], m_vals[keep]])
        fresh = keep & is_new
        new_cells, new_vals = m_cells[fresh], m_vals[fresh]
        # The next round's candidates and merge take about as much as this one's.
        watch.held['round'] = 2 * (cand_vals.nbytes + m_vals.nbytes + m_cells.nbytes
                                   + cand_cells.nbytes)
        watch.check(len(cells))
    del m_cells, m_vals, cand_cells, cand_vals
    watch.end()
    watch.check(len(cells))
    return _to_csr(g, cells, vals)


def _to_csr(g, cells, vals):
    flat = g.to_flat(cells)
    order = lex_order(vals, flat)
    flat, vals = flat[order], vals[order]
    counts = np.bincount(flat, minlength=g.height * g.width)
    offsets = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    dtype = storage_dtype(int(vals.max()) if len(vals) else 0, vals[:, 1:])
    return offsets, np.ascontiguousarray(vals.T, dtype=dtype)
