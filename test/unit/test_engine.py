"""
Tests of the engine layer: one interface, one narrowing rule, identical DAGs, no shared state.

The database facade delegates every query step to an engine; these tests
hold the engines to one contract (the same DAG, the same counts, the same
routes for the same roots) and the facade to its promises (no state kept
between queries, safe from several threads, counting only when asked).
"""

import threading

from cellmap_planner import build_database, ParetoDatabase
from cellmap_planner.engine import compiled, get_engine, KERNELS
from cellmap_planner.engine.common import index_dtype, storage_dtype, working_dtype
from cellmap_planner.engine.interface import Engine
from cellmap_planner.engine.numpy_query import find_labels
from cellmap_planner.errors import InvalidParameter
from cellmap_planner.graph import GridGraph
from cellmap_planner.grid import validate_problem
import numpy as np
import pytest
import reference

needs_numba = pytest.mark.skipif(not compiled.AVAILABLE,
                                 reason=f'numba unavailable: {compiled.IMPORT_ERROR}')
KERNEL_NAMES = [pytest.param('numba', marks=needs_numba), 'numpy']
BUILDS = [pytest.param(('label_setting', 'numba'), marks=needs_numba, id='numba'),
          pytest.param(('label_setting', 'numpy'), id='numpy'),
          pytest.param(('iterative', 'numpy'), id='iterative')]


def _roots(db, starts):
    """Return ``(root ids, padded root cells)``: every label of the given start cells."""
    flat = [r * db.shape[1] + c for r, c in starts]
    ids = np.concatenate([np.arange(db.offsets[f], db.offsets[f + 1]) for f in flat])
    cells = np.searchsorted(db.offsets, ids, side='right') - 1
    return ids.astype(np.int64), GridGraph(_problem(db)).to_padded(cells)


def _problem(db):
    return validate_problem(db.free, db.costs, [tuple(g) for g in db.goals], db.straight,
                            db.diagonal)


# -- the interface ---------------------------------------------------------------------


def test_every_kernel_name_selects_an_engine():
    names = {get_engine(k).name for k in KERNELS if compiled.AVAILABLE or k != 'numba'}
    assert names == ({'numba', 'numpy'} if compiled.AVAILABLE else {'numpy'})
    assert get_engine('auto').name == ('numba' if compiled.AVAILABLE else 'numpy')
    for k in KERNELS:
        if compiled.AVAILABLE or k != 'numba':
            assert isinstance(get_engine(k), Engine)
    for bad in ('gpu', None, 3, ['numpy']):
        with pytest.raises(InvalidParameter, match='kernel'):
            get_engine(bad)


@pytest.mark.parametrize('kernel', KERNEL_NAMES)
def test_database_reports_its_engine(kernel):
    db = build_database(np.ones((2, 2), bool), np.zeros((2, 2), int), [(0, 0)], kernel=kernel)
    assert db.kernel == kernel
    with pytest.raises(AttributeError):
        db.kernel = 'numpy'


@needs_numba
def test_engines_explore_the_same_dag():
    # The DAG contract: nodes in decreasing f1 then label id, edges in motion order.
    rng = np.random.default_rng(12)
    numba, numpy = get_engine('numba'), get_engine('numpy')
    checked = 0
    for i in range(40):
        layers = 1 + i % 3
        p = reference.random_problem(rng, int(rng.integers(3, 12)), int(rng.integers(3, 12)),
                                     obstacle_p=0.2, n_goals=int(rng.integers(1, 3)),
                                     n_starts=int(rng.integers(1, 3)), n_layers=layers,
                                     cost_max=int(rng.choice([0, 1, 5])), max_free=200)
        db = build_database(p.free, p.costs, p.goals)
        ids, cells = _roots(db, p.start)
        if len(ids) == 0:
            continue
        graph = GridGraph(_problem(db))
        a = numba.explore(db.offsets, db.columns, db.successors, graph, ids, cells)
        b = numpy.explore(db.offsets, db.columns, db.successors, graph, ids, cells)
        for field in ('node_ids', 'node_f1', 'node_cells', 'edge_start', 'edge_dst',
                      'root_nodes'):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
        # Topological order: every edge goes to a later node with a smaller f1.
        src = np.repeat(np.arange(a.num_nodes), np.diff(a.edge_start))
        assert (a.edge_dst > src).all() and (a.node_f1[a.edge_dst] < a.node_f1[src]).all()
        assert np.array_equal(a.node_ids[a.root_nodes], ids)
        nodes = np.arange(a.num_nodes)
        assert numba.count(a, graph, nodes) == numpy.count(b, graph, nodes)
        assert [r.tolist() for r in numba.routes(a, graph, a.root_nodes)] == \
            [r.tolist() for r in numpy.routes(b, graph, b.root_nodes)]
        checked += 1
    assert checked > 20


@needs_numba
@pytest.mark.parametrize('objectives', [2, 3, 4])
def test_label_search_is_the_same_in_both_families(objectives):
    # The numpy search and the compiled one agree on hits, misses and empty cells.
    from cellmap_planner.engine import _numba_kernels as kernels
    rng = np.random.default_rng(objectives)
    cells = 30
    sizes = rng.integers(0, 6, size=cells)
    cols = []
    for c in range(cells):
        f1 = np.sort(rng.choice(40, size=sizes[c], replace=False)) if objectives == 2 else \
            np.sort(rng.integers(0, 6, size=sizes[c]))
        rest = rng.integers(0, 6, size=(objectives - 1, sizes[c]))
        vecs = sorted({(int(a), *map(int, r)) for a, r in zip(f1, rest.T)})
        cols.append(vecs)
    offsets = np.r_[0, np.cumsum([len(v) for v in cols])].astype(np.int64)
    columns = np.array([v for vs in cols for v in vs], dtype=np.int64).reshape(-1, objectives).T
    columns = np.ascontiguousarray(columns)
    targets, where = [], []
    for c in range(cells):
        for v in cols[c]:
            targets.append(v)
            where.append(c)
        targets.append(tuple(int(x) for x in rng.integers(0, 40, size=objectives)))
        where.append(c)
    targets = np.array(targets, dtype=np.int64).T
    where = np.array(where, dtype=np.int64)
    got = find_labels(offsets, columns, where, targets[0], targets[1:])
    for j in range(len(where)):
        c = where[j]
        want = -1
        for k in range(offsets[c], offsets[c + 1]):
            if tuple(columns[:, k]) == tuple(targets[:, j]):
                want = k
        assert got[j] == want
        assert kernels._find(columns, offsets[c], offsets[c + 1], targets[0, j],
                             np.ascontiguousarray(targets[1:, j])) == want


# -- one narrowing rule -----------------------------------------------------------------


def _graph(free, costs):
    return GridGraph(validate_problem(free, costs, [(0, 0)]))


def test_working_dtype_rule_at_the_boundary():
    # Three free cells: a candidate adds a fourth cost to a simple path of three.
    free = np.ones((1, 3), bool)
    top = (2 ** 31 - 1) // 4
    assert working_dtype(_graph(free, [[top, 0, 0]])) == np.int32
    assert working_dtype(_graph(free, [[top + 1, 0, 0]])) == np.int64
    assert working_dtype(_graph(free, np.stack([[[0, 0, 0]], [[0, top + 1, 0]]]))) == np.int64
    assert index_dtype(_graph(free, [[0, 0, 0]])) == np.int32
    assert storage_dtype(2 ** 31 - 1, np.array([1])) == np.int32
    assert storage_dtype(5, np.array([2 ** 31])) == np.int64


@pytest.mark.parametrize('build', BUILDS)
@pytest.mark.parametrize('layers', [1, 2])
@pytest.mark.parametrize('width', [2, 3])
def test_candidates_past_int32_stay_exact(build, layers, width):
    # Found while merging the narrowing rules: costs c with c * n < 2**31 - 1 but
    # c * (n + 1) beyond it.  A candidate that steps back onto the path then overflowed
    # int32: the numpy kernel took the wrapped value for a new label at the goal (the build
    # never ended), the compiled one stored negative labels with three objectives.
    method, kernel = build
    c = (2 ** 31 - 2) // width
    free = np.ones((1, width), bool)
    costs = np.full((1, width), c)
    if layers == 2:
        costs = np.stack([costs, np.arange(width).reshape(1, width) + 1])
    db = build_database(free, costs, [(0, 0)], method=method, kernel=kernel, max_labels=50)
    assert db.num_labels == width
    for col in range(width):
        bf = reference.brute_force(db.free, db.costs, (0, col), [(0, 0)])
        assert db.labels((0, col)).tolist() == bf.front.tolist()
    assert db.columns.dtype == np.int32 and (db.columns >= 0).all()


# -- queries: no hidden state, counting only when asked --------------------------------


@pytest.mark.parametrize('kernel', KERNEL_NAMES)
def test_front_routes_and_coverage_never_count(kernel, monkeypatch):
    free = np.ones((12, 12), bool)
    cost = reference.smooth_terrain(np.random.default_rng(3), 12, 12, high=5)
    db = build_database(free, cost, [(6, 11)], kernel=kernel)
    q = db.query((6, 0))
    engine = get_engine(kernel)

    def refuse(*args, **kwargs):
        raise AssertionError('counted')

    monkeypatch.setattr(type(engine), 'count', refuse)
    assert db.front((6, 0)).tolist() == q.front.tolist()
    assert [r.tolist() for r in db.routes((6, 0))] == [r.tolist() for r in q.routes]
    assert np.array_equal(db.coverage((6, 0)), q.coverage)
    with pytest.raises(AssertionError, match='counted'):
        db.path_counts((6, 0))


@pytest.mark.parametrize('kernel', KERNEL_NAMES)
def test_two_threads_query_one_database(kernel):
    rng = np.random.default_rng(8)
    free = rng.random((24, 24)) > 0.15
    free[12, 23] = True
    cost = reference.smooth_terrain(rng, 24, 24, high=20)
    db = build_database(free, cost, [(12, 23)], kernel=kernel)
    starts = [tuple(c) for c in np.argwhere(free)[::7][:16]]

    def answer(start):
        q = db.query(start)
        return (q.front.tolist(), q.counts, [r.tolist() for r in q.routes],
                q.coverage.tobytes())

    expected = {s: answer(s) for s in starts}
    errors = []

    def worker(order):
        try:
            for _ in range(3):
                for s in order:
                    if answer(s) != expected[s]:
                        errors.append(s)
        except Exception as exc:  # collected for the main thread
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(starts,)),
               threading.Thread(target=worker, args=(starts[::-1],))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in threads)
    assert errors == []


def test_query_answers_are_fresh_and_read_only():
    db = build_database(np.ones((3, 4), bool), np.arange(12).reshape(3, 4) % 3, [(0, 0)])
    a, b = db.query((2, 3)), db.query((2, 3))
    assert a is not b and a.front is not b.front
    for array in (a.front, a.coverage, a.start) + a.routes:
        assert not array.flags.writeable
    # The one-answer methods hand out arrays of the caller's own.
    assert db.routes((2, 3))[0].flags.writeable and db.coverage((2, 3)).flags.writeable


# -- the facade delegates save and load -------------------------------------------------


def test_storage_reads_what_the_facade_writes(tmp_path):
    from cellmap_planner.store import storage
    db = build_database(np.ones((4, 4), bool), np.arange(16).reshape(4, 4) % 5, [(0, 0)])
    db.save(tmp_path / 'db.npz')
    stored = storage.read_database(tmp_path / 'db.npz', fingerprint=db.fingerprint)
    assert stored.method == 'label_setting' and stored.build_seconds == db.build_seconds
    assert stored.problem.fingerprint() == db.fingerprint
    assert np.array_equal(stored.offsets, db.offsets)
    assert np.array_equal(stored.columns, db.columns)
    back = ParetoDatabase.load(tmp_path / 'db.npz', kernel='numpy')
    assert back.same_labels(db) and back.kernel == 'numpy'


@needs_numba
def test_warmup_compiles_without_the_database():
    assert compiled.warmup() > 0.0
