"""
Label-setting construction of the Pareto database with numpy (the numpy engine's build).

The search runs backwards from the goal set and settles labels in
lexicographic order of their objective vectors.  Every path length ``f1`` is
an integer combination of the two step lengths, so all candidate labels of
one ``f1`` value form a *layer*, processed as one numpy batch; pending
layers are taken in increasing f1.

Two objectives (one cost layer) use the BOA* idea: labels of a cell are
settled with increasing ``f1``, so a candidate is dominated exactly when its
``f2`` is not below the smallest ``f2`` settled at its cell, an O(1) check.
Three or more objectives compare each candidate with the truncated Pareto
front (the cost components) of the labels already settled at its cell.

Every candidate carries the successor-hint bit of the move back to the
label it came from (:mod:`.successors`); a settled label's hint is the OR
of the bits of the candidates equal to it (a label's successors are exactly
the labels whose candidates tie for it), so the hints cost one more byte
per candidate and no search.
"""

import heapq

import numpy as np

from .common import index_dtype, storage_dtype, working_dtype
from ..conventions import motion_steps
from ..pareto import nondominated_sorted_groups

__all__ = ['build']


class _Settled:
    """
    Labels in the order they are settled, one batch per layer, streamed into the CSR at the end.

    A batch keeps the padded cells and cost values of its labels (no per-label
    rank or f1: a cell's labels are numbered as the batches are moved, and f1
    is the batch's), so the settled labels take about as much memory as the
    database; :meth:`to_csr` moves them batch by batch, dropping each one.
    """

    def __init__(self, graph, num_objectives, label_bytes, watch):
        self.graph = graph
        self.num_objectives = num_objectives
        #: Bytes of a settled label (its cell and cost values).
        self.label_bytes = label_bytes
        self.count = 0
        self.top = 0
        self.per_cell = np.zeros(graph.size, dtype=np.int32)
        self._batches = []
        # The last step (to_csr) writes every label's place in the database, in the order
        # the labels were settled (all over the columns), while the batches live; it
        # holds the labels per cell and the next place of each (int64).
        watch.label_bytes = label_bytes
        watch.plan_end(label_bytes + num_objectives * 4 + 1, graph.size * (4 + 8))

    def add(self, f1, cells, costs, bits, distinct=False):
        """
        Record labels ``(f1, costs[..., i])`` at padded ``cells``, successor hints ``bits``.

        Labels of one cell must be contiguous and in lexicographic order;
        ``distinct`` says that every cell appears once.
        """
        if distinct:
            self.per_cell[cells] += 1
        else:
            np.add.at(self.per_cell, cells, 1)
        self._batches.append((f1, cells, costs, bits, distinct))
        self.count += len(cells)
        if len(cells):
            self.top = max(self.top, int(f1), int(costs.max()))

    def to_csr(self, watch):
        """
        Return ``(offsets, columns, successors)``: per cell, labels sorted lexicographically.

        ``watch`` sees the size of the database and of the step before it is allocated.
        """
        g = self.graph
        dtype = storage_dtype(self.top)
        # Each label also has its successor hint (one byte).
        watch.end(self.label_bytes + self.num_objectives * np.dtype(dtype).itemsize + 1,
                  self.graph.size * (4 + 8))
        watch.check(self.count)
        flat_counts = self.per_cell[g.flat_of_padded >= 0]
        offsets = np.zeros(g.height * g.width + 1, dtype=np.int64)
        np.cumsum(flat_counts, out=offsets[1:])
        columns = np.empty((self.num_objectives, self.count), dtype=dtype)
        successors = np.empty(self.count, dtype=np.uint8)
        # Next free slot of every padded cell, in padded order (as offsets, flat order).
        fill = np.zeros(g.size, dtype=np.int64)
        fill[g.flat_of_padded >= 0] = offsets[:-1]
        batches, self._batches = self._batches, []
        for i, (f1, cells, costs, bits, distinct) in enumerate(batches):
            batches[i] = None
            pos = fill[cells]
            if distinct:
                fill[cells] = pos + 1
            else:
                # A cell's labels are contiguous: number them along the run.
                run = np.ones(len(cells), dtype=bool)
                run[1:] = cells[1:] != cells[:-1]
                first = np.maximum.accumulate(np.where(run, np.arange(len(cells)), 0))
                pos = pos + (np.arange(len(cells)) - first)
                np.add.at(fill, cells, 1)
            columns[0, pos] = f1
            columns[1:, pos] = np.reshape(costs, (self.num_objectives - 1, -1))
            successors[pos] = bits
        return offsets, columns, successors


def build(graph, watch):
    """
    Build the database of ``graph`` by label setting with numpy: ``(offsets, columns, succ)``.

    See :meth:`cellmap_planner.engine.interface.Engine.build`.
    """
    if graph.cost.shape[0] == 1 and _code_top(graph) < 1 << 60:
        return _bi_objective(graph, watch).to_csr(watch)
    # (One cost layer whose codes, f2 * 8 + move, would pass int64: the general build, the
    # same database.)
    return _multi_objective(graph, watch).to_csr(watch)


def _code_top(graph):
    """Return a bound of the f2 of every candidate of a one-cost-layer build."""
    return int(graph.cost.max()) * (int(np.count_nonzero(graph.free)) + 1) \
        if graph.cost.size else 0


class _Ring:
    """
    Candidate labels bucketed by f1: one list of batches per pending f1 value.

    Layers come out in increasing f1 from a heap of the pending values, so
    no time is spent on f1 values no path has, whatever the step lengths.
    """

    def __init__(self):
        self._layers = {}
        self._pending = []
        #: Bytes of the pending candidates.
        self.nbytes = 0

    def push(self, f1, cells, values):
        """Add candidates of path length ``f1``: padded cells and their cost values."""
        layer = self._layers.get(f1)
        if layer is None:
            self._layers[f1] = layer = []
            heapq.heappush(self._pending, f1)
        layer.append((cells, values))
        self.nbytes += _nbytes(cells, values)

    def layers(self):
        """
        Yield ``(f1, cells, values)`` per layer, f1 increasing (pushes included).

        ``values`` is what was pushed: an array, or a tuple of arrays (each
        joined over the batches of the layer).
        """
        while self._pending:
            f1 = heapq.heappop(self._pending)
            bucket = self._layers.pop(f1)
            for cells, values in bucket:
                self.nbytes -= _nbytes(cells, values)
            if len(bucket) == 1:
                yield (f1,) + bucket[0]
            else:
                values = [b[1] for b in bucket]
                yield (f1, np.concatenate([b[0] for b in bucket]),
                       tuple(np.concatenate(v) for v in zip(*values))
                       if isinstance(values[0], tuple) else np.concatenate(values))


def _nbytes(cells, values):
    """Return the bytes of pushed candidates (``values``: an array or a tuple of arrays)."""
    parts = values if isinstance(values, tuple) else (values,)
    return cells.nbytes + sum(v.nbytes for v in parts)


def _step_groups(graph):
    """Return ``[(step, motions)]``, one entry per distinct step length (a slice if it can)."""
    groups = []
    for s in np.unique(graph.step):
        idx = np.flatnonzero(graph.step == s)
        contiguous = idx[-1] - idx[0] + 1 == len(idx)
        groups.append((int(s), slice(int(idx[0]), int(idx[-1]) + 1) if contiguous else idx))
    return groups


def _back_bits(graph):
    """Return, per move, the successor-hint bit of its opposite move (uint8, shape (8,))."""
    d_row, d_col, _ = motion_steps(graph.straight, graph.diagonal)
    back = [int(np.flatnonzero((d_row == -r) & (d_col == -c))[0]) for r, c in zip(d_row, d_col)]
    return (1 << np.array(back)).astype(np.uint8)


def _or_runs(bits, start):
    """Return the OR of ``bits`` over each run that begins where ``start`` is True."""
    return np.bitwise_or.reduceat(bits, np.flatnonzero(start)) if len(bits) else bits


def _bi_objective(graph, watch):
    vt = working_dtype(graph)
    offset = graph.offset.astype(index_dtype(graph))
    # A candidate is one code, f2 * 8 + its move (the move that made it, whose opposite is its
    # successor hint's bit): the move costs no array of its own.  int32 codes when every f2
    # fits 28 bits (the working values' bound of working_dtype, times 8).
    ct = np.int32 if vt is np.int32 and _code_top(graph) < 1 << 28 else np.int64
    # Per padded cell: the cost (vt), the cost and g2min times 8 (codes), the labels per
    # cell (int32).
    watch.hold('working arrays',
               graph.size * (np.dtype(vt).itemsize + 2 * np.dtype(ct).itemsize + 4))
    cost = graph.cost[0].astype(vt)
    # Costs and g2min are kept times 8 too, so that codes compare with them as they are
    # (f2 < g * 8 exactly when f2 * 8 + move < g * 8).
    cost8 = cost.astype(ct) << 3
    # One sort of (cell << 35) | code keys when the cells fit 28 bits (int64 keys).
    packed = ct is np.int32 and graph.size < 1 << 28
    # g2min8: 8 times the smallest f2 settled at each cell; -8 where a cell may never receive
    # a label (obstacles, padding, goal cells), so that one comparison prunes all of those.
    untouched = (np.iinfo(ct).max >> 3) << 3
    g2min8 = np.where(graph.receives, untouched, -8).astype(ct)
    groups = _step_groups(graph)
    moves = np.arange(8, dtype=ct)
    back = _back_bits(graph)
    ring = _Ring()
    # A settled label: its cell, f2 (the codes' dtype) and hint.
    settled = _Settled(graph, 2, offset.itemsize + np.dtype(ct).itemsize + 1, watch)
    watch.reached = lambda cells: g2min8[cells] != untouched

    def expand(f1, cells, f2_8):
        nb = cells[:, None] + offset
        nf2 = cost8[nb]
        nf2 += f2_8[:, None]
        ok = nf2 < g2min8[nb]
        nf2 |= moves
        for step, motions in groups:
            sub = ok[:, motions]
            if sub.any():
                ring.push(f1 + step, nb[:, motions][sub], nf2[:, motions][sub])

    goals = graph.goals.astype(offset.dtype)
    settled.add(0, goals, cost8[goals] >> 3, np.zeros(len(goals), dtype=np.uint8),
                distinct=True)
    watch.check(settled.count)
    expand(0, goals, cost8[goals])
    for f1, cells, code in ring.layers():
        # Candidates were pruned when pushed; labels settled since may dominate them.
        live = code < g2min8[cells]
        cells, code = cells[live], code[live]
        if len(cells) == 0:
            continue
        if len(cells) > 1:
            # Same f1: per cell only the smallest f2 survives (one copy of it, whose hint
            # gathers the moves of every candidate that ties for it).
            if packed:
                key = np.sort((cells.astype(np.int64) << 35) | code)
                cells = (key >> 35).astype(cells.dtype)
                code = (key & ((1 << 35) - 1)).astype(ct)
            else:
                order = np.lexsort((code, cells))
                cells, code = cells[order], code[order]
            f2_8 = code & -8
            first = np.ones(len(cells), dtype=bool)
            first[1:] = cells[1:] != cells[:-1]
            tie = np.ones(len(cells), dtype=bool)
            tie[1:] = first[1:] | (f2_8[1:] != f2_8[:-1])
            bits = _or_runs(back[code & 7], tie)[first[tie]]
            cells, f2_8 = cells[first], f2_8[first]
        else:
            f2_8, bits = code & -8, back[code & 7]
        g2min8[cells] = f2_8
        settled.add(f1, cells, f2_8 >> 3, bits, distinct=True)
        expand(f1, cells, f2_8)
        watch.held['candidates'] = ring.nbytes
        watch.check(settled.count)
    watch.reached = None
    return settled


def _multi_objective(graph, watch):
    num_costs = graph.cost.shape[0]
    receives, offset, cost = graph.receives, graph.offset, graph.cost
    groups = _step_groups(graph)
    back = _back_bits(graph)
    ring = _Ring()
    settled = _Settled(graph, 1 + num_costs, 8 + 8 * num_costs + 1, watch)
    # The truncated front (cost components) of the labels settled at each cell that may
    # receive labels, minus the vectors weakly dominated by a later one (those can prune
    # nothing more): row r of the slab holds fill[r] vectors of cell cell_of_row[r].
    cell_of_row = np.flatnonzero(receives)
    row_of = np.full(graph.size, -1, dtype=np.int64)
    row_of[cell_of_row] = np.arange(len(cell_of_row))
    cap = 8
    row_bytes = 8 * num_costs
    nrows = len(cell_of_row)
    # Per padded cell: row_of and the labels per cell; per receiving cell: its row, its
    # fill and its slab of fronts (cap vectors).
    watch.hold('working arrays', graph.size * (8 + 4) + nrows * 16)
    watch.hold('fronts', nrows * cap * row_bytes)
    slab = np.zeros((nrows * cap, num_costs), dtype=np.int64)
    fill = np.zeros(nrows, dtype=np.int64)
    watch.reached = lambda cells: fill[row_of[cells]] > 0

    def expand(f1, cells, vecs):
        nb = cells[:, None] + offset
        ok = receives[nb]
        for step, motions in groups:
            sub = ok[:, motions]
            if sub.any():
                row, col = np.nonzero(sub)
                to = nb[:, motions][row, col]
                ring.push(f1 + step, to, (vecs[row] + cost[:, to].T, back[motions][col]))

    goals = graph.goals
    settled.add(0, goals, cost[:, goals], np.zeros(len(goals), dtype=np.uint8))
    watch.check(settled.count)
    expand(0, goals, cost[:, goals].T)
    for f1, cells, (vecs, bits) in ring.layers():
        rows = row_of[cells]
        # Merge the candidates into the fronts of their cells: old vectors (smaller f1)
        # sort before equal candidates, so one dominance pass per cell decides both which
        # candidates are settled and which old vectors become redundant.
        touched = np.unique(rows)
        old_n = fill[touched]
        old_rows = np.repeat(touched, old_n)
        within = np.arange(len(old_rows)) - np.repeat(np.cumsum(old_n) - old_n, old_n)
        all_rows = np.concatenate([old_rows, rows])
        all_vecs = np.concatenate([slab[old_rows * cap + within], vecs])
        is_new = np.r_[np.zeros(len(old_rows), dtype=bool), np.ones(len(rows), dtype=bool)]
        all_bits = np.r_[np.zeros(len(old_rows), dtype=np.uint8), bits]
        order = np.lexsort([is_new] + [all_vecs[:, k] for k in range(num_costs - 1, -1, -1)]
                           + [all_rows])
        all_rows, all_vecs, is_new = all_rows[order], all_vecs[order], is_new[order]
        all_bits = all_bits[order]
        keep = nondominated_sorted_groups(all_rows, all_vecs)
        k_rows, k_vecs = all_rows[keep], all_vecs[keep]
        # Every touched cell keeps at least one vector: write the new fronts back.
        first = np.flatnonzero(np.r_[True, k_rows[1:] != k_rows[:-1]])
        sizes = np.diff(np.r_[first, len(k_rows)])
        if sizes.max() > cap:
            grown = 1 << int(sizes.max() - 1).bit_length()
            watch.grow('fronts', grown, grown, nrows * row_bytes, copied=slab.nbytes)
            wider = np.zeros((len(cell_of_row), grown, num_costs), dtype=np.int64)
            wider[:, :cap] = slab.reshape(len(cell_of_row), cap, num_costs)
            slab, cap = wider.reshape(-1, num_costs), grown
        slot = np.arange(len(k_rows)) - np.repeat(first, sizes)
        slab[k_rows * cap + slot] = k_vecs
        fill[k_rows[first]] = sizes
        new = keep & is_new
        if not new.any():
            continue
        # A kept candidate is the first of its run of equal (cell, vector) entries: its hint
        # gathers the moves of the whole run.
        run = np.ones(len(all_rows), dtype=bool)
        run[1:] = (all_rows[1:] != all_rows[:-1]) | (all_vecs[1:] != all_vecs[:-1]).any(axis=1)
        hints = _or_runs(all_bits, run)[new[run]]
        cells = cell_of_row[all_rows[new]]
        vecs = all_vecs[new]
        settled.add(f1, cells, vecs.T.copy(), hints)
        expand(f1, cells, vecs)
        watch.held['candidates'] = ring.nbytes
        watch.check(settled.count)
    watch.reached = None
    return settled
