"""
The global Pareto database and its queries.

:func:`build_database` computes, for every free cell, the Pareto set of the
objective vectors of its paths to the goal set (the paper's ``B_k`` at its
fixed point).  A :class:`ParetoDatabase` then answers any start cell (or
start area) without searching again: the front, the exact number of
Pareto-optimal paths behind each front vector, the cells those paths cover
and one route per front vector.

The queries rest on Bellman's principle: every suffix of a Pareto-optimal
path is Pareto-optimal for its first cell, so the optimal paths from a start
form a DAG over the stored labels, where label ``(n, v)`` leads to label
``(m, v - dF(n -> m))`` of a neighbour ``m`` whenever the latter is stored.
"""

from dataclasses import dataclass
import hashlib
import io
import os
import tempfile
import time

import numpy as np

from .engine import compiled
from .engine.iterative import iterative
from .engine.label_setting import label_setting, resolve_kernel
from .errors import (CorruptDatabase, DatabaseFileError, InvalidParameter, PlannerError,
                     StaleDatabase)
from .graph import GridGraph
from .grid import as_cells, validate_problem
from .pareto import lex_order, nondominated_mask

__all__ = ['DEFAULT_MAX_LABELS', 'ParetoDatabase', 'ParetoQuery', 'build_database',
           'database_fingerprint']

#: Default limit on the number of stored labels: about 1.6 GB of database and
#: a few GB at the peak of a build, comfortable on a machine with 8 GB or more.
DEFAULT_MAX_LABELS = 100_000_000

_METHODS = ('label_setting', 'iterative')
_FORMAT_VERSION = 1
_FILE_KEYS = ('format', 'fingerprint', 'free', 'costs', 'goals', 'steps', 'offsets',
              'columns', 'method', 'build_seconds')


@dataclass(frozen=True, eq=False)
class ParetoQuery:
    """
    Everything the database knows about one start (cell or area); its arrays are read-only.

    Attributes
    ----------
    start : ndarray of int64, shape (S, 2)
        The start cells ``(row, col)``.
    front : ndarray of int64, shape (m, 1 + K)
        The Pareto front, rows sorted ascending (by length first).
    counts : tuple of int
        ``counts[i]``: the exact number of distinct cell sequences from a
        start cell to the goal set whose objective vector is ``front[i]``.
    routes : tuple of ndarray
        ``routes[i]``: one such path, an int64 array (L, 2) of ``(row, col)``.
    coverage : ndarray of bool, shape (H, W)
        The cells of every Pareto-optimal path (the paper's Pareto set).

    """

    start: np.ndarray
    front: np.ndarray
    counts: tuple
    routes: tuple
    coverage: np.ndarray


def database_fingerprint(free, costs, goals, straight=10, diagonal=14):
    """Return the fingerprint a database built from these inputs carries."""
    return validate_problem(free, costs, goals, straight, diagonal).fingerprint()


def build_database(free, costs, goals, *, straight=10, diagonal=14, method='label_setting',
                   max_labels=DEFAULT_MAX_LABELS, cancel=None, progress=None, kernel='auto'):
    """
    Build the global Pareto database of a grid map for a goal set.

    Parameters
    ----------
    free : array_like of bool, shape (H, W)
        True on cells a path may use.
    costs : array_like of int, shape (H, W) or (K, H, W)
        One or K terrain cost layers (non-negative integers).  The objective
        of a layer is the sum of its costs over every cell of the path, start
        and goal included.
    goals : sequence of (row, col)
        The goal set; a path ends at the first goal cell it reaches.
    straight, diagonal : int
        Lengths of straight and diagonal moves.
    method : {'label_setting', 'iterative'}
        ``'label_setting'``: the fast exact search from the goal set;
        ``'iterative'``: the paper's stratified update.  Both give the
        same database.
    max_labels : int
        Stop with :class:`~cellmap_planner.errors.DatabaseTooLarge` once the
        database holds more labels than this.
    cancel : callable, optional
        Polled during the build; when it returns True the build stops with
        :class:`~cellmap_planner.errors.BuildCancelled`.
    progress : callable, optional
        Called now and then with the number of labels built so far.
    kernel : {'auto', 'numba', 'numpy'}
        Engine of the label-setting build and of the queries: the compiled
        numba kernels (``'auto'`` when numba imports) or the numpy ones.
        The iterative method always runs in numpy.

    Returns
    -------
    ParetoDatabase

    """
    problem = validate_problem(free, costs, goals, straight, diagonal)
    if not isinstance(method, str) or method not in _METHODS:
        raise InvalidParameter(f'method: expected one of {sorted(_METHODS)}, got {method!r}')
    if isinstance(max_labels, bool) or not isinstance(max_labels, (int, np.integer)) \
            or max_labels < 1:
        raise InvalidParameter(f'max_labels: expected a positive integer, got {max_labels!r}')
    for name, fn in (('cancel', cancel), ('progress', progress)):
        if fn is not None and not callable(fn):
            raise InvalidParameter(f'{name}: expected a callable or None, got {fn!r}')
    kernel = resolve_kernel(kernel)
    t0 = time.perf_counter()
    if method == 'label_setting':
        offsets, columns = label_setting(problem, max_labels=int(max_labels), cancel=cancel,
                                         progress=progress, kernel=kernel)
    else:
        offsets, columns = iterative(problem, max_labels=int(max_labels), cancel=cancel,
                                     progress=progress)
    return ParetoDatabase(problem, offsets, columns, method=method,
                          build_seconds=time.perf_counter() - t0, kernel=kernel)


class ParetoDatabase:
    """
    Pareto sets of the paths from every free cell to a goal set.

    Built by :func:`build_database` or read by :meth:`load`.  Labels are
    stored by cell (CSR): ``offsets`` delimits the labels of each flat cell
    ``row * W + col`` in ``columns`` (one row per objective), sorted
    lexicographically; int32 is used whenever every value fits.
    """

    def __init__(self, problem, offsets, columns, *, method, build_seconds, kernel='auto'):
        self._problem = problem
        #: Engine of the queries: 'numba' or 'numpy'.
        self.kernel = resolve_kernel(kernel)
        self._offsets = offsets
        self._columns = columns
        self.method = method
        #: Wall-clock seconds the build took.
        self.build_seconds = float(build_seconds)
        self._graph = None
        self._fingerprint = None
        self._last_query = None

    # -- description -------------------------------------------------------------------

    @property
    def shape(self):
        """Return ``(H, W)`` of the map."""
        return self._problem.shape

    @property
    def free(self):
        """Return the map: bool (H, W), True on free cells (read-only)."""
        return self._problem.free

    @property
    def costs(self):
        """Return the cost layers: int64 (K, H, W) (read-only)."""
        return self._problem.costs

    @property
    def goals(self):
        """Return the goal cells as an int64 array (G, 2) of ``(row, col)``."""
        return np.stack(np.divmod(self._problem.goals, self.shape[1]), axis=1)

    @property
    def straight(self):
        """Return the length of a straight move."""
        return self._problem.straight

    @property
    def diagonal(self):
        """Return the length of a diagonal move."""
        return self._problem.diagonal

    @property
    def num_objectives(self):
        """Return ``1 + K``."""
        return self._problem.num_objectives

    @property
    def num_labels(self):
        """Return the number of stored objective vectors, all cells together."""
        return int(self._columns.shape[1])

    @property
    def nbytes(self):
        """Return the memory the labels and their index take [bytes]."""
        return int(self._columns.nbytes + self._offsets.nbytes)

    @property
    def offsets(self):
        """Return the CSR index: int64 (H * W + 1,), labels of flat cell i at offsets[i:i+2]."""
        view = self._offsets.view()
        view.setflags(write=False)
        return view

    @property
    def columns(self):
        """Return every stored label: (1 + K, n) int32 or int64, one row per objective."""
        view = self._columns.view()
        view.setflags(write=False)
        return view

    def same_labels(self, other):
        """
        Return True when ``other`` stores the same labels for the same inputs.

        Same fingerprint, same CSR index and the same label values in the same
        storage dtype: the identity every kernel and method must reach.
        """
        return (isinstance(other, ParetoDatabase) and self.fingerprint == other.fingerprint
                and self._columns.dtype == other._columns.dtype
                and np.array_equal(self._offsets, other._offsets)
                and np.array_equal(self._columns, other._columns))

    @property
    def fingerprint(self):
        """Return the hex digest of map, costs, goals and step lengths."""
        if self._fingerprint is None:
            self._fingerprint = self._problem.fingerprint()
        return self._fingerprint

    def __repr__(self):
        h, w = self.shape
        return (f'<ParetoDatabase {h}x{w}, {self.num_objectives} objectives, '
                f'{len(self._problem.goals)} goal cells, {self.num_labels} labels>')

    # -- queries -----------------------------------------------------------------------

    def labels(self, cell):
        """Return the vectors stored for one cell: int64 (m, 1 + K), sorted ascending."""
        try:
            pair = (not isinstance(cell, (str, bytes, dict, set, frozenset)) and len(cell) == 2
                    and all(np.ndim(v) == 0 for v in cell))
        except (TypeError, ValueError):   # no len(), or a ragged element
            pair = False
        if not pair:
            raise InvalidParameter(f'cell: expected one (row, col) cell, got {cell!r:.80}')
        flat = as_cells(cell, self._problem.free, 'cell')
        a, b = self._offsets[flat[0]], self._offsets[flat[0] + 1]
        return self._columns[:, a:b].T.astype(np.int64)

    def front(self, start):
        """Return the Pareto front from ``start``: int64 (m, 1 + K), rows ascending."""
        return self._roots(self._start_cells(start))[0]

    def path_counts(self, start):
        """Return the exact number of Pareto-optimal paths behind each front row."""
        return list(self.query(start).counts)

    def routes(self, start):
        """Return one route per front row: int64 arrays (L, 2) of ``(row, col)``."""
        return [r.copy() for r in self.query(start).routes]

    def coverage(self, start):
        """Return the cells of all Pareto-optimal paths from ``start``: bool (H, W)."""
        return self.query(start).coverage.copy()

    def query(self, start):
        """Return front, path counts, routes and coverage of ``start`` as a ParetoQuery."""
        starts = self._start_cells(start)
        key = starts.tobytes()
        cached = self._last_query
        if cached is not None and cached[0] == key:
            return cached[1]
        result = self._query(starts)
        # The answer is cached and shared: its arrays are read-only.
        for array in (result.start, result.front, result.coverage) + result.routes:
            array.setflags(write=False)
        self._last_query = (key, result)
        return result

    def _start_cells(self, start):
        return as_cells(start, self._problem.free, 'start')

    def _get_graph(self):
        if self._graph is None:
            self._graph = GridGraph(self._problem)
        return self._graph

    def _roots(self, starts):
        """Return ``(front, ids, row)``: the front and the labels of the start cells behind it."""
        off = self._offsets
        sizes = off[starts + 1] - off[starts]
        ids = np.repeat(off[starts] - np.cumsum(sizes) + sizes, sizes) + np.arange(sizes.sum())
        vals = self._columns[:, ids].T.astype(np.int64)
        if len(starts) > 1:
            keep = nondominated_mask(vals)
            ids, vals = ids[keep], vals[keep]
            order = lex_order(vals)
            ids, vals = ids[order], vals[order]
        new_row = np.ones(len(ids), dtype=bool)
        new_row[1:] = (vals[1:] != vals[:-1]).any(axis=1)
        return vals[new_row], ids, np.cumsum(new_row) - 1

    def _query(self, starts):
        h, w = self.shape
        front, root_ids, root_row = self._roots(starts)
        cells = np.stack(np.divmod(starts, w), axis=1)
        if len(front) == 0:
            return ParetoQuery(cells, front, (), (), np.zeros((h, w), dtype=bool))
        g = self._get_graph()
        root_cells = np.searchsorted(self._offsets, root_ids, side='right') - 1
        # The first root of each front row is where its route starts.
        lead = np.flatnonzero(np.r_[True, root_row[1:] != root_row[:-1]])
        if self.kernel == 'numba':
            node_cells, edge_start, edge_dst, counts, root_local = compiled.explore(
                self._offsets, self._columns, g, root_ids, g.to_padded(root_cells))
            per_row = [0] * len(front)
            for r, i in zip(root_row.tolist(), root_local.tolist()):
                per_row[r] += counts[i]
            coverage = np.zeros(h * w, dtype=bool)
            coverage[g.flat_of_padded[node_cells]] = True
            routes = compiled.routes(edge_start, edge_dst, node_cells, root_local[lead], g)
            return ParetoQuery(cells, front, tuple(per_row), tuple(routes),
                               coverage.reshape(h, w))
        # Explore the DAG of optimal labels from the roots, breadth first.
        visited = np.zeros(self.num_labels, dtype=bool)
        visited[root_ids] = True
        node_ids, node_cells = [root_ids], [g.to_padded(root_cells)]
        e_src, e_dst, e_move = [], [], []
        f_ids, f_cells = node_ids[0], node_cells[0]
        while len(f_ids):
            src, move, dst, dst_cells = self._successors(g, f_ids, f_cells)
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
        order = np.argsort(ids)
        ids = ids[order]
        cells_p = np.concatenate(node_cells)[order]
        src = np.searchsorted(ids, np.concatenate(e_src))
        dst = np.searchsorted(ids, np.concatenate(e_dst))
        move = np.concatenate(e_move)
        at_goal = g.is_goal[cells_p]
        counts = _count_paths(self._columns[0, ids].astype(np.int64), src, dst, at_goal,
                              min(g.straight, g.diagonal))
        roots = np.searchsorted(ids, root_ids)
        per_row = [0] * len(front)
        for r, c in zip(root_row.tolist(), counts[roots].tolist()):
            per_row[r] += int(c)
        coverage = np.zeros(h * w, dtype=bool)
        coverage[g.to_flat(cells_p)] = True
        # One route per row: from its first root, always the first move (motion order).
        routes = _walk(roots[lead], src, dst, move, g.to_flat(cells_p), len(ids), w)
        return ParetoQuery(cells, front, tuple(per_row), tuple(routes),
                           coverage.reshape(h, w))

    def _successors(self, g, ids, cells_p):
        """Return ``(src, move, dst, dst_cells)`` for every DAG edge out of the labels ``ids``."""
        keep = ~g.is_goal[cells_p]
        ids, cells_p = ids[keep], cells_p[keep]
        vals = self._columns[:, ids].astype(np.int64)
        rest = vals[1:] - g.cost[:, cells_p]
        nb = cells_p[:, None] + g.offset
        f1 = vals[0][:, None] - g.step
        ok = g.free[nb] & (f1 >= 0) & (rest >= 0).all(axis=0)[:, None]
        qi, move = np.nonzero(ok)
        to = nb[qi, move]
        found = self._find(g.to_flat(to), f1[qi, move], rest[:, qi])
        hit = found >= 0
        return ids[qi[hit]], move[hit], found[hit], to[hit]

    def _find(self, cells, f1, rest):
        """Return the index of label ``(f1, *rest)`` of each cell, or -1 where it is absent."""
        cols = self._columns
        last = cols.shape[1] - 1
        lo = self._offsets[cells]
        end = self._offsets[cells + 1]
        hi = end.copy()
        target = np.vstack([f1[None, :], rest])
        general = cols.shape[0] > 2
        while True:
            active = lo < hi
            if not active.any():
                break
            mid = (lo + hi) >> 1
            at = np.minimum(mid, last)
            if general:
                less = _lex_less(cols[:, at], target)
            else:
                # Two objectives: f1 is unique among the labels of a cell.
                less = cols[0, at] < f1
            lo = np.where(active & less, mid + 1, lo)
            hi = np.where(active & ~less, mid, hi)
        at = np.minimum(lo, last)
        match = (lo < end) & (cols[:, at] == target).all(axis=0)
        return np.where(match, lo, -1)

    # -- persistence -------------------------------------------------------------------

    def save(self, path):
        """
        Write the database to ``path`` (a numpy ``.npz`` archive, written atomically).

        The file holds the map, costs, goals and parameters with their
        fingerprint, and a digest of its arrays.
        """
        p = self._problem
        arrays = {
            'format': np.array(_FORMAT_VERSION), 'fingerprint': np.array(self.fingerprint),
            'free': p.free, 'costs': p.costs, 'goals': p.goals,
            'steps': np.array([p.straight, p.diagonal]), 'offsets': self._offsets,
            'columns': self._columns, 'method': np.array(self.method),
            'build_seconds': np.array(self.build_seconds),
        }
        path = _file_path(path)
        buf = io.BytesIO()
        np.savez(buf, digest=np.array(_digest(arrays)), **arrays)
        folder = os.path.dirname(os.path.abspath(path))
        try:
            fd, tmp = tempfile.mkstemp(dir=folder, prefix='.tmp-', suffix='.npz')
        except OSError as exc:
            raise DatabaseFileError(f'{path}: cannot write the database ({exc})') from None
        try:
            with os.fdopen(fd, 'wb') as f:
                f.write(buf.getbuffer())
            os.replace(tmp, path)
        except BaseException as exc:
            if os.path.exists(tmp):
                os.unlink(tmp)
            if isinstance(exc, OSError):
                raise DatabaseFileError(f'{path}: cannot write the database ({exc})') from None
            raise

    @classmethod
    def load(cls, path, fingerprint=None, kernel='auto'):
        """
        Read a database written by :meth:`save`; ``kernel`` picks the query engine.

        Raises
        ------
        StaleDatabase
            If ``fingerprint`` is given and the file was built for other inputs.
        CorruptDatabase
            If the file is truncated, damaged or not a database.
        DatabaseFileError
            If the file does not exist or cannot be read.

        """
        kernel = resolve_kernel(kernel)
        path = _file_path(path)
        if not os.path.isfile(path):
            raise DatabaseFileError(f'{path}: no such database file')
        try:
            # Opened here, not by np.load, so that a damaged file is closed at once.
            stream = open(path, 'rb')
        except OSError as exc:
            raise DatabaseFileError(f'{path}: cannot read the database ({exc})') from None
        try:
            with stream, np.load(stream, allow_pickle=False) as archive:
                data = {k: archive[k] for k in archive.files}
        except Exception as exc:  # zipfile, zlib, numpy and seek errors of a damaged file
            raise CorruptDatabase(f'{path}: not a readable database file '
                                  f'({type(exc).__name__}: {exc})') from None
        missing = [k for k in _FILE_KEYS + ('digest',) if k not in data]
        if missing:
            raise CorruptDatabase(f'{path}: not a database file (missing {", ".join(missing)})')
        if data['format'].shape != () or int(data['format']) != _FORMAT_VERSION:
            raise CorruptDatabase(f'{path}: database format {data["format"]!r}, '
                                  f'this version reads format {_FORMAT_VERSION}')
        digest = data.pop('digest')
        if str(digest) != _digest(data):
            raise CorruptDatabase(f'{path}: the arrays do not match their digest')
        stored = str(data['fingerprint'])
        if fingerprint is not None and str(fingerprint) != stored:
            raise StaleDatabase(f'{path}: built for other inputs (fingerprint {stored[:12]}..., '
                                f'expected {str(fingerprint)[:12]}...)')
        try:
            free = data['free']
            goals = np.stack(np.divmod(data['goals'], free.shape[1]), axis=1)
            straight, diagonal = (int(s) for s in data['steps'])
            problem = validate_problem(free, data['costs'], goals, straight, diagonal)
        except (PlannerError, ValueError, TypeError, IndexError) as exc:
            raise CorruptDatabase(f'{path}: invalid inputs stored ({exc})') from None
        if problem.fingerprint() != stored:
            raise CorruptDatabase(f'{path}: the stored inputs do not match their fingerprint')
        offsets, columns = data['offsets'], data['columns']
        method, seconds = data['method'], data['build_seconds']
        # Only the engine's own forms: int64 offsets, int32/int64 labels, a known method.
        if (offsets.dtype != np.int64 or columns.dtype not in (np.int32, np.int64)
                or method.dtype.kind != 'U' or method.shape != () or str(method) not in _METHODS
                or seconds.dtype.kind != 'f' or seconds.shape != ()):
            raise CorruptDatabase(f'{path}: unexpected array types (offsets {offsets.dtype}, '
                                  f'labels {columns.dtype}, method {method.dtype}, '
                                  f'build_seconds {seconds.dtype})')
        columns = np.ascontiguousarray(columns)
        h, w = problem.shape
        if (offsets.shape != (h * w + 1,) or columns.ndim != 2
                or columns.shape[0] != problem.num_objectives or offsets[0] != 0
                or offsets[-1] != columns.shape[1] or (np.diff(offsets) < 0).any()):
            raise CorruptDatabase(f'{path}: inconsistent label index')
        if columns.size and (columns.min() < 0 or not _sorted_by_cell(offsets, columns)):
            raise CorruptDatabase(f'{path}: labels that no build produces (negative, or not '
                                  'in strictly increasing order within a cell)')
        return cls(problem, offsets, columns, method=str(method), build_seconds=float(seconds),
                   kernel=kernel)


def _sorted_by_cell(offsets, columns):
    """Return True when the labels of every cell are in strictly increasing lex order."""
    n = columns.shape[1]
    if n < 2:
        return True
    less = _lex_less(columns[:, :-1], columns[:, 1:])
    # A pair that straddles two cells need not be ordered.
    boundary = np.zeros(n - 1, dtype=bool)
    starts = offsets[1:-1]
    boundary[starts[(starts > 0) & (starts < n)] - 1] = True
    return bool((less | boundary).all())


def _file_path(path):
    """Return ``path`` as a string, or raise DatabaseFileError for what is not a path."""
    try:
        return os.fspath(path)
    except TypeError:
        raise DatabaseFileError(f'expected a file path, got {path!r}') from None


def _digest(arrays):
    h = hashlib.sha256()
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(f'{key}:{a.dtype.str}:{a.shape};'.encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _lex_less(a, b):
    """Return, per column, whether vector ``a[:, j]`` sorts before ``b[:, j]``."""
    less = np.zeros(a.shape[1], dtype=bool)
    for k in range(a.shape[0] - 1, -1, -1):
        less = (a[k] < b[k]) | ((a[k] == b[k]) & less)
    return less


def _count_paths(f1, src, dst, at_goal, min_step):
    """
    Count the paths from every DAG node to the goal set, exactly.

    A node's count is the sum of the counts of its successors, which have an
    ``f1`` smaller by at least ``min_step``: nodes whose ``f1 // min_step``
    agree never depend on each other, so each such band is one numpy batch.
    Counts go in int64 with a float64 shadow; if the shadow shows that int64
    may have overflowed, the count is redone with Python integers.
    """
    band = f1[src] // min_step
    order = np.argsort(band, kind='stable')
    cuts = np.flatnonzero(np.diff(band[order])) + 1
    batches = [(src[b], dst[b]) for b in np.split(order, cuts)]
    for dtype in (np.int64, object):
        counts = np.zeros(len(f1), dtype=dtype)
        counts[at_goal] = 1
        shadow = at_goal.astype(np.float64)
        for s, d in batches:
            np.add.at(counts, s, counts[d])
            if dtype is np.int64:
                np.add.at(shadow, s, shadow[d])
        if dtype is object or shadow.max() < 2.0 ** 62:
            return counts
    raise AssertionError('unreachable')


def _walk(first, src, dst, move, flat_cells, num_nodes, width):
    """Follow, from each node of ``first``, the successor of lowest motion index to a goal."""
    order = np.lexsort((move, src))
    lead = np.ones(len(src), dtype=bool)
    lead[1:] = src[order][1:] != src[order][:-1]
    nxt = np.full(num_nodes, -1, dtype=np.int64)
    nxt[src[order][lead]] = dst[order][lead]
    cur = first.copy()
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
        else np.ones(len(first), dtype=np.int64)
    routes = []
    for i, n in enumerate(lengths.tolist()):
        cells = flat_cells[path[:n, i]]
        routes.append(np.stack(np.divmod(cells, width), axis=1))
    return routes
