"""
Distinct alternatives: a few Pareto-optimal routes that go genuinely different ways.

ROS-free.  A front of 50 to 300 routes on a grid holds mostly routes a few
cells apart; a task planner or an operator asks for "the three different
ways".  Two routes one cell apart share no move yet are the same way, so the
share of two routes is spatial:

``share(a, b)`` is the larger of the fraction of ``a``'s cells within
``corridor`` cells (Chebyshev distance: the square of side ``2 corridor + 1``
around a cell) of some cell of ``b``, and the same with ``a`` and ``b``
swapped.  ``corridor = 0`` counts shared cells only.

:func:`choose_alternatives` picks, greedily, at most ``max_routes`` routes
of the front whose pairwise share is at most ``max_share``:

1. the shortest route (front row 0), always;
2. the extremes, if they qualify: for each cost layer in turn, the route of
   least cost (ties: shorter, then the other costs);
3. then, as long as some route qualifies (its share with every route chosen
   is at most ``max_share``), the route most different from those chosen:
   the least largest share with them (ties: the earlier front row).

It stops at ``max_routes`` or when no route of the front qualifies any more,
so that, below ``max_routes``, no further front route could be added
without passing ``max_share`` with a chosen one.  The result lists the
chosen rows in front order (the shortest first).  Each route is the one the
database walks for its front vector (``query().routes``); where a vector has
several optimal paths, the others are not searched.
"""

from dataclasses import dataclass
import numbers

import numpy as np

from .errors import InvalidParameter

__all__ = ['Alternatives', 'choose_alternatives', 'route_share', 'validate_alternatives']


@dataclass(frozen=True, eq=False)
class Alternatives:
    """
    The choice among the routes of a front (indices into it) and their shares.

    Attributes
    ----------
    rows : ndarray of int64, shape (k,)
        The chosen front rows, ascending (the shortest first).
    shares : ndarray of float64, shape (k, k)
        ``shares[i, j]``: the spatial share of the routes of ``rows[i]`` and
        ``rows[j]`` (1 on the diagonal).
    order : tuple of int
        The rows in the order they were chosen.

    """

    rows: np.ndarray
    shares: np.ndarray
    order: tuple


def validate_alternatives(max_routes, max_share, corridor):
    """
    Return ``(max_routes, max_share, corridor)`` checked and converted.

    Raises
    ------
    InvalidParameter
        For a ``max_routes`` that is not a positive integer, a ``max_share``
        outside [0, 1] or not a number, a ``corridor`` that is not a
        non-negative integer [cells].

    """
    if isinstance(max_routes, bool) or not isinstance(max_routes, numbers.Integral) \
            or max_routes < 1:
        raise InvalidParameter(f'max_routes: expected a positive integer, got {max_routes!r}')
    if isinstance(max_share, bool) or not isinstance(max_share, numbers.Real) \
            or not 0.0 <= float(max_share) <= 1.0:
        raise InvalidParameter(f'max_share: expected a number in [0, 1], got {max_share!r}')
    if isinstance(corridor, bool) or not isinstance(corridor, numbers.Integral) or corridor < 0:
        raise InvalidParameter(f'corridor: expected a non-negative integer number of cells, '
                               f'got {corridor!r}')
    return int(max_routes), float(max_share), int(corridor)


def route_share(a, b, corridor):
    """
    Return the spatial share of routes ``a`` and ``b`` (int arrays (L, 2) of cells).

    The definition of the module docstring, computed directly: the larger of
    the two fractions of cells within ``corridor`` (Chebyshev) of the other
    route.
    """
    a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    if len(a) == 0 or len(b) == 0:
        return 0.0
    near = np.abs(a[:, None, :] - b[None, :, :]).max(axis=2) <= corridor
    return float(max(near.any(axis=1).mean(), near.any(axis=0).mean()))


def choose_alternatives(front, routes, shape, max_routes=5, max_share=0.5, corridor=3):
    """
    Return the :class:`Alternatives` of a front (see the module docstring).

    Parameters
    ----------
    front : ndarray of int, shape (m, 1 + K)
        The front, rows ascending (as ``ParetoDatabase.front`` gives it).
    routes : sequence of ndarray
        One route per row: int (L, 2) cells ``(row, col)``.
    shape : (int, int)
        ``(H, W)`` of the map.
    max_routes, max_share, corridor
        As :func:`validate_alternatives` checks them.

    """
    max_routes, max_share, corridor = validate_alternatives(max_routes, max_share, corridor)
    front = np.asarray(front)
    m = len(front)
    if m == 0:
        return Alternatives(np.zeros(0, dtype=np.int64), np.zeros((0, 0)), ())
    shares = _Shares(routes, shape, corridor)
    worst = np.zeros(m)          # the largest share of each row with the chosen ones
    table = np.full((m, m), np.nan)
    chosen = []

    def take(row):
        chosen.append(row)
        worst[row] = np.inf      # never again
        got = shares.against(row, np.flatnonzero(worst <= max_share), max_share)
        for other, value in got.items():
            table[row, other] = table[other, row] = value
            worst[other] = max(worst[other], value)

    take(0)
    for k in range(1, front.shape[1]):
        if len(chosen) >= max_routes:
            break
        # The least cost k; ties by length, then the other costs in order.
        keys = [front[:, j] for j in range(front.shape[1] - 1, 0, -1) if j != k]
        row = int(np.lexsort(keys + [front[:, 0], front[:, k]])[0])
        if worst[row] <= max_share:
            take(row)
    while len(chosen) < max_routes:
        open_rows = np.flatnonzero(worst <= max_share)
        if len(open_rows) == 0:
            break
        take(int(open_rows[np.argmin(worst[open_rows])]))
    rows = np.array(sorted(chosen), dtype=np.int64)
    pair = table[np.ix_(rows, rows)]
    for i, a in enumerate(rows):
        for j, b in enumerate(rows):
            if i != j and np.isnan(pair[i, j]):
                pair[i, j] = route_share(routes[a], routes[b], corridor)
    np.fill_diagonal(pair, 1.0)
    return Alternatives(rows, pair, tuple(chosen))


class _Shares:
    """
    The spatial shares of one route with many, on a map-sized scratch grid.

    For a chosen route ``b``, the cells within ``corridor`` of it are marked
    once (its near set); a route ``a``'s share from ``a``'s side is the
    fraction of its cells in that set.  From ``b``'s side only the cells of
    ``a`` in ``b``'s near set can be near a cell of ``b``; those are
    dilated (or, when fewer, ``b``'s cells looked around), and only for the
    routes whose first fraction leaves them in the running.
    """

    def __init__(self, routes, shape, corridor):
        self.c = corridor
        h, w = shape
        self.pw = w + 2 * corridor
        self.cells = [self._padded(np.asarray(r, dtype=np.int64)) for r in routes]
        self.stamp = np.zeros((h + 2 * corridor) * self.pw, dtype=np.int32)
        self.tick = 0
        d = np.arange(-corridor, corridor + 1)
        self.square = (d[:, None] * self.pw + d[None, :]).ravel()

    def _padded(self, cells):
        return (cells[:, 0] + self.c) * self.pw + cells[:, 1] + self.c

    def _mark(self, cells, dilate):
        self.tick += 1
        where = (cells[:, None] + self.square[None, :]).ravel() if dilate else cells
        self.stamp[where] = self.tick
        return self.tick

    def against(self, b, others, bound):
        """
        Return ``{a: share(a, b)}`` for the rows ``others``.

        A value above ``bound`` may be any number above it (a route that
        shares too much is out either way).
        """
        cb = self.cells[b]
        near_b = self._mark(cb, True)
        lengths = np.array([len(self.cells[a]) for a in others], dtype=np.int64)
        if len(others) == 0:
            return {}
        every = np.concatenate([self.cells[a] for a in others])
        inside = self.stamp[every] == near_b
        first = np.add.reduceat(inside, np.r_[0, np.cumsum(lengths)[:-1]]) / lengths
        result = {}
        for a, frac, start, size in zip(others.tolist(), first.tolist(),
                                        np.r_[0, np.cumsum(lengths)[:-1]].tolist(),
                                        lengths.tolist()):
            if frac > bound:
                result[a] = frac
                continue
            ya = every[start:start + size][inside[start:start + size]]
            if len(ya) == 0:
                result[a] = frac
                continue
            if len(ya) <= len(cb):
                tick = self._mark(ya, True)
                second = float((self.stamp[cb] == tick).mean())
            else:
                tick = self._mark(ya, False)
                around = self.stamp[cb[:, None] + self.square[None, :]] == tick
                second = float(around.any(axis=1).mean())
            result[a] = max(frac, second)
        return result
