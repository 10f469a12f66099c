"""
The two-objective build: any number of threads gives the same database, and the memory budget.

The compiled build splits every layer over threads by stripes of rows; the
database must not depend on how many, nor on the sizes its buffers start
at (tiny ones make every growth path run).  It is compared with the numpy
build (an independent kernel) and, on tiny maps, with brute force; routes
are re-walked.  ``max_bytes`` refuses a build whose peak would pass it with
DatabaseTooLarge (the memory model itself: ``test_memory.py``).  No timing
here.
"""

from cellmap_planner import build_database
from cellmap_planner.engine import compiled
from cellmap_planner.engine.common import Watch
from cellmap_planner.errors import DatabaseTooLarge, InvalidParameter
import numpy as np
import pytest
import reference

needs_numba = pytest.mark.skipif(not compiled.AVAILABLE,
                                 reason=f'numba unavailable: {compiled.IMPORT_ERROR}')


@pytest.fixture
def small_buffers(monkeypatch):
    """Thread even tiny maps, in stripes of two rows, from buffers of a few entries."""
    monkeypatch.setattr(compiled, '_THREADED_CELLS', 0)
    monkeypatch.setattr(compiled, '_STRIPE_ROWS', 2)
    monkeypatch.setattr(compiled, '_STRIPE_CELLS', 1)
    monkeypatch.setattr(compiled, '_RING_ENTRIES', 4)
    monkeypatch.setattr(compiled, '_LAYERS', 4)


def _random_map(rng):
    h, w = (int(v) for v in rng.integers(1, 36, 2))
    free = rng.random((h, w)) > rng.uniform(0.0, 0.4)
    free[rng.integers(h), rng.integers(w)] = True
    cost = rng.integers(0, int(rng.choice([1, 3, 100])) + 1, (h, w))
    cells = np.argwhere(free)
    pick = rng.choice(len(cells), min(len(cells), int(rng.integers(1, 4))), replace=False)
    return free, cost, [tuple(int(v) for v in cells[i]) for i in pick]


@needs_numba
@pytest.mark.usefixtures('small_buffers')
def test_any_number_of_threads_gives_the_numpy_database():
    rng = np.random.default_rng(2026)
    threaded = 0
    for i in range(60):
        free, cost, goals = _random_map(rng)
        if i % 6 == 0:
            cost = cost * 2 ** 31          # int64 working values and storage
        straight, diagonal = [(10, 14), (1, 1), (3, 2), (7, 100)][i % 4]
        ref = build_database(free, cost, goals, kernel='numpy', straight=straight,
                             diagonal=diagonal)
        for threads in (1, 2, 3, 5):
            db = build_database(free, cost, goals, kernel='numba', threads=threads,
                                straight=straight, diagonal=diagonal)
            assert db.same_labels(ref), (i, threads)
            threaded += threads > 1 and free.shape[0] >= 8
    assert threaded > 50


@needs_numba
def test_threads_on_a_map_large_enough_to_split():
    # The default sizes: 160 x 160 cells go to two threads, in stripes of 16 rows.
    rng = np.random.default_rng(7)
    free = rng.random((160, 160)) > 0.15
    free[80, 150] = True
    cost = reference.smooth_terrain(rng, 160, 160)
    stripes = compiled._Stripes(160, 160, 2)
    assert stripes.threads == 2 and stripes.count >= 8
    one = build_database(free, cost, [(80, 150)], threads=1)
    for threads in (2, 4):
        assert build_database(free, cost, [(80, 150)], threads=threads).same_labels(one)
    assert one.same_labels(build_database(free, cost, [(80, 150)], kernel='numpy'))


@needs_numba
@pytest.mark.usefixtures('small_buffers')
def test_threaded_build_matches_brute_force_and_routes_rewalk():
    checked = 0
    for p in reference.tiny_problems(41, 200):
        if p.costs.shape[0] != 1:
            continue
        db = build_database(p.free, p.costs, p.goals, threads=2)
        expected = reference.brute_force(p.free, p.costs, p.start, p.goals)
        q = db.query(p.start)
        assert q.front.tolist() == expected.front.tolist()
        assert list(q.counts) == list(expected.counts)
        for route, row in zip(q.routes, q.front):
            assert reference.walk_route(p.free, p.costs, p.goals, route,
                                        start=p.start) == tuple(row)
        checked += 1
    assert checked > 100


@pytest.mark.parametrize('kernel', [pytest.param('numba', marks=needs_numba), 'numpy'])
def test_max_bytes_refuses_a_build_whose_peak_would_pass_it(kernel):
    free = np.ones((40, 40), bool)
    cost = reference.smooth_terrain(np.random.default_rng(3), 40, 40)
    db = build_database(free, cost, [(20, 35)], kernel=kernel)
    # The peak holds the database and what the build works with.
    assert db.build_bytes > db.nbytes
    # Enough: the counted peak is accepted; one byte less is refused, with the estimate.
    same = build_database(free, cost, [(20, 35)], kernel=kernel, max_bytes=db.build_bytes)
    assert same.same_labels(db) and same.build_bytes == db.build_bytes
    with pytest.raises(DatabaseTooLarge, match='max_bytes') as info:
        build_database(free, cost, [(20, 35)], kernel=kernel, max_bytes=db.build_bytes - 1)
    err = info.value
    assert err.max_bytes == db.build_bytes - 1 and err.estimated_bytes > err.max_bytes
    assert 'MB' in str(err) and 'max_database_mb' in str(err)
    # A budget below the inputs and the index alone is refused before the build starts.
    calls = []
    with pytest.raises(DatabaseTooLarge, match='before its labels: .* held .inputs'):
        build_database(free, cost, [(20, 35)], kernel=kernel, max_bytes=1000,
                       progress=calls.append)
    assert calls == []


def test_max_bytes_counts_int64_labels_at_their_size():
    watch = Watch(10 ** 6, max_bytes=10 ** 6)
    watch.hold('index', 800)
    watch.label_bytes = 8
    assert watch.peak_bytes(100) == 1600
    watch.check(124_900)
    watch.label_bytes = 16
    with pytest.raises(DatabaseTooLarge):
        watch.check(124_900)


@pytest.mark.parametrize('bad', [0, -1, 1.5, True, '2'])
def test_threads_and_max_bytes_are_validated(bad):
    free, cost = np.ones((3, 3), bool), np.zeros((3, 3), int)
    with pytest.raises(InvalidParameter, match='threads'):
        build_database(free, cost, [(0, 0)], threads=bad)
    with pytest.raises(InvalidParameter, match='max_bytes'):
        build_database(free, cost, [(0, 0)], max_bytes=bad)


@needs_numba
def test_cancel_and_limits_stop_a_threaded_build(monkeypatch):
    monkeypatch.setattr(compiled, '_PAUSE_LABELS', 64)
    free = np.ones((150, 150), bool)
    cost = reference.smooth_terrain(np.random.default_rng(5), 150, 150)
    from cellmap_planner.errors import BuildCancelled
    with pytest.raises(BuildCancelled):
        build_database(free, cost, [(75, 140)], threads=2, cancel=lambda: True)
    with pytest.raises(DatabaseTooLarge, match='max_labels'):
        build_database(free, cost, [(75, 140)], threads=2, max_labels=5000)
    # The same arrays build again afterwards (no thread left behind).
    assert build_database(free, cost, [(75, 140)], threads=2).num_labels > 5000
