"""Tests of the NAMOA* baseline against brute force, hand-made answers and itself."""

from cellmap_planner import errors
from cellmap_planner.grid import validate_problem
from cellmap_planner.namoa import _Graph, HEURISTICS, namoa_star
import numpy as np
import pytest
import reference
from reference import brute_force, walk_route


def check_routes(problem, front, routes, straight=10, diagonal=14):
    """Re-walk every route and compare its vector with its front row."""
    assert len(routes) == len(front)
    for row, route in zip(front, routes):
        assert route.dtype == np.int64 and route.ndim == 2 and route.shape[1] == 2
        vector = walk_route(problem.free, problem.costs, problem.goals, route, straight,
                            diagonal, start=problem.start)
        assert vector == tuple(row.tolist())


def solve(problem, **kwargs):
    return namoa_star(problem.free, problem.costs, problem.start, problem.goals, **kwargs)


# --- against brute force ------------------------------------------------------------------

@pytest.mark.parametrize('chunk', range(10))
def test_matches_brute_force_on_tiny_grids(chunk):
    # 10 x 200 seeded tiny problems; each variant of the search must give the exact front.
    seen = dict.fromkeys(['area', 'goal_area', 'two_layers', 'binary', 'wide', 'start_on_goal',
                          'unreachable', 'several'], 0)
    for problem in reference.tiny_problems(1000 + chunk, 200):
        expected = brute_force(problem.free, problem.costs, problem.start, problem.goals)
        num_layers = problem.costs.shape[0]
        variants = [{'heuristic': h} for h in HEURISTICS]
        if num_layers == 1:
            variants.append({'dimensionality_reduction': False})
        for kwargs in variants:
            front, routes = solve(problem, **kwargs)
            assert front.dtype == np.int64 and front.shape == expected.front.shape, kwargs
            assert np.array_equal(front, expected.front), (kwargs, problem)
            check_routes(problem, front, routes)
        seen['area'] += len(problem.start) > 1
        seen['goal_area'] += len(problem.goals) > 1
        seen['two_layers'] += num_layers == 2
        seen['binary'] += int(problem.costs.max()) <= 1
        seen['wide'] += int(problem.costs.max()) > 3
        seen['start_on_goal'] += bool(set(problem.start) & set(problem.goals))
        seen['unreachable'] += len(expected.front) == 0
        seen['several'] += len(expected.front) > 1
    # Every family of the brief is present in every chunk.
    minimum = {'area': 20, 'goal_area': 20, 'two_layers': 20, 'binary': 20, 'wide': 20,
               'start_on_goal': 5, 'unreachable': 1, 'several': 20}
    assert all(seen[k] >= minimum[k] for k in seen), seen


@pytest.mark.parametrize('straight, diagonal', [
    (10, 14), (10, 20), (10, 25), (10, 5), (10, 10), (3, 4), (1, 1), (7, 13)])
def test_other_step_lengths_match_brute_force(straight, diagonal):
    # Covers every case of the f1 heuristic: octile, Manhattan (diagonal > 2 straight) and
    # Chebyshev (diagonal < straight).
    for problem in reference.tiny_problems(straight * 100 + diagonal, 100):
        expected = brute_force(problem.free, problem.costs, problem.start, problem.goals,
                               straight, diagonal)
        for heuristic in HEURISTICS:
            front, routes = solve(problem, straight=straight, diagonal=diagonal,
                                  heuristic=heuristic)
            assert np.array_equal(front, expected.front), (heuristic, problem)
            check_routes(problem, front, routes, straight, diagonal)


def test_larger_start_and_goal_areas_match_brute_force():
    rng = np.random.default_rng(77)
    for _ in range(150):
        h, w = (int(x) for x in rng.integers(3, 6, size=2))
        problem = reference.random_problem(rng, h, w, obstacle_p=0.3, n_goals=4, n_starts=4,
                                           n_layers=int(rng.integers(1, 3)),
                                           cost_max=int(rng.choice([1, 50])),
                                           max_free=reference.MAX_FREE_CELLS)
        expected = brute_force(problem.free, problem.costs, problem.start, problem.goals)
        front, routes = solve(problem)
        assert np.array_equal(front, expected.front), problem
        check_routes(problem, front, routes)


# --- hand-made cases ----------------------------------------------------------------------

def routes_as_lists(routes):
    return [[tuple(cell) for cell in route.tolist()] for route in routes]


def test_corridor():
    front, routes = namoa_star(np.ones((1, 3), dtype=bool), np.array([[1, 2, 3]]), (0, 0),
                               [(0, 2)])
    assert front.tolist() == [[20, 6]]
    assert routes_as_lists(routes) == [[(0, 0), (0, 1), (0, 2)]]


def test_diagonal_against_two_straights():
    # See test_reference: the straight route (20, 9) and the diagonal one (28, 1) trade off.
    free = np.array([[1, 1, 1], [0, 1, 0]], dtype=bool)
    costs = np.array([[0, 9, 0], [0, 1, 0]])
    for kwargs in ({}, {'dimensionality_reduction': False}, {'heuristic': 'octile'}):
        front, routes = namoa_star(free, costs, (0, 0), [(0, 2)], **kwargs)
        assert front.tolist() == [[20, 9], [28, 1]]
        assert routes_as_lists(routes) == [[(0, 0), (0, 1), (0, 2)], [(0, 0), (1, 1), (0, 2)]]


def test_three_objectives_with_equal_lengths_sorted_lexicographically():
    # 3x3, zero costs except layer 0 at (1,0) = 5 and layer 1 at (1,1) = 5; (0,0) -> (2,1):
    #   via (1,1): (24, 0, 5);  via (1,0): (24, 5, 0);
    #   avoiding both, (0,0) (0,1) (1,2) (2,1): 10 + 14 + 14 = 38, (38, 0, 0).
    costs = np.zeros((2, 3, 3), dtype=int)
    costs[0, 1, 0] = 5
    costs[1, 1, 1] = 5
    front, routes = namoa_star(np.ones((3, 3), dtype=bool), costs, (0, 0), [(2, 1)])
    assert front.tolist() == [[24, 0, 5], [24, 5, 0], [38, 0, 0]]
    assert routes_as_lists(routes) == [[(0, 0), (1, 1), (2, 1)], [(0, 0), (1, 0), (2, 1)],
                                       [(0, 0), (0, 1), (1, 2), (2, 1)]]


def test_goal_in_the_middle_forces_a_detour():
    # See test_reference: (14, 100) to the centre, (34, 1) around it to (2,2).
    costs = np.zeros((3, 3), dtype=int)
    costs[1, 1] = 100
    costs[2, 2] = 1
    front, routes = namoa_star(np.ones((3, 3), dtype=bool), costs, (0, 0), [(1, 1), (2, 2)])
    assert front.tolist() == [[14, 100], [34, 1]]
    assert routes_as_lists(routes)[0] == [(0, 0), (1, 1)]
    assert routes_as_lists(routes)[1] in ([(0, 0), (0, 1), (1, 2), (2, 2)],
                                          [(0, 0), (1, 0), (2, 1), (2, 2)])


def test_goal_in_a_corridor_stops_every_path():
    front, routes = namoa_star(np.ones((1, 4), dtype=bool), np.array([[1, 2, 0, 0]]), (0, 0),
                               [(0, 3), (0, 1)])
    assert front.tolist() == [[10, 3]]
    assert routes_as_lists(routes) == [[(0, 0), (0, 1)]]


def test_start_is_goal():
    for kwargs in ({}, {'dimensionality_reduction': False}):
        front, routes = namoa_star(np.ones((2, 2), dtype=bool), np.array([[3, 0], [0, 0]]),
                                   (0, 0), [(0, 0), (1, 1)], **kwargs)
        assert front.tolist() == [[0, 3]]
        assert routes_as_lists(routes) == [[(0, 0)]]
    # In a start area, the trivial path of a start on a goal competes with the others:
    # from (0,2) (cost 9, a goal) the trivial path is (0, 9); from (0,0) to (0,1): (10, 1).
    front, routes = namoa_star(np.ones((1, 3), dtype=bool), np.array([[1, 0, 9]]),
                               [(0, 0), (0, 2)], [(0, 1), (0, 2)])
    assert front.tolist() == [[0, 9], [10, 1]]
    assert routes_as_lists(routes) == [[(0, 2)], [(0, 0), (0, 1)]]


def test_start_area_keeps_the_best_start():
    front, routes = namoa_star(np.ones((1, 3), dtype=bool), np.array([[1, 0, 5]]),
                               np.array([[0, 2], [0, 0]]), [(0, 1)])
    assert front.tolist() == [[10, 1]]
    assert routes_as_lists(routes) == [[(0, 0), (0, 1)]]


@pytest.mark.parametrize('num_layers', [1, 2])
def test_unreachable_goal_gives_an_empty_front(num_layers):
    free = np.array([[1, 0, 1], [1, 0, 1]], dtype=bool)
    costs = np.ones((num_layers, 2, 3), dtype=int)
    for heuristic in HEURISTICS:
        front, routes = namoa_star(free, costs, [(0, 0), (1, 0)], [(1, 2)], heuristic=heuristic)
        assert front.shape == (0, 1 + num_layers) and front.dtype == np.int64
        assert routes == []


def test_zero_costs_give_the_shortest_length_only():
    # All zero costs: every shortest route dominates every longer one; 4x6 all free from
    # (0,0) to (3,5): three diagonals and two straight moves, 3 * 14 + 2 * 10 = 62.
    front, routes = namoa_star(np.ones((4, 6), dtype=bool), np.zeros((4, 6), dtype=int),
                               (0, 0), [(3, 5)])
    assert front.tolist() == [[62, 0]]


def test_inputs_are_not_modified_and_types_are_accepted():
    free = np.ones((3, 3), dtype=np.int8)
    costs = np.arange(9, dtype=np.float64).reshape(3, 3)
    free_before, costs_before = free.copy(), costs.copy()
    front, _ = namoa_star(free, costs, [0, 0], ((2, 2),))
    assert front.tolist() == [[28, 12]]
    assert np.array_equal(free, free_before) and np.array_equal(costs, costs_before)


# --- the two searches and the two heuristics agree ----------------------------------------

def test_dimensionality_reduction_matches_general_search_on_random_maps():
    rng = np.random.default_rng(2024)
    sizes = []
    for index in range(300):
        problem = reference.random_problem(
            rng, int(rng.integers(4, 21)), int(rng.integers(4, 21)),
            obstacle_p=float(rng.uniform(0, 0.35)), n_goals=int(rng.choice([1, 1, 3])),
            n_starts=int(rng.choice([1, 1, 2])), cost_max=int(rng.choice([1, 10, 100])),
            spread=index % 2 == 0)
        heuristic = HEURISTICS[index % 3 % 2]
        fast, fast_routes = solve(problem, heuristic=heuristic)
        general, general_routes = solve(problem, heuristic=heuristic,
                                        dimensionality_reduction=False)
        assert np.array_equal(fast, general), problem
        check_routes(problem, fast, fast_routes)
        check_routes(problem, general, general_routes)
        if index % 10 == 0:
            other, _ = solve(problem, heuristic=HEURISTICS[1 - index % 3 % 2])
            assert np.array_equal(fast, other)
        sizes.append(len(fast))
    # Not only trivial fronts: the comparison covers fronts of ten and more vectors.
    assert max(sizes) >= 10 and sum(s >= 5 for s in sizes) >= 30


def test_heuristics_agree_with_three_objectives_on_random_maps():
    rng = np.random.default_rng(99)
    for _ in range(40):
        problem = reference.random_problem(rng, 10, 12, obstacle_p=0.2, n_goals=2,
                                           n_layers=2, cost_max=20, spread=True)
        a, routes = solve(problem, heuristic='dijkstra')
        b, _ = solve(problem, heuristic='octile')
        assert np.array_equal(a, b)
        check_routes(problem, a, routes)


def test_searches_agree_on_smooth_terrain():
    # A far start on smooth terrain gives a large front (39 vectors here), like the benchmark.
    costs = reference.smooth_terrain(np.random.default_rng(0), 40, 40)
    free = np.ones((40, 40), dtype=bool)
    free[12:28, 20] = False
    problem = reference.Problem(free=free, costs=costs[None], start=[(20, 2)], goals=[(20, 37)])
    front, routes = solve(problem)
    assert len(front) > 20
    rows = [tuple(r) for r in front.tolist()]
    assert reference.pareto_filter(rows) == rows
    check_routes(problem, front, routes)
    for kwargs in ({'heuristic': 'octile'}, {'dimensionality_reduction': False}):
        assert np.array_equal(solve(problem, **kwargs)[0], front)


# --- the heuristics themselves ------------------------------------------------------------

@pytest.mark.parametrize('straight, diagonal', [(10, 14), (10, 25), (10, 5), (1, 1)])
def test_heuristics_are_consistent_and_zero_on_goals(straight, diagonal):
    rng = np.random.default_rng(diagonal)
    for _ in range(20):
        problem = reference.random_problem(rng, 9, 11, obstacle_p=0.25, n_goals=3, n_layers=2,
                                           cost_max=30)
        valid = validate_problem(problem.free, problem.costs, problem.goals, straight, diagonal)
        graphs = {name: _Graph(valid, name) for name in HEURISTICS}
        for name, graph in graphs.items():
            for goal in valid.goals.tolist():
                assert graph.h[goal] == (0, 0, 0)
            for n, moves in enumerate(graph.moves()):
                for m, step, cost_m, _ in moves:
                    edge = (step,) + cost_m
                    assert all(hn <= c + hm for hn, c, hm in zip(graph.h[n], edge, graph.h[m])), \
                        (name, n, m)
        # The Dijkstra heuristic is the exact distance, so the octile one must not exceed it.
        for h_exact, h_cheap in zip(graphs['dijkstra'].h, graphs['octile'].h):
            if h_exact[0] is not None:
                assert all(c <= e for c, e in zip(h_cheap, h_exact))


def test_dijkstra_heuristic_is_the_exact_single_objective_distance():
    # The brute-force minimum of each objective over all paths from a single start cell is
    # its cost g at the start plus the exact distance h.
    checked = 0
    for problem in reference.tiny_problems(4242, 300):
        if len(problem.start) != 1 or problem.start[0] in problem.goals:
            continue
        expected = brute_force(problem.free, problem.costs, problem.start, problem.goals)
        valid = validate_problem(problem.free, problem.costs, problem.goals)
        graph = _Graph(valid, 'dijkstra')
        s = problem.start[0][0] * problem.free.shape[1] + problem.start[0][1]
        if not expected.all_vectors:
            assert graph.h[s][0] is None
            continue
        vectors = list(expected.all_vectors)
        row, col = problem.start[0]
        g_start = (0,) + tuple(int(c) for c in problem.costs[:, row, col])
        for k in range(1 + problem.costs.shape[0]):
            assert min(v[k] for v in vectors) == g_start[k] + graph.h[s][k]
        checked += 1
    assert checked > 100


# --- limits and errors --------------------------------------------------------------------

def test_max_labels_guard():
    problem = reference.random_problem(np.random.default_rng(8), 15, 15, obstacle_p=0.1,
                                       cost_max=100)
    front, _ = solve(problem)
    for kwargs in ({}, {'dimensionality_reduction': False}):
        with pytest.raises(errors.DatabaseTooLarge, match=r'namoa_star: \d+ labels generated, '
                                                          r'more than max_labels=5') as info:
            solve(problem, max_labels=5, **kwargs)
        assert info.value.max_labels == 5 and info.value.labels > 5
        assert str(info.value.labels) in str(info.value)
        again, _ = solve(problem, max_labels=10 ** 7, **kwargs)
        assert np.array_equal(front, again)
    # Start labels count too.
    with pytest.raises(errors.DatabaseTooLarge):
        namoa_star(np.ones((1, 3), dtype=bool), np.zeros((1, 3)), [(0, 0), (0, 1)], [(0, 2)],
                   max_labels=1)


FREE = np.ones((3, 4), dtype=bool)
FREE[1, 1] = False
COSTS = np.ones((3, 4), dtype=int)


@pytest.mark.parametrize('kwargs, error, message', [
    ({'start': (3, 0)}, errors.StartOutsideMap, r'start: cell \(3, 0\) is outside the 3 x 4'),
    ({'start': [(0, 0), (0, -1)]}, errors.StartOutsideMap, r'\(0, -1\) is outside'),
    ({'start': (1, 1)}, errors.StartOccupied, r'start: cell \(1, 1\) is an obstacle'),
    ({'start': []}, errors.InvalidStart, 'empty start set'),
    ({'start': (0, 0, 0)}, errors.InvalidStart, 'expected a \\(row, col\\) cell'),
    ({'start': (0.5, 0)}, errors.InvalidStart, 'must be integers'),
    ({'goals': [(0, 4)]}, errors.GoalOutsideMap, r'goals: cell \(0, 4\) is outside'),
    ({'goals': [(2, 3), (1, 1)]}, errors.GoalOccupied, r'goals: cell \(1, 1\) is an obstacle'),
    ({'goals': []}, errors.InvalidGoal, 'empty goal set'),
    ({'free': np.ones(4, dtype=bool)}, errors.InvalidGrid, 'expected a 2-D array'),
    ({'free': np.full((3, 4), 2)}, errors.InvalidGrid, 'only 0 and 1'),
    ({'costs': np.ones((4, 3))}, errors.InvalidGrid, 'to match the map'),
    ({'costs': -COSTS}, errors.InvalidGrid, 'must be non-negative'),
    ({'costs': COSTS + 0.5}, errors.InvalidGrid, 'must be integers'),
    ({'straight': 0}, errors.InvalidParameter, r'straight: step length must be in'),
    ({'diagonal': 1.5}, errors.InvalidParameter, 'diagonal: step length must be an integer'),
    ({'max_labels': 0}, errors.InvalidParameter, 'max_labels: expected a positive integer'),
    ({'max_labels': True}, errors.InvalidParameter, 'max_labels: expected a positive'),
    ({'max_labels': 2.0}, errors.InvalidParameter, 'max_labels: expected a positive'),
    ({'heuristic': 'manhattan'}, errors.InvalidParameter, 'heuristic: expected one of'),
    ({'dimensionality_reduction': 'yes'}, errors.InvalidParameter,
     'dimensionality_reduction: expected True, False or None'),
    ({'costs': np.ones((2, 3, 4), dtype=int), 'dimensionality_reduction': True},
     errors.InvalidParameter, 'only possible with two objectives .* got 3 objectives'),
])
def test_errors(kwargs, error, message):
    args = {'free': FREE, 'costs': COSTS, 'start': (0, 0), 'goals': [(2, 3)]}
    args.update(kwargs)
    with pytest.raises(error, match=message) as info:
        namoa_star(args.pop('free'), args.pop('costs'), args.pop('start'), args.pop('goals'),
                   **args)
    assert isinstance(info.value, errors.PlannerError)


def test_error_codes_follow_nav2():
    with pytest.raises(errors.StartOccupied) as info:
        namoa_star(FREE, COSTS, (1, 1), [(2, 3)])
    assert info.value.error_code == 205
    with pytest.raises(errors.GoalOutsideMap) as info:
        namoa_star(FREE, COSTS, (0, 0), [(9, 9)])
    assert info.value.error_code == 204
