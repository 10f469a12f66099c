"""
Distinct alternatives: the rules of ``ParetoDatabase.alternatives`` on warehouse and terrain maps.

Every answer is checked against the rules, with a share computed here from
the definition (each cell against each cell, Chebyshev distance): each route
re-walks to its front vector, which is a row of the full front; the shortest
route comes first and the rows ascend; any two routes share at most
``max_share``; below ``max_routes`` every other front route shares more than
``max_share`` with a chosen one (no further route could be added).
"""

from cellmap_planner import build_database, InvalidParameter
from cellmap_planner.alternatives import choose_alternatives, route_share
from cellmap_planner.engine import compiled
from cellmap_planner.io.demo_world import load_demo_world, smooth_terrain
from cellmap_planner.io.robot_maps import warehouse_map
import numpy as np
import pytest
import reference

KERNELS = [pytest.param('numba', marks=pytest.mark.skipif(
    not compiled.AVAILABLE, reason='numba unavailable')), 'numpy']


def check_rules(db, start, alt, max_routes, max_share, corridor):
    """Assert every rule of an answer of ``db.alternatives`` (see the module docstring)."""
    q = db.query(start, coverage=False, counts=db.exact)
    goals = [tuple(g) for g in db.goals.tolist()]
    rows = alt.rows.tolist()
    assert alt.front_size == len(q.front)
    assert 1 <= len(rows) <= max_routes and rows[0] == 0 and rows == sorted(set(rows))
    assert np.array_equal(alt.front, q.front[rows])
    for route, vector in zip(alt.routes, alt.front.tolist()):
        assert list(reference.walk_route(db.free, db.costs, goals, route,
                                         start=[tuple(s) for s in alt.start])) == vector
    if db.exact:
        assert list(alt.counts) == [q.counts[r] for r in rows]
    else:
        assert alt.counts is None
    for i in range(len(rows)):
        for j in range(i + 1, len(rows)):
            value = reference.spatial_share(alt.routes[i], alt.routes[j], corridor)
            assert value <= max_share
            assert alt.shares[i, j] == alt.shares[j, i] == pytest.approx(value)
    if len(rows) < max_routes:
        for r in set(range(len(q.front))) - set(rows):
            assert max(route_share(q.routes[r], b, corridor) for b in alt.routes) > max_share


@pytest.mark.parametrize('kernel', KERNELS)
def test_alternatives_on_a_warehouse_and_terrain(kernel):
    m = warehouse_map((90, 110), resolution=0.1, seed=3)
    terrain = smooth_terrain((40, 44), seed=2)
    cases = [(m.free, m.cost, m.goal, m.start),
             (np.ones((40, 44), bool), terrain, (20, 41), (20, 2))]
    seen = 0
    for free, cost, goal, start in cases:
        db = build_database(free, cost, [goal], kernel=kernel)
        for max_routes, max_share, corridor in ((5, 0.5, 2), (3, 0.7, 0), (8, 0.3, 1),
                                                (2, 1.0, 3), (6, 0.0, 0)):
            alt = db.alternatives(start, max_routes, max_share, corridor)
            check_rules(db, start, alt, max_routes, max_share, corridor)
            seen = max(seen, len(alt.rows))
    assert seen >= 3


def test_alternatives_on_the_demo_world_and_a_start_area():
    world = load_demo_world()
    db = build_database(world.free, world.cost, [tuple(world.goal_cell)])
    start = tuple(world.start_cell)
    alt = db.alternatives(start)
    check_rules(db, start, alt, 5, 0.5, 3)
    assert len(alt.rows) >= 2 and alt.rows[-1] == alt.front_size - 1  # the cheapest too
    area = [start, (start[0] + 1, start[1])]
    check_rules(db, area, db.alternatives(area, 4, 0.6, 2), 4, 0.6, 2)


def test_three_objectives_take_each_cheapest_route_when_it_qualifies():
    rng = np.random.default_rng(5)
    p = reference.random_problem(rng, 16, 18, obstacle_p=0.15, n_layers=2, cost_max=9)
    db = build_database(p.free, p.costs, p.goals)
    alt = db.alternatives(p.start[0], 6, 0.9, 0)
    check_rules(db, p.start[0], alt, 6, 0.9, 0)
    # The extremes come right after the shortest route when they qualify.
    front = db.front(p.start[0])
    for k in (1, 2):
        best = min(range(len(front)), key=lambda r: (front[r, k], front[r, 0],
                                                     *front[r, 1:]))
        if best in alt.order[:3] or len(alt.rows) == 6:
            continue
        assert max(route_share(db.routes(p.start[0])[best], b, 0) for b in alt.routes) > 0.9


def test_an_approximate_database_chooses_among_its_stored_routes():
    m = warehouse_map((60, 70), resolution=0.1, seed=1)
    db = build_database(m.free, m.cost, [m.goal], epsilon=0.05)
    alt = db.alternatives(m.start, 4, 0.5, 1)
    check_rules(db, m.start, alt, 4, 0.5, 1)


def test_no_path_and_bad_arguments():
    free = np.ones((5, 7), bool)
    free[:, 3] = False
    db = build_database(free, np.zeros((5, 7), int), [(2, 5)])
    alt = db.alternatives((1, 1))
    assert alt.rows.tolist() == [] and alt.routes == () and alt.front.shape == (0, 2)
    for kwargs, word in (({'max_routes': 0}, 'max_routes'), ({'max_routes': 2.5}, 'max_routes'),
                         ({'max_share': 1.5}, 'max_share'), ({'max_share': 'x'}, 'max_share'),
                         ({'corridor': -1}, 'corridor'), ({'corridor': 1.5}, 'corridor')):
        with pytest.raises(InvalidParameter, match=word):
            db.alternatives((2, 6), **kwargs)
    with pytest.raises(InvalidParameter):
        choose_alternatives(np.zeros((0, 2)), [], (3, 3), max_routes=True)


def test_route_share_is_the_definition():
    rng = np.random.default_rng(2)
    for _ in range(200):
        a = rng.integers(0, 12, (int(rng.integers(1, 9)), 2))
        b = rng.integers(0, 12, (int(rng.integers(1, 9)), 2))
        c = int(rng.integers(0, 4))
        assert route_share(a, b, c) == pytest.approx(reference.spatial_share(a, b, c))
        assert route_share(a, b, c) == route_share(b, a, c)
