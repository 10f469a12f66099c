"""
The fast query paths give the answers of the reference paths, bit for bit.

The compiled engine answers a query in one fused walk of the DAG (nodes
in the walk's own topological order, no per-layer sort, a per-move merge
as the successor search) and walks routes alone without the DAG.  These tests
hold it to the numpy engine (breadth-first exploration, canonical DAG)
and to the interface's default answer (canonical DAG, then count and
walk), on seeded random maps and inflation costmaps with two and three
objectives, start areas, goal areas, unreachable starts and start ==
goal; routes are re-walked and their costs re-added.
"""

from cellmap_planner import build_database
from cellmap_planner.engine import compiled, get_engine
from cellmap_planner.engine.interface import Engine
from cellmap_planner.graph import GridGraph
from cellmap_planner.grid import validate_problem
from cellmap_planner.io.robot_maps import warehouse_map
import numpy as np
import pytest
import reference

pytestmark = pytest.mark.skipif(not compiled.AVAILABLE,
                                reason=f'numba unavailable: {compiled.IMPORT_ERROR}')


def _same_query(a, b):
    """Assert that two ParetoQuery answers are identical."""
    assert a.front.tolist() == b.front.tolist()
    assert a.counts == b.counts
    assert [r.tolist() for r in a.routes] == [r.tolist() for r in b.routes]
    assert np.array_equal(a.coverage, b.coverage)


def _check_against_numpy(free, costs, goals, starts):
    """Query numba and numpy databases of one map from each start; return the answers."""
    a = build_database(free, costs, goals, kernel='numba')
    b = build_database(free, costs, goals, kernel='numpy')
    assert a.same_labels(b)
    answers = []
    for start in starts:
        qa, qb = a.query(start), b.query(start)
        _same_query(qa, qb)
        # Each one-answer method (its own fast path) agrees with the full query.
        assert a.front(start).tolist() == qa.front.tolist()
        assert a.path_counts(start) == list(qa.counts)
        assert [r.tolist() for r in a.routes(start)] == [r.tolist() for r in qa.routes]
        assert np.array_equal(a.coverage(start), qa.coverage)
        # Every route re-walked: its costs are its front row, it starts in the area.
        for row, route in zip(qa.front.tolist(), qa.routes):
            assert list(reference.walk_route(free, costs, goals, route, start=start)) == row
        answers.append(qa)
    return answers


@pytest.mark.parametrize('layers', [1, 2])
def test_random_maps_numba_equals_numpy(layers):
    rng = np.random.default_rng(100 + layers)
    checked = 0
    for _ in range(30):
        p = reference.random_problem(rng, int(rng.integers(3, 14)), int(rng.integers(3, 14)),
                                     obstacle_p=float(rng.choice([0.0, 0.15, 0.3])),
                                     n_goals=int(rng.integers(1, 4)),
                                     n_starts=int(rng.integers(1, 4)), n_layers=layers,
                                     cost_max=int(rng.choice([0, 1, 3, 9])), max_free=150)
        starts = [p.start[0], p.start] + [(c,) for c in p.start[1:]]
        answers = _check_against_numpy(p.free, p.costs, p.goals, starts)
        checked += sum(len(q.front) > 0 for q in answers)
    assert checked > 30


@pytest.mark.parametrize('layers, shape, least', [(1, (90, 120), 2 ** 64),
                                                  (2, (60, 80), 2 ** 32)])
def test_inflation_costmaps_numba_equals_numpy(layers, shape, least):
    m = warehouse_map(shape, resolution=0.1, seed=3)
    costs = m.cost if layers == 1 else np.stack(
        [m.cost, reference.smooth_terrain(np.random.default_rng(1), *shape, high=3)])
    cells = np.argwhere(m.free)
    rng = np.random.default_rng(layers)
    picks = [tuple(int(v) for v in c) for c in cells[rng.choice(len(cells), 4, replace=False)]]
    # A goal area (the goal and its free neighbours) and a start area.
    goal = [m.goal] + [(m.goal[0] + dr, m.goal[1] + dc) for dr, dc in ((0, 1), (1, 0))
                       if m.free[m.goal[0] + dr, m.goal[1] + dc]]
    answers = _check_against_numpy(m.free, costs, goal, [m.start, picks] + picks)
    assert max(max(q.counts) for q in answers) > least
    assert len(answers[0].front) > 1


def test_fused_answer_equals_the_canonical_dag_answer():
    # The engine's fused answer against the interface's default one (canonical DAG from
    # explore, then count and routes): every root's count, every route, the coverage.
    rng = np.random.default_rng(5)
    engine = get_engine('numba')
    checked = 0
    for i in range(25):
        p = reference.random_problem(rng, int(rng.integers(4, 13)), int(rng.integers(4, 13)),
                                     obstacle_p=0.2, n_goals=int(rng.integers(1, 3)),
                                     n_starts=3, n_layers=1 + i % 2, cost_max=2)
        db = build_database(p.free, p.costs, p.goals)
        graph = GridGraph(validate_problem(p.free, p.costs, p.goals))
        flat = sorted({r * db.shape[1] + c for r, c in p.start})
        ids = np.concatenate([np.arange(db.offsets[f], db.offsets[f + 1]) for f in flat])
        if len(ids) == 0:
            continue
        cells = graph.to_padded(np.searchsorted(db.offsets, ids, side='right') - 1)
        asked = {'counts': True, 'route_roots': np.arange(len(ids)), 'coverage': True}
        fused = engine.answer(db.offsets, db.columns, db.successors, graph, ids, cells, **asked)
        default = Engine.answer(engine, db.offsets, db.columns, db.successors, graph, ids,
                                cells, **asked)
        assert fused.counts == default.counts
        assert [r.tolist() for r in fused.routes] == [r.tolist() for r in default.routes]
        assert np.array_equal(fused.coverage, default.coverage)
        alone = engine.answer(db.offsets, db.columns, db.successors, graph, ids, cells,
                              route_roots=np.arange(len(ids)))
        assert alone.counts is None and alone.coverage is None
        assert [r.tolist() for r in alone.routes] == [r.tolist() for r in default.routes]
        checked += 1
    assert checked > 15


def test_routes_alone_never_walk_the_dag(monkeypatch):
    m = warehouse_map((40, 50), resolution=0.1, seed=2)
    db = build_database(m.free, m.cost, [m.goal], kernel='numba')
    q = db.query(m.start)

    def refuse(*args, **kwargs):
        raise AssertionError('walked the DAG')

    monkeypatch.setattr(compiled, '_walk', refuse)
    assert [r.tolist() for r in db.routes(m.start)] == [r.tolist() for r in q.routes]
    with pytest.raises(AssertionError, match='walked the DAG'):
        db.coverage(m.start)


@pytest.mark.parametrize('kernel', ['numba', 'numpy'])
def test_unreachable_start_and_start_at_the_goal(kernel):
    free = np.ones((5, 7), bool)
    free[:, 3] = False  # a wall: the left half never reaches the goal
    cost = np.arange(35).reshape(5, 7) % 4
    db = build_database(free, cost, [(2, 5)], kernel=kernel)
    for start in ((1, 1), [(0, 0), (4, 2)]):
        q = db.query(start)
        assert q.front.shape == (0, 2) and q.counts == () and q.routes == ()
        assert not q.coverage.any()
        assert db.path_counts(start) == [] and db.routes(start) == []
        assert not db.coverage(start).any()
    q = db.query((2, 5))
    assert q.front.tolist() == [[0, int(cost[2, 5])]] and q.counts == (1,)
    assert [r.tolist() for r in q.routes] == [[[2, 5]]]
    assert np.flatnonzero(q.coverage).tolist() == [2 * 7 + 5]
    # A start area with the goal inside: the goal's trivial path dominates the rest
    # unless another cell is cheaper.
    q = db.query([(2, 5), (2, 6)])
    for row, route in zip(q.front.tolist(), q.routes):
        assert list(reference.walk_route(free, cost, [(2, 5)], route,
                                         start=[(2, 5), (2, 6)])) == row
