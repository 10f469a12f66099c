"""
Rules and helpers shared by every engine: one home each.

- :class:`Watch`: cancel, progress and ``max_labels`` during a build;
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

__all__ = ['Answer', 'BITS_STEP', 'Dag', 'Watch', 'count_bits', 'index_dtype', 'lex_less',
           'limbs_to_int', 'storage_dtype', 'working_dtype']

# Seconds between two calls of the progress callback.
PROGRESS_PERIOD = 0.25
_INT32_MAX = int(np.iinfo(np.int32).max)


class Watch:
    """
    Polls the cancel callback, reports progress and enforces ``max_labels`` and ``max_bytes``.

    Every build calls :meth:`check` with the number of labels settled so
    far, between two slices of its work, and before it allocates the
    database.  The size of the database is estimated as ``labels *
    label_bytes + fixed_bytes`` (the index); a build raises ``label_bytes``
    when its values need int64, so the estimate never exceeds the real size.
    """

    def __init__(self, max_labels, cancel=None, progress=None, *, max_bytes=None,
                 label_bytes=8, fixed_bytes=0):
        self.max_labels, self.cancel, self.progress = max_labels, cancel, progress
        self.max_bytes, self.label_bytes, self.fixed_bytes = max_bytes, label_bytes, fixed_bytes
        self.next_report = time.monotonic() + PROGRESS_PERIOD

    def database_bytes(self, labels):
        """Return the size of a database of ``labels`` labels as estimated now [bytes]."""
        return int(labels) * self.label_bytes + self.fixed_bytes

    def check(self, labels):
        """Raise DatabaseTooLarge or BuildCancelled, or report progress now and then."""
        if labels > self.max_labels:
            raise DatabaseTooLarge(
                f'build stopped at {labels} labels, over max_labels={self.max_labels}; '
                'the Pareto sets of this map, cost grid and goal are too large to store',
                labels=labels, max_labels=self.max_labels)
        size = self.database_bytes(labels)
        if self.max_bytes is not None and size > self.max_bytes:
            raise DatabaseTooLarge(
                f'the database would take {size / 2 ** 20:.1f} MB or more ({labels} labels '
                f'of {self.label_bytes} B so far and an index of {self.fixed_bytes} B), over '
                f'max_bytes={self.max_bytes} ({self.max_bytes / 2 ** 20:.1f} MB); allow more '
                'memory (max_bytes; the node parameter max_database_mb) or make the problem '
                'smaller: '
                'a smaller or coarser map, fewer cost layers, costs with fewer distinct values',
                labels=labels, max_labels=self.max_labels, max_bytes=self.max_bytes,
                estimated_bytes=size)
        if self.cancel is not None and self.cancel():
            raise BuildCancelled(f'build cancelled after {labels} labels')
        if self.progress is not None and time.monotonic() >= self.next_report:
            self.progress(labels)
            self.next_report = time.monotonic() + PROGRESS_PERIOD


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
