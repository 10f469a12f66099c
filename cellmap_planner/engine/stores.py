"""
The label stores of a database: exact and approximate behind one interface.

A :class:`~cellmap_planner.database.ParetoDatabase` holds one
:class:`LabelStore` and asks it every query; it never asks which kind it
holds.  Both keep their labels by cell (CSR: ``offsets`` and ``columns``,
sorted lexicographically within a cell) and answer on a graph the database
hands them:

- :class:`ExactLabels`: the labels of an exact build, every one visible,
  with their successor hints (:mod:`.successors`).  The optimal paths from a
  start form a DAG over them, which an engine walks: exact path counts,
  one route per front row, the cells of every optimal path.
- :class:`ApproxLabels`: the elements of an approximate build
  (:mod:`.approx`): the visible ones are the answer of their cell, the
  support ones lie on their routes; each keeps the first move of its route.
  No exact counts; the coverage is the cells of the front's routes.

A database with ``epsilon > 0`` whose approximate build would not pay
(:func:`.approx.thins`) holds the exact labels (every exact vector covers
itself) with the answers of an approximate database: no counts, the
coverage of its routes (``ExactLabels(..., approximate=True)``), so that
what a query returns depends on ``epsilon`` alone, never on the rule.
"""

import abc
from dataclasses import dataclass

import numpy as np

from . import approx
from ..errors import CountsUnavailable
from ..pareto import front_rows

__all__ = ['ApproxLabels', 'ExactLabels', 'LabelStore', 'StoreAnswer', 'make_store']


@dataclass(frozen=True, eq=False)
class StoreAnswer:
    """What a store found for some start cells (the fields a query did not ask are None)."""

    #: int64 (m, 1 + K): the front, rows ascending.
    front: np.ndarray
    #: Per front row, the exact number of optimal paths (a list), or None.
    counts: list
    #: Per front row, one route: int64 (L, 2) cells, or None.
    routes: list
    #: bool (H, W): the cells the answer covers, or None.
    coverage: np.ndarray


class LabelStore(abc.ABC):
    """
    The stored labels of a database and the queries on them.

    Attributes
    ----------
    offsets : ndarray of int64, shape (H * W + 1,)
        The labels of flat cell ``i`` at ``offsets[i]:offsets[i + 1]``.
    columns : ndarray, shape (1 + K, n)
        Their vectors, int32 or int64.

    """

    def __init__(self, offsets, columns, engine):
        self.offsets, self.columns, self.engine = offsets, columns, engine

    @property
    @abc.abstractmethod
    def visible(self):
        """Return, per stored label, whether it is a vector of its cell's answer (bool (n,))."""

    @property
    def moves(self):
        """Return the first move of each stored label's route (uint8 (n,)), or None."""
        return None

    @property
    def successors(self):
        """Return the successor hint of each stored label (uint8 (n,)), or None."""
        return None

    @property
    def num_labels(self):
        """Return the number of visible labels."""
        return int(np.count_nonzero(self.visible))

    @property
    def nbytes(self):
        """Return the memory of the stored arrays [bytes]."""
        extra = [a for a in (self.moves, self.successors, self._visible_array()) if a is not None]
        return int(self.offsets.nbytes + self.columns.nbytes + sum(a.nbytes for a in extra))

    def _visible_array(self):
        """Return the stored visibility flags (None when every label is visible)."""
        return None

    def labels(self, flat):
        """Return the visible vectors of flat cell ``flat``: int64 (m, 1 + K), ascending."""
        a, b = self.offsets[flat], self.offsets[flat + 1]
        ids = np.arange(a, b)[self.visible[a:b]]
        return self.columns[:, ids].T.astype(np.int64)

    @abc.abstractmethod
    def front(self, starts):
        """Return the front of the flat ``starts``: int64 (m, 1 + K), rows ascending."""

    @abc.abstractmethod
    def answer(self, graph, starts, *, counts=False, routes=False, coverage=False):
        """Return the :class:`StoreAnswer` of the flat ``starts`` on ``graph``."""

    @abc.abstractmethod
    def row_counts(self, graph, starts, rows):
        """Return the exact path counts of some front ``rows`` (a list), or None."""

    def path_counts(self, graph, starts, epsilon):
        """Return the exact path count of every front row, or raise CountsUnavailable."""
        got = self.answer(graph, starts, counts=True).counts
        if got is None:
            raise CountsUnavailable(
                f'path_counts: this database is approximate (epsilon={epsilon:g}); its '
                'vectors are those of representative paths, exact counts exist only for an '
                'exact database (epsilon=0)')
        return got

    @abc.abstractmethod
    def file_arrays(self):
        """Return the arrays a database file holds beyond the labels (a dict)."""

    def same(self, other):
        """Return True when ``other`` stores the same labels and arrays in the same kind."""
        if type(other) is not type(self) or self.columns.dtype != other.columns.dtype:
            return False
        if not (np.array_equal(self.offsets, other.offsets)
                and np.array_equal(self.columns, other.columns)):
            return False
        mine, theirs = self.file_arrays(), other.file_arrays()
        return mine.keys() == theirs.keys() and all(
            np.array_equal(mine[k], theirs[k]) for k in mine)


def _route_coverage(shape, routes):
    coverage = np.zeros(shape, dtype=bool)
    for route in routes:
        coverage[route[:, 0], route[:, 1]] = True
    return coverage


def _lead_rows(row):
    """Return the index of the first entry of each run of equal ``row`` values."""
    return np.flatnonzero(np.r_[True, row[1:] != row[:-1]])


@dataclass(frozen=True, eq=False)
class _Roots:
    """The front from some start cells and the labels behind it."""

    #: int64 (m, 1 + K): the front, rows ascending.
    front: np.ndarray
    #: The root labels (columns), grouped by front row.
    ids: np.ndarray
    #: The front row of each root.
    row: np.ndarray


class ExactLabels(LabelStore):
    """
    The labels of an exact build and their successor hints; an engine walks their DAG.

    ``approximate``: the labels of a database with ``epsilon > 0`` whose
    approximate build would not pay: its answers are those of an
    approximate database (no counts, the coverage of the front's routes).
    """

    def __init__(self, offsets, columns, engine, successors, approximate=False):
        super().__init__(offsets, columns, engine)
        self._successors = successors
        self.approximate = bool(approximate)

    @property
    def visible(self):
        return np.ones(self.columns.shape[1], dtype=bool)

    @property
    def successors(self):
        return self._successors

    @property
    def num_labels(self):
        return int(self.columns.shape[1])

    def labels(self, flat):
        a, b = self.offsets[flat], self.offsets[flat + 1]
        return self.columns[:, a:b].T.astype(np.int64)

    def _roots(self, starts):
        off = self.offsets
        if len(starts) == 1:
            # One cell: its labels are the front, distinct and ascending (a query's
            # common case, without the grouping below).
            a, b = int(off[starts[0]]), int(off[starts[0] + 1])
            return _Roots(self.columns[:, a:b].T.astype(np.int64), np.arange(a, b),
                          np.arange(b - a))
        sizes = off[starts + 1] - off[starts]
        ids = np.repeat(off[starts] - np.cumsum(sizes) + sizes, sizes) + np.arange(sizes.sum())
        return _Roots(*front_rows(ids, self.columns[:, ids].T.astype(np.int64),
                                  len(starts) > 1))

    def front(self, starts):
        return self._roots(starts).front

    def _walk(self, graph, roots, ids, counts=False, routes=False, coverage=False):
        """Return the engine's :class:`~.common.Answer` below the root labels ``ids``."""
        root_cells = np.searchsorted(self.offsets, ids, side='right') - 1
        lead = _lead_rows(roots.row) if routes else None
        return self.engine.answer(self.offsets, self.columns, self._successors, graph, ids,
                                  graph.to_padded(root_cells), counts=counts, route_roots=lead,
                                  coverage=coverage)

    def answer(self, graph, starts, *, counts=False, routes=False, coverage=False):
        roots = self._roots(starts)
        # Approximate answers: no counts, the coverage of the front's routes.
        walk_counts = counts and not self.approximate
        walk_cover = coverage and not self.approximate
        walk_routes = routes or (coverage and self.approximate)
        got_counts, got_routes, cover = [], [], None
        if len(roots.front) and (walk_counts or walk_routes or walk_cover):
            found = self._walk(graph, roots, roots.ids, walk_counts, walk_routes, walk_cover)
            if walk_counts:
                got_counts = [0] * len(roots.front)
                for r, c in zip(roots.row.tolist(), found.counts):
                    got_counts[r] += c
            if walk_routes:
                got_routes = list(found.routes)
            if walk_cover:
                cover = found.coverage
            elif coverage:
                cover = _route_coverage((graph.height, graph.width), got_routes)
        if coverage and cover is None:
            cover = np.zeros((graph.height, graph.width), bool)
        return StoreAnswer(roots.front, got_counts if walk_counts else None,
                           got_routes if routes else None, cover if coverage else None)

    def row_counts(self, graph, starts, rows):
        if self.approximate:
            return None
        roots = self._roots(starts)
        keep = np.isin(roots.row, rows)
        if not np.any(keep):
            return [0] * len(rows)
        found = self._walk(graph, roots, roots.ids[keep], counts=True)
        per_row = dict.fromkeys(np.asarray(rows).tolist(), 0)
        for r, c in zip(roots.row[keep].tolist(), found.counts):
            per_row[r] += c
        return [per_row[r] for r in np.asarray(rows).tolist()]

    def file_arrays(self):
        return {'successors': self._successors}


class ApproxLabels(LabelStore):
    """The elements of an approximate build: visible and support, with their first moves."""

    def __init__(self, offsets, columns, engine, visible, moves):
        super().__init__(offsets, columns, engine)
        self._visible, self._moves = visible, moves

    @property
    def visible(self):
        return self._visible

    @property
    def moves(self):
        return self._moves

    def _visible_array(self):
        return self._visible

    def front(self, starts):
        return approx.front_ids(self, starts)[0]

    def answer(self, graph, starts, *, counts=False, routes=False, coverage=False):
        front, ids, row = approx.front_ids(self, starts)
        got_routes = None
        if routes or coverage:
            got_routes = []
            if len(front):
                got_routes = approx.walk_routes(self, graph, ids[_lead_rows(row)],
                                                self.engine.name)
        cover = None
        if coverage:
            cover = _route_coverage((graph.height, graph.width), got_routes)
        return StoreAnswer(front, None, got_routes if routes else None, cover)

    def row_counts(self, graph, starts, rows):
        return None

    def file_arrays(self):
        return {'visible': self._visible, 'moves': self._moves}


def make_store(offsets, columns, engine, *, epsilon=0.0, visible=None, moves=None,
               successors=None):
    """
    Return the store of a database's arrays.

    ``moves`` given (an approximate build's elements): :class:`ApproxLabels`;
    else :class:`ExactLabels` with ``successors`` (approximate answers when
    ``epsilon > 0``).
    """
    if moves is not None:
        return ApproxLabels(offsets, columns, engine, visible, moves)
    return ExactLabels(offsets, columns, engine, successors, approximate=epsilon > 0)
