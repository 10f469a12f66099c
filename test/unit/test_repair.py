"""
The incremental repair (``build_database(..., previous=db)``): identical to fresh builds.

Every repaired database is compared label by label with a fresh build of
the same inputs (``same_labels``: the CSR index, every value and the storage
dtype).  Random maps with random local changes, sequences of changes (a box
appearing, moving, vanishing, back to the first costmap), changes next to
the goal and far from it, obstacles that cut a corridor (labels disappear)
and open one; then the fallback rule (each reason for a full build), the
limits (``max_labels``, ``max_bytes``, cancel, progress) and the promise
that ``previous`` is only read, also while other threads query it.

On small maps the rule would often prefer a full build (a build is cheap
there), so most tests lift its two bounds (``always_repair``) to exercise
the repair itself; ``test_the_rule_*`` test the bounds.  Both kernels: two
objectives, and three or more (the multi-objective kernel's staircase path
for two cost components, its general one for more).
"""

import threading

from cellmap_planner import build_database, BuildCancelled, DatabaseTooLarge, InvalidParameter
from cellmap_planner import ParetoDatabase
from cellmap_planner.engine import compiled
from cellmap_planner.engine import repair as incremental
import numpy as np
import pytest

needs_numba = pytest.mark.skipif(not compiled.AVAILABLE, reason='the repair needs numba')


@pytest.fixture
def always_repair(monkeypatch):
    """Lift the rule's bounds: every repairable change is repaired, however large."""
    monkeypatch.setattr(incremental, 'MAX_CHANGED_FRACTION', 1.0)
    monkeypatch.setattr(incremental, 'MAX_WORK_PER_LABEL', float('inf'))


def _random_world(rng, shape=None, max_cost=None, obstacles=None):
    h, w = shape if shape is not None else rng.integers(4, 40, 2)
    free = rng.random((h, w)) >= (rng.uniform(0, 0.35) if obstacles is None else obstacles)
    cost = rng.integers(0, max_cost or int(rng.integers(1, 40)), (h, w))
    cells = np.argwhere(free)
    if len(cells) == 0:
        free[0, 0] = True
        cells = np.argwhere(free)
    goals = [tuple(int(v) for v in cells[i])
             for i in rng.choice(len(cells), int(rng.integers(1, 4)), replace=False)]
    return free, cost, goals


def _local_change(rng, free, cost, goals):
    """Return ``(free, cost)`` with a few boxes of new costs, obstacles or free cells."""
    free, cost = free.copy(), cost.copy()
    h, w = free.shape
    for _ in range(int(rng.integers(1, 4))):
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        k = int(rng.integers(1, 5))
        kind = int(rng.integers(4))
        if kind == 0:
            cost[r:r + k, c:c + k] = rng.integers(0, 60)
        elif kind == 1:
            free[r:r + k, c:c + k] = False
        elif kind == 2:
            free[r:r + k, c:c + k] = True
        else:
            cost[r:r + k, c:c + k] = np.maximum(cost[r:r + k, c:c + k]
                                                + rng.integers(-9, 10), 0)
    for goal in goals:
        free[goal] = True
    return free, cost


def _repaired(free, cost, goals, previous, **kw):
    """Return the database repaired from ``previous``, checked against a fresh build."""
    db = build_database(free, cost, goals, previous=previous, **kw)
    fresh = build_database(free, cost, goals, **kw)
    assert db.same_labels(fresh), db.repair
    assert db.columns.dtype == fresh.columns.dtype
    # same_labels compares them too: said here, as it is the repair's promise.
    assert np.array_equal(db.successors, fresh.successors)
    r = db.repair
    if r.reason == 'repaired':
        # New hints only where labels or inputs changed, and next to them.
        assert 0 < r.hint_cells <= 9 * (r.cells_changed + r.changed_cells)
    return db


@needs_numba
@pytest.mark.parametrize('seed', range(4))
def test_random_local_changes_repair_to_the_fresh_database(always_repair, seed):
    rng = np.random.default_rng(seed)
    repaired = 0
    for _ in range(60):
        free, cost, goals = _random_world(rng)
        db0 = build_database(free, cost, goals)
        free1, cost1 = _local_change(rng, free, cost, goals)
        db = _repaired(free1, cost1, goals, db0)
        assert db.repair.previous == db0.fingerprint
        if db.repair.reason == 'repaired':
            repaired += 1
            assert db.repaired_from == db0.fingerprint
            assert db.repair.changed_cells > 0
            assert db.repair.labels_added - db.repair.labels_removed == \
                db.num_labels - db0.num_labels
        else:
            assert db.repair.reason == 'unchanged' and db.same_labels(db0)
    assert repaired > 40


@needs_numba
@pytest.mark.parametrize('long_copy', [1, 7, 1 << 40])
def test_unchanged_blocks_copied_by_numpy_or_the_kernels(always_repair, monkeypatch, long_copy):
    # The kernels leave the blocks of unchanged labels of at least _LONG_COPY labels to
    # numpy (every block with 1, a mix with 7, none with 2 ** 40): the same databases,
    # two objectives and three.
    monkeypatch.setattr(incremental, '_LONG_COPY', long_copy)
    rng = np.random.default_rng(70)
    for trial in range(24):
        free, cost, goals = _random_world(rng)
        costs = cost if trial % 2 else np.stack([cost, rng.integers(0, 5, cost.shape)])
        db0 = build_database(free, costs, goals)
        free1, cost1 = _local_change(rng, free, cost, goals)
        costs1 = cost1 if trial % 2 else np.stack([cost1, costs[1]])
        _repaired(free1, costs1, goals, db0)


@needs_numba
def test_a_repair_computes_the_hints_of_the_changed_cells_only():
    # A 0-cost map whose far corner gets a box of cost: only the labels behind it change
    # (nothing leads through it to the goal at the other corner), their hints and their
    # neighbours' are computed again; every other hint is the previous database's.
    free = np.ones((60, 60), dtype=bool)
    cost = np.zeros((60, 60), dtype=np.int64)
    db0 = build_database(free, cost, [(0, 0)])
    cost1 = cost.copy()
    cost1[55:58, 55:58] = 7
    db = _repaired(free, cost1, [(0, 0)], db0)
    assert db.repair.reason == 'repaired'
    assert db.repair.hint_cells < 0.05 * free.size
    far = db.offsets[:30 * 60 + 1]          # the rows far from the box: the same hints
    assert np.array_equal(db.successors[:far[-1]], db0.successors[:far[-1]])


@needs_numba
@pytest.mark.parametrize('layers', [2, 3])
def test_three_and_four_objectives_repair_to_the_fresh_database(always_repair, layers):
    # Three objectives take the kernel's staircase path (two cost components that fit 31
    # bits), four its general one.
    rng = np.random.default_rng(30 + layers)
    repaired = 0
    for trial in range(25):
        free, cost, goals = _random_world(rng, shape=tuple(rng.integers(4, 22, 2)))
        costs = np.stack([cost] + [rng.integers(0, int(rng.integers(1, 12)), cost.shape)
                                   for _ in range(layers - 1)])
        kw = {'straight': 3, 'diagonal': 4} if trial % 3 == 2 else {}
        db = build_database(free, costs, goals, **kw)
        f, c = free, costs
        for _ in range(2):
            f, first = _local_change(rng, f, c[0], goals)
            c = c.copy()
            c[0] = first
            r, col = int(rng.integers(0, f.shape[0])), int(rng.integers(0, f.shape[1]))
            c[int(rng.integers(layers)), r:r + 3, col:col + 3] = rng.integers(0, 12)
            db = _repaired(f, c, goals, db, **kw)
            repaired += db.repair.reason == 'repaired'
    assert repaired > 35


@needs_numba
def test_a_box_appears_moves_vanishes_and_the_first_costmap_returns(always_repair):
    rng = np.random.default_rng(7)
    free, cost, goals = _random_world(rng, shape=(36, 44), max_cost=20, obstacles=0.1)
    db0 = build_database(free, cost, goals)
    db = db0
    boxes = [(5, 6), (20, 30), (28, 3), None]
    for box in boxes + boxes[:2] + [None]:
        f, c = free.copy(), cost.copy()
        if box is not None:
            r, col = box
            f[r:r + 4, col:col + 4] = False
            c[max(0, r - 2):r + 6, max(0, col - 2):col + 6] += 30   # its inflation
            for goal in goals:
                f[goal] = True
        db = _repaired(f, c, goals, db)
        assert db.repair.repaired
    # Back to the first costmap: the first database's labels.
    assert db.same_labels(db0)


@needs_numba
@pytest.mark.parametrize('where', ['at the goal', 'next to the goal', 'far from the goal'])
def test_changes_near_and_far_from_the_goal(always_repair, where):
    rng = np.random.default_rng({'at the goal': 1, 'next to the goal': 2,
                                 'far from the goal': 3}[where])
    free = np.ones((30, 30), dtype=bool)
    cost = rng.integers(0, 15, (30, 30))
    goals = [(2, 3)]
    db0 = build_database(free, cost, goals)
    for trial in range(6):
        f, c = free.copy(), cost.copy()
        if where == 'at the goal':
            c[2, 3] = int(rng.integers(0, 40))          # the goal's own label changes
        elif where == 'next to the goal':
            r, col = 2 + int(rng.integers(-2, 3)), 3 + int(rng.integers(-2, 3))
            if (r, col) != (2, 3):
                f[r, col] = trial % 2 == 1
            c[1:5, 2:6] = rng.integers(0, 40, (4, 4))
        else:
            c[24:29, 22:29] = rng.integers(0, 40, (5, 7))
            f[26, 25] = trial % 2 == 0
        db = _repaired(f, c, goals, db0)
        assert db.repair.repaired


@needs_numba
def test_an_obstacle_cutting_a_corridor_and_opening_it(always_repair):
    # Two rooms joined by a one-cell corridor; the goal is in the left room.
    free = np.zeros((9, 21), dtype=bool)
    free[1:8, 1:8] = True
    free[1:8, 13:20] = True
    free[4, 8:13] = True
    cost = (np.arange(9 * 21).reshape(9, 21) * 7) % 11
    goals = [(4, 2)]
    db_open = build_database(free, cost, goals)
    cut = free.copy()
    cut[4, 10] = False
    db_cut = _repaired(cut, cost, goals, db_open)
    assert db_cut.repair.reason == 'repaired'
    # The right room lost every label: no path to the goal any more.
    right = db_cut.offsets[np.ravel_multi_index((5, 16), (9, 21))]
    assert db_cut.labels((5, 16)).shape[0] == 0 and db_open.labels((5, 16)).shape[0] > 0
    assert right == db_cut.offsets[np.ravel_multi_index((5, 16), (9, 21)) + 1]
    assert db_cut.repair.labels_removed > 0 and db_cut.num_labels < db_open.num_labels
    # Opened again: every label is back.
    db_again = _repaired(free, cost, goals, db_cut)
    assert db_again.same_labels(db_open)
    # A second corridor opens: a shorter way into the right room.
    wider = free.copy()
    wider[1, 8:13] = True
    db_wider = _repaired(wider, cost, goals, db_open)
    assert db_wider.repair.labels_added > 0


@needs_numba
@pytest.mark.parametrize('steps', [(10, 14), (1, 1), (3, 4), (7, 10), (2, 40)])
def test_any_step_lengths(always_repair, steps):
    rng = np.random.default_rng(sum(steps))
    for _ in range(15):
        free, cost, goals = _random_world(rng)
        kw = {'straight': steps[0], 'diagonal': steps[1]}
        db0 = build_database(free, cost, goals, **kw)
        free1, cost1 = _local_change(rng, free, cost, goals)
        _repaired(free1, cost1, goals, db0, **kw)


@needs_numba
def test_int64_values_both_ways(always_repair):
    # Costs that push the path sums past int32 and back: the storage dtype follows the
    # values, as a fresh build's does.
    rng = np.random.default_rng(11)
    free = np.ones((12, 12), dtype=bool)
    cost = rng.integers(0, 20, (12, 12))
    goals = [(0, 0)]
    db_small = build_database(free, cost, goals)
    big = cost.copy()
    big[5:8, 5:8] = 2 ** 30
    db_big = _repaired(free, big, goals, db_small)
    assert db_big.columns.dtype == np.int64
    db_back = _repaired(free, cost, goals, db_big)
    assert db_back.columns.dtype == np.int32 and db_back.same_labels(db_small)


@needs_numba
def test_a_repaired_database_answers_as_a_fresh_one(always_repair):
    rng = np.random.default_rng(5)
    free, cost, goals = _random_world(rng, shape=(25, 25), obstacles=0.15)
    db0 = build_database(free, cost, goals)
    free1, cost1 = _local_change(rng, free, cost, goals)
    db = _repaired(free1, cost1, goals, db0)
    fresh = build_database(free1, cost1, goals)
    for start in np.argwhere(free1)[::17]:
        start = tuple(int(v) for v in start)
        got, want = db.query(start), fresh.query(start)
        assert np.array_equal(got.front, want.front)
        assert got.counts == want.counts
        assert all(np.array_equal(a, b) for a, b in zip(got.routes, want.routes))


@needs_numba
def test_a_loaded_database_repairs(always_repair, tmp_path):
    rng = np.random.default_rng(9)
    free, cost, goals = _random_world(rng, shape=(20, 30))
    build_database(free, cost, goals).save(tmp_path / 'db.npz')
    loaded = ParetoDatabase.load(tmp_path / 'db.npz')
    free1, cost1 = _local_change(rng, free, cost, goals)
    db = _repaired(free1, cost1, goals, loaded)
    assert db.repaired_from == loaded.fingerprint


@needs_numba
def test_previous_is_only_read_while_other_threads_query_it(always_repair):
    rng = np.random.default_rng(3)
    free, cost, goals = _random_world(rng, shape=(40, 40), max_cost=30, obstacles=0.1)
    db0 = build_database(free, cost, goals)
    offsets, columns = db0.offsets.copy(), db0.columns.copy()
    starts = [tuple(int(v) for v in s) for s in np.argwhere(free)[::31]]
    answers = {s: db0.query(s) for s in starts}
    stop, seen = threading.Event(), []

    def ask():
        while not stop.is_set():
            for s in starts:
                q = db0.query(s)
                seen.append(np.array_equal(q.front, answers[s].front)
                            and q.counts == answers[s].counts)

    worker = threading.Thread(target=ask)
    worker.start()
    try:
        for _ in range(5):
            free1, cost1 = _local_change(rng, free, cost, goals)
            _repaired(free1, cost1, goals, db0)
    finally:
        stop.set()
        worker.join()
    assert seen and all(seen)
    assert np.array_equal(db0.offsets, offsets) and np.array_equal(db0.columns, columns)


# -- the rule: when a full build is made, and why -------------------------------------------


def _world():
    rng = np.random.default_rng(0)
    free, cost, goals = _random_world(rng, shape=(20, 24), max_cost=10, obstacles=0.1)
    return free, cost, goals, build_database(free, cost, goals)


def _full_build(db, fresh, words):
    assert db.same_labels(fresh)
    assert db.repair is not None and not db.repair.repaired and db.repaired_from is None
    assert words in db.repair.reason, db.repair.reason


def test_the_rule_rebuilds_for_other_goals_sizes_steps_and_layers():
    free, cost, goals, db0 = _world()
    other = [tuple(int(v) for v in np.argwhere(free)[-1])]
    _full_build(build_database(free, cost, other, previous=db0),
                build_database(free, cost, other), 'goal set')
    _full_build(build_database(free[:-1], cost[:-1], goals, previous=db0),
                build_database(free[:-1], cost[:-1], goals), 'size')
    _full_build(build_database(free, cost, goals, straight=5, diagonal=7, previous=db0),
                build_database(free, cost, goals, straight=5, diagonal=7), 'step lengths')
    two = np.stack([cost, cost[::-1]])
    _full_build(build_database(free, two, goals, previous=db0),
                build_database(free, two, goals), 'cost layers')
    db2 = build_database(free, two, goals)
    _full_build(build_database(free, cost, goals, previous=db2),
                build_database(free, cost, goals), 'cost layers')


def test_the_rule_rebuilds_approximate_databases_and_with_the_numpy_kernel():
    free, cost, goals, db0 = _world()
    cost1 = cost.copy()
    cost1[3, 3] += 5
    _full_build(build_database(free, cost1, goals, previous=db0, epsilon=0.1),
                build_database(free, cost1, goals, epsilon=0.1), 'approximate')
    approx = build_database(free, cost, goals, epsilon=0.1)
    _full_build(build_database(free, cost1, goals, previous=approx),
                build_database(free, cost1, goals), 'approximate')
    _full_build(build_database(free, cost1, goals, previous=db0, kernel='numpy'),
                build_database(free, cost1, goals), 'numba')


def test_the_rule_shares_the_labels_of_unchanged_inputs():
    free, cost, goals, db0 = _world()
    db = build_database(free.copy(), cost.copy(), goals, previous=db0)
    assert db.repair.reason == 'unchanged' and db.repair.repaired
    assert db.same_labels(db0) and db.repaired_from == db0.fingerprint
    assert np.shares_memory(db.columns, db0.columns)


@needs_numba
def test_the_rule_rebuilds_when_most_of_the_map_changed(monkeypatch):
    monkeypatch.setattr(incremental, 'MAX_WORK_PER_LABEL', float('inf'))
    free, cost, goals, db0 = _world()
    most = np.where(free, cost + 1, 0)
    _full_build(build_database(free, most, goals, previous=db0),
                build_database(free, most, goals), 'cells changed')
    few = cost.copy()
    few[:2] += 1      # 2 of 20 rows: under the fraction
    db = build_database(free, few, goals, previous=db0)
    assert db.repair.reason == 'repaired' and db.repair.changed_cells == int(free[:2].sum())


@needs_numba
def test_the_rule_gives_up_a_repair_that_reaches_too_many_labels(monkeypatch):
    monkeypatch.setattr(incremental, 'MAX_CHANGED_FRACTION', 1.0)
    free, cost, goals, db0 = _world()
    cost1 = cost.copy()
    r, c = goals[0]
    cost1[max(0, r - 1):r + 2, max(0, c - 1):c + 2] += 7   # around the goal: most labels
    cost1[goals[0]] = cost[goals[0]]
    monkeypatch.setattr(incremental, 'MAX_WORK_PER_LABEL', 0.05)
    db = build_database(free, cost1, goals, previous=db0)
    _full_build(db, build_database(free, cost1, goals), 'gave up')
    assert db.repair.work > 0.05 * db0.num_labels
    monkeypatch.setattr(incremental, 'MAX_WORK_PER_LABEL', 100.0)
    db = build_database(free, cost1, goals, previous=db0)
    assert db.repair.reason == 'repaired' and db.repair.work > 0.05 * db0.num_labels


@needs_numba
def test_the_rule_builds_when_the_cost_of_every_goal_changed(monkeypatch):
    monkeypatch.setattr(incremental, 'MAX_CHANGED_FRACTION', 1.0)
    free, cost, goals, db0 = _world()
    cost1 = cost.copy()
    for goal in goals:
        cost1[goal] += 7      # every label of the map changes
    _full_build(build_database(free, cost1, goals, previous=db0),
                build_database(free, cost1, goals), 'every goal cell')
    # Without the work bound the repair goes through: every label changes.
    monkeypatch.setattr(incremental, 'MAX_WORK_PER_LABEL', float('inf'))
    db = build_database(free, cost1, goals, previous=db0)
    assert db.repair.reason == 'repaired'
    assert db.repair.labels_added == db.repair.labels_removed == db0.num_labels


def test_previous_must_be_a_database():
    free, cost, goals, db0 = _world()
    for bad in ('db', db0.offsets, 3):
        with pytest.raises(InvalidParameter, match='previous'):
            build_database(free, cost, goals, previous=bad)


# -- limits -----------------------------------------------------------------------------------


@needs_numba
def test_the_repair_obeys_max_labels_max_bytes_cancel_and_progress(always_repair):
    rng = np.random.default_rng(4)
    free, cost, goals = _random_world(rng, shape=(30, 30), max_cost=20, obstacles=0.1)
    db0 = build_database(free, cost, goals)
    cost1 = cost.copy()
    cost1[10:14, 10:14] = 0       # cheaper: more labels
    fresh = build_database(free, cost1, goals)
    with pytest.raises(DatabaseTooLarge):
        build_database(free, cost1, goals, previous=db0, max_labels=fresh.num_labels - 1)
    with pytest.raises(DatabaseTooLarge):
        build_database(free, cost1, goals, previous=db0, max_bytes=fresh.nbytes - 1)
    assert build_database(free, cost1, goals, previous=db0,
                          max_labels=fresh.num_labels).same_labels(fresh)
    with pytest.raises(BuildCancelled):
        build_database(free, cost1, goals, previous=db0, cancel=lambda: True)
    seen = []
    build_database(free, cost1, goals, previous=db0, progress=seen.append)
    assert seen[-1] == fresh.num_labels
    # Unchanged inputs obey the limits too.
    with pytest.raises(DatabaseTooLarge):
        build_database(free, cost, goals, previous=db0, max_labels=db0.num_labels - 1)
