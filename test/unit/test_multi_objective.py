"""
Tests of the builds with three or more objectives (two or more cost layers).

The compiled kernel must store exactly the labels of the numpy one (same
labels, same order, same dtype) on many seeded random grids, including
open grids with anti-correlated layers whose cells hold fronts of hundreds
to thousands of vectors, and with every buffer of the compiled build made
tiny so that each of its growth and resume paths runs.  On tiny grids both
are checked against brute-force enumeration, every route re-walked.
"""

from cellmap_planner import build_database, DatabaseTooLarge
from cellmap_planner.engine import compiled
from cellmap_planner.errors import BuildCancelled
import numpy as np
import pytest
import reference

needs_numba = pytest.mark.skipif(not compiled.AVAILABLE,
                                 reason=f'numba unavailable: {compiled.IMPORT_ERROR}')


def build_both(free, costs, goals, **kw):
    """Build with the numpy and the compiled kernel, assert identical databases, return both."""
    a = build_database(free, costs, goals, kernel='numpy', **kw)
    b = build_database(free, costs, goals, kernel='numba', **kw)
    assert a.same_labels(b)
    assert a.columns.dtype == b.columns.dtype
    assert np.array_equal(a.offsets, b.offsets) and np.array_equal(a.columns, b.columns)
    return a, b


def front_sizes(db):
    """Return, per free cell, the size of the 2-D front of the first two cost components."""
    sizes = []
    for c in range(db.shape[0] * db.shape[1]):
        v = db.columns[1:3, db.offsets[c]:db.offsets[c + 1]].T.astype(np.int64)
        if len(v) == 0:
            continue
        v = v[np.lexsort((v[:, 1], v[:, 0]))]
        low = np.minimum.accumulate(v[:, 1])
        sizes.append(1 + int((v[1:, 1] < low[:-1]).sum()))
    return np.array(sizes)


def anti_correlated(rng, n, top):
    """Return two layers on an n x n grid whose sum is ``top`` on every cell."""
    c0 = rng.integers(0, top + 1, size=(n, n))
    return np.stack([c0, top - c0])


def random_grid(rng, n_layers, side=12):
    """Return ``(free, costs, goals, straight, diagonal)``, sides at most ``side`` cells."""
    h, w = (int(x) for x in rng.integers(1, side + 1, size=2))
    free = rng.random((h, w)) >= rng.uniform(0.0, 0.4)
    if not free.any():
        free[rng.integers(h), rng.integers(w)] = True
    top = int(rng.choice([1, 3, 9, 100, 1000]))
    costs = rng.integers(0, top + 1, size=(n_layers, h, w))
    if rng.random() < 0.3:
        costs[1] = top - costs[0]
    cells = np.argwhere(free)
    pick = rng.choice(len(cells), size=min(len(cells), int(rng.integers(1, 5))), replace=False)
    goals = [tuple(int(x) for x in cells[i]) for i in pick]
    straight, diagonal = [(10, 14), (10, 14), (1, 1), (3, 4), (10, 5), (10, 25)][
        rng.integers(6)]
    return free, costs, goals, straight, diagonal


# -- compiled == numpy ------------------------------------------------------------------


@needs_numba
@pytest.mark.parametrize('n_layers', [2, 3])
def test_random_grids_store_the_same_labels(n_layers):
    rng = np.random.default_rng(1200 + n_layers)
    labels = 0
    for _ in range(150):
        free, costs, goals, straight, diagonal = random_grid(rng, n_layers)
        a, _ = build_both(free, costs, goals, straight=straight, diagonal=diagonal)
        assert a.num_labels >= len(goals)
        labels += a.num_labels
    assert labels > 20000


@needs_numba
@pytest.mark.parametrize('n_layers', [2, 3])
def test_smooth_terrain_stores_the_same_labels(n_layers):
    rng = np.random.default_rng(77 + n_layers)
    n = 24 if n_layers == 2 else 12
    free = np.ones((n, n), bool)
    free[3:n - 3, n // 3] = False
    costs = np.stack([reference.smooth_terrain(rng, n, n) for _ in range(n_layers)])
    a, _ = build_both(free, costs, [(n // 2, n - 2), (1, 1)])
    assert a.num_labels > 20 * n * n


@needs_numba
@pytest.mark.parametrize('seed', [7, 8])
def test_large_staircases_store_the_same_labels(seed):
    # Anti-correlated layers on an open grid: most paths are mutually non-dominated, so
    # the fronts of the cells hold hundreds of vectors (up to about 2000), each layer
    # inserts candidates in the middle of them and drops runs of several old vectors.
    rng = np.random.default_rng(seed)
    free = np.ones((18, 18), bool)
    a, _ = build_both(free, anti_correlated(rng, 18, 1000), [(9, 9)], max_labels=10 ** 7)
    sizes = front_sizes(a)
    assert sizes.max() > 1000 and sizes.mean() > 100


@needs_numba
def test_every_buffer_of_the_compiled_build_can_grow(monkeypatch):
    # Tiny first sizes: the working store of recent layers is compacted and grown, the
    # output is cut into many chunks, the pool of fronts grows, and the kernel returns
    # to Python after every few labels and resumes where it stopped.
    monkeypatch.setattr(compiled, '_STORE_LABELS', 4)
    monkeypatch.setattr(compiled, '_POOL_ROWS', 1)
    monkeypatch.setattr(compiled, '_CHUNK_LABELS', 7)
    monkeypatch.setattr(compiled, '_PAUSE_LABELS', 5)
    rng = np.random.default_rng(3)
    free = np.ones((14, 14), bool)
    free[2:12, 6] = False
    for costs in (anti_correlated(rng, 14, 1000),
                  np.stack([reference.smooth_terrain(rng, 14, 14) for _ in range(3)])):
        a, _ = build_both(free, costs, [(7, 12), (0, 0)], max_labels=10 ** 7)
        assert a.num_labels > 1000


@needs_numba
@pytest.mark.parametrize('n_layers', [2, 3])
def test_values_beyond_int32_store_the_same_labels(n_layers):
    # Costs near 2**33 make the working values int64 (no narrow path).
    rng = np.random.default_rng(5)
    for _ in range(30):
        free, costs, goals, straight, diagonal = random_grid(rng, n_layers, side=7)
        costs = costs * 2 ** 33 + rng.integers(0, 3, size=costs.shape)
        a, _ = build_both(free, costs, goals, straight=straight, diagonal=diagonal)
        assert a.columns.dtype == np.int64


@needs_numba
def test_goal_areas_and_closed_rooms_store_the_same_labels():
    rng = np.random.default_rng(11)
    free = np.ones((16, 16), bool)
    free[5, :] = False       # a wall with no door: the top rows never receive a label
    free[10, 2:] = False
    costs = anti_correlated(rng, 16, 100)
    goals = [(r, c) for r in range(12, 16) for c in range(12, 16)]
    a, b = build_both(free, costs, goals)
    assert (np.diff(b.offsets).reshape(16, 16)[:5] == 0).all()
    # Goal cells keep only their own trivial label.
    for g in goals:
        assert b.labels(g).tolist() == [[0, *costs[:, g[0], g[1]].tolist()]]


# -- exact answers ----------------------------------------------------------------------


@needs_numba
@pytest.mark.parametrize('n_layers', [2, 3])
def test_tiny_grids_against_brute_force(n_layers):
    rng = np.random.default_rng(4000 + n_layers)
    checked = 0
    for _ in range(60):
        p = reference.random_problem(
            rng, int(rng.integers(2, 6)), int(rng.integers(2, 6)),
            obstacle_p=float(rng.uniform(0.0, 0.4)), n_goals=int(rng.choice([1, 1, 2, 3])),
            n_layers=n_layers, cost_max=int(rng.choice([1, 3, 9, 1000])),
            max_free=reference.MAX_FREE_CELLS)
        straight, diagonal = [(10, 14), (10, 14), (1, 1), (10, 5), (3, 7)][rng.integers(5)]
        _, db = build_both(p.free, p.costs, p.goals, straight=straight, diagonal=diagonal)
        for cell in np.argwhere(p.free):
            cell = tuple(int(x) for x in cell)
            bf = reference.brute_force(p.free, p.costs, cell, p.goals, straight, diagonal)
            # The labels of a cell are its Pareto front.
            assert db.labels(cell).tolist() == bf.front.tolist()
            if len(bf.front) == 0:
                continue
            q = db.query(cell)
            assert q.front.tolist() == bf.front.tolist()
            assert list(q.counts) == list(bf.counts)
            assert np.array_equal(q.coverage, bf.coverage)
            for route, row in zip(q.routes, q.front):
                assert reference.walk_route(db.free, db.costs, p.goals, route, straight,
                                            diagonal, start=cell) == tuple(row)
            checked += len(bf.front)
    assert checked > 500


# -- the build's control -----------------------------------------------------------------


@needs_numba
def test_compiled_build_stops_at_max_labels_and_on_cancel(monkeypatch):
    rng = np.random.default_rng(9)
    free = np.ones((14, 14), bool)
    costs = anti_correlated(rng, 14, 1000)
    full = build_database(free, costs, [(7, 7)], kernel='numba')
    with pytest.raises(DatabaseTooLarge):
        build_database(free, costs, [(7, 7)], kernel='numba', max_labels=full.num_labels - 1)
    assert build_database(free, costs, [(7, 7)], kernel='numba',
                          max_labels=full.num_labels).same_labels(full)
    monkeypatch.setattr(compiled, '_PAUSE_LABELS', 100)
    polls = []

    def cancel():
        polls.append(1)
        return len(polls) > 4

    with pytest.raises(BuildCancelled):
        build_database(free, costs, [(7, 7)], kernel='numba', cancel=cancel)
    assert len(polls) == 5
