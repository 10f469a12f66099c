"""
Tests of the Pareto database: exact answers against independent methods.

Every front is compared with brute-force enumeration (tiny grids) or NAMOA*
(larger grids), every path count with the enumeration, and every returned
route is re-walked by ``reference.walk_route``, which re-adds its costs.
"""

from cellmap_planner import (build_database, DatabaseTooLarge, GoalOccupied, GoalOutsideMap,
                             InvalidGoal, InvalidGrid, InvalidParameter, InvalidStart,
                             namoa_star, ParetoDatabase, StartOccupied, StartOutsideMap)
from cellmap_planner.engine import compiled
from cellmap_planner.errors import BuildCancelled
import numpy as np
import pytest
import reference

needs_numba = pytest.mark.skipif(not compiled.AVAILABLE,
                                 reason=f'numba unavailable: {compiled.IMPORT_ERROR}')
#: Every way to build a database: (method, kernel).
ENGINES = [pytest.param(('label_setting', 'numba'), marks=needs_numba, id='numba'),
           pytest.param(('label_setting', 'numpy'), id='numpy'),
           pytest.param(('iterative', 'numpy'), id='iterative')]
KERNELS = [pytest.param('numba', marks=needs_numba), 'numpy']


def build_all(free, costs, goals, iterative=True, **kw):
    """Build with every available engine, assert the databases are identical, return them."""
    dbs = [build_database(free, costs, goals, kernel='numpy', **kw)]
    if compiled.AVAILABLE:
        dbs.append(build_database(free, costs, goals, kernel='numba', **kw))
    if iterative:
        dbs.append(build_database(free, costs, goals, method='iterative', **kw))
    for other in dbs[1:]:
        assert_same_database(dbs[0], other)
    return dbs


def assert_same_database(a, b):
    """Assert two databases store exactly the same labels."""
    assert a.same_labels(b) and b.same_labels(a)
    assert np.array_equal(a.offsets, b.offsets)
    assert a.columns.dtype == b.columns.dtype
    assert np.array_equal(a.columns, b.columns)


def assert_answer(db, start, expected_front, expected_counts=None, expected_coverage=None):
    """Check front, counts and coverage of a query, and re-walk every route."""
    q = db.query(start)
    assert q.front.dtype == np.int64
    assert q.front.tolist() == np.asarray(expected_front).reshape(-1, db.num_objectives).tolist()
    assert db.front(start).tolist() == q.front.tolist()
    if expected_counts is not None:
        assert list(q.counts) == list(expected_counts)
        assert all(type(c) is int for c in q.counts)
    if expected_coverage is not None:
        assert np.array_equal(q.coverage, expected_coverage)
    assert len(q.routes) == len(q.front)
    goals = [tuple(g) for g in db.goals]
    for route, row in zip(q.routes, q.front):
        vec = reference.walk_route(db.free, db.costs, goals, route, db.straight, db.diagonal,
                                   start=start)
        assert vec == tuple(row)
    # Coverage holds every route and nothing outside the free cells.
    for route in q.routes:
        assert q.coverage[route[:, 0], route[:, 1]].all()
    assert not (q.coverage & ~db.free).any()
    return q


# -- hand-made grids with exact answers ------------------------------------------------


@pytest.mark.parametrize('engine', ENGINES)
def test_corridor(engine):
    method, kernel = engine
    # 1 x 3 corridor, costs 1 2 3, goal at the right end: one path.
    db = build_database(np.ones((1, 3), bool), [[1, 2, 3]], [(0, 2)], method=method, kernel=kernel)
    q = assert_answer(db, (0, 0), [[20, 6]], [1])
    assert q.routes[0].tolist() == [[0, 0], [0, 1], [0, 2]]
    assert db.labels((0, 1)).tolist() == [[10, 5]]
    assert db.labels((0, 2)).tolist() == [[0, 3]]
    assert db.num_labels == 3


@pytest.mark.parametrize('engine', ENGINES)
def test_conflict_straight_against_detour(engine):
    method, kernel = engine
    # From (1, 0) to (1, 2): straight through the expensive middle (20, 9), or the
    # diagonal detour over the cheap top row (28, 0); the bottom detour costs 1 and
    # is dominated by the top one; longer detours are dominated too.
    costs = np.array([[0, 0, 0], [0, 9, 0], [1, 1, 1]])
    db = build_database(np.ones((3, 3), bool), costs, [(1, 2)], method=method, kernel=kernel)
    q = assert_answer(db, (1, 0), [[20, 9], [28, 0]], [1, 1])
    assert q.routes[1].tolist() == [[1, 0], [0, 1], [1, 2]]
    expected = np.zeros((3, 3), bool)
    expected[1, :] = True
    expected[0, 1] = True
    assert np.array_equal(q.coverage, expected)


@pytest.mark.parametrize('engine', ENGINES)
def test_equal_paths_are_counted(engine):
    method, kernel = engine
    # With unit moves and no cost, (0, 0) -> (0, 2) on a 2 x 3 grid has two shortest
    # paths: through (0, 1) and through (1, 1).
    db = build_database(np.ones((2, 3), bool), np.zeros((2, 3), int), [(0, 2)],
                        straight=1, diagonal=1, method=method, kernel=kernel)
    q = assert_answer(db, (0, 0), [[2, 0]], [2])
    assert q.coverage.tolist() == [[True, True, True], [False, True, False]]


@pytest.mark.parametrize('kernel', KERNELS)
def test_counts_beyond_64_bits_are_exact(kernel):
    # Unit moves, no cost, a 3-row strip: the shortest paths from the middle of the
    # first column to the middle of the last move one column per step, so their number
    # is entry (1, 1) of M ** (L - 1), M the 3 x 3 tridiagonal matrix of ones.
    length = 90
    db = build_database(np.ones((3, length), bool), np.zeros((3, length), int),
                        [(1, length - 1)], straight=1, diagonal=1, kernel=kernel)
    m = [[1, 1, 0], [1, 1, 1], [0, 1, 1]]
    power = [[int(i == j) for j in range(3)] for i in range(3)]
    for _ in range(length - 1):
        power = [[sum(power[i][k] * m[k][j] for k in range(3)) for j in range(3)]
                 for i in range(3)]
    expected = power[1][1]
    assert expected > 2 ** 63
    # Every cell but the four corners (first and last steps leave and enter the middle).
    coverage = np.ones((3, length), bool)
    coverage[[0, 2, 0, 2], [0, 0, -1, -1]] = False
    assert_answer(db, (1, 0), [[length - 1, 0]], [expected], coverage)


@pytest.mark.parametrize('engine', ENGINES)
def test_start_is_goal(engine):
    method, kernel = engine
    db = build_database(np.ones((3, 3), bool), np.arange(9).reshape(3, 3), [(1, 1)],
                        method=method, kernel=kernel)
    q = assert_answer(db, (1, 1), [[0, 4]], [1])
    assert q.routes[0].tolist() == [[1, 1]]
    assert q.coverage.sum() == 1


@pytest.mark.parametrize('engine', ENGINES)
def test_unreachable_start_gives_empty_front(engine):
    method, kernel = engine
    free = np.ones((3, 5), bool)
    free[:, 2] = False
    db = build_database(free, np.ones((3, 5), int), [(1, 4)], method=method, kernel=kernel)
    q = db.query((1, 0))
    assert q.front.shape == (0, 2)
    assert q.counts == () and q.routes == ()
    assert not q.coverage.any()
    assert db.labels((1, 0)).shape == (0, 2)
    assert db.path_counts((1, 0)) == []


def test_goal_cell_blocks_paths_through_it():
    # A path ends at the first goal cell it reaches: in a 1 x 5 corridor with goals at
    # (0, 2) and (0, 4), goal (0, 4) lies behind goal (0, 2) seen from (0, 0), so the
    # only path from there is the one to (0, 2).  From (0, 3) both goals are one step
    # away: two distinct paths with the same vector (10, 0).
    db = build_database(np.ones((1, 5), bool), np.zeros((1, 5), int), [(0, 2), (0, 4)])
    q = assert_answer(db, (0, 0), [[20, 0]], [1])
    assert q.coverage.tolist() == [[True, True, True, False, False]]
    assert_answer(db, (0, 3), [[10, 0]], [2])


def test_start_area_takes_union_without_dominated():
    costs = np.array([[0, 0, 0], [0, 9, 0], [1, 1, 1]])
    db = build_database(np.ones((3, 3), bool), costs, [(1, 2)])
    bf = reference.brute_force(db.free, db.costs, [(1, 0), (2, 0)], [(1, 2)])
    q = assert_answer(db, [(1, 0), (2, 0)], bf.front, bf.counts, bf.coverage)
    # The same vector reached from two start cells counts the paths of both.
    bf2 = reference.brute_force(db.free, db.costs, [(0, 0), (2, 0)], [(1, 2)])
    assert_answer(db, [(0, 0), (2, 0)], bf2.front, bf2.counts, bf2.coverage)
    assert len(q.start) == 2


def test_two_cost_layers_hand_made():
    # Two layers that disagree: the top row is cheap in layer 1, the bottom row in layer 2.
    c1 = np.array([[0, 0, 0], [0, 5, 0], [9, 9, 9]])
    c2 = np.array([[9, 9, 9], [0, 5, 0], [0, 0, 0]])
    db = build_database(np.ones((3, 3), bool), np.stack([c1, c2]), [(1, 2)])
    assert db.num_objectives == 3
    assert_answer(db, (1, 0), [[20, 5, 5], [28, 0, 9], [28, 9, 0]], [1, 1, 1])


# -- brute force on thousands of tiny grids --------------------------------------------


def test_tiny_grids_against_brute_force():
    checked = 0
    for i, p in enumerate(reference.tiny_problems(seed=2024, count=1500)):
        dbs = build_all(p.free, p.costs, p.goals, iterative=i % 3 == 0)
        bf = reference.brute_force(p.free, p.costs, p.start, p.goals)
        routes = [[r.tolist() for r in assert_answer(db, p.start, bf.front, bf.counts,
                                                     bf.coverage).routes] for db in dbs]
        # Both query engines pick the same route (the first move in motion order).
        assert all(r == routes[0] for r in routes)
        checked += 1
    assert checked == 1500


def test_every_cell_of_tiny_grids_against_brute_force():
    rng = np.random.default_rng(7)
    for _ in range(150):
        h, w = (int(x) for x in rng.integers(2, 5, size=2))
        p = reference.random_problem(rng, h, w, obstacle_p=0.25, n_goals=int(rng.integers(1, 3)),
                                     n_layers=int(rng.integers(1, 3)),
                                     cost_max=int(rng.choice([1, 20])), max_free=10)
        dbs = build_all(p.free, p.costs, p.goals, iterative=False)
        for cell in np.argwhere(p.free):
            bf = reference.brute_force(p.free, p.costs, tuple(cell), p.goals)
            for db in dbs:
                assert_answer(db, tuple(cell), bf.front, bf.counts, bf.coverage)
                # labels(cell) is the front of that cell.
                assert db.labels(cell).tolist() == bf.front.tolist()


@pytest.mark.parametrize('straight,diagonal', [(1, 1), (3, 7), (10, 25), (10, 5), (2, 3)])
def test_other_step_lengths_against_brute_force(straight, diagonal):
    for p in reference.tiny_problems(seed=straight * 100 + diagonal, count=150):
        dbs = build_all(p.free, p.costs, p.goals, straight=straight, diagonal=diagonal)
        bf = reference.brute_force(p.free, p.costs, p.start, p.goals, straight, diagonal)
        for db in dbs:
            assert_answer(db, p.start, bf.front, bf.counts, bf.coverage)


def test_huge_costs_use_wide_storage():
    # Costs near 2**40 do not fit int32 sums: the database stores int64 and stays exact.
    for p in reference.tiny_problems(seed=99, count=100):
        costs = p.costs * (2 ** 40 // 1000) + 2 ** 39
        costs[:, ~p.free] = 0
        dbs = build_all(p.free, costs, p.goals)
        assert dbs[0].columns.dtype == np.int64
        bf = reference.brute_force(p.free, costs, p.start, p.goals)
        for db in dbs:
            assert_answer(db, p.start, bf.front, bf.counts, bf.coverage)


# -- larger maps: iterative == label_setting == NAMOA* ---------------------------------


def _random_map(rng, size):
    h = int(rng.integers(max(5, size // 2), size + 1))
    w = int(rng.integers(max(5, size // 2), size + 1))
    free = rng.random((h, w)) >= rng.uniform(0.0, 0.35)
    # Obstacle clusters: a few random rectangles.
    for _ in range(int(rng.integers(0, 5))):
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        free[r:r + int(rng.integers(1, h // 3 + 2)), c:c + int(rng.integers(1, 4))] = False
    if rng.random() < 0.5:
        cost = reference.smooth_terrain(rng, h, w, high=int(rng.choice([10, 100])))
    else:
        cost = rng.integers(0, 2, size=(h, w))
    return free, cost


def test_random_maps_iterative_label_setting_namoa():
    rng = np.random.default_rng(31)
    maps = 0
    while maps < 100:
        size = 8 + int(rng.integers(0, 53)) if maps % 4 else 60
        free, cost = _random_map(rng, size)
        cells = np.argwhere(free)
        if len(cells) < 2:
            continue
        goal = tuple(cells[rng.integers(len(cells))])
        dbs = build_all(free, cost, [goal], iterative=free.size <= 30 * 30 or maps % 10 == 0)
        for start in cells[rng.choice(len(cells), size=2, replace=False)]:
            start = tuple(start)
            front, routes = namoa_star(free, cost, start, [goal])
            for db in dbs:
                assert_answer(db, start, front)
        maps += 1


def test_goal_areas_against_namoa():
    rng = np.random.default_rng(5)
    for _ in range(20):
        free, cost = _random_map(rng, 30)
        cells = np.argwhere(free)
        if len(cells) < 12:
            continue
        # Two or three disjoint square goal areas.
        goals = []
        for _ in range(int(rng.integers(2, 4))):
            r, c = cells[rng.integers(len(cells))]
            goals += [tuple(x) for x in np.argwhere(free[r:r + 2, c:c + 2]) + (r, c)]
        dbs = build_all(free, cost, goals)
        assert sorted(map(tuple, dbs[0].goals.tolist())) == sorted(set(goals))
        for start in cells[rng.choice(len(cells), size=3, replace=False)]:
            front, _ = namoa_star(free, cost, tuple(start), goals)
            for db in dbs:
                assert_answer(db, tuple(start), front)


def test_two_layers_against_namoa():
    rng = np.random.default_rng(11)
    for _ in range(15):
        free, cost = _random_map(rng, 14)
        costs = np.stack([cost, reference.smooth_terrain(rng, *free.shape, high=20)])
        cells = np.argwhere(free)
        if len(cells) < 2:
            continue
        goal = tuple(cells[0])
        dbs = build_all(free, costs, [goal])
        for start in cells[rng.choice(len(cells), size=2, replace=False)]:
            front, _ = namoa_star(free, costs, tuple(start), [goal])
            for db in dbs:
                assert_answer(db, tuple(start), front)


def test_three_layers_all_engines_against_brute_force():
    # Four objectives take the general dominance check of every engine.
    rng = np.random.default_rng(23)
    for _ in range(120):
        h, w = (int(x) for x in rng.integers(2, 5, size=2))
        p = reference.random_problem(rng, h, w, obstacle_p=0.2, n_goals=int(rng.integers(1, 3)),
                                     n_layers=3, cost_max=int(rng.choice([1, 9])), max_free=10)
        dbs = build_all(p.free, p.costs, p.goals)
        bf = reference.brute_force(p.free, p.costs, p.start, p.goals)
        for db in dbs:
            assert_answer(db, p.start, bf.front, bf.counts, bf.coverage)


def test_start_area_against_namoa():
    rng = np.random.default_rng(13)
    for _ in range(10):
        free, cost = _random_map(rng, 25)
        cells = np.argwhere(free)
        if len(cells) < 6:
            continue
        goal = tuple(cells[0])
        db, db_numpy = build_all(free, cost, [goal], iterative=False)[::-1][:2]
        area = [tuple(c) for c in cells[rng.choice(len(cells), size=4, replace=False)]]
        front, _ = namoa_star(free, cost, area, [goal])
        q = assert_answer(db, area, front)
        assert db_numpy.query(area).counts == q.counts
        # Counts of an area are the sums over its cells of the counts of each vector.
        expected = []
        for row in q.front.tolist():
            total = 0
            for cell in area:
                qc = db.query(cell)
                hits = [i for i, r in enumerate(qc.front.tolist()) if r == row]
                total += sum(qc.counts[i] for i in hits)
            expected.append(total)
        assert list(q.counts) == expected


# -- coverage and counts against a second computation on small grids ---------------------


def test_coverage_is_union_of_optimal_paths():
    for p in reference.tiny_problems(seed=17, count=200):
        db = build_database(p.free, p.costs, p.goals)
        bf = reference.brute_force(p.free, p.costs, p.start, p.goals)
        assert np.array_equal(db.coverage(p.start), bf.coverage)
        assert db.path_counts(p.start) == bf.counts
        assert len(db.routes(p.start)) == len(bf.front)


# -- errors ----------------------------------------------------------------------------


def test_errors_name_argument_and_values():
    free = np.ones((3, 4), bool)
    free[1, 1] = False
    cost = np.zeros((3, 4), int)
    with pytest.raises(GoalOutsideMap, match=r'goals: cell \(3, 0\) is outside the 3 x 4'):
        build_database(free, cost, [(3, 0)])
    with pytest.raises(GoalOccupied, match=r'goals: cell \(1, 1\) is an obstacle'):
        build_database(free, cost, [(0, 0), (1, 1)])
    with pytest.raises(InvalidGoal, match='empty goal set'):
        build_database(free, cost, [])
    with pytest.raises(InvalidGoal, match='integers'):
        build_database(free, cost, [(0.5, 1)])
    with pytest.raises(InvalidGrid, match=r'costs: expected shape \(3, 4\)'):
        build_database(free, np.zeros((4, 3), int), [(0, 0)])
    with pytest.raises(InvalidGrid, match=r'costs: cost of free cell \(0, 2\) in layer 0 is -1'):
        c = cost.copy()
        c[0, 2] = -1
        build_database(free, c, [(0, 0)])
    with pytest.raises(InvalidGrid, match='nan'):
        c = cost.astype(float)
        c[2, 3] = np.nan
        build_database(free, c, [(0, 0)])
    with pytest.raises(InvalidGrid, match='must be integers'):
        build_database(free, cost + 0.5, [(0, 0)])
    with pytest.raises(InvalidGrid, match='free: expected a 2-D array'):
        build_database(np.ones(4, bool), cost, [(0, 0)])
    with pytest.raises(InvalidGrid, match='free: a numeric map must hold only 0 and 1'):
        build_database(np.full((3, 4), 100), cost, [(0, 0)])
    with pytest.raises(InvalidParameter, match='method'):
        build_database(free, cost, [(0, 0)], method='dijkstra')
    with pytest.raises(InvalidParameter, match='straight'):
        build_database(free, cost, [(0, 0)], straight=0)
    with pytest.raises(InvalidParameter, match='diagonal'):
        build_database(free, cost, [(0, 0)], diagonal=1.5)
    with pytest.raises(InvalidParameter, match='max_labels'):
        build_database(free, cost, [(0, 0)], max_labels=0)
    with pytest.raises(InvalidParameter, match='kernel'):
        build_database(free, cost, [(0, 0)], kernel='gpu')
    db = build_database(free, cost, [(0, 0)])
    with pytest.raises(StartOutsideMap, match=r'start: cell \(0, -1\) is outside'):
        db.front((0, -1))
    with pytest.raises(StartOccupied, match=r'start: cell \(1, 1\) is an obstacle'):
        db.query((1, 1))
    with pytest.raises(InvalidStart):
        db.routes('here')
    with pytest.raises(InvalidStart, match='empty'):
        db.coverage([])
    with pytest.raises(StartOutsideMap):
        db.labels((5, 5))
    # Obstacle costs are ignored (NaN or negative there is fine).
    c = cost.astype(float)
    c[1, 1] = np.nan
    assert build_database(free, c, [(0, 0)]).num_labels == db.num_labels


def test_error_types_mirror_nav2_codes():
    assert StartOutsideMap.error_code == 203 and GoalOutsideMap.error_code == 204
    assert StartOccupied.error_code == 205 and GoalOccupied.error_code == 206
    assert issubclass(InvalidGrid, ValueError)


@pytest.mark.parametrize('engine', ENGINES)
def test_max_labels_stops_build(engine):
    method, kernel = engine
    free = np.ones((30, 30), bool)
    cost = reference.smooth_terrain(np.random.default_rng(1), 30, 30)
    full = build_database(free, cost, [(15, 28)])
    with pytest.raises(DatabaseTooLarge, match=r'build stopped at \d+ labels, over '
                                               r'max_labels=1000') as info:
        build_database(free, cost, [(15, 28)], max_labels=1000, method=method, kernel=kernel)
    assert 1000 < info.value.labels <= full.num_labels and info.value.max_labels == 1000
    # A limit the build stays under changes nothing.
    same = build_database(free, cost, [(15, 28)], max_labels=full.num_labels, method=method,
                          kernel=kernel)
    assert_same_database(full, same)


@pytest.mark.parametrize('engine', ENGINES)
def test_progress_reports_growing_counts(engine):
    method, kernel = engine
    free = np.ones((40, 40), bool)
    cost = reference.smooth_terrain(np.random.default_rng(2), 40, 40)
    seen = []
    db = build_database(free, cost, [(20, 38)], progress=seen.append, method=method,
                        kernel=kernel)
    assert seen and seen[-1] == db.num_labels and seen == sorted(seen)


@pytest.mark.parametrize('engine', ENGINES)
def test_cancel_stops_build(engine):
    method, kernel = engine
    free = np.ones((40, 40), bool)
    cost = reference.smooth_terrain(np.random.default_rng(2), 40, 40)
    with pytest.raises(BuildCancelled, match='cancelled'):
        build_database(free, cost, [(20, 38)], cancel=lambda: True, method=method,
                       kernel=kernel)


def test_numpy_kernel_polls_cancel_every_layer():
    free = np.ones((40, 40), bool)
    cost = reference.smooth_terrain(np.random.default_rng(2), 40, 40)
    polls = []

    def cancel():
        polls.append(1)
        return len(polls) > 5

    for method in ('label_setting', 'iterative'):
        polls.clear()
        with pytest.raises(BuildCancelled):
            build_database(free, cost, [(20, 38)], cancel=cancel, method=method,
                           kernel='numpy')
        assert len(polls) == 6


@needs_numba
def test_compiled_kernel_polls_cancel_between_slices(monkeypatch):
    # The compiled build returns to Python every _PAUSE_LABELS labels to poll cancel.
    monkeypatch.setattr(compiled, '_PAUSE_LABELS', 100)
    free = np.ones((40, 40), bool)
    cost = reference.smooth_terrain(np.random.default_rng(2), 40, 40)
    full = build_database(free, cost, [(20, 38)])
    polls = []

    def cancel():
        polls.append(1)
        return len(polls) > 5

    with pytest.raises(BuildCancelled, match=r'after \d+ labels'):
        build_database(free, cost, [(20, 38)], cancel=cancel, kernel='numba')
    assert len(polls) == 6
    # Many small slices give the same database as one long run.
    assert_same_database(full, build_database(free, cost, [(20, 38)], kernel='numba'))


# -- storage and persistence ------------------------------------------------------------


@pytest.mark.parametrize('kernel', KERNELS)
def test_storage_is_compact(kernel):
    free = np.ones((60, 60), bool)
    cost = reference.smooth_terrain(np.random.default_rng(3), 60, 60)
    db = build_database(free, cost, [(30, 55)], kernel=kernel)
    assert db.columns.dtype == np.int32
    # 8 bytes per label and its 1-byte successor hint, plus an 8-byte offset per cell.
    assert db.nbytes == 9 * db.num_labels + 8 * (60 * 60 + 1)


def test_save_load_round_trip_and_refusals(tmp_path):
    rng = np.random.default_rng(4)
    free, cost = _random_map(rng, 20)
    goal = tuple(np.argwhere(free)[0])
    db = build_database(free, cost, [goal])
    path = tmp_path / 'db.npz'
    db.save(path)
    back = ParetoDatabase.load(path, fingerprint=db.fingerprint)
    assert_same_database(db, back)
    assert ParetoDatabase.load(path, kernel='numpy').query(
        tuple(np.argwhere(free)[-1])).counts == back.query(tuple(np.argwhere(free)[-1])).counts
    assert back.fingerprint == db.fingerprint and back.method == db.method
    start = tuple(np.argwhere(free)[-1])
    a, b = db.query(start), back.query(start)
    assert a.front.tolist() == b.front.tolist() and a.counts == b.counts
    assert np.array_equal(a.coverage, b.coverage)
    # A file built for another goal, costs or parameters is refused as stale.
    from cellmap_planner import database_fingerprint, StaleDatabase, CorruptDatabase
    from cellmap_planner import DatabaseFileError
    other = database_fingerprint(free, cost + 1, [goal])
    with pytest.raises(StaleDatabase, match='built for other inputs'):
        ParetoDatabase.load(path, fingerprint=other)
    assert database_fingerprint(free, cost, [goal]) == db.fingerprint
    assert database_fingerprint(free, cost, [goal], diagonal=15) != db.fingerprint
    # Truncated, flipped and foreign files are refused as corrupt, never used.
    raw = path.read_bytes()
    (tmp_path / 'cut.npz').write_bytes(raw[:len(raw) // 2])
    with pytest.raises(CorruptDatabase):
        ParetoDatabase.load(tmp_path / 'cut.npz')
    flipped = bytearray(raw)
    for pos in (len(raw) // 3, len(raw) // 2, 2 * len(raw) // 3):
        flipped[pos] ^= 0xFF
    (tmp_path / 'flip.npz').write_bytes(bytes(flipped))
    with pytest.raises(CorruptDatabase):
        ParetoDatabase.load(tmp_path / 'flip.npz')
    (tmp_path / 'junk.npz').write_bytes(b'not a database')
    with pytest.raises(CorruptDatabase):
        ParetoDatabase.load(tmp_path / 'junk.npz')
    np.savez(tmp_path / 'other.npz', x=np.arange(3))
    with pytest.raises(CorruptDatabase, match='missing'):
        ParetoDatabase.load(tmp_path / 'other.npz')
    with pytest.raises(DatabaseFileError, match='no such database file'):
        ParetoDatabase.load(tmp_path / 'absent.npz')
    # save() writes exactly the given path, atomically (no temporary left behind).
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ['db.npz', 'cut.npz', 'flip.npz', 'junk.npz', 'other.npz'])


@needs_numba
def test_compiled_build_across_many_output_chunks(monkeypatch):
    # Tiny output chunks and pool force every growth path of the compiled builds.
    monkeypatch.setattr(compiled, '_CHUNK_LABELS', 7)
    rng = np.random.default_rng(41)
    free = np.ones((18, 18), bool)
    free[4:14, 9] = False
    for layers in (1, 2):
        costs = reference.smooth_terrain(rng, 18, 18) if layers == 1 else np.stack(
            [reference.smooth_terrain(rng, 18, 18), reference.smooth_terrain(rng, 18, 18)])
        goal = (9, 16)
        a = build_database(free, costs, [goal], kernel='numpy')
        b = build_database(free, costs, [goal], kernel='numba')
        assert a.num_labels > 50
        assert_same_database(a, b)


@pytest.mark.parametrize('top', [2 ** 31 - 1, 2 ** 31])
def test_every_engine_stores_the_same_dtype_at_the_int32_boundary(top):
    # A label value of exactly 2**31 - 1 fits int32, one more does not (found by fuzzing:
    # the kernels disagreed at the boundary).
    dbs = build_all(np.ones((1, 1), bool), [[top]], [(0, 0)])
    assert dbs[0].columns.dtype == (np.int32 if top < 2 ** 31 else np.int64)
    assert dbs[0].labels((0, 0)).tolist() == [[0, top]]


@pytest.mark.parametrize('epsilon', [0.0, 0.05])
def test_a_query_without_counts_and_coverage_has_the_same_front_and_routes(epsilon):
    rng = np.random.default_rng(17)
    free = rng.random((14, 16)) > 0.15
    free[0, 0] = free[13, 15] = True
    cost = rng.integers(0, 50, (14, 16))
    db = build_database(free, cost, [(13, 15)], kernel='numpy', epsilon=epsilon)
    for start in [(0, 0), [(0, 0), (2, 3)]]:
        full = db.query(start)
        short = db.query(start, counts=False, coverage=False)
        assert short.counts is None and short.coverage is None
        assert short.front.tolist() == full.front.tolist()
        assert [r.tolist() for r in short.routes] == [r.tolist() for r in full.routes]
        assert short.start.tolist() == full.start.tolist()
        assert (full.counts is None) == (epsilon > 0)
