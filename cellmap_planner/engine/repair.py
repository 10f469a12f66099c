"""
Exact incremental repair of a Pareto database after its costs or obstacles changed.

``build_database(free, costs, goals, previous=db)`` computes the database of
the new inputs from ``db`` (same map size, goal set and step lengths),
settling again only the labels that the changed cells reach; the result is
identical to a fresh build, array for array.  This module decides whether to
repair (:func:`attempt`, the rule below) and drives the numba kernel
(:mod:`._numba_repair`); the numpy kernel has no repair and builds from
scratch.

The fixed point
---------------
For a cell ``n`` that may receive labels (free, not a goal) the database
holds ``L(n) = ND( U_d L(n - off_d) + (s_d, c(n)) )``, the non-dominated
extensions of its neighbours' labels by one move (step ``s_d``, the cost
``c(n)`` of ``n``); a goal holds ``{(0, c(g))}``, an obstacle nothing
(the paper's ``B_k`` at its fixed point).  Write ``L(n)|f`` for the labels of
``n`` with path length ``f`` (one at most with two objectives).  Since every
step is positive, the layered form is well founded:

    (L) ``L(n)|f = R(c(n), S(n, f), L(m_d)|(f - s_d) for the 8 moves d)``

where ``S(n, f)``, the state, is the least cost component of ``L(n)|<f``
(``R`` keeps the least candidate ``v + c(n)`` when it is below the state).
With three or more objectives ``L(n)|f`` is a run of labels and the state
the truncated front of ``L(n)|<f`` (the least cost vectors; ``R`` keeps the
candidates no vector of it, nor a lesser candidate, weakly dominates): the
same argument holds with sets (the multi-objective kernel keeps the fronts
sorted, so that two are compared in one pass).
The old and the new database are the fixed points of (L) for the old and
the new inputs.

The repair
----------
It walks the f1 values upwards (multiples of the gcd of the step lengths).
At each one it settles the labels of the *active* cells only: the cells
whose inputs changed (the seeds, active for good), and a receiving cell ``n``
from the f1 at which a neighbour ``m`` has a *diff* at ``f - s`` (its new
label there differs from its old one: added, removed or another value).  An
active cell leaves once its state is the old one again.  A cell is
*watched* while it or a neighbour is active: its cursor passes its old
labels layer by layer, a check for an active cell, a *source* for its
active neighbours otherwise; the settled labels of active cells are sources
too.  A cell activated at ``f`` is handed the labels its neighbours hold in
``[f - s, f)`` (their *window*: old labels, replaced by their diffs) unless
they were watched all that time.

Proof sketch (why the repaired sets are those of the new inputs).  By
induction on ``f``, with the invariant (I): after the layer of ``f`` the
labels the repair holds for every cell at every ``f' <= f`` (its old labels
with its diffs applied) are the new database's.

* An inactive cell's labels at ``f`` are its old ones.  It is not a seed,
  so ``c(n)`` is unchanged; its state is the old one (it left with the old
  state, or never was active, and since then its labels were the old ones);
  and no neighbour has a diff at ``f - s_d``, or step A would have activated
  it at ``f``.  All arguments of (L) are the old ones, hence so is the result.
* An active cell gets every candidate of (L): each neighbour's new labels
  at ``f - s_d``.  The cell was activated at some ``f_a <= f`` and watches
  its neighbours from then on (a neighbour stops only when no neighbour of
  it is active); a watched neighbour's labels are sources of their layer
  (settled values if it is active, else its old labels, which are its new
  ones by the first point); those in ``[f_a - s_d, f_a)`` came with its
  window, by (I).  Labels offered twice do not change a minimum.  Its state
  is exact: the old one at activation (its labels below ``f_a`` are old
  ones), then updated by the labels it settles.  So it settles exactly
  ``R`` of the new inputs, and a difference from its old label is a diff.
* Leaving is safe by the first point: a cell whose state is the old one and
  that no diff reaches settles its old labels; a diff reactivates it.

The walk ends when no active cell is left and no diff lies within one
longest step behind (nothing can be activated again), or when nothing is
pending.  The new CSR is the old one with every diff applied, cell by cell
in f1 order (the order a build stores them in), in the storage dtype of the
same rule (int32 whenever the largest value fits).  Its successor hints
(:mod:`.successors`) are a function of the label sets and the inputs in
which a cell's hints read only its own labels and cost and its eight
neighbours' labels and obstacle state: the cells whose labels or inputs
changed and their neighbours get theirs from the engine's ``successors``,
every other cell keeps its labels and so its hints (copied in blocks).
Tests compare every repaired database, hints included, with a fresh build
(``test/unit/test_repair.py``).

The rule: repair or build from scratch
--------------------------------------
A full build, by itself, when: the previous database is approximate or an
approximate one is asked for; the map size, goal set, step lengths or the
number of cost layers differ; the kernel is numpy (or numba is missing);
the step lengths are more than
``MAX_WINDOW`` f1 values apart or the old path lengths span more than
``MAX_F1_VALUES`` of them (the layer tables); the cost of every goal cell
changed (every label changes); more than ``MAX_CHANGED_FRACTION`` (20 %) of
the free cells changed; or the repair gives up: its work (cells activated,
cursor steps, labels settled; with three or more objectives the
candidates and labels handled, ``MULTI_WORK_UNIT`` (4) of them a unit)
passes ``MAX_WORK_PER_LABEL`` (0.6) units per label of the previous
database.  Measured here (Nav2-like warehouses, 1000 x
1000) a repair costs 1.3 to 1.6 times ``work / labels`` of a one-thread
build (0.3 to 0.5 of a build at 0.3 units per label, 0.6 to 1.0 at 0.55),
so a repair that would cost more than a build is given up at about 0.8 to
0.95 of one, and such a change costs about 1.9 builds in all; with three
objectives (a 200 x 200 warehouse, its inflation and a smooth layer) 0.3 to
0.35 times the units per label.  Unchanged
inputs give a database that shares the previous labels (a database never
changes).  :class:`RepairReport` says which path was taken and why
(``ParetoDatabase.repair``).

Where the repair loses: changes that reach most labels.  With three or more
objectives the label sets are large and even a 0.5 m box changes a third of
the labels of a warehouse: there the repair costs about a build (0.3 to 1.7
of one measured), and the rule builds from scratch from about 0.8 on.  A
change at or next to the goal (every label of the map depends on the goal's
cost), an obstacle that closes the aisle most routes take, a costmap shifted
as a whole (a new localisation) all cost as much as a build or more, and are
built from scratch once the rule sees it.

Its floor is writing the new database whole: the cells without diffs are
copied in blocks (numpy's memcpy for blocks of ``_LONG_COPY`` labels or
more), 9 bytes a label with their hints.  Measured here: 0.03 to 0.05 s of
CPU for the 18.8 M labels of the 1000 x 1000 warehouse, 0.2 s or more for
the 127 M of the 2000 x 2000 one, most of a small change's repair.  Sharing
the unchanged cells' storage with the previous database would remove it; it
needs queries that read a cell's labels through start and end indices
instead of the CSR (not done).

It runs on one thread.  Memory: besides the new database, one row per
padded cell (64 bytes, 128 with three or more objectives) whose pages only
the cells the repair reaches touch (zero-filled lazily), the diffs (two
objectives: 33 bytes per label added or removed during the walk, 17 more
while the new database is written), the sources of the last longest step of
layers, and a cursor (24 bytes) per watched cell; the previous database is
only read (the kernel gets read-only views of it).  Measured on the 1000 x
1000 warehouse, the peak above the previous database: 144 MB for a box
(the new database: 151 MB), 211 MB for a change of 29 % of the labels (a
fresh build: 170 to 177 MB).
"""

from dataclasses import dataclass
import math
import time

import numpy as np

from .common import working_dtype
try:
    from . import _numba_repair as _r
    from . import _numba_repair_multi as _rm
except Exception as exc:  # numba missing, or broken in this environment
    _r = _rm = None
    IMPORT_ERROR = f'{type(exc).__name__}: {exc}'
else:
    IMPORT_ERROR = None

__all__ = ['Outcome', 'Previous', 'RepairReport', 'attempt', 'changed_cells', 'warmup']

#: Units of work (cells activated, cursor steps, labels settled) between two polls.
_PAUSE_WORK = 1 << 18
_INT32_MAX = int(np.iinfo(np.int32).max)
#: Blocks of at least this many unchanged labels are copied with numpy, not in the kernels.
_LONG_COPY = 1 << 15
#: Above this fraction of the free cells changed, a full build is made without trying.
MAX_CHANGED_FRACTION = 0.2
#: The repair gives up once its work passes this many units per label of the previous
#: database (about 0.8 of a one-thread build's time here, see the rule).
MAX_WORK_PER_LABEL = 0.6
#: Units of work of the multi-objective kernel (candidates and labels handled) per unit of
#: the two-objective kernel's: it costs about the same time here.
MULTI_WORK_UNIT = 4
#: The largest number of distinct f1 values (``max f1 / gcd(straight, diagonal)``) and of
#: f1 values within one longest step that the repair's layer tables take.
MAX_F1_VALUES = 1 << 26
MAX_WINDOW = 1 << 10


class Abandoned(Exception):
    """The repair stopped because it would cost more than a full build (see the rule)."""


@dataclass(frozen=True)
class RepairReport:
    """
    How a database built with ``previous=`` was obtained.

    Attributes
    ----------
    repaired : bool
        True when it was computed from the previous database (repaired, or
        its labels shared when nothing changed), False when it was built
        from scratch (``reason`` says why).
    reason : str
        ``'repaired'``, ``'unchanged'`` (the inputs are the previous ones:
        the new database shares its labels), or why a full build was made.
    previous : str
        The fingerprint of the previous database.
    changed_cells : int
        Cells whose obstacle state or cost (any layer) differs from the previous inputs.
    labels_settled : int
        Labels the repair computed again (each cell and f1 it settled).
    labels_added, labels_removed : int
        Labels of the new database that the previous one does not hold, and the reverse.
    cells_changed : int
        Cells whose label set differs from the previous database's.
    hint_cells : int
        Cells whose successor hints were computed again (those whose labels
        or inputs changed, and their neighbours); the others keep theirs.
    work : int
        Units of work of the repair (cells activated, cursor steps, labels
        settled), the measure the rule bounds.
    seconds : float
        Wall-clock time of the repair, or of the attempt before a full build.
    cpu_seconds : float
        CPU time of the calling thread over the same (the repair runs in it).

    """

    repaired: bool
    reason: str
    previous: str
    changed_cells: int = 0
    labels_settled: int = 0
    labels_added: int = 0
    labels_removed: int = 0
    cells_changed: int = 0
    hint_cells: int = 0
    work: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0


@dataclass(frozen=True, eq=False)
class Previous:
    """What the repair reads of the previous database (never written)."""

    problem: object
    offsets: np.ndarray
    columns: np.ndarray
    successors: np.ndarray
    epsilon: float
    fingerprint: str


@dataclass(frozen=True, eq=False)
class Outcome:
    """The repaired CSR and its successor hints (None: build from scratch), and the report."""

    offsets: np.ndarray
    columns: np.ndarray
    successors: np.ndarray
    report: RepairReport


def changed_cells(old, new):
    """Return the flat indices of the cells whose obstacle state or cost differs."""
    mask = (old.free != new.free) | (old.costs != new.costs).any(axis=0)
    return np.flatnonzero(mask)


def _full_build_reason(previous, problem, kernel, epsilon):
    """Return why ``previous`` cannot be repaired into the database of ``problem``, or None."""
    old = previous.problem
    if epsilon > 0 or previous.epsilon > 0:
        return 'approximate databases (epsilon > 0) are built from scratch'
    if old.shape != problem.shape:
        return f'the map changed size ({old.shape[0]} x {old.shape[1]} -> ' \
               f'{problem.shape[0]} x {problem.shape[1]})'
    if not np.array_equal(old.goals, problem.goals):
        return 'the goal set changed'
    if (old.straight, old.diagonal) != (problem.straight, problem.diagonal):
        return 'the step lengths changed'
    if old.costs.shape[0] != problem.costs.shape[0]:
        return 'the number of cost layers changed'
    if kernel != 'numba' or _r is None:
        return 'the repair needs the numba kernels' + (f' ({IMPORT_ERROR})' if _r is None
                                                       else " (kernel='numpy')")
    g = math.gcd(problem.straight, problem.diagonal)
    if max(problem.straight, problem.diagonal) // g > MAX_WINDOW:
        return "the step lengths are too far apart for the repair's layer tables"
    return None


def attempt(previous, problem, graph, watch, engine, epsilon=0.0):
    """
    Return the :class:`Outcome` of repairing ``previous`` into the database of ``problem``.

    ``graph`` is the padded view of ``problem``, ``watch`` the build's
    limits; ``engine`` the database's :class:`~.interface.Engine` (its
    ``successors`` computes the hints of the cells the repair touched).  The
    outcome's arrays are None when the rule asks for a full build (its
    report says why).
    """
    t0, c0 = time.perf_counter(), time.thread_time()

    def times():
        return {'seconds': time.perf_counter() - t0, 'cpu_seconds': time.thread_time() - c0}

    def full(reason, **counts):
        return Outcome(None, None, None, RepairReport(False, reason, previous.fingerprint,
                                                      **times(), **counts))

    reason = _full_build_reason(previous, problem, engine.name, epsilon)
    if reason is not None:
        return full(reason)
    changed = changed_cells(previous.problem, problem)
    if len(changed) == 0:
        # The same inputs: the same labels (a database never changes, so they are shared).
        watch.label_bytes = previous.columns.shape[0] * previous.columns.dtype.itemsize + 1
        watch.check(previous.columns.shape[1])
        return Outcome(previous.offsets, previous.columns, previous.successors, RepairReport(
            True, 'unchanged', previous.fingerprint, **times()))
    free = max(1, int(problem.free.sum()))
    goal_changed = np.isin(problem.goals, changed)
    if goal_changed.all() and MAX_WORK_PER_LABEL < 1:
        # Every path ends at a goal whose cost changed: every label changes.
        return full('the cost of every goal cell changed: every label changes',
                    changed_cells=len(changed))
    if len(changed) > MAX_CHANGED_FRACTION * free:
        return full(f'{len(changed)} cells changed, more than {MAX_CHANGED_FRACTION:.0%} of '
                    f'the {free} free cells', changed_cells=len(changed))
    f1_top = int(_r.top_f1(previous.offsets, previous.columns))
    if f1_top // math.gcd(problem.straight, problem.diagonal) > MAX_F1_VALUES:
        return full("the previous database's path lengths span too many values for the "
                    "repair's layer tables", changed_cells=len(changed))
    budget = MAX_WORK_PER_LABEL * previous.columns.shape[1] + 1024
    budget = None if math.isinf(budget) else int(budget)
    run = _repair_bi if problem.costs.shape[0] == 1 else _repair_multi
    try:
        offsets, columns, stats, touched = run(previous.offsets, previous.columns, graph,
                                               changed, watch, budget, f1_top)
    except Abandoned as exc:
        return full(f'the repair gave up after {exc.args[0]} units of work (more than '
                    f'{MAX_WORK_PER_LABEL:g} per label of the previous database): the change '
                    'reaches too many labels', changed_cells=len(changed), work=exc.args[0])
    successors, hint_cells = _hints(previous.offsets, previous.successors, offsets, columns,
                                    graph, touched, changed, engine.successors)
    keep = ('labels_settled', 'labels_added', 'labels_removed', 'cells_changed', 'work')
    return Outcome(offsets, columns, successors, RepairReport(
        True, 'repaired', previous.fingerprint, changed_cells=len(changed),
        hint_cells=hint_cells, **times(), **{k: stats[k] for k in keep}))


def _hints(oo, old, offsets, columns, graph, touched, changed, successors):
    """
    Return the successor hints of the repaired database and how many cells got new ones.

    The hints of a cell depend only on its labels and cost and on the labels
    and obstacle state of its eight neighbours
    (:mod:`~cellmap_planner.engine.successors`): the cells whose labels
    (``touched``, sorted) or inputs (``changed``) differ, and their
    neighbours, get theirs from ``successors`` (the engine's one function);
    every other cell keeps its labels, and so its hints, copied in blocks.
    """
    new = np.empty(columns.shape[1], dtype=np.uint8)
    old = _read_only(old).reshape(1, -1)
    runs = _runs(old)
    _r.carry_hints(oo, old, offsets, new.reshape(1, -1), touched, runs)
    _copy_runs(old, new.reshape(1, -1), runs)
    cells = _with_neighbours(graph, np.union1d(touched, changed))
    successors(offsets, columns, graph, cells, new)
    return new, len(cells)


def _with_neighbours(graph, cells):
    """Return the flat ``cells`` and their eight neighbours on the map, sorted, unique."""
    h, w = graph.height, graph.width
    rows, cols = np.divmod(np.asarray(cells, dtype=np.int64), w)
    # A mark per cell of the map (a scan of H * W bytes) rather than sorting nine times
    # the cells: a change reaching 10 % of a 1000 x 1000 map took 40 ms to sort.
    mark = np.zeros((h, w), dtype=bool)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            r, c = rows + dr, cols + dc
            inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
            mark[r[inside], c[inside]] = True
    return np.flatnonzero(mark)


@dataclass(eq=False)
class _Walk:
    """What both kernels' walks start from: the motion table by step length, seeds, state."""

    g: int                  # gcd of the step lengths: f1 = index * g
    qstep: np.ndarray       # the distinct step lengths, and the one of each move
    qof: np.ndarray
    off: np.ndarray         # padded offset and length of each move
    step: np.ndarray
    wmax: int               # f1 indices within one longest step
    seeds: np.ndarray       # padded cells whose inputs changed
    f_cells: int            # f1 indices of the layer tables at first
    ehead: np.ndarray       # per f1 index of an old label: the cursor steps due there
    ecnt: np.ndarray
    st: np.ndarray          # the kernel's state vector


def _walk(graph, changed, f1_top):
    g = math.gcd(graph.straight, graph.diagonal)
    qstep = np.unique(graph.step).astype(np.int64)
    wmax = int(qstep[-1]) // g
    st = np.zeros(_r.STATE_SLOTS, dtype=np.int64)
    st[[_r.EV_FREE, _r.DN_FREE, _r.LAST_IDX]] = -1
    seeds = graph.to_padded(changed)
    st[_r.NSEED] = len(seeds)
    return _Walk(g, qstep, np.searchsorted(qstep, graph.step).astype(np.int64),
                 graph.offset.astype(np.int64), graph.step.astype(np.int64), wmax, seeds,
                 f1_top // g + wmax + 2, np.full(f1_top // g + 1, -1, dtype=np.int64),
                 np.zeros(f1_top // g + 1, dtype=np.int64), st)


def _poll(watch, st, labels, max_work, unit=1):
    """Between two slices: the limits (labels as estimated now), then the rule's work bound."""
    watch.check(labels + int(st[_r.ADDED]) - int(st[_r.REMOVED]))
    if max_work is not None and st[_r.WORK] > max_work * unit:
        raise Abandoned(int(st[_r.WORK]) // unit)


def _storage(oc, st):
    """Return the dtype the new labels take: int32 unless an old or a new value needs int64."""
    return np.int64 if oc.dtype == np.int64 or int(st[_r.TOP]) > _INT32_MAX else np.int32


def _grouped(graph, dif_cell, ndif, cells):
    """Return ``(cells, start, slot)`` of the diffs (:func:`._numba_repair.group_by_cell`)."""
    dflat = graph.flat_of_padded[dif_cell[:ndif]].astype(np.int64)
    return _r.group_by_cell(dflat, ndif, np.zeros(cells, dtype=np.int64))


def _columns(watch, nobj, n, dtype):
    """Return the new database's label store (refused first when it passes the limits)."""
    watch.label_bytes = nobj * np.dtype(dtype).itemsize + 1     # and its successor hint
    watch.check(n)
    return np.empty((nobj, n), dtype=dtype)


def _narrowed(columns):
    """Return ``columns`` as int32 when its values all fit (an int64 previous may narrow)."""
    if columns.dtype == np.int64 and columns.size and int(columns.max()) <= _INT32_MAX:
        return columns.astype(np.int32)
    return columns


def _repair_bi(oo, oc, graph, changed, watch, max_work, f1_top):
    """Return ``(offsets, columns, stats)``: the two-objective database repaired."""
    # Read-only views: a kernel that wrote into the previous database would not compile.
    oo, oc = _read_only(oo), _read_only(oc)
    w = _walk(graph, changed, f1_top)
    st = w.st
    cost = graph.cost[0]
    # A goal among the seeds settles its new cost.
    seed_g2 = np.where(graph.is_goal[w.seeds], cost[w.seeds], _r.INF).astype(np.int64)
    ci = _zeros_rows(graph.size, 8)
    buf = {
        'lay_of': np.full(w.f_cells + 64, -1, dtype=np.int64),
        'lay_f1': np.zeros(1024, dtype=np.int64),
        'lay_src': np.zeros(1024, dtype=np.int64),
        'lay_dif': np.zeros(1024, dtype=np.int64),
        'src': np.empty((1 << 14, 2), dtype=np.int64),
        'dif_cell': np.empty(1 << 14, dtype=np.int64),
        'dif_f1': np.empty(1 << 14, dtype=np.int64),
        'dif_new': np.empty(1 << 14, dtype=np.int64),
        'dif_oldp': np.empty(1 << 14, dtype=np.bool_),
        'dif_prev': np.empty(1 << 14, dtype=np.int64),
        'ev': np.empty((1 << 14, 3), dtype=np.int64),
        'dhead': np.full(w.f_cells + 64, -1, dtype=np.int64),
        'dn': np.empty((1 << 12, 3), dtype=np.int64),
        'alist': np.empty(max(1024, len(w.seeds)), dtype=np.int64),
        'touched': np.empty(1024, dtype=np.int64),
    }
    b = buf
    while True:
        code = _r.bi_repair(st, w.g, w.qstep, w.qof, w.off, w.step, cost, graph.receives,
                            graph.flat_of_padded, oo, oc, ci, w.seeds, seed_g2, b['lay_of'],
                            b['lay_f1'], b['lay_src'], b['lay_dif'], b['src'], b['dif_cell'],
                            b['dif_f1'], b['dif_new'], b['dif_oldp'], b['dif_prev'], w.ehead,
                            w.ecnt, b['ev'], b['dhead'], b['dn'], b['alist'], b['touched'],
                            _PAUSE_WORK)
        if code == _r.GROW:
            _grow(st, buf)
            continue
        _poll(watch, st, oc.shape[1], max_work)
        if code == _r.DONE:
            break
    del ci
    ndif = int(st[_r.NDIF])
    stats = _stats(st)
    dtype = _storage(oc, st)
    cells, start, slot = _grouped(graph, buf['dif_cell'], ndif, len(oo) - 1)
    new = buf['dif_new'][:ndif]
    f1, grouped = np.empty(ndif, dtype=dtype), np.empty(ndif, dtype=dtype)
    f1[slot] = buf['dif_f1'][:ndif]
    grouped[slot] = new
    gain = np.empty(ndif, dtype=np.int8)
    gain[slot] = (new != _r.NONE).astype(np.int8) - buf['dif_oldp'][:ndif]
    buf.clear()
    offsets = _r.shifted_offsets(oo, cells, start, gain)
    del gain, slot
    stats['cells_changed'] = len(cells)
    columns = _columns(watch, 2, int(offsets[-1]), dtype)
    runs = _runs(oc)
    _r.fill(oo, oc, offsets, columns, cells, start, f1, grouped, runs)
    _copy_runs(oc, columns, runs)
    return offsets, _narrowed(columns), stats, cells


def _stats(st):
    return {'labels_settled': int(st[_r.SETTLED]), 'labels_added': int(st[_r.ADDED]),
            'labels_removed': int(st[_r.REMOVED]), 'work': int(st[_r.WORK]),
            'activations': int(st[_r.N_ACT]), 'cursor_steps': int(st[_r.N_STEP]),
            'deferred': int(st[_r.N_DEFER]), 'windows': int(st[_r.N_WINDOW])}


def _repair_multi(oo, oc, graph, changed, watch, max_work, f1_top):
    """Return ``(offsets, columns, stats)``: a database of three or more objectives repaired."""
    oo, oc = _read_only(oo), _read_only(oc)
    w = _walk(graph, changed, f1_top)
    st = w.st
    ncost = graph.cost.shape[0]
    cost = graph.cost
    seed_vec = np.full((len(w.seeds), ncost), -1, dtype=np.int64)
    goal = graph.is_goal[w.seeds]
    seed_vec[goal] = cost[:, w.seeds[goal]].T
    mi = _zeros_rows(graph.size, _rm.M_WIDTH)
    b = [np.full(w.f_cells + 64, -1, dtype=np.int64),          # lay_of
         np.zeros(1024, dtype=np.int64), np.zeros(1024, dtype=np.int64),
         np.zeros(1024, dtype=np.int64),                        # lay_f1, lay_src, lay_dif
         np.empty((1 << 12, 1 + ncost), dtype=np.int64),        # src (a ring)
         np.empty(1 << 12, dtype=np.int64), np.empty(1 << 12, dtype=np.int64),
         np.empty(1 << 12, dtype=np.int64), np.empty(1 << 12, dtype=np.int64),
         np.empty(1 << 12, dtype=np.int64), np.empty(1 << 12, dtype=np.int64),
         np.empty((1 << 12, ncost), dtype=np.int64),            # the diffs and their runs
         np.empty((1 << 12, 3), dtype=np.int64),                # ev
         np.full(w.f_cells + 64, -1, dtype=np.int64),           # dhead
         np.empty((1 << 12, 2 + ncost), dtype=np.int64),        # dn
         np.empty((1 << 12, 1 + ncost), dtype=np.int64),        # cand
         np.empty((1 << 14, ncost), dtype=np.int64),            # pool
         np.empty(max(1024, len(w.seeds)), dtype=np.int64), np.empty(1024, dtype=np.int64)]
    # Two cost components whose sums fit 31 bits sort as one key (the working-dtype bound).
    pack = ncost == 2 and working_dtype(graph) == np.int32
    while True:
        out = _rm.multi_repair(st, w.g, w.qstep, w.qof, w.off, w.step, cost, graph.receives,
                               graph.flat_of_padded, oo, oc, mi, w.seeds, seed_vec, *b[:12],
                               w.ehead, w.ecnt, *b[12:], pack, _PAUSE_WORK)
        code, b = out[0], list(out[1:])
        _poll(watch, st, oc.shape[1], max_work, MULTI_WORK_UNIT)
        if code == _r.DONE:
            break
    del mi
    ndif = int(st[_r.NDIF])
    stats = {'labels_settled': int(st[_r.SETTLED]), 'labels_added': int(st[_r.ADDED]),
             'labels_removed': int(st[_r.REMOVED]),
             'work': int(st[_r.WORK]) // MULTI_WORK_UNIT}
    dif_cell, dif_f1, dif_start, dif_len, dif_oldn, dvec = b[5], b[6], b[7], b[8], b[9], b[11]
    b = None
    cells, start, slot = _grouped(graph, dif_cell, ndif, len(oo) - 1)
    f1, rstart, rlen = (np.empty(ndif, dtype=np.int64) for _ in range(3))
    f1[slot], rstart[slot], rlen[slot] = dif_f1[:ndif], dif_start[:ndif], dif_len[:ndif]
    gain = np.empty(ndif, dtype=np.int64)
    gain[slot] = dif_len[:ndif] - dif_oldn[:ndif]
    del dif_cell, dif_f1, dif_start, dif_len, dif_oldn
    offsets = _r.shifted_offsets(oo, cells, start, gain)
    del gain, slot
    stats['cells_changed'] = len(cells)
    columns = _columns(watch, 1 + ncost, int(offsets[-1]), _storage(oc, st))
    runs = _runs(oc)
    _rm.fill_runs(oo, oc, offsets, columns, cells, start, f1, rstart, rlen, dvec, runs)
    _copy_runs(oc, columns, runs)
    return offsets, _narrowed(columns), stats, cells


def _runs(old):
    """Return the table of the long blocks a copy kernel leaves to :func:`_copy_runs`."""
    runs = np.empty((old.shape[1] // _LONG_COPY + 2, 3), dtype=np.int64)
    runs[0, :2] = 0, _LONG_COPY
    return runs


def _copy_runs(old, new, runs):
    """Copy the blocks of unchanged labels recorded in ``runs`` (``copy_cells``) with numpy."""
    for s_old, s_new, n in runs[1:1 + runs[0, 0]].tolist():
        new[:, s_new:s_new + n] = old[:, s_old:s_old + n]


def _read_only(array):
    view = array.view()
    view.setflags(write=False)
    return view


def _zeros_rows(rows, width):
    """Return zeroed int64 rows ``(rows, width)`` starting on a 64-byte boundary (lazy pages)."""
    raw = np.zeros(rows * width + 8, dtype=np.int64)
    skip = (-raw.ctypes.data % 64) // 8
    return raw[skip:skip + rows * width].reshape(rows, width)


def _grow(st, buf):
    """Enlarge every buffer the kernel asked for (``st[NEED_*]``), keeping its contents."""
    def bigger(a, need, fill=None):
        size = max(2 * a.shape[0], int(need))
        out = np.empty((size,) + a.shape[1:], dtype=a.dtype) if fill is None else \
            np.full((size,) + a.shape[1:], fill, dtype=a.dtype)
        out[:a.shape[0]] = a
        return out

    r = _r
    if st[r.NEED_ACT] > buf['alist'].shape[0]:
        buf['alist'] = bigger(buf['alist'], st[r.NEED_ACT])
    if st[r.NEED_TOUCH] > buf['touched'].shape[0]:
        buf['touched'] = bigger(buf['touched'], st[r.NEED_TOUCH])
    if st[r.NEED_DIF] > buf['dif_cell'].shape[0]:
        for key in ('dif_cell', 'dif_f1', 'dif_new', 'dif_oldp', 'dif_prev'):
            buf[key] = bigger(buf[key], st[r.NEED_DIF])
    if st[r.NEED_EV] > buf['ev'].shape[0]:
        buf['ev'] = bigger(buf['ev'], st[r.NEED_EV])
    if st[r.NEED_DN] > buf['dn'].shape[0]:
        buf['dn'] = bigger(buf['dn'], st[r.NEED_DN])
    need = st[r.NEED_LAYERS] + 2
    if need > buf['lay_of'].shape[0]:
        buf['lay_of'] = bigger(buf['lay_of'], need, -1)
    if need > buf['dhead'].shape[0]:
        buf['dhead'] = bigger(buf['dhead'], need, -1)
    if need > buf['lay_f1'].shape[0]:
        for key in ('lay_f1', 'lay_src', 'lay_dif'):
            buf[key] = bigger(buf[key], need)
    if st[r.NEED_SRC] > buf['src'].shape[0]:
        cap = buf['src'].shape[0]
        new_cap = max(2 * cap, 1 << (int(st[r.NEED_SRC]) - 1).bit_length())
        pos = np.arange(int(st[r.SRC_KEEP]), int(st[r.NSRC]))
        grown = np.empty((new_cap, 2), dtype=np.int64)
        grown[pos & (new_cap - 1)] = buf['src'][pos & (cap - 1)]
        buf['src'] = grown
    for slot in (r.NEED_ACT, r.NEED_TOUCH, r.NEED_DIF, r.NEED_EV, r.NEED_DN, r.NEED_LAYERS,
                 r.NEED_SRC):
        st[slot] = 0


def warmup(scales=(1, 2 ** 33), layers=(1, 2)):
    """
    Compile the repair kernels on a tiny grid; nothing without numba.

    ``scales`` multiply its costs: 1 gives int32 labels, ``2 ** 33`` int64
    ones; ``layers``: numbers of cost layers (1: the two-objective kernel,
    more: the multi-objective one).  The defaults compile every variant.
    """
    if _r is None:
        return
    from ..graph import GridGraph
    from ..grid import validate_problem
    from . import get_engine
    from .common import Watch
    from .label_setting import build
    free = np.ones((4, 5), dtype=bool)
    base = np.arange(20).reshape(4, 5) % 3
    for num in layers:
        layer = np.stack([(base + k) % 3 for k in range(num)])
        for big in scales:
            old = validate_problem(free, layer * big, [(0, 4)])
            offsets, columns, hints = build(GridGraph(old), Watch(10 ** 6))
            new_free = free.copy()
            new_free[2, 2] = False
            new = validate_problem(new_free, (layer + 1) * big, [(0, 4)])
            graph = GridGraph(new)
            run = _repair_bi if num == 1 else _repair_multi
            changed = changed_cells(old, new)
            no, nc, _, touched = run(offsets, columns, graph, changed, Watch(10 ** 6), None,
                                     int(_r.top_f1(offsets, columns)))
            _hints(offsets, hints, no, nc, graph, touched, changed,
                   get_engine('numba').successors)
