"""
Rules and helpers shared by every engine: one home each.

- :class:`Watch`: cancel, progress, ``max_labels`` and the memory model of
  a build (:class:`LabelEstimate`: its final labels estimated from its
  progress; :func:`reachable`: the cells a path leads from);
- :func:`working_dtype`: the one narrowing rule of the working values of a
  build (int32 or int64), :func:`index_dtype` the one of cell indices,
  :func:`storage_dtype` the one of the stored labels;
- :func:`lex_less`: lexicographic comparison of label columns;
- :class:`Dag`: the DAG of optimal labels a query explores, the one form
  that every engine's ``explore`` returns and ``count``/``routes`` take;
- :func:`count_bits` (:data:`BITS_STEP`): the bound on the bit length of
  the exact path counts that sizes the numpy engine's fixed-width digits
  (the compiled engine gives each count the limbs it uses), and
  :func:`limbs_to_int`, the conversion of limbs to Python integers;
- :class:`Answer`: what one query asked of an engine (counts, routes, coverage).
"""

from dataclasses import dataclass
import time

import numpy as np

from ..conventions import label_dtype
from ..errors import BuildCancelled, DatabaseTooLarge

__all__ = ['Answer', 'BITS_STEP', 'Dag', 'EARLY_FACTOR', 'LabelEstimate', 'ProbeStopped', 'Watch',
           'count_bits', 'index_dtype', 'lex_less', 'limbs_to_int', 'reachable',
           'storage_dtype', 'working_dtype']

# Seconds between two calls of the progress callback.
PROGRESS_PERIOD = 0.25
_INT32_MAX = int(np.iinfo(np.int32).max)
_MB = 2 ** 20

#: A build is refused before its end when its peak, estimated from the labels per
#: reached cell, passes the budget by this factor.  Far cells hold larger fronts than
#: near ones, and the fronts of reached cells are not complete yet, so the estimate
#: stayed below the final count on every robot and terrain map measured; on a map made
#: against it (a rough room around the goal, a clean corridor from a large clean hall,
#: whose cells hold one label each) it reached 1.8 times the final count.
EARLY_FACTOR = 2.0
#: Receiving cells sampled to tell which part of the map a build has reached (all
#: of them on smaller maps), and the sampled cells it must have reached before its
#: estimate counts.
SAMPLE_CELLS = 1 << 16
MIN_SAMPLE_HITS = 64
#: Labels a build settles between two estimates (or a sixteenth of those so far).
ESTIMATE_LABELS = 1 << 16


class ProbeStopped(Exception):
    """
    A probe build (the builds an epsilon hint tries) used up its work and stopped unrefused.

    Raised by :meth:`Watch.check` only for a watch with ``max_work`` set,
    never for a build the caller keeps.  ``labels``, ``peak`` [bytes] and
    ``share``: its last estimate of its final labels and peak, and the share
    of the reachable cells it had reached then (all None before an estimate).
    """

    def __init__(self, labels, peak, share):
        super().__init__('probe stopped unrefused')
        self.labels, self.peak, self.share = labels, peak, share


class Watch:
    """
    Polls the cancel callback, reports progress and holds a build to its limits.

    The limits: ``max_labels`` and the memory budget ``max_bytes``.

    Every build calls :meth:`check` with the number of labels settled so
    far, between two slices of its work.  The memory model: the build's peak
    is ``held + labels * label_bytes``, where ``held`` sums what it holds
    whatever its labels (its inputs, working arrays per cell, the index of
    the database; :meth:`hold` records each before it is allocated) and
    ``label_bytes`` is what one label takes at the build's peak (its working
    form and, where both live at once, its place in the database).  Growing
    arrays ask :meth:`grow` for their capacity, which counts the copy.  With
    ``max_bytes`` set, a build whose peak would pass it stops with
    :class:`DatabaseTooLarge`:

    - as soon as what it holds and has settled passes it, or
    - early, when :attr:`estimator` (set by the caller) and :attr:`reached`
      (set by the build: which padded cells hold a label) tell that its final
      labels, estimated from the labels per reached cell
      (:class:`LabelEstimate`), would pass it ``early_factor`` times
      (:data:`EARLY_FACTOR` unless given).

    A *probe* (``max_work`` given) also stops, with :class:`ProbeStopped`,
    once its :attr:`work` (set by a build that counts it: the exact labels a
    stream build sweeps) passes ``max_work``.

    ``peak`` is the largest estimate of the peak that the build reached.
    """

    def __init__(self, max_labels, cancel=None, progress=None, *, max_bytes=None,
                 estimator=None, early_factor=EARLY_FACTOR, max_work=None):
        self.max_labels, self.cancel, self.progress = max_labels, cancel, progress
        self.max_bytes = max_bytes
        self.estimator = estimator
        self.early_factor, self.max_work = early_factor, max_work
        self.work = 0
        self.guess = None
        self.reached = None
        self.label_bytes = 8
        self.held = {}
        self._end = None
        self._next_estimate = 0
        self.labels = 0
        self.peak = 0
        self.next_report = time.monotonic() + PROGRESS_PERIOD

    def peak_bytes(self, labels=None):
        """
        Return the peak of the build with ``labels`` labels (default: so far) [bytes].

        The larger of what it holds now and what its last step will hold (see
        :meth:`plan_end`).
        """
        labels = self.labels if labels is None else labels
        held = self.held
        peak = sum(held.values()) + int(labels * self.label_bytes)
        if self._end is not None:       # (a loop: the numpy builds ask at every layer)
            label_bytes, last, keep = self._end
            last += int(labels * label_bytes)
            for what in keep:
                last += held.get(what, 0)
            peak = max(peak, last)
        return peak

    def hold(self, what, nbytes):
        """Record that the build holds ``nbytes`` for ``what`` (replacing the last figure)."""
        self.held[what] = int(nbytes)
        self._check_bytes(self.labels)

    def release(self, what):
        """Record that the build no longer holds anything for ``what``."""
        self.held.pop(what, None)

    def plan_end(self, label_bytes, extra=0, keep=('inputs', 'index')):
        """
        Declare the last step of the build (the database assembled from its labels).

        It will hold only ``keep`` of what is held now, ``extra`` bytes more,
        and ``label_bytes`` per label (their working form and their place in
        the database, where both live at once); from now on the peak is the
        larger of now and then, so that a build stops as soon as its last
        step could not fit.  :meth:`end` enters it.
        """
        self._end = (int(label_bytes), int(extra), tuple(keep))

    def end(self, label_bytes=None, extra=None):
        """Enter the last step of :meth:`plan_end` (with the figures known by now, if given)."""
        planned, planned_extra, keep = self._end
        self.held = {k: v for k, v in self.held.items() if k in keep}
        self.held['assembly'] = int(planned_extra if extra is None else extra)
        self.label_bytes = planned if label_bytes is None else label_bytes
        self._end = None
        self._check_bytes(self.labels)

    def grow(self, what, need, want, item_bytes, copied=0):
        """
        Return the capacity (items) a growing array ``what`` gets, and hold it.

        ``want`` items, or fewer when only fewer fit the budget next to the
        ``copied`` bytes of the old array (alive during the copy), but at least
        ``need``: refused when even that does not fit.
        """
        cap = int(want)
        others = (sum(self.held.values()) - self.held.get(what, 0)
                  + int(self.labels * self.label_bytes) + int(copied))
        if self.max_bytes is not None:
            room = (self.max_bytes - others) // max(1, int(item_bytes))
            cap = max(int(need), min(cap, room))
        during = others + cap * int(item_bytes)
        self.peak = max(self.peak, during)
        if self.max_bytes is not None and during > self.max_bytes:
            self.held[what] = int(copied) + cap * int(item_bytes)
            self._refuse(self.labels)
        self.held[what] = cap * int(item_bytes)
        return cap

    def room_labels(self):
        """Return how many labels more fit the budget (None without one)."""
        if self.max_bytes is None:
            return None
        return max(0, (self.max_bytes - self.peak_bytes()) // max(1, int(self.label_bytes)))

    def check(self, labels):
        """Raise DatabaseTooLarge or BuildCancelled, or report progress now and then."""
        self.labels = labels
        if labels > self.max_labels:
            raise DatabaseTooLarge(
                f'build stopped at {labels} labels, over max_labels={self.max_labels}; '
                'the Pareto sets of this map, cost grid and goal are too large to store',
                labels=labels, max_labels=self.max_labels)
        self._check_bytes(labels)
        if self.max_bytes is not None and self.estimator is not None \
                and self.reached is not None:
            self._check_estimate(labels)
        if self.cancel is not None and self.cancel():
            raise BuildCancelled(f'build cancelled after {labels} labels')
        if self.max_work is not None and self.work > self.max_work:
            if self.guess is None:
                raise ProbeStopped(None, None, None)
            raise ProbeStopped(int(self.guess), self.peak_bytes(self.guess),
                               self.estimator.reached_share)
        if self.progress is not None and time.monotonic() >= self.next_report:
            self.progress(labels)
            self.next_report = time.monotonic() + PROGRESS_PERIOD

    def _check_bytes(self, labels):
        size = self.peak_bytes(labels)
        self.peak = max(self.peak, size)
        if self.max_bytes is not None and size > self.max_bytes:
            self._refuse(labels)

    def _check_estimate(self, labels):
        # Not at every check: the numpy builds check at every layer (thousands of small
        # ones), and a look at the sample costs a fraction of a millisecond.
        if labels < self._next_estimate:
            return
        self._next_estimate = labels + max(ESTIMATE_LABELS, labels // 16)
        guess = self.estimator.labels(labels, self.reached, self._fits)
        if guess is not None:
            self.guess = guess
            if not self._fits(guess):
                self._refuse(labels, guess)

    def _fits(self, labels):
        return self.peak_bytes(labels / self.early_factor) <= self.max_bytes

    def _parts(self):
        parts = ', '.join(f'{what} {_size(nbytes)}' for what, nbytes in self.held.items()
                          if nbytes)
        return f'{_size(sum(self.held.values()))} held ({parts})'

    def _refuse(self, labels, guess=None):
        budget = f'max_bytes={self.max_bytes} ({_size(self.max_bytes)})'
        held = self._parts()
        if guess is None:
            size = self.peak_bytes(labels)
            what = (f'the build would take {_size(size)} or more at its peak ('
                    + (f'{labels} labels of {self.label_bytes:g} B so far and ' if labels else
                       'before its labels: ') + held + ')')
        else:
            size = self.peak_bytes(guess)
            what = (f'the build would take about {_size(size)} at its peak (estimated '
                    f'after {labels} labels on {self.estimator.reached_share:.0%} of the '
                    f'reachable cells: about {int(guess)} labels of {self.label_bytes:g} B and '
                    f'{held})')
        raise DatabaseTooLarge(
            f'{what}, over {budget}; allow more memory (max_bytes; the node parameter '
            'max_database_mb) or make the problem smaller: a smaller or coarser map, fewer '
            'cost layers, costs with fewer distinct values',
            labels=labels, max_labels=self.max_labels, max_bytes=self.max_bytes,
            estimated_bytes=size, estimated_labels=None if guess is None else int(guess))


def _size(nbytes):
    """Return ``nbytes`` as text: MB (2 ** 20 bytes) from a tenth of one, else kB."""
    if nbytes >= _MB // 10:
        return f'{nbytes / _MB:.1f} MB'
    return f'{nbytes / 1024:.1f} kB'


class LabelEstimate:
    """
    The labels a build will end with, estimated from its labels per reached cell.

    ``labels * reachable / reached`` over a fixed sample of the cells that
    may receive labels (every stride-th padded cell, so that about
    :data:`SAMPLE_CELLS` are sampled, every one on smaller maps): the labels
    settled so far per cell reached, times
    the cells the build will reach.  Which of the sampled cells the goals
    reach is worked out by ``reachable(graph)`` (bool per padded cell), only
    once the estimate with every sampled cell counted as reachable (an upper
    bound) would refuse the build.
    """

    def __init__(self, graph, reachable):
        # Every stride-th padded cell, of those that receive labels.
        lattice = np.arange(0, graph.size, max(1, graph.size // SAMPLE_CELLS), dtype=np.int64)
        self.cells = lattice[graph.receives[lattice]]
        self._graph, self._reachable = graph, reachable
        self._total = None
        self.reached_share = 0.0

    def labels(self, labels, reached, fits):
        """
        Return the estimated final labels, or None before there is an estimate.

        ``reached(cells)`` tells which padded cells hold a label; ``fits(n)``
        whether ``n`` final labels would fit (the reachable cells are only
        worked out when the cheaper upper bound does not).
        """
        if not len(self.cells):
            return None
        hits = int(np.count_nonzero(reached(self.cells)))
        total = len(self.cells) if self._total is None else self._total
        if hits < min(MIN_SAMPLE_HITS, total) or hits == 0:
            return None
        guess = labels * total / hits
        if self._total is None and not fits(guess):
            self._total = max(1, int(np.count_nonzero(
                self._reachable(self._graph)[self.cells])))
            total = self._total
            guess = labels * total / max(hits, 1)
        self.reached_share = min(1.0, hits / total)
        return guess


def reachable(graph):
    """
    Return, per padded cell, whether some path leads from it to the goal set (numpy).

    A breadth-first search from the goals over the free cells, one numpy
    batch per ring of cells.
    """
    seen = np.zeros(graph.size, dtype=bool)
    ring = np.unique(graph.goals.astype(np.int64))
    seen[ring] = True
    offset = graph.offset.astype(np.int64)
    free = graph.free
    while len(ring):
        nb = (ring[:, None] + offset).ravel()
        nb = nb[free[nb] & ~seen[nb]]
        ring = np.unique(nb)
        seen[ring] = True
    return seen


def working_dtype(graph):
    """
    Return the dtype of the cost components a build computes with: int32 or int64.

    A settled label is a simple path (a loop would be dominated by the path
    without it), so each of its cost components is at most ``c * n`` for the
    largest cost ``c`` and ``n`` free cells; a candidate adds one more cell.
    int32 halves the memory traffic and is used whenever ``c * (n + 1)``
    fits; the cell indices have their own rule (:func:`index_dtype`).
    """
    top = int(graph.cost.max()) if graph.cost.size else 0
    return np.int32 if top * (int(graph.free.sum()) + 1) <= _INT32_MAX else np.int64


def index_dtype(graph):
    """Return the dtype of padded cell indices: int32 whenever every index fits."""
    return np.int32 if graph.size <= _INT32_MAX else np.int64


def storage_dtype(f1_max, costs=None):
    """
    Return the dtype of the stored labels for the largest ``f1`` and these cost values.

    The one storage rule (:func:`~cellmap_planner.conventions.label_dtype`):
    int32 whenever every stored value fits.
    """
    top = int(costs.max()) if costs is not None and costs.size else 0
    return label_dtype(max(int(f1_max), top))


def lex_less(a, b):
    """Return, per column, whether vector ``a[:, j]`` sorts before ``b[:, j]``."""
    less = np.zeros(a.shape[1], dtype=bool)
    for k in range(a.shape[0] - 1, -1, -1):
        less = (a[k] < b[k]) | ((a[k] == b[k]) & less)
    return less


@dataclass(frozen=True, eq=False)
class Dag:
    """
    The DAG of the optimal labels below some roots, as every engine explores it.

    Label ``(n, v)`` leads to label ``(m, v - dF(n -> m))`` of a neighbour
    ``m`` whenever that one is stored (Bellman's principle).  Nodes are in
    decreasing f1 and, within one f1, increasing label id: a topological
    order (every edge goes to a later node), the same in every engine.

    Attributes
    ----------
    node_ids : ndarray of int64, shape (N,)
        The label (column of the database) of each node.
    node_f1 : ndarray of int64, shape (N,), or None
        Its path length f1 (None in the DAG an engine walks for itself,
        whose nodes are in some other topological order).
    node_cells : ndarray of int64, shape (N,)
        Its padded cell.
    edge_start : ndarray of int64, shape (N + 1,)
        Node ``i`` has the edges ``edge_start[i]:edge_start[i + 1]``, in
        motion order.
    edge_dst : ndarray of int64
        The node each edge leads to.
    root_nodes : ndarray of int64
        The node of each root, in the order the roots were given.

    """

    node_ids: np.ndarray
    node_f1: np.ndarray
    node_cells: np.ndarray
    edge_start: np.ndarray
    edge_dst: np.ndarray
    root_nodes: np.ndarray

    @property
    def num_nodes(self):
        """Return the number of nodes."""
        return len(self.node_ids)


@dataclass(frozen=True, eq=False)
class Answer:
    """
    The parts of a query an engine was asked for (None: not asked).

    Attributes
    ----------
    counts : list of int or None
        The exact path count below each root, in the order of the roots.
    routes : list of ndarray or None
        From each asked root, the route along first edges: int64 (L, 2) cells.
    coverage : ndarray of bool, shape (H, W), or None
        The cells of every node of the DAG below the roots.

    """

    counts: list = None
    routes: list = None
    coverage: np.ndarray = None


#: Bits a node's path count may have beyond its largest successor's, by number of edges
#: ``d`` (at most 8, one per move): ``ceil(log2(d))``, since d counts below ``2 ** b`` sum
#: to less than ``2 ** (b + ceil(log2(d)))``.
BITS_STEP = np.array([0, 0, 1, 2, 2, 3, 3, 3, 3], dtype=np.int64)


def count_bits(successor_bits, degree, at_goal):
    """
    Return the bound on the bit length of path counts: the one rule of every engine.

    A goal node counts one path (1 bit); any other node has at most
    ``BITS_STEP[degree]`` bits more than its largest successor bound (0 bits
    for no successor: no path).  Arrays, one entry per node.
    """
    return np.where(at_goal, 1, successor_bits + BITS_STEP[degree])


def limbs_to_int(limbs):
    """Return the Python integer of little-endian unsigned limbs (any unsigned dtype)."""
    limbs = np.asarray(limbs)
    return int.from_bytes(limbs.astype(limbs.dtype.newbyteorder('<')).tobytes(), 'little')
