"""
epsilon-approximate Pareto databases: apex/representative labels with a proven bound.

For ``epsilon > 0`` the build stores, for every free cell ``n``, a set ``U(n)``
of vectors of real paths from ``n`` to the goal set such that

    (G) for every exact Pareto-optimal vector ``v`` of ``n`` some ``u`` in
        ``U(n)`` has ``u[i] <= (1 + epsilon) v[i]`` for every objective ``i``;

``U(n)`` is an antichain (mutually non-dominated), and every ``u`` is the
vector of a simple path that the database can walk back exactly (a route).

Labels
------
A label at cell ``n`` is a pair (apex ``a``, representative ``r``): ``r`` is
the vector of one real path from ``n`` (an *element*, below), ``a <= r <=
(1 + e) a`` componentwise, and ``a`` is a component-wise lower bound of the
vectors of the paths the label stands for (A*pex, Zhang et al., ICAPS 2022).
``e = num / den <= epsilon`` is a rational (``den`` a power of two), so that
every test ``r <= (1 + e) a`` is exact integer arithmetic: ``r * den <= a *
(den + num)``.  Extending a label by the move ``n -> m`` backwards (``d =
(step, cost(p))`` for the predecessor ``p``, all components >= 0) gives ``(a
+ d, r + d)``, and ``r + d <= (1 + e) a + d <= (1 + e) (a + d)``.  Merging two
labels of one cell gives the apex ``min(a1, a2)`` with whichever of ``r1``,
``r2`` is within ``(1 + e)`` of it (none: no merge).

Order
-----
Labels are settled (expanded) in layers of increasing apex ``f1``, as in the
exact label-setting build; a candidate (a pushed extension) is dropped when
its apex is weakly dominated by the apex of a label settled at its cell.
Before a label of layer ``F`` at cell ``n`` is expanded it *pulls* the
candidates still pending at ``n`` (apex ``f1`` in ``(F, F + max step]``):
a pulled candidate whose apex it weakly dominates is deleted, one it can
merge with is merged into it (its apex ``f1`` stays ``F``), the others stay.
Candidates of one cell and layer are merged by the chain rule of
:func:`_chain` (with two objectives: the least apex ``f2``).

Proof of (G)
------------
Invariant (I): for every cell ``n`` and every exact Pareto vector ``v`` of
``n``, some label settled at ``n`` has its apex ``a <= v``.  By induction on
``v[0]``.  A goal cell settles ``(v, v)``.  Otherwise (Bellman) ``v = d +
v'`` for an exact Pareto vector ``v'`` of the next cell ``m`` of an optimal
path, ``v'[0] < v[0]``: by induction a label with apex ``a' <= v'`` was
settled at ``m``, and when it was expanded it pushed the candidate ``a' + d
<= v`` to ``n``.  From then on some candidate pending at ``n`` or some label
settled at ``n`` has an apex ``<= v``: a merge only lowers an apex; a
candidate is dropped or deleted only for an apex ``<= `` its own that is
settled (or being settled) at ``n``; and every pending candidate is
eventually taken.  A label's apex never changes once it is expanded, and it
is expanded with apex ``f1 = F`` while every candidate it pushes or still
pulls has ``f1 > F``: layers stay in order and the dominance test against
the labels settled so far stays exact.  Every representative stays within
``(1 + e)`` of its apex (seeds ``r = a``; extension and merge shown above;
the element reuse below only replaces ``r`` by an element ``y <= r``).  So
the label of (I) has ``r <= (1 + e) a <= (1 + e) v``, and the stored set
(the non-dominated elements of ``n``, each weakly below some representative)
holds a ``u <= r``: (G).  The error does not compound, because the invariant
is about apexes, which are exact lower bounds, never about representatives;
a candidate is never dropped because a *representative* covers it.

Elements and routes
-------------------
An element is ``(cell, vector, parent element, move)``: a real path, its
first move and the element of the rest of it.  A label that settles with a
representative ``r`` reuses the element ``y`` of its cell with ``y <= r``
that has the smallest ``(f2, ..., f1)`` (a better real path, so still within
the bound); only when there is none does ``r`` become a new element.  So the
elements of a cell are distinct, none is weakly dominated by an older one,
and the path of an element is simple: a path that came back to ``n`` would
end in an older element ``y`` of ``n`` with ``y <= r`` (costs are not
negative and steps positive), which reuse excludes.  The database stores the
*visible* elements (per cell the non-dominated ones: ``U(n)``) and, as
*support*, every element on the path of a visible one; a stored element
keeps its move, and the next element of its route is the stored vector
``u - (step, cost(n))`` of the next cell (vectors of a cell are distinct).

What is not proven: that no cell stores more visible vectors than the exact
database has labels.  A merge can produce an apex below no exact vector (in
the notch between two consecutive exact vectors); its label covers none, yet
its element can be non-dominated.  The tests check the bound against the
exact build on every map they use.
"""

import hashlib
import heapq
import math
import numbers

import numpy as np

from .common import lex_less, storage_dtype
from ..errors import InvalidParameter
from ..pareto import nondominated_sorted_groups

__all__ = ['ApproxStore', 'GOAL_MOVE', 'build', 'epsilon_fingerprint', 'epsilon_ratio',
           'find_vectors', 'front_ids', 'validate_epsilon', 'walk_routes']

# Exponent of the power-of-two denominator of the rational epsilon (at most).
_DEN_BITS = 30
# Move value of a stored element at a goal cell: the route ends there.
GOAL_MOVE = 255


def validate_epsilon(epsilon):
    """Return ``epsilon`` as a float, or raise InvalidParameter (finite, not negative)."""
    if isinstance(epsilon, (bool, np.bool_)) or not isinstance(epsilon, numbers.Real) \
            or not math.isfinite(float(epsilon)) or float(epsilon) < 0:
        raise InvalidParameter(f'epsilon: expected a finite number >= 0, got {epsilon!r}')
    return float(epsilon)


def epsilon_fingerprint(fingerprint, epsilon):
    """
    Return the fingerprint of a database built with ``epsilon`` from inputs of ``fingerprint``.

    ``epsilon == 0`` (exact) keeps the inputs' fingerprint unchanged.
    """
    if epsilon == 0:
        return fingerprint
    return hashlib.sha256(f'{fingerprint};epsilon={float(epsilon)!r}'.encode()).hexdigest()


def epsilon_ratio(graph, epsilon):
    """
    Return ``(num, den)``: the rational ``num / den <= epsilon`` the build uses.

    ``den`` is a power of two (at most ``2 ** 30``) and ``num`` is capped so
    that ``value * (den + num)`` fits int64 for every objective value a
    simple path of this graph (plus one move) can have.
    """
    n_free = int(graph.free.sum())
    top = max(int(graph.step.max()), int(graph.cost.max()) if graph.cost.size else 0)
    bound = top * (n_free + 2) + 1
    spare = 62 - bound.bit_length() - (int(epsilon) + 2).bit_length()
    den = 1 << max(0, min(_DEN_BITS, spare))
    num = min(int(math.floor(float(epsilon) * den)), max(0, (1 << 62) // bound - den))
    return num, den


def _opposite(graph):
    """Return, per move, the index of the reverse move."""
    off = graph.offset
    return np.array([int(np.flatnonzero(off == -o)[0]) for o in off], dtype=np.int64)


class ApproxStore:
    """
    The stored elements of an approximate database, by cell (CSR).

    Attributes
    ----------
    offsets : ndarray of int64, shape (H * W + 1,)
        Elements of flat cell ``i`` at ``offsets[i]:offsets[i + 1]``, sorted
        lexicographically (visible and support together).
    columns : ndarray, shape (1 + K, n)
        Their vectors (int32 or int64 by the storage rule).
    visible : ndarray of bool, shape (n,)
        True for the vectors of ``U(n)``; False for support elements.
    moves : ndarray of uint8, shape (n,)
        The first move of each element's route (``GOAL_MOVE`` at a goal).

    """

    def __init__(self, offsets, columns, visible, moves):
        self.offsets, self.columns, self.visible, self.moves = offsets, columns, visible, moves

    @property
    def nbytes(self):
        """Return the memory of the arrays [bytes]."""
        return int(self.offsets.nbytes + self.columns.nbytes + self.visible.nbytes
                   + self.moves.nbytes)


def build(graph, watch, epsilon, kernel='numpy'):
    """
    Build the approximate database of ``graph``; return an :class:`ApproxStore`.

    ``kernel`` is ``'numpy'`` or ``'numba'`` (identical results).
    """
    num, den = epsilon_ratio(graph, epsilon)
    if kernel == 'numba':
        raise NotImplementedError('numba approx kernel: not yet')
    if graph.cost.shape[0] == 1:
        els = _bi_objective(graph, watch, num, den)
    else:
        els = _multi_objective(graph, watch, num, den)
    return _finish(graph, els)


# ---------------------------------------------------------------------------- numpy build

class _Ring:
    """Pending candidates bucketed by apex f1: per f1 one list of column batches."""

    def __init__(self):
        self._layers = {}
        self._pending = []

    def push(self, f1, batch):
        layer = self._layers.get(f1)
        if layer is None:
            self._layers[f1] = layer = []
            heapq.heappush(self._pending, f1)
        layer.append(batch)

    def pop(self):
        """Return ``(f1, batch)`` of the lowest pending layer, or None."""
        while self._pending:
            f1 = heapq.heappop(self._pending)
            batch = _concat(self._layers.pop(f1))
            if batch[0].shape[0]:
                return f1, batch
        return None

    def window(self, lo, hi):
        """Return the pending f1 values in ``(lo, hi]``, increasing."""
        return sorted(f for f in self._layers if lo < f <= hi)

    def get(self, f1):
        batch = _concat(self._layers[f1])
        self._layers[f1] = [batch]
        return batch

    def put(self, f1, batch):
        self._layers[f1] = [batch]


def _concat(batches):
    if len(batches) == 1:
        return batches[0]
    return tuple(np.concatenate(cols, axis=-1) for cols in zip(*batches))


def _take(batch, idx):
    return tuple(col[..., idx] for col in batch)


class _Elements:
    """Elements in creation order: cell, vector (1 + K rows), parent element, move."""

    def __init__(self, graph, nobj):
        self.n = 0
        cap = 1024
        self.cell = np.empty(cap, dtype=np.int64)
        self.vec = np.empty((nobj, cap), dtype=np.int64)
        self.parent = np.empty(cap, dtype=np.int64)
        self.move = np.empty(cap, dtype=np.int64)
        # Per cell: the newest element, and per element the next older one of its cell.
        self.head = np.full(graph.size, -1, dtype=np.int64)
        self.older = np.empty(cap, dtype=np.int64)

    def add(self, cells, vecs, parents, moves):
        """Append elements (cells distinct, or in creation order); return their ids."""
        m = len(cells)
        while self.n + m > len(self.cell):
            cap = 2 * len(self.cell)
            for name in ('cell', 'parent', 'move', 'older'):
                old = getattr(self, name)
                new = np.empty(cap, dtype=old.dtype)
                new[:self.n] = old[:self.n]
                setattr(self, name, new)
            vec = np.empty((self.vec.shape[0], cap), dtype=np.int64)
            vec[:, :self.n] = self.vec[:, :self.n]
            self.vec = vec
        ids = np.arange(self.n, self.n + m)
        self.cell[ids] = cells
        self.vec[:, ids] = vecs
        self.parent[ids] = parents
        self.move[ids] = moves
        self.older[ids] = self.head[cells]
        self.head[cells] = ids
        self.n += m
        return ids

    def best_below(self, cells, vecs):
        """
        Return, per query, the element of ``cells[i]`` weakly below ``vecs[:, i]`` (or -1).

        Among several: the least ``(f2, ..., f1)`` (elements of a cell are distinct).
        """
        best = np.full(len(cells), -1, dtype=np.int64)
        cur = self.head[cells].copy()
        nobj = self.vec.shape[0]
        while True:
            act = np.flatnonzero(cur >= 0)
            if len(act) == 0:
                return best
            y = cur[act]
            below = (self.vec[:, y] <= vecs[:, act]).all(axis=0)
            b = best[act]
            better = below & ((b < 0) | _key_less(self.vec[:, y], self.vec[:, np.maximum(b, 0)],
                                                  nobj))
            best[act[better]] = y[better]
            cur[act] = self.older[y]


def _key_less(x, y, nobj):
    """Per column: is ``x`` before ``y`` in the order ``(f2, ..., f_last, f1)``."""
    less = np.zeros(x.shape[1], dtype=bool)
    order = list(range(1, nobj)) + [0]
    for k in reversed(order):
        less = (x[k] < y[k]) | ((x[k] == y[k]) & less)
    return less


def _within(r, a, num, den):
    """Per column: ``r <= (1 + num / den) a`` in every row (exact integers)."""
    return (r * den <= a * (den + num)).all(axis=0)


def _bi_objective(graph, watch, num, den):
    """Build with two objectives (one label per cell and layer); return the elements."""
    cost = graph.cost[0]
    offset, step = graph.offset, graph.step
    opp = _opposite(graph)
    smax = int(step.max())
    top = np.iinfo(np.int64).max
    g2min = np.where(graph.receives, top, -1).astype(np.int64)
    els = _Elements(graph, 2)
    goals = graph.goals
    els.add(goals, np.vstack([np.zeros(len(goals), np.int64), cost[goals]]),
            np.full(len(goals), -1), np.full(len(goals), GOAL_MOVE))
    settled = len(goals)
    watch.check(els.n)
    ring = _Ring()
    slot = np.full(graph.size, -1, dtype=np.int64)

    def expand(f1, cells, a2, eids):
        nb = cells[:, None] + offset
        na2 = a2[:, None] + cost[nb]
        ok = na2 < g2min[nb]
        for d in range(8):
            sub = np.flatnonzero(ok[:, d])
            if len(sub) == 0:
                continue
            to = nb[sub, d]
            e = eids[sub]
            ring.push(f1 + int(step[d]), (
                to, na2[sub, d], els.vec[0, e] + step[d], els.vec[1, e] + cost[to], e,
                np.full(len(sub), opp[d], dtype=np.int64)))

    expand(0, goals, cost[goals], np.arange(len(goals)))
    while True:
        got = ring.pop()
        if got is None:
            break
        f1, batch = got
        cells, a2 = batch[0], batch[1]
        live = np.flatnonzero(a2 < g2min[cells])
        if len(live) == 0:
            continue
        lab = _first_per_cell(_take(batch, live))
        cells, a2, r1, r2, par, mv = (col.copy() for col in lab)
        # Pull the candidates still pending at these cells, layer by layer.
        slot[cells] = np.arange(len(cells))
        for f in ring.window(f1, f1 + smax):
            pend = ring.get(f)
            hit = np.flatnonzero(slot[pend[0]] >= 0)
            if len(hit) == 0:
                continue
            e = _first_per_cell(_take(pend, hit))
            i = slot[e[0]]
            gone = a2[i] <= e[1]
            # Merged apex (f1, e2): a representative within (1 + e) of it, the better first.
            mine = (r1[i] * den <= f1 * (den + num)) & (r2[i] * den <= e[1] * (den + num))
            theirs = (e[2] * den <= f1 * (den + num)) & (e[3] * den <= e[1] * (den + num))
            theirs_better = (e[3] < r2[i]) | ((e[3] == r2[i]) & (e[2] < r1[i]))
            take = ~gone & theirs & (theirs_better | ~mine)
            merge = ~gone & (mine | theirs)
            a2[i[merge]] = e[1][merge]
            j = i[take]
            r1[j], r2[j], par[j], mv[j] = e[2][take], e[3][take], e[4][take], e[5][take]
            done_cells = e[0][gone | merge]
            if len(done_cells):
                keep = np.ones(len(pend[0]), dtype=bool)
                mark = slot[pend[0]] >= 0
                # Every pending candidate of a done cell goes (all are weakly above).
                done = np.zeros(len(cells), dtype=bool)
                done[slot[done_cells]] = True
                keep[mark] = ~done[slot[pend[0][mark]]]
                ring.put(f, _take(pend, np.flatnonzero(keep)))
        slot[cells] = -1
        prev = g2min[cells].copy()
        g2min[cells] = a2
        eids = _settle(els, cells, np.vstack([r1, r2]), par, mv, prev < top,
                       r2 >= prev)
        settled += len(cells)
        expand(f1, cells, a2, eids)
        watch.check(els.n)
    return els


def _first_per_cell(batch):
    """Return the least candidate of each cell: by (cell, apex f2, r2, r1, parent, move)."""
    cells, a2, r1, r2, par, mv = batch
    order = np.lexsort((mv, par, r1, r2, a2, cells))
    c = cells[order]
    first = np.ones(len(c), dtype=bool)
    first[1:] = c[1:] != c[:-1]
    idx = order[first]
    return _take(batch, idx)


def _settle(els, cells, reps, par, mv, has_old, maybe):
    """
    Give each settled label (cells distinct) its element; return the element ids.

    Reuse the best element weakly below the representative when there is one
    (``maybe`` marks the labels where one can exist); else add a new element.
    """
    eid = np.full(len(cells), -1, dtype=np.int64)
    ask = np.flatnonzero(has_old & maybe)
    if len(ask):
        eid[ask] = els.best_below(cells[ask], reps[:, ask])
    new = np.flatnonzero(eid < 0)
    if len(new):
        eid[new] = els.add(cells[new], reps[:, new], par[new], mv[new])
    return eid


def _multi_objective(graph, watch, num, den):
    raise NotImplementedError('three or more objectives: not yet')


# ---------------------------------------------------------------------------- finish

def _finish(graph, els):
    """Select the visible elements, add their support, return the :class:`ApproxStore`."""
    n = els.n
    flat = graph.flat_of_padded[els.cell[:n]].astype(np.int64)
    vec = els.vec[:, :n]
    nobj = vec.shape[0]
    order = np.lexsort([vec[k] for k in range(nobj - 1, -1, -1)] + [flat])
    visible = np.zeros(n, dtype=bool)
    visible[order[nondominated_sorted_groups(flat[order], vec[:, order].T)]] = True
    stored = _support(els.parent[:n], visible)
    keep = order[stored[order]]
    counts = np.bincount(flat[keep], minlength=graph.height * graph.width)
    offsets = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    cols = vec[:, keep]
    columns = cols.astype(storage_dtype(int(cols.max()) if cols.size else 0))
    return ApproxStore(offsets, columns, visible[keep],
                       els.move[keep].astype(np.uint8))


def _support(parent, visible):
    """Return the elements on the path of a visible one (parents precede children)."""
    stored = visible.copy()
    front = np.flatnonzero(visible)
    while len(front):
        p = parent[front]
        p = p[p >= 0]
        p = p[~stored[p]]
        p = np.unique(p)
        stored[p] = True
        front = p
    return stored


# ---------------------------------------------------------------------------- queries

def front_ids(store, flat_starts):
    """
    Return ``(front, ids, row)`` for some start cells: the front and its elements.

    ``front`` (m, 1 + K) int64 rows ascending; ``ids`` the visible elements
    of the start cells that are on the front (grouped by row); ``row`` the
    front row of each.
    """
    from ..pareto import lex_order, nondominated_mask
    off = store.offsets
    parts = [np.arange(off[s], off[s + 1]) for s in flat_starts]
    ids = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    ids = ids[store.visible[ids]]
    vals = store.columns[:, ids].T.astype(np.int64)
    if len(flat_starts) > 1:
        keep = nondominated_mask(vals)
        ids, vals = ids[keep], vals[keep]
        order = lex_order(vals)
        ids, vals = ids[order], vals[order]
    new_row = np.ones(len(ids), dtype=bool)
    new_row[1:] = (vals[1:] != vals[:-1]).any(axis=1)
    return vals[new_row], ids, np.cumsum(new_row) - 1


def find_vectors(offsets, columns, cells, target):
    """
    Return the index of vector ``target[:, i]`` among the elements of flat cell ``cells[i]``.

    -1 where it is absent; a binary search in the lexicographically sorted
    elements of each cell, all searches at once.
    """
    last = columns.shape[1] - 1
    lo = offsets[cells].copy()
    end = offsets[cells + 1]
    hi = end.copy()
    while True:
        active = lo < hi
        if not active.any():
            break
        mid = (lo + hi) >> 1
        less = lex_less(columns[:, np.minimum(mid, last)], target)
        lo = np.where(active & less, mid + 1, lo)
        hi = np.where(active & ~less, mid, hi)
    at = np.minimum(lo, last)
    match = (lo < end) & (columns[:, at] == target).all(axis=0)
    return np.where(match, lo, -1)


def walk_routes(store, graph, ids, kernel='numpy'):
    """Return the route of each stored element ``ids``: (L, 2) int64 ``(row, col)`` arrays."""
    ids = np.asarray(ids, dtype=np.int64)
    off, cols = store.offsets, store.columns
    flat_of = np.searchsorted(off, ids, side='right') - 1
    cur = ids.copy()
    cells = graph.to_padded(flat_of)
    steps = [cells.copy()]
    active = store.moves[cur] != GOAL_MOVE
    while active.any():
        a = np.flatnonzero(active)
        mv = store.moves[cur[a]].astype(np.int64)
        here = cells[a]
        nxt = here + graph.offset[mv]
        vals = cols[:, cur[a]].astype(np.int64)
        f1 = vals[0] - graph.step[mv]
        rest = vals[1:] - graph.cost[:, here]
        found = find_vectors(off, cols, graph.to_flat(nxt), np.vstack([f1[None], rest]))
        if (found < 0).any():
            raise RuntimeError('approximate database: a route element is missing')
        cur[a] = found
        cells[a] = nxt
        step_cells = np.full(len(ids), -1, dtype=np.int64)
        step_cells[a] = nxt
        steps.append(step_cells)
        active[a] = store.moves[found] != GOAL_MOVE
    path = np.stack(steps)
    routes = []
    for i in range(len(ids)):
        col = path[:, i]
        col = col[col >= 0]
        flat = graph.to_flat(col)
        routes.append(np.stack(np.divmod(flat, graph.width), axis=1))
    return routes
