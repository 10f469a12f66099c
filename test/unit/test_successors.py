"""
Tests of the successor hints: the definition, every build, the recompute of some cells, files.

The reference here recomputes the hints from the label sets by the
definition (``cellmap_planner.engine.successors``), with Python sets and
the motion table written out: bit ``d`` of label ``(n, v)`` is set when
``n`` is no goal and the free neighbour ``n + MOTIONS[d]`` stores
``v - (step_d, cost(n))``.
"""

import os

from cellmap_planner import build_database, ParetoDatabase
from cellmap_planner.engine import compiled, get_engine
from cellmap_planner.engine.successors import FIRST_MOVE, NO_MOVE
from cellmap_planner.errors import CorruptDatabase, StaleDatabase
from cellmap_planner.graph import GridGraph
from cellmap_planner.grid import validate_problem
from cellmap_planner.io.robot_maps import warehouse_map
from cellmap_planner.store import storage
import numpy as np
import pytest
import reference

needs_numba = pytest.mark.skipif(not compiled.AVAILABLE,
                                 reason=f'numba unavailable: {compiled.IMPORT_ERROR}')
KERNELS = [pytest.param('numba', marks=needs_numba), 'numpy']
# conventions.MOTIONS, written out: the hint's bit order.
MOTIONS = ((-1, 0), (0, -1), (0, 1), (1, 0), (-1, -1), (-1, 1), (1, -1), (1, 1))


def _reference_hints(db):
    """Return the hints of every label of ``db`` by the definition."""
    h, w = db.shape
    labels = [set(map(tuple, db.labels((r, c)).tolist())) if db.free[r, c] else set()
              for r in range(h) for c in range(w)]
    goals = {tuple(g) for g in db.goals.tolist()}
    hints = []
    for r in range(h):
        for c in range(w):
            if not db.free[r, c]:
                continue
            for v in db.labels((r, c)).tolist():
                bits = 0
                for d, (dr, dc) in enumerate(MOTIONS):
                    rr, cc = r + dr, c + dc
                    if (r, c) in goals or not (0 <= rr < h and 0 <= cc < w) \
                            or not db.free[rr, cc]:
                        continue
                    step = db.diagonal if dr and dc else db.straight
                    want = (v[0] - step,) + tuple(v[k] - int(db.costs[k - 1, r, c])
                                                  for k in range(1, len(v)))
                    if want in labels[rr * w + cc]:
                        bits |= 1 << d
                hints.append(bits)
    return np.array(hints, dtype=np.uint8)


@pytest.mark.parametrize('kernel', KERNELS)
@pytest.mark.parametrize('method', ['label_setting', 'iterative'])
def test_hints_are_the_definition_on_random_maps(kernel, method):
    rng = np.random.default_rng(19)
    for i in range(12):
        p = reference.random_problem(rng, int(rng.integers(3, 10)), int(rng.integers(3, 10)),
                                     obstacle_p=0.2, n_goals=int(rng.integers(1, 4)),
                                     n_layers=1 + i % 3, cost_max=int(rng.choice([0, 2, 6])),
                                     max_free=80)
        db = build_database(p.free, p.costs, p.goals, kernel=kernel, method=method)
        hints = db.successors
        assert hints.dtype == np.uint8 and hints.shape == (db.num_labels,)
        assert np.array_equal(hints, _reference_hints(db))
        # A goal label has none, every other label at least one (its path goes on).
        goal_ids = db.offsets[[r * db.shape[1] + c for r, c in db.goals.tolist()]]
        assert not hints[goal_ids].any()
        others = np.ones(db.num_labels, bool)
        others[goal_ids] = False
        assert hints[others].all()


@needs_numba
@pytest.mark.parametrize('threads', [1, 2])
def test_the_threaded_build_gives_the_hints_of_the_definition(threads):
    # Large enough for the two-objective build to use its threads (2 ** 14 cells).
    m = warehouse_map((160, 200), seed=4)
    db = build_database(m.free, m.cost, [m.goal], kernel='numba', threads=threads)
    graph = GridGraph(validate_problem(m.free, m.cost, [m.goal]))
    numpy_hints = get_engine('numpy').successors(db.offsets, db.columns, graph)
    assert np.array_equal(db.successors, numpy_hints)
    assert np.array_equal(db.successors,
                          get_engine('numba').successors(db.offsets, db.columns, graph))
    assert db.same_labels(build_database(m.free, m.cost, [m.goal], kernel='numpy'))


@pytest.mark.parametrize('kernel', KERNELS)
def test_hints_of_some_cells_are_recomputed_in_place(kernel):
    # The repair's use: recompute the hints of a set of cells into an existing array.
    rng = np.random.default_rng(3)
    free = rng.random((14, 17)) > 0.2
    costs = rng.integers(0, 4, (2, 14, 17))
    goal = tuple(np.argwhere(free)[0])
    db = build_database(free, costs, [goal], kernel=kernel)
    graph = GridGraph(validate_problem(free, costs, [goal]))
    engine = get_engine(kernel)
    cells = rng.choice(14 * 17, 40, replace=False)
    out = np.full(db.num_labels, 77, dtype=np.uint8)
    got = engine.successors(db.offsets, db.columns, graph, cells, out)
    assert got is out
    mine = np.zeros(db.num_labels, bool)
    for f in cells:
        mine[db.offsets[f]:db.offsets[f + 1]] = True
    assert np.array_equal(out[mine], db.successors[mine])
    assert (out[~mine] == 77).all()


@pytest.mark.parametrize('kernel', KERNELS)
def test_routes_follow_the_lowest_bit(kernel):
    m = warehouse_map((40, 50), resolution=0.1, seed=2)
    db = build_database(m.free, m.cost, [m.goal], kernel=kernel)
    q = db.query(m.start)
    w = db.shape[1]
    assert FIRST_MOVE[0] == NO_MOVE
    for route, row in zip(q.routes, q.front.tolist()):
        label = np.array(row)
        for (r, c), (r2, c2) in zip(route[:-1].tolist(), route[1:].tolist()):
            ids = np.arange(db.offsets[r * w + c], db.offsets[r * w + c + 1])
            at = ids[(db.columns[:, ids].T == label).all(axis=1)][0]
            assert MOTIONS[FIRST_MOVE[db.successors[at]]] == (r2 - r, c2 - c)
            step = db.diagonal if r2 != r and c2 != c else db.straight
            label = label - np.r_[step, db.costs[:, r, c]]
        end = route[-1].tolist()
        assert db.successors[db.offsets[end[0] * w + end[1]]] == 0


def test_hints_are_stored_and_compared(tmp_path):
    rng = np.random.default_rng(8)
    free = rng.random((12, 12)) > 0.2
    cost = rng.integers(0, 5, (12, 12))
    goal = tuple(np.argwhere(free)[0])
    db = build_database(free, cost, [goal])
    path = tmp_path / 'db.npz'
    db.save(path)
    back = ParetoDatabase.load(path)
    assert db.same_labels(back) and np.array_equal(db.successors, back.successors)
    assert db.nbytes == db.columns.nbytes + db.offsets.nbytes + db.num_labels
    # Other hints: another database.
    other = ParetoDatabase(validate_problem(free, cost, [goal]), db.offsets, db.columns,
                           method=db.method,
                           build_seconds=0, successors=db.successors ^ np.uint8(1))
    assert not db.same_labels(other)
    # A file of format 1 (before the hints) is stale; damaged hints are refused.
    with np.load(path) as archive:
        data = {k: archive[k] for k in archive.files}
    for change, error in ((lambda d: d.update(format=np.array(1)), StaleDatabase),
                          (lambda d: d.pop('successors'), CorruptDatabase),
                          (lambda d: d.update(successors=d['successors'].astype(np.int16)),
                           CorruptDatabase),
                          (lambda d: d.update(successors=d['successors'][:-1]),
                           CorruptDatabase)):
        bad = dict(data)
        bad.pop('digest')
        change(bad)
        target = tmp_path / f'bad{id(change)}.npz'
        np.savez(target, digest=np.array(storage.file_digest(bad)), **bad)
        with pytest.raises(error):
            ParetoDatabase.load(target)
        os.remove(target)


def test_an_approximate_database_has_no_hints():
    free = np.ones((10, 12), bool)
    cost = np.arange(120).reshape(10, 12) % 7
    db = build_database(free, cost, [(5, 11)], epsilon=0.1)
    assert db.successors is None


@pytest.mark.parametrize('layers', [1, 2])
@pytest.mark.parametrize('kernel', KERNELS)
def test_hints_that_lead_nowhere_are_a_corrupt_database(kernel, layers):
    # Hints that no build writes (a crafted file whose digest matches): every move away from
    # the goal, so routes reach no label (or the map's edge).  Queries refuse them, and so
    # does the walk of every optimal path (counts, coverage).
    free = np.ones((10, 12), bool)
    cost = np.arange(120).reshape(10, 12) % 7
    if layers == 2:
        cost = np.stack([cost, np.arange(120).reshape(10, 12) % 5])
    problem = validate_problem(free, cost, [(5, 11)])
    db = build_database(free, cost, [(5, 11)], kernel=kernel)
    hints = np.where(db.successors != 0, np.uint8(1 << 1), np.uint8(0))    # (0, -1): left
    bad = ParetoDatabase(problem, db.offsets, db.columns, method=db.method, build_seconds=0,
                         successors=hints, kernel=kernel)
    for start in [(5, 0), (2, 6)]:
        for ask in (bad.routes, bad.query, bad.coverage, bad.path_counts,
                    lambda s: bad.query(s, counts=False, coverage=False)):
            with pytest.raises(CorruptDatabase, match='successor hints'):
                ask(start)
        bad.front(start)        # the front does not read the hints


def test_one_layer_too_large_for_move_codes_builds_the_same_database():
    # The numpy build codes a candidate as f2 * 8 + move; where that passes int64 it builds
    # with the general (multi-objective) build instead: the same labels and hints.
    free = np.ones((2, 3), bool)
    cost = np.array([[2 ** 59 - 1, 2, 0], [1, 2 ** 58, 3]])
    db = build_database(free, cost, [(0, 0)], kernel='numpy')
    assert db.columns.dtype == np.int64
    assert np.array_equal(db.successors, _reference_hints(db))
    if compiled.AVAILABLE:
        other = build_database(free, cost, [(0, 0)], kernel='numba')
        assert db.same_labels(other)
