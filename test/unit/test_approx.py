"""
Tests of the epsilon-approximate database against the exact one, cell by cell.

For every free cell and every exact Pareto-optimal vector ``v`` the database
must hold a vector ``u`` of a real path with ``u <= (1 + epsilon) v``
(checked in exact rational arithmetic), its vectors must be mutually
non-dominated and no more than the exact labels of the cell, every route is
re-walked by ``reference.walk_route`` (a simple path, its costs re-added)
and so is every stored vector, support labels included.  The maps: random
grids, smooth terrain and small Nav2-like inflation costmaps made here.

Below :data:`~cellmap_planner.engine.approx.MIN_EPSILON` a build gives the
exact labels; the tests of the approximate builds lower it (fixture
``thin_always``) so that they run at every epsilon.
"""

from fractions import Fraction
import os

from cellmap_planner import (build_database, CorruptDatabase, DatabaseTooLarge,
                             InvalidParameter, ParetoDatabase, StaleDatabase)
from cellmap_planner.database import database_fingerprint
from cellmap_planner.engine import approx, compiled, stores
from cellmap_planner.engine.common import Watch
from cellmap_planner.errors import CountsUnavailable
from cellmap_planner.graph import GridGraph
import numpy as np
import pytest
import reference

needs_numba = pytest.mark.skipif(not compiled.AVAILABLE,
                                 reason=f'numba unavailable: {compiled.IMPORT_ERROR}')
KERNELS = [pytest.param('numba', marks=needs_numba), 'numpy']
EPSILONS = (0.001, 0.01, 0.05, 0.2)
#: The long profile (``CELLMAP_FUZZ=long``, as the fuzz tests) checks more maps of the
#: slow kinds (three objectives; both kernels); the suite's default keeps it within time.
LONG = os.environ.get('CELLMAP_FUZZ', 'ci') == 'long'


# ---------------------------------------------------------------------------- maps

def inflation_map(rng, height, width, *, racks=4, clutter=6, resolution=0.05):
    """
    Return ``(free, cost)``: racks and boxes with a Nav2-like inflation cost.

    Cost 100 up to 0.25 m from an obstacle, ``floor(99 exp(-3 (d - 0.25)))``
    up to 0.55 m, 0 beyond (the rule of Nav2's inflation layer), d by brute
    force over the obstacle cells.
    """
    obstacles = np.zeros((height, width), dtype=bool)
    for _ in range(racks):
        r = int(rng.integers(1, height - 3))
        c = int(rng.integers(0, width - 4))
        obstacles[r:r + 2, c:c + int(rng.integers(4, max(5, width // 2)))] = True
    for _ in range(clutter):
        r, c = (int(v) for v in rng.integers(0, (height, width)))
        obstacles[r:r + int(rng.integers(1, 3)), c:c + int(rng.integers(1, 3))] = True
    rows, cols = np.nonzero(obstacles)
    grid_r, grid_c = np.mgrid[0:height, 0:width]
    if len(rows):
        d2 = ((grid_r[..., None] - rows) ** 2 + (grid_c[..., None] - cols) ** 2).min(axis=-1)
        d = np.sqrt(d2) * resolution
    else:
        d = np.full((height, width), np.inf)
    cost = np.where(d <= 0.25, 100, np.where(d <= 0.55, np.floor(99 * np.exp(-3 * (d - 0.25))),
                                             0)).astype(np.int64)
    free = ~obstacles
    cost[~free] = 0
    return free, cost


def random_free_cells(rng, free, count):
    cells = np.argwhere(free)
    pick = rng.choice(len(cells), size=min(count, len(cells)), replace=False)
    return [tuple(int(v) for v in cells[i]) for i in pick]


def instances(seed, count, layers=1):
    """Yield ``(name, free, costs, goals)``: random grids, smooth terrain, inflation maps."""
    rng = np.random.default_rng(seed)
    for i in range(count):
        kind = i % 3
        h, w = (int(v) for v in rng.integers(6, 26, size=2))
        if kind == 0:
            p = reference.random_problem(rng, h, w, obstacle_p=float(rng.uniform(0, 0.35)),
                                         n_goals=int(rng.integers(1, 4)), n_layers=layers,
                                         cost_max=int(rng.choice([1, 9, 100, 1000])))
            yield f'random {i}', p.free, p.costs, p.goals
            continue
        if kind == 1:
            free = rng.random((h, w)) >= float(rng.uniform(0, 0.25))
            costs = np.stack([reference.smooth_terrain(rng, h, w) for _ in range(layers)])
        else:
            h, w = h + 10, w + 10
            free, cost = inflation_map(rng, h, w)
            costs = [cost] + [reference.smooth_terrain(rng, h, w) for _ in range(layers - 1)]
            costs = np.stack(costs)
        if not free.any():
            free[0, 0] = True
        costs = costs * free
        goals = random_free_cells(rng, free, int(rng.integers(1, 3)))
        yield f'{"smooth" if kind == 1 else "inflation"} {i}', free, costs, goals


@pytest.fixture
def thin_always(monkeypatch):
    """Make every build with epsilon > 0 an approximate one (no exact fallback)."""
    monkeypatch.setattr(approx, 'MIN_EPSILON', {2: 0.0, 3: 0.0})


@pytest.fixture
def merge_always(monkeypatch):
    """Make every two-objective stream build an apex sweep (labels merged at every epsilon)."""
    monkeypatch.setattr(approx, 'MERGE_EPSILON', 0.0)


# ---------------------------------------------------------------------------- checks

def cell_sets(db, visible_only=True):
    """Yield ``(flat cell, vectors int64 (m, D))`` for every cell of a database."""
    off, cols = db.offsets, db.columns.astype(np.int64)
    vis = db.visible
    for c in range(len(off) - 1):
        ids = np.arange(off[c], off[c + 1])
        if visible_only:
            ids = ids[vis[ids]]
        yield c, cols[:, ids].T


def assert_guarantee(approx_db, exact_db, epsilon):
    """Assert (G), the antichain, the label bound and the routes, cell by cell."""
    assert approx_db.epsilon == epsilon and exact_db.epsilon == 0
    # A sufficient test in int64 (num / den <= epsilon), the exact one where it fails.
    den = 1 << 30
    num = int(Fraction(epsilon) * den)
    bound = 1 + Fraction(epsilon)   # the exact value of the float
    for (c, u), (_, v) in zip(cell_sets(approx_db), cell_sets(exact_db)):
        assert (len(u) == 0) == (len(v) == 0), c
        assert len(u) <= len(v), f'cell {c}: {len(u)} vectors, the exact database has {len(v)}'
        if len(u) == 0:
            continue
        # Mutually non-dominated (and distinct).
        below = (u[:, None, :] <= u[None, :, :]).all(axis=2)
        assert below.sum() == len(u), f'cell {c}: dominated vectors {u.tolist()}'
        covered = (u[None, :, :] * den <= v[:, None, :] * (den + num)).all(axis=2).any(axis=1)
        for row in v[~covered].tolist():
            limit = [bound * x for x in row]
            assert any(all(int(x) <= lim for x, lim in zip(cand, limit)) for cand in u.tolist()), \
                f'cell {c}: no stored vector within (1 + {epsilon}) of {row}: {u.tolist()}'


def assert_all_stored_walk(db, sample=None):
    """Re-walk the route of every stored vector (or of ``sample`` random ones), support too."""
    assert db.moves is not None, 'the exact labels: their routes are checked by the queries'
    graph = GridGraph(db._problem)
    ids = np.arange(db.columns.shape[1])
    if sample is not None and sample < len(ids):
        ids = np.sort(np.random.default_rng(0).choice(ids, size=sample, replace=False))
    routes = approx.walk_routes(db._labels, graph, ids, db.kernel)
    free, costs, goals = db.free, db.costs, [tuple(g) for g in db.goals]
    cells = np.searchsorted(db.offsets, ids, side='right') - 1
    for i, cell, route in zip(ids.tolist(), cells.tolist(), routes):
        assert tuple(route[0]) == divmod(cell, db.shape[1])
        assert reference.walk_route(free, costs, goals, route) == \
            tuple(int(x) for x in db.columns[:, i])


def assert_queries(db, exact_db, start):
    """Check front, routes and coverage of one start (cell or area) against the exact front."""
    q = db.query(start)
    assert q.counts is None
    assert q.front.tolist() == db.front(start).tolist()
    assert [r.tolist() for r in q.routes] == [r.tolist() for r in db.routes(start)]
    assert np.array_equal(q.coverage, db.coverage(start))
    assert len(q.routes) == len(q.front)
    goals = [tuple(g) for g in db.goals]
    covered = np.zeros(db.shape, dtype=bool)
    for route, row in zip(q.routes, q.front):
        assert reference.walk_route(db.free, db.costs, goals, route, start=start) == \
            tuple(row)
        covered[route[:, 0], route[:, 1]] = True
    assert np.array_equal(covered, q.coverage)
    exact = exact_db.front(start)
    bound = 1 + Fraction(db.epsilon)
    for v in exact.tolist():
        assert any(all(int(x) <= bound * y for x, y in zip(u, v)) for u in q.front.tolist())
    if len(q.front):
        assert (q.front[:, None, :] <= q.front[None, :, :]).all(axis=2).sum() == len(q.front)


# ---------------------------------------------------------------------------- the guarantee

@pytest.mark.parametrize('epsilon', EPSILONS)
@pytest.mark.parametrize('kernel', KERNELS)
def test_guarantee_on_every_cell_two_objectives(kernel, epsilon, thin_always):
    for name, free, costs, goals in instances(11, 18):
        exact = build_database(free, costs, goals, kernel=kernel)
        db = build_database(free, costs, goals, kernel=kernel, epsilon=epsilon)
        assert_guarantee(db, exact, epsilon)
        assert_all_stored_walk(db)
        rng = np.random.default_rng(len(name))
        for start in random_free_cells(rng, free, 3):
            assert_queries(db, exact, start)
        assert_queries(db, exact, random_free_cells(rng, free, 3))


@pytest.mark.parametrize('epsilon', EPSILONS)
@pytest.mark.parametrize('kernel', KERNELS)
def test_guarantee_on_every_cell_three_objectives(kernel, epsilon, thin_always):
    for name, free, costs, goals in instances(23, 9 if LONG else 4, layers=2):
        exact = build_database(free, costs, goals, kernel=kernel)
        db = build_database(free, costs, goals, kernel=kernel, epsilon=epsilon)
        assert db.num_objectives == 3
        assert_guarantee(db, exact, epsilon)
        assert_all_stored_walk(db)
        rng = np.random.default_rng(len(name))
        for start in random_free_cells(rng, free, 2):
            assert_queries(db, exact, start)


@needs_numba
@pytest.mark.parametrize('layers', [1, 2, 3])
def test_numba_and_numpy_build_identical_databases(layers, thin_always):
    count = (12 if layers < 3 else 4) if LONG else (6 if layers == 1 else 3 if layers == 2 else 2)
    for _, free, costs, goals in instances(31 + layers, count, layers):
        for epsilon in EPSILONS:
            a = build_database(free, costs, goals, kernel='numpy', epsilon=epsilon)
            b = build_database(free, costs, goals, kernel='numba', epsilon=epsilon)
            assert a.same_labels(b) and b.same_labels(a)
            assert a.columns.dtype == b.columns.dtype
            start = tuple(int(v) for v in np.argwhere(free)[-1])
            assert [r.tolist() for r in a.routes(start)] == [r.tolist() for r in b.routes(start)]


@pytest.mark.parametrize('epsilon', EPSILONS)
@pytest.mark.parametrize('kernel', KERNELS)
def test_guarantee_with_merged_labels_at_every_epsilon(kernel, epsilon, thin_always,
                                                       merge_always):
    """The apex sweep keeps (G) on every cell, also at the epsilons where it does not pay."""
    for name, free, costs, goals in instances(17, 12):
        exact = build_database(free, costs, goals, kernel=kernel)
        db = build_database(free, costs, goals, kernel=kernel, epsilon=epsilon)
        assert_guarantee(db, exact, epsilon)
        assert_all_stored_walk(db)
        rng = np.random.default_rng(len(name) + 1)
        for start in random_free_cells(rng, free, 2):
            assert_queries(db, exact, start)


@needs_numba
def test_merges_prune_the_sweep_and_both_kernels_agree(thin_always, merge_always, monkeypatch):
    """
    Merged labels are not swept, and (G) still holds.

    The sweep takes fewer labels than the exact one on the warehouse, at
    most as many on the random maps.

    On a Nav2-like warehouse (layer cells sorted by the compiled build) and
    random maps, numba and numpy build the same database with merges.
    """
    from cellmap_planner.io.robot_maps import warehouse_map
    world = warehouse_map((120, 140), seed=1)
    maps = [('warehouse', world.free, world.cost[None], [world.goal])]
    maps += list(instances(23, 4))
    monkeypatch.setattr(approx, '_SORTED_CELLS', 0)
    for name, free, costs, goals in maps:
        exact = build_database(free, costs, goals, kernel='numpy')
        graph = GridGraph(exact._problem)
        for epsilon in (0.01, 0.05):
            swept = {}
            for window in (True, False):
                with monkeypatch.context() as patch:
                    if not window:
                        patch.setattr(approx, 'merge_window', lambda graph, epsilon: 0)
                    watch = Watch(10 ** 9)
                    approx.build(graph, watch, epsilon, 'numpy')
                    swept[window] = watch.work
            # The plain sweep sweeps every exact label but the goals' own.
            assert swept[False] + len(graph.goals) == exact.num_labels, name
            fewer = swept[True] < swept[False]
            assert fewer or (name != 'warehouse' and swept[True] == swept[False]), name
            a = build_database(free, costs, goals, kernel='numpy', epsilon=epsilon)
            b = build_database(free, costs, goals, kernel='numba', epsilon=epsilon)
            assert a.same_labels(b) and b.same_labels(a), name
            assert_guarantee(b, exact, epsilon)
            assert_all_stored_walk(b)


@needs_numba
def test_sorting_the_layers_changes_nothing(thin_always, monkeypatch):
    """The compiled stream build sorts each layer's cells on large maps: the same database."""
    from cellmap_planner.io.robot_maps import warehouse_map
    world = warehouse_map((120, 140), seed=1)
    for epsilon in (0.001, 0.02, 0.05):
        plain = build_database(world.free, world.cost, [world.goal], kernel='numba',
                               epsilon=epsilon)
        with monkeypatch.context() as patch:
            patch.setattr(approx, '_SORTED_CELLS', 0)
            sorted_ = build_database(world.free, world.cost, [world.goal], kernel='numba',
                                     epsilon=epsilon)
        assert sorted_.same_labels(plain) and plain.moves is not None


def test_guarantee_on_a_larger_inflation_map(thin_always):
    rng = np.random.default_rng(5)
    free, cost = inflation_map(rng, 70, 90, racks=9, clutter=20)
    goals = random_free_cells(rng, free, 1)
    exact = build_database(free, cost, goals, kernel='numpy')
    for epsilon in (0.01, 0.05):
        db = build_database(free, cost, goals, kernel='numpy', epsilon=epsilon)
        assert_guarantee(db, exact, epsilon)
        assert db.num_labels < exact.num_labels
        assert_all_stored_walk(db, sample=400)


@pytest.mark.parametrize('kernel', KERNELS)
def test_guarantee_on_a_nav2_like_warehouse(kernel, thin_always):
    from cellmap_planner.io.robot_maps import warehouse_map
    world = warehouse_map((150, 170), seed=3)
    exact = build_database(world.free, world.cost, [world.goal], kernel=kernel)
    for epsilon in (0.01, 0.05):
        db = build_database(world.free, world.cost, [world.goal], kernel=kernel,
                            epsilon=epsilon)
        assert_guarantee(db, exact, epsilon)
        assert_all_stored_walk(db, sample=300)
        assert_queries(db, exact, world.start)
        assert db.num_labels < exact.num_labels


def test_zero_epsilon_is_the_exact_database_bit_for_bit():
    for _, free, costs, goals in instances(3, 6):
        for kernel in ('numpy',) + (('numba',) if compiled.AVAILABLE else ()):
            exact = build_database(free, costs, goals, kernel=kernel)
            for zero in (0, 0.0, np.float64(0)):
                db = build_database(free, costs, goals, kernel=kernel, epsilon=zero)
                assert db.same_labels(exact) and exact.same_labels(db)
                assert db.epsilon == 0.0 and db.exact and db.moves is None
                assert db.fingerprint == exact.fingerprint == \
                    database_fingerprint(free, costs, goals)
                assert db.columns.dtype == exact.columns.dtype
                assert np.array_equal(db.columns, exact.columns)


def test_an_approximate_build_runs_from_min_epsilon_on():
    # The rule: from MIN_EPSILON of its number of objectives on (three and more share one).
    for nobj in (2, 3, 4, 5):
        least = approx.MIN_EPSILON[min(nobj, 3)]
        assert approx.thins(nobj, least) and approx.thins(nobj, 1.0)
        assert not approx.thins(nobj, least * (1 - 1e-9)) and not approx.thins(nobj, 0.0)
    assert approx.MIN_EPSILON[2] <= approx.MIN_EPSILON[3]
    # At MIN_EPSILON itself the build thins: moves and fewer labels than the exact one.
    free = np.ones((24, 24), dtype=bool)
    costs = reference.smooth_terrain(np.random.default_rng(3), 24, 24)
    exact = build_database(free, costs, [(12, 21)])
    db = build_database(free, costs, [(12, 21)], epsilon=approx.MIN_EPSILON[2])
    assert db.moves is not None and db.num_labels < exact.num_labels
    assert_guarantee(db, exact, approx.MIN_EPSILON[2])


@pytest.mark.parametrize('kernel', KERNELS)
def test_below_min_epsilon_the_database_is_the_exact_one(kernel, tmp_path):
    for _, free, costs, goals in instances(17, 6):
        exact = build_database(free, costs, goals, kernel=kernel)
        epsilon = approx.MIN_EPSILON[2] / 2
        db = build_database(free, costs, goals, kernel=kernel, epsilon=epsilon)
        assert db.epsilon == epsilon and not db.exact and db.moves is None
        assert np.array_equal(db.offsets, exact.offsets)
        assert np.array_equal(db.columns, exact.columns)
        assert db.num_labels == exact.num_labels and db.num_support == 0
        assert db.fingerprint == database_fingerprint(free, costs, goals, epsilon=epsilon)
        assert_guarantee(db, exact, epsilon)
        rng = np.random.default_rng(len(goals))
        for start in random_free_cells(rng, free, 3):
            assert_queries(db, exact, start)
            assert db.front(start).tolist() == exact.front(start).tolist()
            with pytest.raises(CountsUnavailable):
                db.path_counts(start)
        db.save(tmp_path / 'db.npz')
        back = ParetoDatabase.load(tmp_path / 'db.npz', fingerprint=db.fingerprint)
        assert back.same_labels(db) and db.same_labels(back) and back.moves is None
    # Three objectives: below their own least epsilon.
    for _, free, costs, goals in instances(19, 2, layers=2):
        epsilon = approx.MIN_EPSILON[3] / 2
        assert approx.thins(2, epsilon) and not approx.thins(3, epsilon)
        db = build_database(free, costs, goals, kernel=kernel, epsilon=epsilon)
        assert db.moves is None and db.same_labels(db)
        assert np.array_equal(db.columns, build_database(free, costs, goals).columns)


def test_path_counts_are_refused_and_query_has_none():
    free = np.ones((4, 5), dtype=bool)
    cost = np.arange(20).reshape(4, 5) % 4
    db = build_database(free, cost, [(0, 4)], epsilon=0.1, kernel='numpy')
    with pytest.raises(CountsUnavailable, match='approximate'):
        db.path_counts((3, 0))
    assert db.query((3, 0)).counts is None
    assert not db.exact and db.epsilon == 0.1
    assert CountsUnavailable.error_code == 201


# ---------------------------------------------------------------------------- arguments

@pytest.mark.parametrize('bad', [-0.1, float('nan'), float('inf'), True, '0.1', None, [0.1]])
def test_bad_epsilon_is_refused(bad):
    free = np.ones((3, 3), dtype=bool)
    with pytest.raises(InvalidParameter, match='epsilon'):
        build_database(free, np.zeros((3, 3), int), [(0, 0)], epsilon=bad)
    with pytest.raises(InvalidParameter, match='epsilon'):
        database_fingerprint(free, np.zeros((3, 3), int), [(0, 0)], epsilon=bad)


def test_epsilon_needs_label_setting():
    free = np.ones((3, 3), dtype=bool)
    with pytest.raises(InvalidParameter, match='label_setting'):
        build_database(free, np.zeros((3, 3), int), [(0, 0)], epsilon=0.1, method='iterative')


def test_max_labels_bounds_an_approximate_build():
    rng = np.random.default_rng(2)
    free = np.ones((30, 30), dtype=bool)
    cost = reference.smooth_terrain(rng, 30, 30)
    with pytest.raises(DatabaseTooLarge):
        build_database(free, cost, [(0, 0)], epsilon=0.01, max_labels=100, kernel='numpy')


def test_a_refused_build_says_which_epsilon_fits():
    rng = np.random.default_rng(2)
    free = np.ones((40, 40), dtype=bool)
    cost = reference.smooth_terrain(rng, 40, 40)
    exact = build_database(free, cost, [(0, 0)])
    graph = GridGraph(exact._problem)
    # max_labels bounds the elements a build creates.
    sizes = {eps: approx.build(graph, Watch(10 ** 9), eps, exact.kernel).created
             for eps in approx.PROBE_EPSILONS}
    assert sizes[0.2] <= sizes[0.05] <= sizes[0.01] < exact.num_labels
    for limit, expect in ((sizes[0.01], 0.01), (sizes[0.05], 0.05), (sizes[0.2], 0.2)):
        with pytest.raises(DatabaseTooLarge, match=f'fits: epsilon={expect:g} .checked') as info:
            build_database(free, cost, [(0, 0)], max_labels=limit)
        assert info.value.max_labels == limit and info.value.labels > limit
    with pytest.raises(DatabaseTooLarge, match='no approximate database'):
        build_database(free, cost, [(0, 0)], max_labels=sizes[0.2] - 1)
    # A refused approximate build only tries larger epsilons.
    with pytest.raises(DatabaseTooLarge, match='epsilon=0.05'):
        build_database(free, cost, [(0, 0)], max_labels=sizes[0.05], epsilon=0.01)


@needs_numba
def test_warmup_compiles_the_approximate_kernels():
    assert approx.warmup() > 0.0


def test_epsilon_ratio_is_below_epsilon_and_exact():
    free = np.ones((5, 5), dtype=bool)
    for epsilon in EPSILONS + (1e-12, 3.0, 1e6):
        for top in (9, 2 ** 40):
            graph = GridGraph(build_database(free, np.full((5, 5), top), [(0, 0)])._problem)
            num, den = approx.epsilon_ratio(graph, epsilon)
            assert den & (den - 1) == 0 and 0 <= Fraction(num, den) <= Fraction(epsilon)
            # The tests of the build stay in int64.
            assert (top * 27 + 1) * (num + den) < 2 ** 63


# ---------------------------------------------------------------------------- files

def test_save_load_round_trip_with_epsilon_in_the_fingerprint(tmp_path):
    rng = np.random.default_rng(4)
    free, cost = inflation_map(rng, 30, 40)
    goals = random_free_cells(rng, free, 2)
    db = build_database(free, cost, goals, epsilon=0.05, kernel='numpy')
    exact = build_database(free, cost, goals, kernel='numpy')
    fp = database_fingerprint(free, cost, goals, epsilon=0.05)
    assert db.fingerprint == fp != exact.fingerprint
    assert fp != database_fingerprint(free, cost, goals, epsilon=0.01)
    path = tmp_path / 'approx.npz'
    db.save(path)
    back = ParetoDatabase.load(path, fingerprint=fp)
    assert back.same_labels(db) and db.same_labels(back)
    assert back.epsilon == 0.05 and back.fingerprint == fp
    start = random_free_cells(rng, free, 1)[0]
    assert back.front(start).tolist() == db.front(start).tolist()
    assert [r.tolist() for r in back.routes(start)] == [r.tolist() for r in db.routes(start)]
    with pytest.raises(StaleDatabase):
        ParetoDatabase.load(path, fingerprint=exact.fingerprint)
    # An exact file (no epsilon in it) reads as epsilon 0.
    exact.save(tmp_path / 'exact.npz')
    old = ParetoDatabase.load(tmp_path / 'exact.npz', fingerprint=exact.fingerprint)
    assert old.epsilon == 0.0 and old.exact and old.same_labels(exact)
    with np.load(tmp_path / 'exact.npz') as archive:
        assert 'epsilon' not in archive.files


def test_damaged_approximate_file_is_refused(tmp_path):
    from cellmap_planner.store import storage
    free = np.ones((6, 6), dtype=bool)
    cost = np.arange(36).reshape(6, 6) % 5
    db = build_database(free, cost, [(0, 0)], epsilon=0.1, kernel='numpy')
    path = tmp_path / 'a.npz'
    db.save(path)
    with np.load(path) as archive:
        data = {k: archive[k] for k in archive.files}
    for change in ('drop_moves', 'bad_moves', 'bad_epsilon'):
        arrays = {k: v for k, v in data.items() if k != 'digest'}
        if change == 'drop_moves':
            del arrays['moves']
        elif change == 'bad_moves':
            arrays['moves'] = np.full_like(arrays['moves'], 9)
        else:
            arrays['epsilon'] = np.array(-1.0)
        np.savez(tmp_path / 'b.npz', digest=np.array(storage.file_digest(arrays)), **arrays)
        with pytest.raises(CorruptDatabase):
            ParetoDatabase.load(tmp_path / 'b.npz')


# ---------------------------------------------------------------------------- command line

def test_cli_plan_with_epsilon(tmp_path, capsys):
    import json
    from cellmap_planner.io.demo_world import load_demo_world
    from cellmap_planner import cli
    world = load_demo_world()
    code = cli.main(['plan', '--epsilon', '0.05', '--out', str(tmp_path), '--no-plots'])
    out = capsys.readouterr().out
    assert code == 0
    assert 'epsilon 0.05' in out and 'approximate Pareto front' in out
    doc = json.loads((tmp_path / 'front.json').read_text())
    assert doc['epsilon'] == 0.05 and doc['counts'] is None and doc['total_paths'] is None
    exact = build_database(world.free, world.cost, [world.goal_cell])
    front = np.array(doc['front'])
    for route, vector in zip(doc['routes'], doc['front']):
        assert reference.walk_route(world.free, world.cost, [world.goal_cell],
                                    np.array(route['cells']),
                                    start=[world.start_cell]) == tuple(vector)
    for v in exact.front(world.start_cell).tolist():
        assert (front <= (1 + Fraction(0.05)) * np.array(v, dtype=object)).all(axis=1).any()
    assert cli.main(['plan', '--epsilon', '-1', '--out', str(tmp_path), '--no-plots']) == 2
    assert 'epsilon' in capsys.readouterr().err


def brute_least_cover(front, epsilon):
    """Return the size of a least subset of ``front`` covering it within (1 + epsilon)."""
    from itertools import combinations
    bound = 1 + Fraction(epsilon)
    rows = [tuple(int(x) for x in r) for r in front]
    for size in range(1, len(rows) + 1):
        for pick in combinations(rows, size):
            if all(any(all(u[i] <= bound * v[i] for i in range(len(v))) for u in pick)
                   for v in rows):
                return size
    return 0


def test_least_labels_is_the_least_cover_and_bounds_every_build(thin_always):
    from suite.approx import least_labels
    checked = 0
    for _, free, costs, goals in instances(41, 9):
        exact = build_database(free, costs, goals, kernel='numpy')
        for epsilon in EPSILONS:
            least = least_labels(exact.offsets, exact.columns, epsilon)
            db = build_database(free, costs, goals, kernel='numpy', epsilon=epsilon)
            assert least <= db.num_labels <= exact.num_labels
            small = [v for _, v in cell_sets(exact) if 0 < len(v) <= 7]
            flat = [c for c, v in cell_sets(exact) if 0 < len(v) <= 7]
            for c, v in list(zip(flat, small))[:40]:
                one = least_labels(exact.offsets[c:c + 2] - exact.offsets[c],
                                   exact.columns[:, exact.offsets[c]:exact.offsets[c + 1]],
                                   epsilon)
                assert one == brute_least_cover(v, epsilon), (c, v.tolist(), epsilon)
                checked += 1
    assert checked > 500


@pytest.mark.parametrize('kernel', KERNELS)
def test_every_kind_of_store_answers_through_one_interface(kernel):
    # Exact, approximate, and epsilon > 0 below MIN_EPSILON (the exact labels with the
    # answers of an approximate database): the database only delegates to its store.
    free = np.ones((20, 22), dtype=bool)
    free[5:15, 10] = False
    costs = reference.smooth_terrain(np.random.default_rng(5), 20, 22)
    goal = [(10, 19)]
    kinds = {'exact': 0.0, 'approximate': 0.05, 'exact labels': approx.MIN_EPSILON[2] / 2}
    dbs = {k: build_database(free, costs, goal, kernel=kernel, epsilon=e)
           for k, e in kinds.items()}
    assert isinstance(dbs['exact']._labels, stores.ExactLabels)
    assert isinstance(dbs['approximate']._labels, stores.ApproxLabels)
    assert isinstance(dbs['exact labels']._labels, stores.ExactLabels)
    assert dbs['exact labels'].successors is not None and dbs['approximate'].successors is None
    for name, db in dbs.items():
        assert isinstance(db._labels, stores.LabelStore)
        for start in [(2, 2), (18, 1), [(2, 2), (3, 5)]]:
            q = db.query(start)
            assert q.front.tolist() == db.front(start).tolist()
            assert [r.tolist() for r in q.routes] == [r.tolist() for r in db.routes(start)]
            assert np.array_equal(q.coverage, db.coverage(start))
            for route in q.routes:
                assert q.coverage[route[:, 0], route[:, 1]].all()
            if db.exact:
                assert list(q.counts) == db.path_counts(start)
            else:
                assert q.counts is None
                # Its coverage is that of its routes.
                cover = np.zeros(db.shape, dtype=bool)
                for route in q.routes:
                    cover[route[:, 0], route[:, 1]] = True
                assert np.array_equal(q.coverage, cover)
            alt = db.alternatives(start, max_routes=3, coverage=True)
            assert (alt.counts is None) == (not db.exact)
            assert np.array_equal(alt.coverage, q.coverage)
