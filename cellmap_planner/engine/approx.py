"""
epsilon-approximate Pareto databases, with a proven bound.

For ``epsilon > 0`` a build stores, for every free cell ``n``, a set ``U(n)``
of vectors of real paths from ``n`` to the goal set such that

    (G) for every exact Pareto-optimal vector ``v`` of ``n`` some ``u`` in
        ``U(n)`` has ``u[i] <= (1 + epsilon) v[i]`` for every objective ``i``;

``U(n)`` is an antichain (mutually non-dominated), no larger than the exact
front of ``n``, and every ``u`` is the vector of a simple path that the
database can walk back exactly (a route).  ``e = num / den <= epsilon`` is a
rational (``den`` a power of two), so that every test ``r <= (1 + e) a`` is
exact integer arithmetic: ``r * den <= a * (den + num)``.

An *element* is ``(cell, vector, parent element, move)``: a real path, its
first move and the element of the rest of it; a goal cell's element is its
trivial path.  The database stores the *visible* elements (per cell the
non-dominated ones: ``U(n)``) and, as *support*, every element on the route
of a visible one; a stored element keeps its move, and the next element of
its route is the stored vector ``u - (step, cost(n))`` of the next cell
(the vectors of a cell are distinct).

Below :data:`MIN_EPSILON` (by number of objectives) the approximate build
costs more than the exact one it would replace, and :func:`thins` says so:
the database is then the exact one, where every vector covers itself.

Two objectives: the stream build
--------------------------------
The exact label-setting sweep runs as in the exact build (layers of
increasing ``f1``; the exact label of cell ``n`` in layer ``F`` is the least
``f2`` over the moves from the labels of layers ``F - step``), but its labels
are not stored: they stream by, and each is checked when it arrives.  Let
``y(n)`` be the newest element of ``n``.  A label ``v = (F, v2)`` of ``n``

- is *covered* when ``y(n)[1] <= (1 + e) v2``;
- else ``n`` gets a new element ``u = y + (step(n -> m), cost(n))``: over the
  eight neighbours ``m``, the element ``y`` of ``m`` made in an earlier layer
  with ``y[0] + step <= (1 + e) F`` whose ``u`` is the least by ``(u2, u1,
  move)``.  Among the elements of ``m`` it suffices to search its staircase
  (below): the newest that passes the test has the least ``f2``.

Proof of (G).  (1) Every element of ``n`` made for a label of layer ``F``
has ``u[0] <= (1 + e) F`` (the test), and is made only when no element of
``n`` covers the label, in particular ``u[1] <= (1 + e) v2 < y(n)[1]``
(shown in (2)): the elements of a cell have strictly decreasing ``f2`` in
the order they are made, and the newest has the least.  (2) Claim: when the
exact label ``v`` of ``n`` has arrived (layer ``F = v1``), some element ``u``
of ``n`` has ``u <= (1 + e) v``.  By induction on ``v1``; a goal's label is
its element.  Otherwise ``v = v' + (s, cost(n))`` for the exact label ``v'``
of a neighbour ``m`` in layer ``v1 - s`` that the sweep extended (Bellman;
the sweep is exact).  If ``y(n)`` covers ``v``: its ``f1`` is at most
``(1 + e)`` times the layer it was made for, an earlier one, so ``y(n) <=
(1 + e) v``.  Otherwise, by induction an element ``y'`` of ``m`` made by
layer ``v1 - s`` has ``y' <= (1 + e) v'``; it passes the test (``y'[0] + s
<= (1 + e) (v1 - s) + s <= (1 + e) v1``), and the chosen ``u`` has ``u2 <=
y'[1] + cost(n) <= (1 + e) v'2 + cost(n) <= (1 + e) v2``, ``u1 <= (1 + e)
v1``.  (3) A visible element dominates every element of its cell it
replaced, so ``U(n)`` covers the exact front.  No error compounds: the
induction compares each exact vector with the element chosen for it, and
the element of the next cell is within ``(1 + e)`` of the next exact vector
itself, never of another approximation.

Routes are simple: a route that came back to ``n`` would end in an element
``z`` of ``n`` made before the first one ``u`` (parents are made in earlier
layers), and ``u >= z`` componentwise (costs are not negative, steps
positive), while ``u[1] < z[1]`` by (1).  No cell holds more elements than
exact labels: each is made for a different one.  The *staircase* of a cell:
its visible elements in the order they were made (``f1`` increasing, ``f2``
decreasing); each element links to the one before it in the staircase when
it was made, and a new element drops from it those with ``f1`` at least its
own.

From :data:`MERGE_EPSILON` on: the apex sweep
---------------------------------------------
The sweep then merges labels, as A*pex merges candidates: a swept label
``(F, a2)`` of ``n`` is an *apex*, a lower bound of the exact vectors it
stands for, no longer an exact vector.  Layer ``F``'s candidates are formed
and dropped as above (the least ``a2`` over the moves from the labels of
layers ``F - step``, dropped unless below every ``a2`` of ``n`` so far).  A
candidate ``(F, a2)`` of ``n`` that is covered (``y(n)[1] <= (1 + e) a2``)
while the last label ``(F0, b2)`` of ``n`` has ``F - F0 < w``, ``w`` the
least step, is *merged* into it: that label becomes ``(F0, a2)`` and the
candidate is not swept.  The label of layer ``F0`` is read first by layer
``F0 + w > F``, so its apex never changes once read, and layers stay in
order.

Proof of (G) with merges.  (I) Every exact Pareto vector ``v`` of ``n`` has
a label of ``n`` with (final) apex ``a <= v``.  By induction on ``v1``; a
goal's label is ``v``.  Otherwise ``v = v' + (s, cost(n))`` (Bellman) and
by induction a label of the next cell ``m`` has apex ``a' <= v'``; the
layer ``a'1 + s <= v1`` reads it (final) and gives ``n`` a candidate with
``a2 <= a'2 + cost(n) <= v2``.  It is dropped for a label of ``n`` with
apex ``<= `` its own, swept, or merged into a label of ``n`` of an earlier
layer that takes its ``a2``; later merges only lower an apex.  (E) Every
label ``(F, a2)`` of ``n`` has an element ``u`` of ``n`` with ``u <= (1 +
e) (F, a2)`` (final apex), made before the layers that read the label: a
swept one as in (2) above, with the apex of the label of ``m`` it came from
in place of ``v'`` (every element is made with ``u1 <= (1 + e)`` the layer
it is made for); a merged one keeps ``y(n)``, which covers the new apex:
``y(n)[1] <= (1 + e) a2`` (the test) and ``y(n)[0] <= (1 + e) F0`` (made
for a label of layer ``F0`` or before).  So ``u <= (1 + e) a <= (1 + e)
v``: (G), with the whole epsilon, because the comparisons are against
apexes, which are exact lower bounds, never against another approximation.
The elements keep (1) and the routes stay simple (elements are made only
for uncovered swept labels, as above).  Not proven with merges: that no
cell stores more visible vectors than exact labels (the tests check it).
Merges lower apexes, which then need more elements: below
:data:`MERGE_EPSILON` that costs more than the sweep saves.

Three or more objectives: the apex build
----------------------------------------
A label at cell ``n`` is a pair (apex ``a``, representative ``r``): ``a`` is a
component-wise lower bound of the vectors of the paths the label stands for,
``r`` the vector of one real path from ``n`` (an element) with ``r <= (1 +
e) a`` componentwise (A*pex, Zhang et al., ICAPS 2022; ``r`` need not be one
of the paths ``a`` stands for, nor above ``a``).  Extending a label by the
move ``n -> m`` backwards (``d = (step, cost(p))`` for the predecessor
``p``, all components >= 0) gives ``(a + d, r + d)``, and ``r + d <= (1 +
e) a + d <= (1 + e) (a + d)``.  Merging two labels of one cell gives the
apex ``min(a1, a2)`` with whichever of ``r1``, ``r2`` is within ``(1 + e)``
of it (none: no merge).

Labels are settled (expanded) in layers of increasing apex ``f1``; a
candidate (a pushed extension) is dropped when its apex is weakly dominated
by the apex of a label settled at its cell.  Before a label of layer ``F``
at cell ``n`` is expanded it *pulls* the candidates still pending at ``n``
(apex ``f1`` in ``(F, F + max step]``): a pulled candidate whose apex it
weakly dominates is deleted, one it can merge with is merged into it (its
apex ``f1`` stays ``F``), the others stay.

Proof of (G).  Invariant (I): for every cell ``n`` and every exact Pareto
vector ``v`` of ``n``, some label settled at ``n`` has its apex ``a <= v``.
By induction on ``v[0]``.  A goal cell settles ``(v, v)``.  Otherwise
(Bellman) ``v = d + v'`` for an exact Pareto vector ``v'`` of the next cell
``m`` of an optimal path, ``v'[0] < v[0]``: by induction a label with apex
``a' <= v'`` was settled at ``m``, and when it was expanded it pushed the
candidate ``a' + d <= v`` to ``n``.  From then on some candidate pending at
``n`` or some label settled at ``n`` has an apex ``<= v``: a merge only
lowers an apex; a candidate is dropped or deleted only for an apex ``<=``
its own that is settled (or being settled) at ``n``; and every pending
candidate is eventually taken.  A label's apex never changes once it is
expanded, and it is expanded with apex ``f1 = F`` while every candidate it
pushes or still pulls has ``f1 > F``: layers stay in order and the
dominance test against the labels settled so far stays exact.  Every
representative stays within ``(1 + e)`` of its apex (seeds ``r = a``;
extension and merge shown above; the element reuse below only replaces
``r`` by an element ``y <= r``).  So the label of (I) has ``r <= (1 + e) a
<= (1 + e) v``, and the stored set holds a ``u <= r``: (G).  The error does
not compound, because the invariant is about apexes, which are exact lower
bounds, never about representatives.

A label that settles with a representative ``r`` reuses the element ``y``
of its cell with ``y <= r`` that has the smallest ``(f2, ..., f1)`` (a
better real path, so still within the bound); only when there is none does
``r`` become a new element.  So the elements of a cell are distinct, none is
weakly dominated by an older one, and the path of an element is simple: a
path that came back to ``n`` would end in an older element ``y`` of ``n``
with ``y <= r``, which reuse excludes.  What is not proven here: that no cell
stores more visible vectors than the exact database has labels (a merge can
produce an apex below no exact vector); the tests check it on every map.
"""

import heapq
import math
import numbers

import numpy as np

from .common import index_dtype, lex_less, storage_dtype
from ..errors import InvalidParameter
from ..memory import mapped_empty
from ..pareto import nondominated_sorted_groups

try:
    from . import _numba_approx as _nk
except Exception as exc:  # numba missing or broken in this environment
    _nk = None
    IMPORT_ERROR = f'{type(exc).__name__}: {exc}'
else:
    IMPORT_ERROR = None

__all__ = ['ApproxStore', 'GOAL_MOVE', 'MERGE_EPSILON', 'MIN_EPSILON', 'PROBE_EPSILONS',
           'PROBE_WORK', 'build', 'epsilon_ratio', 'find_vectors', 'front_ids', 'merge_window',
           'suggest_epsilon', 'thins', 'validate_epsilon', 'walk_routes', 'warmup']

# Exponent of the power-of-two denominator of the rational epsilon (at most).
_DEN_BITS = 30
# Move value of a stored element at a goal cell: the route ends there.
GOAL_MOVE = 255


def validate_epsilon(epsilon, method='label_setting'):
    """
    Return ``epsilon`` as a float, or raise InvalidParameter.

    It must be finite and not negative, and above 0 only with the build
    ``method`` that makes approximate databases (``'label_setting'``).
    """
    if isinstance(epsilon, (bool, np.bool_)) or not isinstance(epsilon, numbers.Real) \
            or not math.isfinite(float(epsilon)) or float(epsilon) < 0:
        raise InvalidParameter(f'epsilon: expected a finite number >= 0, got {epsilon!r}')
    if epsilon > 0 and method != 'label_setting':
        raise InvalidParameter(f'epsilon: an approximate database (epsilon {float(epsilon):g}) '
                               f'needs method label_setting, got {method!r}')
    return float(epsilon)


#: Least epsilon at which an approximate build pays, by number of objectives (two, and
#: three or more): below it the build costs more than the exact one it would replace, and
#: the database is the exact one (each vector covers itself, so (G) holds trivially).
#: Measured side by side with the exact build, one thread, one process, CPU medians
#: (load 4-10): the stream build on the warehouses 400 x 400 and 1000 x 1000 takes 1.13 and
#: 1.22 x the exact time at 0.005, 0.87 and 0.98-0.99 x at 0.008, 0.74 and 0.92-0.95 x at
#: 0.01; the apex build on 60 x 60 with two smooth layers 2.2 x at 0.02, 0.97-0.99 x at
#: 0.03, 0.67 x at 0.04.  The thresholds keep a margin to those crossings.
MIN_EPSILON = {2: 0.01, 3: 0.04}


def thins(num_objectives, epsilon):
    """Return True when an approximate build runs for ``epsilon`` (else the exact one does)."""
    return epsilon >= MIN_EPSILON[min(int(num_objectives), 3)]


#: Least epsilon from which the stream build (two objectives) merges labels in its sweep
#: (the apex sweep of the module docstring).  Measured side by side with the plain stream
#: build, one thread, one process (load 4-6), warehouse 1000 x 1000, CPU time / exact and
#: labels / exact: 0.02 0.67 x (0.65 x plain) and 0.306 (0.079); 0.03 0.46 x (0.61 x) and
#: 0.174 (0.061); 0.04 0.29 x (0.58 x) and 0.104 (0.046); 0.05 0.15 x (0.55 x) and 0.067
#: (0.040); at 0.01 no window of merges pays (0.77-1.25 x the plain build's time, up to 4 x
#: its labels).  Below it the sweep is exact.
MERGE_EPSILON = 0.05


def merge_window(graph, epsilon):
    """Return the merge window of a two-objective stream build: the least step, 0 for none."""
    return int(graph.step.min()) if epsilon >= MERGE_EPSILON else 0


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


#: Epsilons a refused build tries, least first (see :func:`suggest_epsilon`).
PROBE_EPSILONS = (0.01, 0.05, 0.2)
#: Exact labels the probes of one hint sweep in all, at least (about 0.15 s of a stream
#: build; more when the refused build settled more, see ``database._with_epsilon_hint``).
PROBE_WORK = 1 << 22


def suggest_epsilon(fits, epsilon=0.0):
    """
    Return a sentence naming the least probed epsilon whose build fits, or may fit.

    ``fits(eps)`` builds the approximate database within the refused build's
    limits and returns ``(True, labels, peak bytes, share)``, or ``(False,
    None, peak bytes or None, None)`` when it is refused too (with its
    estimated peak, when it was refused for its memory).  ``share`` is None
    for a build that ran to its end: it fits, with those labels and peak
    (checked).  Otherwise the probe was stopped unrefused when the hint's
    work was used up (:class:`~cellmap_planner.engine.common.ProbeStopped`):
    it *may* fit, and the sentence says so, with its estimate (``labels``
    and ``peak`` after ``share`` of the reachable cells, or None).

    An estimate cannot see the fronts of the cells not reached yet, so only a
    build to its end checks that an epsilon fits: at a tenth of the reachable
    cells, the final count was 1.1 times the estimate on the 2000 x 2000
    warehouse at epsilon 0.05 (1.7 times at 0.01), and about 8 and 10 times
    on open smooth terrain and on a 300 x 300 office map.  A refusal from the
    estimate is safe the other way: the estimate stayed below the final
    count on every map measured.  Epsilons of :data:`PROBE_EPSILONS` above
    ``epsilon`` are tried from the least up, until one fits or may fit.
    """
    last = None
    for eps in PROBE_EPSILONS:
        if eps <= epsilon:
            continue
        ok, labels, peak, share = fits(eps)
        if ok and share is None and labels is not None:
            return (f'; an approximate database fits: epsilon={eps:g} (checked: {labels} '
                    f'labels, a build peak of {peak / 2 ** 20:.1f} MB; every exact Pareto '
                    f'vector within a factor {1 + eps:g})')
        if ok:
            below = '' if last is None else f'; epsilon={last[0]:g} does not fit'
            seen = ('no estimate yet' if labels is None else
                    f'its estimate after {share:.0%} of the reachable cells is about {labels} '
                    f'stored vectors and a build peak of about {peak / 2 ** 20:.1f} MB, '
                    'which can be far below the final size')
            return (f'; an approximate database may fit: epsilon={eps:g} (not built: {seen}'
                    f'{below}; every exact Pareto vector within a factor {1 + eps:g})')
        last = (eps, peak)
    need = ''
    if last is not None and last[1] is not None:
        need = f' (epsilon={last[0]:g} would take about {last[1] / 2 ** 20:.1f} MB or more)'
    return (f'; no approximate database with epsilon up to {PROBE_EPSILONS[-1]:g} fits '
            f'either{need}: allow more memory or make the problem smaller (a coarser map, '
            'fewer cost layers)')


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
    created : int
        Elements the build created (``max_labels`` bounds these); those
        neither visible nor support are dropped at the end.

    """

    def __init__(self, offsets, columns, visible, moves, created=None):
        self.offsets, self.columns, self.visible, self.moves = offsets, columns, visible, moves
        self.created = created

    @property
    def nbytes(self):
        """Return the memory of the arrays [bytes]."""
        return int(self.offsets.nbytes + self.columns.nbytes + self.visible.nbytes
                   + (0 if self.moves is None else self.moves.nbytes))


def build(graph, watch, epsilon, kernel='numpy'):
    """
    Build the approximate database of ``graph``; return an :class:`ApproxStore`.

    Two objectives: the stream build; three or more: the apex build (see the
    module docstring).  ``kernel`` is ``'numpy'`` or ``'numba'`` (identical
    results).
    """
    num, den = epsilon_ratio(graph, epsilon)
    if kernel == 'numba' and _nk is None:
        raise InvalidParameter(f'kernel: the compiled approximate build is not available '
                               f'({IMPORT_ERROR})')
    if graph.cost.shape[0] == 1:
        window = merge_window(graph, epsilon)
        if kernel == 'numba':
            return _numba_stream(graph, watch, num, den, window)
        return _stream_numpy(graph, watch, num, den, window)
    if kernel == 'numba':
        return _numba_multi(graph, watch, num, den)
    els = _multi_objective(graph, watch, num, den)
    # The finish reads neither the chains of older elements nor their heads.
    els.head = els.older = None
    watch.end()
    watch.check(els.n)
    return _finish(graph, els)


# ---------------------------------------------------------------------------- numpy build

class _Ring:
    """Pending candidates bucketed by apex f1: per f1 one list of column batches."""

    def __init__(self):
        self._layers = {}
        self._pending = []
        #: Bytes of the pending candidates.
        self.nbytes = 0

    def push(self, f1, batch):
        layer = self._layers.get(f1)
        if layer is None:
            self._layers[f1] = layer = []
            heapq.heappush(self._pending, f1)
        layer.append(batch)
        self.nbytes += _nbytes(batch)

    def pop(self):
        """Return ``(f1, batch)`` of the lowest pending layer, or None."""
        while self._pending:
            f1 = heapq.heappop(self._pending)
            batch = _concat(self._layers.pop(f1))
            self.nbytes -= _nbytes(batch)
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
        self.nbytes += _nbytes(batch) - _nbytes(self.get(f1))
        self._layers[f1] = [batch]


def _nbytes(batch):
    return sum(col.nbytes for col in batch)


def _concat(batches):
    if len(batches) == 1:
        return batches[0]
    return tuple(np.concatenate(cols, axis=-1) for cols in zip(*batches))


def _take(batch, idx):
    return tuple(col[..., idx] for col in batch)


class _Elements:
    """Elements in creation order: cell, vector (1 + K rows), parent element, move."""

    def __init__(self, graph, nobj, watch):
        self.n = 0
        self.watch = watch
        cap = 1024
        self.cell = np.empty(cap, dtype=np.int64)
        self.vec = np.empty((nobj, cap), dtype=np.int64)
        self.parent = np.empty(cap, dtype=np.int64)
        self.move = np.empty(cap, dtype=np.int64)
        # Per cell: the newest element, and per element the next older one of its cell.
        self.head = np.full(graph.size, -1, dtype=np.int64)
        self.older = np.empty(cap, dtype=np.int64)

    @staticmethod
    def plan(watch, graph, nobj):
        """Declare to ``watch`` what the elements and :func:`_finish` take."""
        item = 8 * (4 + nobj)
        watch.hold('elements per cell', 8 * graph.size)
        watch.label_bytes = item
        # The finish keeps cell, vector, parent and move of every element and adds its
        # flat cell, order and sorted copy, two flags and (at most) its stored copy.
        watch.plan_end(item - 8 + 8 + 8 + 8 * nobj + 2 + 8 + 12 * nobj + 2,
                       16 * (graph.height * graph.width + 1))

    def add(self, cells, vecs, parents, moves):
        """Append elements (cells distinct, or in creation order); return their ids."""
        m = len(cells)
        while self.n + m > len(self.cell):
            cap = 2 * len(self.cell)
            copied = self.n * 8 * (4 + self.vec.shape[0])
            self.watch.grow('copy of the elements', copied, copied, 1)
            for name in ('cell', 'parent', 'move', 'older'):
                old = getattr(self, name)
                new = mapped_empty(cap, old.dtype)
                new[:self.n] = old[:self.n]
                setattr(self, name, new)
            vec = mapped_empty((self.vec.shape[0], cap), np.int64)
            vec[:, :self.n] = self.vec[:, :self.n]
            self.vec = vec
            self.watch.release('copy of the elements')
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


def _stream_numpy(graph, watch, num, den, window):
    """Build two objectives with numpy (the stream build of :func:`_numba_stream`)."""
    top = np.iinfo(np.int64).max
    none = _stream_dtype(graph, num, den)[1]
    # Per padded cell: the info rows (4), ev1, made, the newest element, a layer's least f2,
    # the layer of its last label and its place there (int64).
    watch.hold('working arrays', 10 * 8 * graph.size)
    _StreamElements.plan(watch, graph)
    info, goals, qstep, qmoves, nqm = _stream_setup(graph, np.int64, none)
    g2, cost, ev2 = info[:, _C_G2], info[:, _C_COST], info[:, _C_EV2]
    # Merging sweeps: per cell the layer of its last label and its place in it.
    lf1 = np.full(graph.size, (-top - 1) // 2, dtype=np.int64)
    lidx = np.zeros(graph.size, dtype=np.int64)
    ev1 = np.zeros(graph.size, dtype=np.int64)
    made = np.full(graph.size, top, dtype=np.int64)
    made[goals] = -1
    ehead = np.full(graph.size, -1, dtype=np.int64)
    g = len(goals)
    ehead[goals] = np.arange(g)
    els = _StreamElements(watch)
    els.add(goals, np.zeros(g, dtype=np.int64), cost[goals], np.full(g, -1),
            np.full(g, GOAL_MOVE), np.full(g, -1), np.full(g, -1))
    offset, step = graph.offset, graph.step
    layers = {0: (goals, cost[goals])}
    pending = {}   # f1 -> the step classes whose source layer is f1 - step
    for q in range(len(qstep)):
        pending.setdefault(int(qstep[q]), []).append(q)
    watch.reached = lambda cells: ehead[cells] >= 0
    watch.check(els.n)
    while pending:
        f1 = min(pending)
        qs = pending.pop(f1)
        # The layers kept and this one's candidates (cell, f2 and a flag each).
        kept = sum(c.nbytes + v.nbytes for c, v in layers.values())
        watch.hold('layers', kept + 17 * 8 * sum(len(layers[f1 - int(qstep[q])][0])
                                                 for q in qs if f1 - int(qstep[q]) in layers))
        # The least f2 each cell receives from the source layers.
        cand_p, cand_v = [], []
        for q in qs:
            cells, f2 = layers[f1 - int(qstep[q])]
            for j in range(int(nqm[q])):
                p = cells + qmoves[q, j]
                cand_p.append(p)
                cand_v.append(f2 + cost[p])
        p = np.concatenate(cand_p)
        v = np.concatenate(cand_v)
        ok = v < g2[p]
        p, v = p[ok], v[ok]
        if len(p):
            best = np.full(graph.size, top, dtype=np.int64)
            np.minimum.at(best, p, v)
            cells = np.unique(p)
            v2 = best[cells]
            g2[cells] = v2
            if window > 0:
                # Covered labels whose cell's last label is not read yet merge into it.
                merge = (ev2[cells] * den <= v2 * (den + num)) & (f1 - lf1[cells] < window)
                for f in np.unique(lf1[cells[merge]]).tolist():
                    into = merge & (lf1[cells] == f)
                    layers[f][1][lidx[cells[into]]] = v2[into]
                cells, v2 = cells[~merge], v2[~merge]
                lf1[cells] = f1
                lidx[cells] = np.arange(len(cells))
            if len(cells):
                layers[f1] = (cells, v2)
                for q in range(len(qstep)):
                    pending.setdefault(f1 + int(qstep[q]), []).append(q)
                _stream_covers(f1, cells, v2, num, den, offset, step, cost, ev1, ev2, made,
                               ehead, els)
                watch.work += len(cells)
        # Layers no step can reach again.
        for f in [f for f in layers if f < f1 + 1 - int(qstep.max())]:
            del layers[f]
        watch.check(els.n)
    watch.reached = None
    del info, ev1, made, layers, lf1, lidx
    ehead = None
    return els.finish(graph)


def _stream_covers(f1, cells, v2, num, den, offset, step, cost, ev1, ev2, made, ehead, els):
    """Give the exact labels ``(f1, v2)`` of ``cells`` that arrive uncovered their new element."""
    need = np.flatnonzero(ev2[cells] * den > v2 * (den + num))
    if len(need) == 0:
        return
    p = cells[need]
    lim = f1 * (den + num)
    cp = cost[p]
    best_u2 = np.full(len(p), -1, dtype=np.int64)
    best_u1 = np.zeros(len(p), dtype=np.int64)
    best_d = np.zeros(len(p), dtype=np.int64)
    best_y = np.full(len(p), -1, dtype=np.int64)
    for d in range(8):
        m = p + offset[d]
        s = int(step[d])
        # The staircase of m before this layer, from its newest element down.
        y = np.where(made[m] < f1, ehead[m], els.older[np.maximum(ehead[m], 0)])
        y[made[m] == np.iinfo(np.int64).max] = -1
        found = np.full(len(p), -1, dtype=np.int64)
        act = np.flatnonzero(y >= 0)
        while len(act):
            yy = y[act]
            hit = (els.v1[yy] + s) * den <= lim
            found[act[hit]] = yy[hit]
            act = act[~hit]
            y[act] = els.vprev[y[act]]
            act = act[y[act] >= 0]
        i = np.flatnonzero(found >= 0)
        u2 = els.v2[found[i]] + cp[i]
        u1 = els.v1[found[i]] + s
        b2, b1 = best_u2[i], best_u1[i]
        better = (b2 < 0) | (u2 < b2) | ((u2 == b2) & (u1 < b1))
        i = i[better]
        best_u2[i], best_u1[i], best_d[i], best_y[i] = u2[better], u1[better], d, found[i]
    # The elements the new ones dominate leave the staircases (f1 >= theirs).
    old = ehead[p]
    z = np.where(ev1[p] >= best_u1, old, -1)
    z[old < 0] = -1
    act = np.flatnonzero(z >= 0)
    while len(act):
        zz = z[act]
        hit = els.v1[zz] >= best_u1[act]
        els.vis[zz[hit]] = False
        z[act[hit]] = els.vprev[zz[hit]]
        z[act[~hit]] = zz[~hit]
        act = act[hit]
        act = act[z[act] >= 0]
    vprev = np.where(ev1[p] >= best_u1, z, old)
    ids = els.add(p, best_u1, best_u2, best_y, best_d, old, vprev)
    ehead[p] = ids
    ev1[p] = best_u1
    ev2[p] = best_u2
    made[p] = f1


class _StreamElements:
    """The elements of a numpy stream build, in the order they are made (growable)."""

    _FIELDS = ('cell', 'v1', 'v2', 'par', 'mv', 'older', 'vprev', 'vis')

    #: Bytes of one element (seven int64 fields and a flag).
    ITEM = 7 * 8 + 1

    def __init__(self, watch):
        self.n = 0
        self.watch = watch
        cap = 1024
        for name in self._FIELDS:
            setattr(self, name, np.empty(cap, dtype=bool if name == 'vis' else np.int64))

    @classmethod
    def plan(cls, watch, graph):
        """Declare to ``watch`` what the elements and :meth:`finish` take."""
        watch.label_bytes = cls.ITEM
        # The finish keeps the elements but their chains (two fields) and adds per element
        # its stored flag, its stored index, flat cell and order, their sorted copies, its
        # sort's work and at most its stored vector (twice), flag and move.
        watch.plan_end(cls.ITEM - 16 + 1 + 6 * 8 + 4 * 8 + 2, 8 * (graph.height * graph.width))

    def add(self, cells, v1, v2, par, mv, older, vprev):
        m = len(cells)
        if self.n + m > len(self.cell):
            cap = max(2 * len(self.cell), self.n + m)
            # One field after the other: each old one is freed before the next is copied.
            copied = self.n * 8
            self.watch.grow('copy of the elements', copied, copied, 1)
            for name in self._FIELDS:
                old = getattr(self, name)
                new = mapped_empty(cap, old.dtype)
                new[:self.n] = old[:self.n]
                setattr(self, name, new)
                del old, new
            self.watch.release('copy of the elements')
        ids = np.arange(self.n, self.n + m)
        for name, values in zip(self._FIELDS, (cells, v1, v2, par, mv, older, vprev, True)):
            getattr(self, name)[ids] = values
        self.n += m
        return ids

    def finish(self, graph):
        """Return the :class:`ApproxStore`: visible elements and their support, by cell."""
        n = self.n
        self.older = self.vprev = None
        self.watch.end()
        self.watch.check(n)
        stored = _support(self.par[:n], self.vis[:n])
        keep = np.flatnonzero(stored)
        flat = graph.flat_of_padded[self.cell[keep]].astype(np.int64)
        order = np.lexsort((self.v2[keep], self.v1[keep], flat))
        keep, flat = keep[order], flat[order]
        counts = np.bincount(flat, minlength=graph.height * graph.width)
        offsets = np.zeros(len(counts) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        cols = np.vstack([self.v1[keep], self.v2[keep]])
        columns = cols.astype(storage_dtype(int(cols.max()) if cols.size else 0))
        return ApproxStore(offsets, columns, self.vis[keep].copy(),
                           self.mv[keep].astype(np.uint8), n)


class _Front:
    """
    Per cell, the apex cost parts of its settled labels (the non-dominated ones).

    With labels settled in increasing apex f1, a candidate's apex is weakly
    dominated by a settled one exactly when its cost part is weakly
    dominated by one in the front of its cell.  Row ``r`` of the slab holds
    ``fill[r]`` vectors of the cell ``cell_of_row[r]``.
    """

    def __init__(self, graph, ncost, watch, name):
        self.watch, self.name = watch, name
        self.cap = 4
        self.ncost = ncost
        rows = int(np.count_nonzero(graph.receives))
        # Per receiving cell: its cell, its fill and its slab.
        watch.hold(name, rows * (16 + self.cap * ncost * 8))
        self.cell_of_row = np.flatnonzero(graph.receives)
        self.row_of = np.full(graph.size, -1, dtype=np.int64)
        self.row_of[self.cell_of_row] = np.arange(len(self.cell_of_row))
        self.slab = np.zeros((len(self.cell_of_row), self.cap, ncost), dtype=np.int64)
        self.fill = np.zeros(len(self.cell_of_row), dtype=np.int64)

    def dominated(self, cells, vecs):
        """Per query: is ``vecs[:, i]`` weakly above a front vector of ``cells[i]``."""
        rows = self.row_of[cells]
        n = self.fill[rows]
        out = np.zeros(len(cells), dtype=bool)
        q = np.repeat(np.arange(len(cells)), n)
        if len(q) == 0:
            return out
        slot = np.arange(len(q)) - np.repeat(np.cumsum(n) - n, n)
        below = (self.slab[rows[q], slot] <= vecs[:, q].T).all(axis=1)
        out[q[below]] = True
        return out

    def insert(self, cells, vecs):
        """Add vectors (cells distinct) and drop the front vectors they weakly dominate."""
        rows = self.row_of[cells]
        n = self.fill[rows]
        q = np.repeat(np.arange(len(cells)), n)
        slot = np.arange(len(q)) - np.repeat(np.cumsum(n) - n, n)
        old = self.slab[rows[q], slot]
        stay = ~(vecs[:, q].T <= old).all(axis=1)
        kept_rows, kept = rows[q[stay]], old[stay]
        all_rows = np.concatenate([kept_rows, rows])
        all_vecs = np.concatenate([kept, vecs.T])
        order = np.argsort(all_rows, kind='stable')
        all_rows, all_vecs = all_rows[order], all_vecs[order]
        first = np.flatnonzero(np.r_[True, all_rows[1:] != all_rows[:-1]])
        sizes = np.diff(np.r_[first, len(all_rows)])
        if sizes.max() > self.cap:
            cap = 1 << int(sizes.max() - 1).bit_length()
            rows = self.slab.shape[0]
            self.watch.grow(self.name, cap, cap, rows * self.ncost * 8,
                            copied=self.slab.nbytes + 16 * rows)
            self.watch.held[self.name] += 16 * rows
            wider = np.zeros((self.slab.shape[0], cap, self.ncost), dtype=np.int64)
            wider[:, :self.cap] = self.slab
            self.slab, self.cap = wider, cap
        pos = np.arange(len(all_rows)) - np.repeat(first, sizes)
        self.slab[all_rows, pos] = all_vecs
        self.fill[all_rows[first]] = sizes


def _sort_candidates(batch):
    """Return the order of candidates by (cell, apex costs, r[1:], r[0], move)."""
    cells, acost, rep, par, mv = batch
    keys = [mv, rep[0]] + [rep[k] for k in range(rep.shape[0] - 1, 0, -1)]
    keys += [acost[k] for k in range(acost.shape[0] - 1, -1, -1)] + [cells]
    return np.lexsort(keys)


def _merge_step(f1, l_a, l_r, c_a, c_r, num, den):
    """
    Return ``(merged apex costs, merge, take)`` for running labels and candidates.

    ``merge``: a representative is within ``(1 + e)`` of the merged apex;
    ``take``: the candidate's one is (and is better, or the label's is not).
    """
    m = np.minimum(l_a, c_a)
    ma = np.vstack([np.full((1, m.shape[1]), f1, dtype=np.int64), m])
    mine = _within(l_r, ma, num, den)
    theirs = _within(c_r, ma, num, den)
    take = theirs & (_key_less(c_r, l_r, c_r.shape[0]) | ~mine)
    return m, mine | theirs, take


def _multi_objective(graph, watch, num, den):
    """Build with three or more objectives (chain rule per cell and layer); return elements."""
    ncost = graph.cost.shape[0]
    nobj = 1 + ncost
    cost, offset, step, receives = graph.cost, graph.offset, graph.step, graph.receives
    opp = _opposite(graph)
    smax = int(step.max())
    # Per padded cell: group_of and the two fronts' row_of (int64).
    watch.hold('working arrays', 3 * 8 * graph.size)
    _Elements.plan(watch, graph, nobj)
    front = _Front(graph, ncost, watch, 'fronts')
    # The cost parts of the elements: an element weakly below a representative can
    # only exist where one of them is (then the elements are searched).
    efront = _Front(graph, ncost, watch, 'fronts of the elements')
    els = _Elements(graph, nobj, watch)
    goals = graph.goals
    gvec = np.vstack([np.zeros((1, len(goals)), np.int64), cost[:, goals]])
    els.add(goals, gvec, np.full(len(goals), -1), np.full(len(goals), GOAL_MOVE))
    watch.check(els.n)
    ring = _Ring()
    group_of = np.full(graph.size, -1, dtype=np.int64)
    watch.reached = lambda cells: els.head[cells] >= 0

    def expand(f1, cells, acost, eids):
        for d in range(8):
            to = cells + offset[d]
            ok = receives[to]
            na = acost[:, ok] + cost[:, to[ok]]
            to, e = to[ok], eids[ok]
            live = ~front.dominated(to, na)
            if not live.any():
                continue
            to, na, e = to[live], na[:, live], e[live]
            rep = els.vec[:, e] + np.vstack([np.full((1, len(e)), step[d]), cost[:, to]])
            ring.push(f1 + int(step[d]), (to, na, rep, e, np.full(len(e), opp[d])))

    expand(0, goals, cost[:, goals], np.arange(len(goals)))
    while True:
        got = ring.pop()
        if got is None:
            break
        f1, batch = got
        live = np.flatnonzero(~front.dominated(batch[0], batch[1]))
        if len(live) == 0:
            continue
        batch = _take(batch, live)
        batch = _take(batch, _sort_candidates(batch))
        cells, acost, rep, par, mv = batch
        starts = np.flatnonzero(np.r_[True, cells[1:] != cells[:-1]])
        sizes = np.diff(np.r_[starts, len(cells)])
        ng = len(starts)
        # The chain: a running label per cell (L_*), the closed ones in closed_*.
        l_a, l_r = acost[:, starts].copy(), rep[:, starts].copy()
        l_par, l_mv = par[starts].copy(), mv[starts].copy()
        ncl = np.zeros(ng, dtype=np.int64)
        closed = []   # (groups, apex costs, reps, parents, moves, rank)
        width = int(sizes.max())
        closed_a = np.zeros((ng, max(1, width), ncost), dtype=np.int64) if width > 1 else None
        for j in range(1, width):
            act = np.flatnonzero(sizes > j)
            ci = starts[act] + j
            c_a = acost[:, ci]
            drop = (l_a[:, act] <= c_a).all(axis=0)
            if j > 1 or ncl.any():
                k = int(ncl[act].max())
                if k:
                    within_k = np.arange(k) < ncl[act][:, None]
                    below = (closed_a[act, :k] <= c_a.T[:, None, :]).all(axis=2)
                    drop |= (below & within_k).any(axis=1)
            m, merge, take = _merge_step(f1, l_a[:, act], l_r[:, act], c_a, rep[:, ci], num,
                                         den)
            merge &= ~drop
            take &= merge
            new = ~drop & ~merge
            g = act[merge]
            l_a[:, g] = m[:, merge]
            g, t = act[take], ci[take]
            l_r[:, g], l_par[g], l_mv[g] = rep[:, t], par[t], mv[t]
            g, t = act[new], ci[new]
            if len(g):
                closed.append((g, l_a[:, g].copy(), l_r[:, g].copy(), l_par[g].copy(),
                               l_mv[g].copy(), ncl[g].copy()))
                closed_a[g, ncl[g]] = l_a[:, g].T
                ncl[g] += 1
                l_a[:, g], l_r[:, g], l_par[g], l_mv[g] = acost[:, t], rep[:, t], par[t], mv[t]
        # The running label pulls the candidates pending at its cell, layer by layer.
        lead = cells[starts]
        group_of[lead] = np.arange(ng)
        for f in ring.window(f1, f1 + smax):
            pend = ring.get(f)
            hit = np.flatnonzero(group_of[pend[0]] >= 0)
            if len(hit) == 0:
                continue
            hit = hit[_sort_candidates(_take(pend, hit))]
            pc = pend[0][hit]
            pstart = np.flatnonzero(np.r_[True, pc[1:] != pc[:-1]])
            psize = np.diff(np.r_[pstart, len(pc)])
            gone = np.zeros(len(hit), dtype=bool)
            for j in range(int(psize.max())):
                sel = np.flatnonzero(psize > j)
                ei = hit[pstart[sel] + j]
                g = group_of[pend[0][ei]]
                e_a, e_r = pend[1][:, ei], pend[2][:, ei]
                dom = (l_a[:, g] <= e_a).all(axis=0)
                m, merge, take = _merge_step(f1, l_a[:, g], l_r[:, g], e_a, e_r, num, den)
                merge &= ~dom
                take &= merge
                l_a[:, g[merge]] = m[:, merge]
                gt, et = g[take], ei[take]
                l_r[:, gt], l_par[gt], l_mv[gt] = e_r[:, take], pend[3][et], pend[4][et]
                gone[pstart[sel] + j] = dom | merge
            if gone.any():
                keep = np.ones(len(pend[0]), dtype=bool)
                keep[hit[gone]] = False
                ring.put(f, _take(pend, np.flatnonzero(keep)))
        group_of[lead] = -1
        # Settle, rank by rank (closed labels in order, the running one last).
        ranks = [(g, a, r, p_, m_, rk) for g, a, r, p_, m_, rk in closed]
        ranks.append((np.arange(ng), l_a, l_r, l_par, l_mv, ncl))
        lab_g = np.concatenate([x[0] for x in ranks])
        lab_a = np.concatenate([x[1] for x in ranks], axis=1)
        lab_r = np.concatenate([x[2] for x in ranks], axis=1)
        lab_p = np.concatenate([x[3] for x in ranks])
        lab_m = np.concatenate([x[4] for x in ranks])
        lab_k = np.concatenate([x[5] for x in ranks])
        lab_e = np.empty(len(lab_g), dtype=np.int64)
        for k in range(int(lab_k.max()) + 1):
            sel = np.flatnonzero(lab_k == k)
            sel = sel[np.argsort(lab_g[sel])]
            c = lead[lab_g[sel]]
            r = lab_r[:, sel]
            maybe = efront.dominated(c, r[1:])
            eid = np.full(len(sel), -1, dtype=np.int64)
            ask = np.flatnonzero(maybe)
            if len(ask):
                eid[ask] = els.best_below(c[ask], r[:, ask])
            new = np.flatnonzero(eid < 0)
            if len(new):
                eid[new] = els.add(c[new], r[:, new], lab_p[sel][new], lab_m[sel][new])
                efront.insert(c[new], r[1:, new])
            lab_e[sel] = eid
            front.insert(c, lab_a[:, sel])
        expand(f1, lead[lab_g], lab_a, lab_e)
        watch.held['candidates'] = ring.nbytes
        watch.check(els.n)
    watch.reached = None
    return els


# ---------------------------------------------------------------------------- numba drivers

# Elements a compiled build adds between two returns to Python (about 0.02 s of work).
_PAUSE = 1 << 18


class _Pool:
    """Growable arrays of a compiled build: ``fields`` name -> (dtype, rows or None)."""

    def __init__(self, fields, cap, alloc=mapped_empty):
        self.fields = fields
        # mapped_empty: only the items written take memory, in pages of their own.
        self.alloc = alloc
        self.arrays = {name: alloc(cap if rows is None else (rows, cap), dtype)
                       for name, (dtype, rows) in fields.items()}

    @property
    def cap(self):
        name = next(iter(self.fields))
        return self.arrays[name].shape[-1]

    @property
    def item_bytes(self):
        """Return the bytes of one item over every field it holds."""
        return sum(a.dtype.itemsize * (a.shape[0] if a.ndim == 2 else 1)
                   for a in self.arrays.values())

    def grow(self, need, used, watch, factor=1.5):
        """
        Give the pool room for ``need`` items (``factor`` times as many, or ``need``).

        Only the ``used`` items are copied, and only items written take memory
        (the rest of the arrays is never touched); ``watch`` sees the copy,
        which briefly holds the used items of one field twice: the fields are
        copied one after the other, and each old array is freed before the
        next is copied (nothing else holds them between two kernel calls).
        """
        if need <= self.cap:
            return
        cap = max(int(self.cap * factor), int(need))
        copied = int(used) * max(a.dtype.itemsize * (a.shape[0] if a.ndim == 2 else 1)
                                 for a in self.arrays.values())
        watch.grow('copy of the elements', copied, copied, 1)
        for name in list(self.arrays):
            old = self.arrays.pop(name)
            new = self.alloc(old.shape[:-1] + (cap,), old.dtype)
            new[..., :used] = old[..., :used]
            self.arrays[name] = new
            del old, new
        watch.release('copy of the elements')

    def __getitem__(self, name):
        return self.arrays[name]


def _element_pool(graph, nobj, goals, goal_vecs, vt=np.int64):
    n_free = int(graph.free.sum())
    it = index_dtype(graph)
    pool = _Pool({'el_cell': (it, None), 'el_vec': (vt, nobj), 'el_par': (np.int64, None),
                  'el_mv': (np.uint8, None), 'el_older': (np.int64, None)},
                 max(1024, 2 * n_free))
    g = len(goals)
    pool['el_cell'][:g] = goals
    pool['el_vec'][:, :g] = goal_vecs
    pool['el_par'][:g] = -1
    pool['el_mv'][:g] = GOAL_MOVE
    pool['el_older'][:g] = -1
    head = np.full(graph.size, -1, dtype=np.int64)
    head[goals] = np.arange(g)
    return pool, head


def _slots(graph):
    """Return ``(g, R)``: the gcd of the step lengths and the number of pending slots."""
    g = int(np.gcd.reduce(graph.step.astype(np.int64)))
    return g, int(graph.step.max()) // g + 1


def _value_dtype(graph):
    """Return int32 when every objective value of a path (plus one move) fits, else int64."""
    n_free = int(graph.free.sum())
    top = max(int(graph.step.max()), int(graph.cost.max()) if graph.cost.size else 0)
    return np.int32 if top * (n_free + 2) < np.iinfo(np.int32).max else np.int64


def _plan_elements(watch, graph, nobj, vt, held):
    """
    Declare the memory of a compiled approximate build to ``watch``; return its element bytes.

    ``held``: the bytes of its working arrays.  Each element it creates
    takes its pool fields; :func:`_numba_finish` keeps them but the chain of
    older elements (8 B) and adds, per element, its place in the cell order
    (8 B), two flags (2 B) and at most its stored vector, flag and move, and
    per cell the start and fill counters.
    """
    item = np.dtype(index_dtype(graph)).itemsize + nobj * np.dtype(vt).itemsize + 8 + 1 + 8
    watch.hold('working arrays', held)
    watch.label_bytes = item
    watch.plan_end(item - 8 + 8 + 2 + nobj * 4 + 2, 16 * (graph.height * graph.width + 1))
    return item


def _stream_dtype(graph, num, den):
    """
    Return ``(dtype, none)``: the value dtype of a compiled stream build, and its "no element" f2.

    int32 when every value of a path (plus one move) and ``none`` fit; ``none
    * den`` exceeds ``v * (den + num)`` for every such value ``v``, so that a
    cell without an element never counts as covered.
    """
    n_free = int(graph.free.sum())
    top = max(int(graph.step.max()), int(graph.cost.max()) if graph.cost.size else 0)
    bound = top * (n_free + 2)
    none = bound * (den + num) // den + 1
    if none < np.iinfo(np.int32).max:
        return np.int32, none
    return np.int64, none


def _stream_setup(graph, vt, none):
    """Return the per-cell rows, move tables and goal seeds shared by both stream builds."""
    info = np.zeros((graph.size, 4), dtype=vt)
    info[:, _C_COST] = graph.cost[0]
    info[:, _C_G2] = np.where(graph.receives, np.iinfo(vt).max, -1)
    info[:, _C_STAMP] = -1
    info[:, _C_EV2] = none
    goals = graph.goals.astype(np.int64)
    info[goals, _C_EV2] = graph.cost[0, goals]
    qstep = np.unique(graph.step).astype(np.int64)
    qmoves = np.zeros((len(qstep), 8), dtype=np.int64)
    nqm = np.zeros(len(qstep), dtype=np.int64)
    for q, s in enumerate(qstep):
        moves = graph.offset[graph.step == s]
        qmoves[q, :len(moves)] = moves
        nqm[q] = len(moves)
    return info, goals, qstep, qmoves, nqm


_C_COST, _C_G2, _C_STAMP, _C_EV2 = range(4)
# Exact labels a compiled stream build sweeps between two returns to Python.
_PAUSE_LABELS = 1 << 20
# Cells (padded) from which a compiled stream build sorts the cells of each layer.
_SORTED_CELLS = 1 << 19


def _numba_stream(graph, watch, num, den, window):
    """Build two objectives with the compiled stream kernel; return the :class:`ApproxStore`."""
    vt, none = _stream_dtype(graph, num, den)
    it = index_dtype(graph)
    g = len(graph.goals)
    n_free = int(graph.free.sum())
    # Element ids: int32 when every element the watch allows has one.
    most = watch.max_labels + 1
    if watch.max_bytes is not None:
        most = min(most, watch.max_bytes // (2 * np.dtype(vt).itemsize + 4) + 1)
    et = np.int32 if most + n_free + g < np.iinfo(np.int32).max // 2 else np.int64
    vi, ii, ei = (np.dtype(t).itemsize for t in (vt, it, et))
    ring0 = 1 << max(12, (2 * g).bit_length())
    # Per padded cell: the info and element rows (6 values), the newest element, the layer
    # and ring index of its last label; the touched cells twice; the ring of the layers,
    # the layer table.
    watch.hold('working arrays', graph.size * (7 * vi + ei + 8) + 2 * (n_free + 1) * ii)
    watch.hold('ring', ring0 * (ii + vi))
    watch.hold('layer table', 4096 * 16)
    # An element: cell, vector, parent, move, older, previous visible and flag; the
    # finish adds, per element, its stored flag and at most its stored vector, flag and
    # move, and per cell its fill counter and mixed flag.
    item = ii + 2 * vi + 3 * ei + 2
    watch.label_bytes = item
    watch.plan_end(item - ei + 1 + 2 * 4 + 2, 9 * (graph.height * graph.width + 1))
    info, goals, qstep, qmoves, nqm = _stream_setup(graph, vt, none)
    einf = np.zeros((graph.size, 2), dtype=vt)
    einf[:, _nk.E_MADE] = np.iinfo(vt).max
    einf[goals, _nk.E_MADE] = -1
    ehead = np.full(graph.size, -1, dtype=et)
    ehead[goals] = np.arange(g)
    lpos = np.zeros(graph.size, dtype=np.int64)
    lf1 = np.full(graph.size, np.iinfo(vt).min // 2, dtype=vt)
    fields = {'el_cell': (it, None), 'el_vec': (vt, 2), 'el_par': (et, None),
              'el_mv': (np.uint8, None), 'el_older': (et, None), 'el_vprev': (et, None),
              'el_vis': (np.bool_, None)}
    els = _stream_pool(fields, max(1024, 2 * n_free), watch)
    els['el_cell'][:g] = goals
    els['el_vec'][0, :g] = 0
    els['el_vec'][1, :g] = graph.cost[0, goals]
    els['el_par'][:g] = -1
    els['el_mv'][:g] = GOAL_MOVE
    els['el_older'][:g] = -1
    els['el_vprev'][:g] = -1
    els['el_vis'][:g] = True
    ring_cell = np.empty(ring0, dtype=it)
    ring_f2 = np.empty(len(ring_cell), dtype=vt)
    ring_cell[:g] = goals
    ring_f2[:g] = graph.cost[0, goals]
    layer_f1 = np.zeros(4096, dtype=np.int64)
    layer_end = np.zeros(4096, dtype=np.int64)
    layer_end[0] = g
    touched = np.empty(n_free + 1, dtype=it)
    spare = np.empty_like(touched)
    # Sorting each layer's cells pays where the per-cell rows pass the caches (measured:
    # -8 % at 1000 x 1000, -20 % at 2000 x 2000; +15 % at 400 x 400).
    passes = 0
    if graph.size >= _SORTED_CELLS:
        passes = -(-(graph.size - 1).bit_length() // _nk.RADIX)
    st = np.zeros(_nk.SB_H0 + len(qstep), dtype=np.int64)
    st[_nk.SB_EL] = g
    st[_nk.SB_NL] = 1
    watch.reached = lambda cells: ehead[cells] >= 0
    watch.check(g)
    while True:
        n = int(st[_nk.SB_EL])
        code = _nk.stream_run(st, num, den, info, einf, ehead, lpos, lf1, graph.offset,
                              graph.step, qstep, qmoves, nqm, layer_f1, layer_end, ring_cell,
                              ring_f2, touched, spare,
                              *(els[k] for k in ('el_cell', 'el_vec', 'el_par', 'el_mv',
                                                 'el_older', 'el_vprev', 'el_vis')),
                              min(n + _PAUSE, watch.max_labels + 1),
                              int(st[_nk.SB_LABELS]) + _PAUSE_LABELS, passes, window)
        if code == _nk.GROW:
            els.grow(int(st[_nk.SB_NEED]), int(st[_nk.SB_EL]), watch, 2)
        elif code == _nk.GROW_LAYERS:
            watch.grow('layer table', 2 * len(layer_f1), 2 * len(layer_f1), 16,
                       copied=16 * len(layer_f1))
            layer_f1, layer_end = (np.concatenate([a, np.zeros_like(a)])
                                   for a in (layer_f1, layer_end))
        elif code == _nk.GROW_RING:
            need = 1 << (max(int(st[_nk.SB_NEED]), 2 * len(ring_cell)) - 1).bit_length()
            watch.grow('ring', need, need, ii + vi, copied=len(ring_cell) * (ii + vi + 8))
            ring_cell, ring_f2 = _regrown_ring(
                (ring_cell, ring_f2), int(st[_nk.SB_OLD]), int(layer_end[st[_nk.SB_NL] - 1]),
                need)
        else:
            if code != _nk.DONE:        # (a finished probe is checked, never stopped)
                watch.work = int(st[_nk.SB_LABELS])
            watch.check(int(st[_nk.SB_EL]))
            if code == _nk.DONE:
                break
    n = int(st[_nk.SB_EL])
    watch.reached = None
    del info, einf, lpos, lf1, ring_cell, ring_f2, touched, spare
    ehead = None
    vec = els['el_vec']
    dtype = storage_dtype(int(vec[:, :n].max()) if n else 0)
    # The finish reads neither the chains of the elements nor the pool's spare room.
    del els.arrays['el_older'], els.arrays['el_vprev']
    watch.end(els.item_bytes + 1 + 2 * np.dtype(dtype).itemsize + 2)
    watch.check(n)
    offsets, columns, visible, moves = _nk.stream_finish(
        n, els['el_cell'], vec, els['el_par'], els['el_mv'], els['el_vis'],
        graph.flat_of_padded, graph.height * graph.width, np.zeros(0, dtype=dtype))
    return ApproxStore(offsets, columns, visible, moves, n)


def _stream_pool(fields, cap, watch):
    """
    Return the element pool of a compiled stream build, of ``cap`` items or more.

    Under a budget, of as many items as the budget leaves room for: its
    untouched pages take no memory, and a pool that never grows is never
    copied (a copy holds a field twice, which the estimate of the peak does
    not foresee); where the system refuses so large an allocation, of ``cap``.
    """
    room = watch.room_labels()
    if room is None or room + 1 <= cap:
        # No budget, or one that the default capacity passes: it never grows within it.
        return _Pool(fields, cap, _plain_empty)
    try:
        return _Pool(fields, min(room + 1, watch.max_labels + 1), _plain_empty)
    except MemoryError:
        return _Pool(fields, cap, _plain_empty)


def _plain_empty(shape, dtype):
    """
    Return ``np.empty(shape, dtype)``: the element pool of the stream build.

    Its pages fill in the order they are written, and a rebuild in the same
    process reuses the heap; in maps of their own (``mapped_empty``) every
    build faults its pages anew and the stream build took 1.22 x the exact
    build's CPU time at 400 x 400 and epsilon 0.01 instead of 0.98 x (0.90
    x instead of 0.80 x at 1000 x 1000; medians of 7 and 3 in one process).
    The memory model counts the written items either way.
    """
    return np.empty(shape, dtype=dtype)


def _regrown_ring(rings, oldest, tail, need):
    """Return the ring arrays at a capacity of at least ``need``, entries at their places."""
    cap = len(rings[0])
    new_cap = 1 << (max(need, 2 * cap) - 1).bit_length()
    pos = np.arange(oldest, tail)
    grown = []
    for ring in rings:
        new = np.empty(new_cap, dtype=ring.dtype)
        new[pos & (new_cap - 1)] = ring[pos & (cap - 1)]
        grown.append(new)
    return grown


def _numba_multi(graph, watch, num, den):
    ncost = graph.cost.shape[0]
    g, nslot = _slots(graph)
    n_free = int(graph.free.sum())
    cap = 1024
    rows = max(1 << 16, 8 * n_free)
    # Per padded cell: costs, the pending table (nslot), the element head, two fronts'
    # start, size and capacity, a scratch word (int64); the entries of the slots; the two
    # pools of front rows (touched as they fill).
    _plan_elements(watch, graph, 1 + ncost, np.int64,
                   graph.size * 8 * (ncost + nslot + 1 + 6 + 1)
                   + nslot * cap * 8 * (2 * ncost + 5))
    cost = graph.cost.astype(np.int64)
    offset, step = graph.offset.astype(np.int64), graph.step.astype(np.int64)
    opp = _opposite(graph).astype(np.uint8)
    goals = graph.goals.astype(np.int64)
    gvec = np.vstack([np.zeros((1, len(goals)), np.int64), cost[:, goals]])
    els, el_head = _element_pool(graph, 1 + ncost, goals, gvec)
    cap = max(cap, 8 * len(goals))
    ent_a = np.empty((nslot, cap, ncost), dtype=np.int64)
    ent_r = np.empty((nslot, cap, 1 + ncost), dtype=np.int64)
    ent_i = np.empty((nslot, cap, 4), dtype=np.int64)
    s_f1 = np.full(nslot, -1, dtype=np.int64)
    s_n = np.zeros(nslot, dtype=np.int64)
    tbl = np.full((graph.size, nslot), -1, dtype=np.int64)
    fr_pool = np.empty((rows, ncost), dtype=np.int64)
    fr_start = np.zeros(graph.size, dtype=np.int64)
    fr_size = np.zeros(graph.size, dtype=np.int64)
    fr_cap = np.zeros(graph.size, dtype=np.int64)
    fr_used = np.zeros(1, dtype=np.int64)
    ef_pool = np.empty_like(fr_pool)
    ef_start = np.zeros(graph.size, dtype=np.int64)
    ef_size = np.zeros(graph.size, dtype=np.int64)
    ef_cap = np.zeros(graph.size, dtype=np.int64)
    ef_used = np.zeros(1, dtype=np.int64)
    scratch = np.zeros(graph.size, dtype=np.int64)
    receives = graph.receives
    _nk.multi_seed(goals, cost, offset, step, opp, g, receives, tbl, s_f1, s_n, ent_a, ent_r,
                   ent_i)
    st = np.array([len(goals), 0, 0], dtype=np.int64)
    row_bytes = 8 * ncost

    def pools():
        watch.held['front rows'] = (int(fr_used[0]) + int(ef_used[0])) * row_bytes

    watch.reached = lambda cells: el_head[cells] >= 0
    watch.check(int(st[_nk.N_EL]))
    while True:
        pause = max(1, min(_PAUSE, watch.max_labels + 1 - int(st[_nk.N_EL])))
        code = _nk.multi_run(st, num, den, cost, offset, step, opp, g, receives, tbl, s_f1,
                             s_n, ent_a, ent_r, ent_i, fr_pool, fr_start, fr_size, fr_cap,
                             fr_used, ef_pool, ef_start, ef_size, ef_cap, ef_used, scratch,
                             *(els[k] for k in ('el_cell', 'el_vec', 'el_par', 'el_mv')),
                             el_head, els['el_older'], pause)
        pools()
        if code == _nk.GROW:
            need = int(st[_nk.NEED_E])
            if need > ent_a.shape[1]:
                entry = nslot * 8 * (2 * ncost + 5)
                new_cap = watch.grow('slot entries', need, max(2 * ent_a.shape[1], need),
                                     entry, copied=ent_a.shape[1] * entry)
                grown = []
                for old in (ent_a, ent_r, ent_i):
                    new = np.empty((nslot, new_cap, old.shape[2]), dtype=np.int64)
                    new[:, :old.shape[1]] = old
                    grown.append(new)
                ent_a, ent_r, ent_i = grown
            els.grow(int(st[_nk.NEED_EL]), int(st[_nk.N_EL]), watch)
            continue
        if code == _nk.GROW_FRONT:
            grown = []
            for pool, used, need in ((fr_pool, fr_used, _nk.NEED_E),
                                     (ef_pool, ef_used, _nk.NEED_EL)):
                if int(st[need]) > len(pool):
                    copied = int(used[0]) * row_bytes
                    watch.grow('copy of the front rows', copied, copied, 1)
                    bigger = np.empty((max(2 * len(pool), int(st[need])), ncost),
                                      dtype=np.int64)
                    bigger[:int(used[0])] = pool[:int(used[0])]
                    pool = bigger
                    watch.release('copy of the front rows')
                grown.append(pool)
            fr_pool, ef_pool = grown
            continue
        watch.check(int(st[_nk.N_EL]))
        if code == _nk.DONE:
            break
    watch.reached = None
    del tbl, ent_a, ent_r, ent_i, fr_pool, ef_pool, scratch, cost
    el_head = None
    return _numba_finish(graph, els, int(st[_nk.N_EL]), watch)


def _numba_finish(graph, els, n, watch):
    vec = els['el_vec']
    top = int(vec[:, :n].max()) if n else 0
    dtype = storage_dtype(top)
    # The finish reads neither the chain of older elements nor the pool's spare room.
    del els.arrays['el_older']
    watch.end(els.item_bytes + 8 + 2 + vec.shape[0] * np.dtype(dtype).itemsize + 2)
    watch.check(n)
    offsets, columns, visible, moves = _nk.finish(
        n, els['el_cell'], vec, els['el_par'], els['el_mv'], graph.flat_of_padded,
        graph.height * graph.width, np.zeros(0, dtype=dtype))
    return ApproxStore(offsets, columns, visible, moves, n)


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
                       els.move[keep].astype(np.uint8), n)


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
    from ..pareto import front_rows
    off = store.offsets
    parts = [np.arange(off[s], off[s + 1]) for s in flat_starts]
    ids = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
    ids = ids[store.visible[ids]]
    return front_rows(ids, store.columns[:, ids].T.astype(np.int64), len(flat_starts) > 1)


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
    if kernel == 'numba' and _nk is not None:
        # Without the compiled kernels the numpy walk answers (the same routes).
        cells = graph.to_padded(np.searchsorted(off, ids, side='right') - 1)
        path, ends = _nk.walk(off, cols, store.moves, graph.cost, graph.offset, graph.step,
                              graph.flat_of_padded, ids, cells, GOAL_MOVE)
        if len(ends) and ends[0] < 0:
            raise RuntimeError('approximate database: a route element is missing')
        flat = graph.flat_of_padded[path].astype(np.int64)
        rc = np.stack(np.divmod(flat, graph.width), axis=1)
        return np.split(rc, ends[:-1])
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


def warmup():
    """
    Compile the approximate build and walk kernels on a tiny grid; return the seconds taken.

    0.0 without numba.  With numba's on-disk cache this is fast after the first run.
    """
    import time
    from ..graph import GridGraph
    from ..grid import validate_problem
    from .common import Watch
    if _nk is None:
        return 0.0
    t0 = time.perf_counter()
    free = np.ones((4, 5), dtype=bool)
    layer = np.arange(20).reshape(4, 5) % 3
    for costs in (layer, np.stack([layer, np.arange(20).reshape(4, 5) % 2])):
        for big in (1, 2 ** 33):
            graph = GridGraph(validate_problem(free, costs * big, [(0, 4)]))
            store = build(graph, Watch(10 ** 6), 0.1, 'numba')
            walk_routes(store, graph, np.flatnonzero(store.visible)[:3], 'numba')
    return time.perf_counter() - t0
