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

With ``epsilon > 0`` the database is approximate
(:mod:`cellmap_planner.engine.approx`): for every free cell and every exact
Pareto-optimal vector ``v`` it stores the vector ``u`` of a real path with
``u <= (1 + epsilon) v`` in every objective.  ``front``, ``routes`` and
``coverage`` then answer on those stored vectors (coverage: the cells of the
routes of the front); exact path counts are not available there
(:class:`~cellmap_planner.errors.CountsUnavailable`).

A database holds its labels in one store (:mod:`cellmap_planner.engine.stores`:
the exact labels or an approximate build's elements) and asks it every
query; it never asks which kind it holds.
"""

from dataclasses import dataclass
import os
import threading
import time

import numpy as np

from .alternatives import choose_alternatives, validate_alternatives
from .engine import approx, get_engine, iterative, METHODS
from .engine import repair as incremental
from .engine.common import LabelEstimate, ProbeStopped, Watch
from .engine.stores import make_store
from .errors import BuildCancelled, DatabaseTooLarge, InvalidParameter
from .graph import GridGraph
from .grid import as_cells, validate_problem
from .memory import give_back
from .store import storage

__all__ = ['DEFAULT_MAX_LABELS', 'ParetoAlternatives', 'ParetoDatabase', 'ParetoQuery',
           'available_cores', 'build_database', 'database_fingerprint']

#: Default limit on the number of stored labels of a build without ``max_bytes``:
#: about 0.8 GB of two-objective database (int32), 1.6 GB with int64 values.
DEFAULT_MAX_LABELS = 100_000_000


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
    counts : tuple of int, or None
        ``counts[i]``: the exact number of distinct cell sequences from a
        start cell to the goal set whose objective vector is ``front[i]``;
        None on an approximate database (``epsilon > 0``) and when the query
        did not ask for them.
    routes : tuple of ndarray
        ``routes[i]``: one such path, an int64 array (L, 2) of ``(row, col)``.
    coverage : ndarray of bool, shape (H, W), or None
        The cells of every Pareto-optimal path (the paper's Pareto set); None
        when the query did not ask for it.

    """

    start: np.ndarray
    front: np.ndarray
    counts: tuple
    routes: tuple
    coverage: np.ndarray


@dataclass(frozen=True, eq=False)
class ParetoAlternatives:
    """
    A few Pareto-optimal routes from one start that go different ways; arrays read-only.

    Chosen by :meth:`ParetoDatabase.alternatives` (the rule is in
    :mod:`cellmap_planner.alternatives`).

    Attributes
    ----------
    start : ndarray of int64, shape (S, 2)
        The start cells ``(row, col)``.
    front : ndarray of int64, shape (k, 1 + K)
        The chosen front rows, ascending (the shortest first).
    counts : tuple of int, or None
        The exact number of optimal paths behind each chosen row; None on an
        approximate database and when not asked for.
    routes : tuple of ndarray
        One route per chosen row, int64 (L, 2) cells.
    rows : ndarray of int64, shape (k,)
        The index of each chosen row in the full front (``front()``).
    shares : ndarray of float64, shape (k, k)
        Pairwise spatial shares of the chosen routes (1 on the diagonal).
    front_size : int
        The number of rows of the full front.
    order : tuple of int
        The chosen rows in the order they were chosen.
    coverage : ndarray of bool, shape (H, W), or None
        With ``coverage=True``: the cells of every Pareto-optimal path from
        the start (the whole Pareto set, as :meth:`ParetoDatabase.coverage`).

    """

    start: np.ndarray
    front: np.ndarray
    counts: tuple
    routes: tuple
    rows: np.ndarray
    shares: np.ndarray
    front_size: int
    order: tuple
    coverage: np.ndarray = None


def available_cores():
    """Return the number of cores this process may run on (its CPU affinity where known)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def database_fingerprint(free, costs, goals, straight=10, diagonal=14, epsilon=0.0):
    """Return the fingerprint a database built from these inputs carries."""
    problem = validate_problem(free, costs, goals, straight, diagonal)
    return problem.fingerprint(approx.validate_epsilon(epsilon))


def build_database(free, costs, goals, *, straight=10, diagonal=14, method='label_setting',
                   max_labels=None, cancel=None, progress=None, kernel='auto',
                   threads=None, max_bytes=None, epsilon=0.0, previous=None):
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
    max_labels : int, optional
        Stop with :class:`~cellmap_planner.errors.DatabaseTooLarge` once the
        database holds more labels than this (default: :data:`DEFAULT_MAX_LABELS`
        without ``max_bytes``, no limit with it: the budget decides).
    cancel : callable, optional
        Polled during the build; when it returns True the build stops with
        :class:`~cellmap_planner.errors.BuildCancelled`.
    progress : callable, optional
        Called now and then with the number of labels built so far.
    kernel : {'auto', 'numba', 'numpy'}
        Engine of the label-setting build and of the queries: the compiled
        numba kernels (``'auto'`` when numba imports) or the numpy ones.
        The iterative method always runs in numpy.
    threads : int, optional
        Threads the build may use (default: every core this process may run
        on).  The compiled two-objective build splits each layer over them;
        the other builds, and small maps, use one.  The database is the same
        for any number of threads.
    max_bytes : int, optional
        Memory budget of the build [bytes]: its peak, working memory
        included (default: no budget).  The build counts what it allocates
        (the validated inputs and the graph over them, its working arrays,
        its labels, the database) and stops with
        :class:`~cellmap_planner.errors.DatabaseTooLarge` before that would
        pass ``max_bytes``; its resident size grows by at most about that
        much (``1.25 * max_bytes`` and some MB of allocator slack, as the
        tests check).  It also stops early, seconds into a build that would
        take far more, when its peak estimated from the labels per cell it
        has reached passes the budget twice.  The message says how
        large the build would be, and names the least epsilon (of 0.01,
        0.05, 0.2) whose approximate build fits the same budget (each tried
        under the same rules; the first that fits is built).  A refused
        build gives its memory back.  :attr:`ParetoDatabase.build_bytes` is
        the peak a build counted, about the least budget that builds it.
    epsilon : float
        ``0``: the exact database.  ``> 0``: an approximate one, for every
        free cell and every exact Pareto-optimal vector ``v`` holding the
        vector ``u`` of a real path with ``u[i] <= (1 + epsilon) * v[i]`` in
        every objective (see :mod:`cellmap_planner.engine.approx`); needs
        ``method='label_setting'`` and builds on one thread.  ``max_labels``
        then bounds the vectors the build creates.
    previous : ParetoDatabase, optional
        A database of the same map size, goal set and step lengths, e.g.
        the one being served before a costmap update: the new database is
        then repaired from it, following only the labels the changed cells
        reach (:mod:`cellmap_planner.engine.repair`).  It is identical to a
        fresh build (:meth:`ParetoDatabase.same_labels`), obeys the same
        limits, and ``previous`` is only read.  When the change is too large
        to pay (another goal set, size or step lengths, most of the map
        changed, the numpy kernel, an approximate database...) it is built
        from scratch by itself; :attr:`ParetoDatabase.repair` says which path
        was taken and why.  Its inputs also shorten the validation: int64
        costs are checked on the cells that differ from them only, and the
        fingerprint digests only the blocks of rows holding such a cell
        (:func:`~cellmap_planner.grid.validate_problem`).

    Returns
    -------
    ParetoDatabase

    """
    if previous is not None and not isinstance(previous, ParetoDatabase):
        raise InvalidParameter(f'previous: expected a ParetoDatabase or None, got '
                               f'{type(previous).__name__}')
    if previous is not None:
        previous.fingerprint    # its block digests, which the new fingerprint reuses
    # A costmap update: the cells that changed are checked, the rest was (the same Problem).
    problem = validate_problem(free, costs, goals, straight, diagonal,
                               previous=None if previous is None else previous._problem)
    if not isinstance(method, str) or method not in METHODS:
        raise InvalidParameter(f'method: expected one of {sorted(METHODS)}, got {method!r}')
    if max_labels is None:
        max_labels = DEFAULT_MAX_LABELS if max_bytes is None else 2 ** 62
    elif isinstance(max_labels, bool) or not isinstance(max_labels, (int, np.integer)) \
            or max_labels < 1:
        raise InvalidParameter(f'max_labels: expected a positive integer or None, got '
                               f'{max_labels!r}')
    if threads is None:
        threads = available_cores()
    elif isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InvalidParameter(f'threads: expected a positive integer or None, got {threads!r}')
    if max_bytes is not None and (isinstance(max_bytes, bool)
                                  or not isinstance(max_bytes, (int, np.integer))
                                  or max_bytes < 1):
        raise InvalidParameter(f'max_bytes: expected a positive integer (bytes) or None, got '
                               f'{max_bytes!r}')
    for name, fn in (('cancel', cancel), ('progress', progress)):
        if fn is not None and not callable(fn):
            raise InvalidParameter(f'{name}: expected a callable or None, got {fn!r}')
    epsilon = approx.validate_epsilon(epsilon, method)
    engine = get_engine(kernel)
    t0 = time.perf_counter()
    watch = Watch(int(max_labels), cancel, progress,
                  max_bytes=None if max_bytes is None else int(max_bytes))
    graph = None
    report = None
    try:
        # The validated copies of the inputs, the graph over them and the index of the
        # database: refused before the build allocates anything when those pass the budget.
        watch.hold('inputs', _inputs_bytes(problem) + GridGraph.footprint(problem))
        watch.hold('index', 8 * (problem.shape[0] * problem.shape[1] + 1))
        watch.check(len(problem.goals))
        graph = _graph_of(problem, previous)
        if max_bytes is not None:
            watch.estimator = LabelEstimate(graph, engine.reachable)
        if previous is not None:
            outcome = incremental.attempt(previous._previous(), problem, graph, watch,
                                          engine, epsilon)
            if outcome.offsets is not None:
                if progress is not None:
                    progress(outcome.columns.shape[1])
                return ParetoDatabase(problem, outcome.offsets, outcome.columns, method=method,
                                      build_seconds=time.perf_counter() - t0,
                                      kernel=engine.name, successors=outcome.successors,
                                      repair=outcome.report, build_bytes=watch.peak,
                                      graph=graph)
            report = outcome.report
        if epsilon > 0 and approx.thins(problem.num_objectives, epsilon):
            store = approx.build(graph, watch, epsilon, engine.name)
            if progress is not None:
                progress(int(store.visible.sum()))
            return ParetoDatabase(problem, store.offsets, store.columns, method=method,
                                  build_seconds=time.perf_counter() - t0, kernel=engine.name,
                                  epsilon=epsilon, visible=store.visible, moves=store.moves,
                                  repair=report, build_bytes=watch.peak)
        if method == 'label_setting':
            offsets, columns, successors = engine.build(graph, watch, threads=int(threads))
        else:
            offsets, columns = iterative(graph, watch)
            successors = engine.successors(offsets, columns, graph)
    except DatabaseTooLarge as exc:
        # Without its traceback, which holds the frames of the build and their arrays:
        # the probes and the caller get that memory back.
        refused = exc.with_traceback(None)
        refused.__context__ = None
    else:
        refused = None
    finally:
        # A build's test of reached cells holds its arrays (and may hold the watch).
        watch.reached = None
        give_back()
    if refused is not None:
        error = refused
        if graph is not None:
            error = _with_epsilon_hint(refused, epsilon, graph, watch, engine)
        # The traceback holds this frame: not the build's inputs and graph, and not the
        # error itself (a cycle that only the garbage collector would free).
        del graph, watch, problem, refused
        give_back()
        try:
            raise error from None
        finally:
            del error
    if progress is not None:
        progress(columns.shape[1])
    return ParetoDatabase(problem, offsets, columns, method=method,
                          build_seconds=time.perf_counter() - t0, kernel=engine.name,
                          build_bytes=watch.peak, epsilon=epsilon, successors=successors,
                          repair=report, graph=graph)


def _graph_of(problem, previous):
    """Return the graph of ``problem``: with ``previous``'s flat index table when it fits."""
    graph = GridGraph(problem)
    old = previous._graph if previous is not None else None
    # The table depends on the shape only, and nothing writes it: a costmap update shares it.
    if old is not None and old._flat_of_padded is not None \
            and (old.height, old.width) == (graph.height, graph.width):
        graph._flat_of_padded = old._flat_of_padded
    return graph


def _inputs_bytes(problem):
    """Return the bytes of the validated copies of a problem's arrays."""
    return problem.free.nbytes + problem.costs.nbytes + problem.goals.nbytes


def _with_epsilon_hint(exc, epsilon, graph, watch, engine):
    """Return ``exc`` (a refused build) with the least probed epsilon whose build fits."""
    # The probes together sweep at most about as many exact labels as the refused build
    # settled (or approx.PROBE_WORK): the hint costs about what the refusal did.
    work = [max(int(exc.labels or 0), approx.PROBE_WORK)]

    def fits(eps):
        if not approx.thins(graph.cost.shape[0] + 1, eps):
            return False, None, None, None   # its database would be the exact one, refused
        # Refused as soon as its estimate passes the budget (not twice over, as a build
        # the caller keeps: a probe refused too early only makes the hint larger).
        probe = Watch(watch.max_labels, watch.cancel, None, max_bytes=watch.max_bytes,
                      estimator=watch.estimator, early_factor=1.0, max_work=work[0])
        for what in ('inputs', 'index'):
            probe.hold(what, watch.held[what])
        try:
            return True, int(approx.build(graph, probe, eps, engine.name).visible.sum()), \
                probe.peak, None
        except ProbeStopped as stopped:
            return True, stopped.labels, stopped.peak, stopped.share
        except DatabaseTooLarge as exc:
            return False, None, exc.estimated_bytes, None
        except MemoryError:
            return False, None, None, None
        finally:
            work[0] = max(0, work[0] - probe.work)
            probe.reached = None
            give_back()

    try:
        hint = approx.suggest_epsilon(fits, epsilon)
    except BuildCancelled:
        raise
    except Exception:  # the hint is a courtesy: a probe that fails never hides the refusal
        hint = ''
    return DatabaseTooLarge(str(exc) + hint, labels=exc.labels,
                            max_labels=exc.max_labels, max_bytes=exc.max_bytes,
                            estimated_bytes=exc.estimated_bytes,
                            estimated_labels=exc.estimated_labels)


class ParetoDatabase:
    """
    Pareto sets of the paths from every free cell to a goal set.

    Built by :func:`build_database` or read by :meth:`load`.  Labels are
    stored by cell (CSR): ``offsets`` delimits the labels of each flat cell
    ``row * W + col`` in ``columns`` (one row per objective), sorted
    lexicographically; int32 is used whenever every value fits.

    A database never changes once built and keeps no state between queries:
    any number of threads may query it at once.

    An exact database also stores, per label, its successor hint (the moves
    to its successors, :mod:`cellmap_planner.engine.successors`), which the
    queries follow.  An approximate database (``epsilon > 0``) stores, per
    label, whether it is *visible* (a vector of the cell's answer) or
    *support* (an element on the route of a visible one), and the first
    move of its route.
    """

    def __init__(self, problem, offsets, columns, *, method, build_seconds, kernel='auto',
                 epsilon=0.0, visible=None, moves=None, build_bytes=None, successors=None,
                 repair=None, graph=None):
        self._problem = problem
        self._engine = get_engine(kernel)
        self._epsilon = float(epsilon)
        if moves is None and successors is None:
            successors = self._engine.successors(
                offsets, columns, graph if graph is not None else GridGraph(problem))
        # The labels and their queries (exact or approximate: engine.stores).
        self._labels = make_store(offsets, columns, self._engine, epsilon=self._epsilon,
                                  visible=visible, moves=moves, successors=successors)
        self.method = method
        #: Wall-clock seconds the build took.
        self.build_seconds = float(build_seconds)
        #: The peak memory of the build as its memory model counted it [bytes]: the
        #: least ``max_bytes`` that builds it again (None for a database read from a file).
        self.build_bytes = None if build_bytes is None else int(build_bytes)
        # The padded graph of the queries (the build's own, when it hands it over).
        self._graph = graph
        self._graph_lock = threading.Lock()
        self._fingerprint = None
        self._repair = repair

    # -- description -------------------------------------------------------------------

    @property
    def kernel(self):
        """Return the engine of the queries: ``'numba'`` or ``'numpy'``."""
        return self._engine.name

    @property
    def epsilon(self):
        """Return the approximation factor: 0.0 for an exact database."""
        return self._epsilon

    @property
    def exact(self):
        """Return True for an exact database (``epsilon == 0``)."""
        return self._epsilon == 0

    @property
    def visible(self):
        """Return, per stored label, whether it is visible: bool (n,) (all True when exact)."""
        return _read_only(self._labels.visible)

    @property
    def moves(self):
        """Return the first move of each stored label's route (approximate databases), or None."""
        return _read_only(self._labels.moves)

    @property
    def successors(self):
        """
        Return the successor hint of each stored label: uint8 (n,), or None when approximate.

        Bit ``d`` is set when the neighbour through ``MOTIONS[d]`` stores the
        label's successor (:mod:`cellmap_planner.engine.successors`).  A
        database with ``epsilon > 0`` whose labels are the exact ones (an
        epsilon too small to pay) has them too.
        """
        return _read_only(self._labels.successors)

    @property
    def repair(self):
        """
        Return how a build with ``previous=`` got this database, or None (no ``previous``).

        A :class:`~cellmap_planner.engine.repair.RepairReport`: repaired
        (``repaired``, ``reason``, labels settled, added and removed) or built
        from scratch and why.
        """
        return self._repair

    @property
    def repaired_from(self):
        """Return the fingerprint of the database this one was repaired from, or None."""
        return self._repair.previous if self._repair is not None and self._repair.repaired \
            else None

    def _previous(self):
        """Return what a repair reads of this database."""
        return incremental.Previous(self._problem, self._labels.offsets, self._labels.columns,
                                    self._labels.successors, self._epsilon, self.fingerprint)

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
        """Return the number of stored objective vectors, all cells together (visible ones)."""
        return self._labels.num_labels

    @property
    def num_support(self):
        """Return the number of support labels of an approximate database (0 when exact)."""
        return int(self._labels.columns.shape[1]) - self.num_labels

    @property
    def nbytes(self):
        """Return the memory the labels, their index and their per-label arrays take [bytes]."""
        return self._labels.nbytes

    @property
    def offsets(self):
        """Return the CSR index: int64 (H * W + 1,), labels of flat cell i at offsets[i:i+2]."""
        return _read_only(self._labels.offsets)

    @property
    def columns(self):
        """Return every stored label: (1 + K, n) int32 or int64, one row per objective."""
        return _read_only(self._labels.columns)

    def same_labels(self, other):
        """
        Return True when ``other`` stores the same labels for the same inputs.

        Same fingerprint, same CSR index, the same label values in the same
        storage dtype and the same per-label arrays (successor hints, or
        visibility and moves): the identity every kernel and method must reach.
        """
        return (isinstance(other, ParetoDatabase) and self.fingerprint == other.fingerprint
                and self.epsilon == other.epsilon and self._labels.same(other._labels))

    @property
    def fingerprint(self):
        """Return the hex digest of map, costs, goals, step lengths (and epsilon if not 0)."""
        if self._fingerprint is None:
            self._fingerprint = self._problem.fingerprint(self._epsilon)
        return self._fingerprint

    def __repr__(self):
        h, w = self.shape
        kind = '' if self.exact else f', epsilon {self._epsilon:g}'
        return (f'<ParetoDatabase {h}x{w}, {self.num_objectives} objectives, '
                f'{len(self._problem.goals)} goal cells, {self.num_labels} labels{kind}>')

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
        return self._labels.labels(flat[0])

    def front(self, start):
        """Return the Pareto front from ``start``: int64 (m, 1 + K), rows ascending."""
        return self._labels.front(self._start_cells(start))

    def path_counts(self, start):
        """
        Return the exact number of Pareto-optimal paths behind each front row.

        Raises
        ------
        CountsUnavailable
            On an approximate database (``epsilon > 0``).

        """
        return self._labels.path_counts(self._get_graph(), self._start_cells(start),
                                        self._epsilon)

    def routes(self, start):
        """Return one route per front row: int64 arrays (L, 2) of ``(row, col)``."""
        return self._labels.answer(self._get_graph(), self._start_cells(start),
                                   routes=True).routes

    def coverage(self, start):
        """
        Return the cells of all Pareto-optimal paths from ``start``: bool (H, W).

        On an approximate database: the cells of the routes of the front.
        """
        return self._labels.answer(self._get_graph(), self._start_cells(start),
                                   coverage=True).coverage

    def query(self, start, *, counts=True, coverage=True):
        """
        Return front, path counts, routes and coverage of ``start`` as a ParetoQuery.

        ``counts=False`` and ``coverage=False`` leave those out (None): the front
        and one route per row alone (what ``get_plan`` needs) skip the walk of
        every optimal path.
        """
        starts = self._start_cells(start)
        cells = np.stack(np.divmod(starts, self.shape[1]), axis=1)
        found = self._labels.answer(self._get_graph(), starts, counts=counts, routes=True,
                                    coverage=coverage)
        got = None if found.counts is None else tuple(found.counts)
        result = ParetoQuery(cells, found.front, got, tuple(found.routes), found.coverage)
        for array in (result.start, result.front) + result.routes:
            array.setflags(write=False)
        if result.coverage is not None:
            result.coverage.setflags(write=False)
        return result

    def alternatives(self, start, max_routes=5, max_share=0.5, corridor=3, *, counts=True,
                     coverage=False):
        """
        Return at most ``max_routes`` Pareto-optimal routes that go different ways.

        Each route's vector is on the front; any two chosen routes share at
        most ``max_share`` spatially: the larger of the fractions of either
        route's cells within ``corridor`` cells (Chebyshev distance) of the
        other route.  The shortest route always comes first, then the
        extremes (the cheapest in each cost) and the routes most different
        from those chosen, until ``max_routes`` or no further front route
        qualifies (:mod:`cellmap_planner.alternatives` states the rule).
        ``counts=False`` skips the exact counts of the chosen rows;
        ``coverage=True`` adds the whole Pareto set's cells (one walk of the
        optimal paths gives both).  On an approximate database it chooses
        among its stored routes (counts None, coverage: their cells).

        Returns
        -------
        ParetoAlternatives

        Raises
        ------
        InvalidParameter
            For a ``max_routes`` below 1, a ``max_share`` outside [0, 1] or a
            negative ``corridor`` (and bad starts as :meth:`query`).

        """
        max_routes, max_share, corridor = validate_alternatives(max_routes, max_share, corridor)
        starts = self._start_cells(start)
        cells = np.stack(np.divmod(starts, self.shape[1]), axis=1)
        # With coverage, one walk of the DAG gives the counts of every row too.
        found = self._labels.answer(self._get_graph(), starts, counts=coverage and counts,
                                    routes=True, coverage=coverage)
        front, routes, cover, every = found.front, found.routes, found.coverage, found.counts
        choice = choose_alternatives(front, routes, self.shape, max_routes, max_share,
                                     corridor)
        rows = choice.rows
        got = None
        if counts:
            if every is None:
                every = self._labels.row_counts(self._get_graph(), starts, rows)
                got = None if every is None else tuple(every)
            else:
                got = tuple(every[r] for r in rows.tolist())
        result = ParetoAlternatives(cells, front[rows], got,
                                    tuple(routes[r] for r in rows.tolist()), rows,
                                    choice.shares, len(front), choice.order, cover)
        for array in (result.start, result.front, result.rows, result.shares) + result.routes:
            array.setflags(write=False)
        if cover is not None:
            cover.setflags(write=False)
        return result

    def _start_cells(self, start):
        return as_cells(start, self._problem.free, 'start')

    def _get_graph(self):
        with self._graph_lock:
            if self._graph is None:
                self._graph = GridGraph(self._problem)
            return self._graph

    # -- persistence -------------------------------------------------------------------

    def save(self, path):
        """
        Write the database to ``path`` (a numpy ``.npz`` archive, written atomically).

        The file holds the map, costs, goals and parameters with their
        fingerprint, and a digest of its arrays (see :mod:`cellmap_planner.store.storage`).
        """
        extra = self._labels.file_arrays()
        if not self.exact:
            extra['epsilon'] = self._epsilon
        storage.write_database(path, self._problem, self._labels.offsets, self._labels.columns,
                               method=self.method, build_seconds=self.build_seconds, **extra)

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
        engine = get_engine(kernel)
        stored = storage.read_database(path, fingerprint)
        return cls(stored.problem, stored.offsets, stored.columns, method=stored.method,
                   build_seconds=stored.build_seconds, kernel=engine.name,
                   epsilon=stored.epsilon, visible=stored.visible, moves=stored.moves,
                   successors=stored.successors)


def _read_only(array):
    """Return a read-only view of ``array`` (None stays None)."""
    if array is None:
        return None
    view = array.view()
    view.setflags(write=False)
    return view
