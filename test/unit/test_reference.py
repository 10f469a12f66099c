"""Tests of the test reference itself: brute force, pareto filter, route walker, generators."""

import ast
import os
import sys

import numpy as np
import pytest

import reference
from reference import brute_force, pareto_filter, walk_route


def test_reference_is_importable_from_the_support_directory():
    # pytest.ini's `pythonpath = test/support` puts the shared test helpers on sys.path.
    support = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                           'support')
    assert os.path.dirname(os.path.abspath(reference.__file__)) == support
    assert support in [os.path.abspath(p) for p in sys.path]


def test_reference_imports_nothing_of_the_planner():
    with open(reference.__file__, encoding='utf-8') as f:
        tree = ast.parse(f.read())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module)
    assert imported == {'dataclasses', 'numpy'}


def test_pareto_filter_removes_duplicates_and_dominated_vectors():
    # (2, 2) is dominated by (1, 2) and (2, 1); (1, 2) appears twice; (3, 0) trades off.
    vectors = [(2, 2), (1, 2), (2, 1), (1, 2), (3, 0), (3, 3)]
    assert pareto_filter(vectors) == [(1, 2), (2, 1), (3, 0)]
    assert pareto_filter([]) == []
    assert pareto_filter([np.array([5, 1, 1])]) == [(5, 1, 1)]
    # Three objectives: (1, 1, 9) and (1, 9, 1) trade off; (1, 9, 9) is dominated.
    assert pareto_filter([(1, 9, 9), (1, 1, 9), (1, 9, 1)]) == [(1, 1, 9), (1, 9, 1)]


def test_dominates_is_strict():
    assert reference.dominates((1, 2), (1, 3))
    assert not reference.dominates((1, 2), (1, 2))
    assert not reference.dominates((1, 3), (2, 2))


def test_corridor_1x3():
    # The only simple path is (0,0) -> (0,1) -> (0,2): length 10 + 10, cost 1 + 2 + 3.
    free = np.ones((1, 3), dtype=bool)
    costs = np.array([[1, 2, 3]])
    result = brute_force(free, costs, (0, 0), [(0, 2)])
    assert result.front.tolist() == [[20, 6]]
    assert result.front.dtype == np.int64
    assert result.counts == [1]
    assert result.coverage.tolist() == [[True, True, True]]
    assert result.all_vectors == {(20, 6): 1}


def test_all_free_2x2_with_costs():
    # costs c00=1 c01=5 / c10=2 c11=0, from (0,0) to (1,1).  The five simple paths:
    #   diagonal                     14, 1 + 0          = (14, 1)
    #   via (0,1)                    20, 1 + 5 + 0      = (20, 6)
    #   via (1,0)                    20, 1 + 2 + 0      = (20, 3)
    #   via (0,1) then (1,0)         10 + 14 + 10, 8    = (34, 8)
    #   via (1,0) then (0,1)         10 + 14 + 10, 8    = (34, 8)
    # The diagonal visits a subset of every other path's cells and is shorter: it dominates.
    free = np.ones((2, 2), dtype=bool)
    costs = np.array([[1, 5], [2, 0]])
    result = brute_force(free, costs, (0, 0), [(1, 1)])
    assert result.front.tolist() == [[14, 1]]
    assert result.counts == [1]
    assert result.coverage.tolist() == [[True, False], [False, True]]
    assert result.all_vectors == {(14, 1): 1, (20, 6): 1, (20, 3): 1, (34, 8): 2}


def test_diagonal_against_two_straights_conflict():
    # free: row 0 all free, row 1 only the middle cell; from (0,0) to (0,2).
    #   A straight  (0,0) (0,1) (0,2)        20, 0 + 9 + 0      = (20, 9)
    #   B diagonals (0,0) (1,1) (0,2)        28, 0 + 1 + 0      = (28, 1)
    #   C (0,0) (0,1) (1,1) (0,2)            10 + 10 + 14, 10   = (34, 10)
    #   D (0,0) (1,1) (0,1) (0,2)            14 + 10 + 10, 10   = (34, 10)
    # A and B trade off; C and D are dominated by A.
    free = np.array([[1, 1, 1], [0, 1, 0]], dtype=bool)
    costs = np.array([[0, 9, 0], [0, 1, 0]])
    result = brute_force(free, costs, (0, 0), [(0, 2)])
    assert result.front.tolist() == [[20, 9], [28, 1]]
    assert result.counts == [1, 1]
    assert result.coverage.tolist() == [[True, True, True], [False, True, False]]
    assert result.all_vectors == {(20, 9): 1, (28, 1): 1, (34, 10): 2}


def test_diagonal_and_two_straights_tie_exactly():
    # diagonal = 2 * straight = 20 on a 2x2 with c01 = c10 = 0: the diagonal and both
    # L-shaped paths all give (20, 1 + 2); the two three-move paths give (40, 3).
    free = np.ones((2, 2), dtype=bool)
    costs = np.array([[1, 0], [0, 2]])
    result = brute_force(free, costs, (0, 0), [(1, 1)], straight=10, diagonal=20)
    assert result.front.tolist() == [[20, 3]]
    assert result.counts == [3]
    assert result.coverage.all()
    assert result.all_vectors == {(20, 3): 3, (40, 3): 2}


def test_equal_cost_paths_counted_3x3_to_a_knight_cell():
    # Zero costs, from (0,0) to (2,1): the shortest is one diagonal and one straight move
    # (24), in either order: via (1,1) or via (1,0).  Every other path has 3+ moves (>= 30).
    free = np.ones((3, 3), dtype=bool)
    result = brute_force(free, np.zeros((3, 3)), (0, 0), [(2, 1)])
    assert result.front.tolist() == [[24, 0]]
    assert result.counts == [2]
    expected = np.zeros((3, 3), dtype=bool)
    expected[[0, 1, 1, 2], [0, 0, 1, 1]] = True
    assert np.array_equal(result.coverage, expected)
    assert min(result.all_vectors) == (24, 0)


def test_delannoy_count_on_3x3_corner_to_corner():
    # With diagonal = 2 * straight, a path of length 40 from (0,0) to (2,2) may only use
    # the moves down, right and down-right: the central Delannoy number D(2, 2) = 13.
    free = np.ones((3, 3), dtype=bool)
    result = brute_force(free, np.zeros((3, 3)), (0, 0), [(2, 2)], straight=10, diagonal=20)
    assert result.front.tolist() == [[40, 0]]
    assert result.counts == [13]
    assert result.coverage.all()


def test_start_is_goal():
    # The trivial path [start]: length 0, cost of the cell itself.
    result = brute_force(np.ones((1, 1), dtype=bool), np.array([[7]]), (0, 0), [(0, 0)])
    assert result.front.tolist() == [[0, 7]]
    assert result.counts == [1]
    assert result.coverage.tolist() == [[True]]
    # A start on a goal stops there even when other goals exist.
    result = brute_force(np.ones((2, 2), dtype=bool), np.array([[3, 0], [0, 0]]), (0, 0),
                         [(0, 0), (1, 1)])
    assert result.front.tolist() == [[0, 3]]
    assert result.all_vectors == {(0, 3): 1}


def test_unreachable_goal():
    free = np.array([[1, 0, 1]], dtype=bool)
    result = brute_force(free, np.ones((1, 3)), (0, 0), [(0, 2)])
    assert result.front.shape == (0, 2)
    assert result.counts == []
    assert not result.coverage.any()
    assert result.all_vectors == {}


def test_goal_in_a_corridor_blocks_paths_through_it():
    # 1x4 corridor, goals (0,1) and (0,3): every path stops at (0,1), (0,3) is never reached.
    free = np.ones((1, 4), dtype=bool)
    costs = np.array([[1, 2, 0, 0]])
    result = brute_force(free, costs, (0, 0), [(0, 1), (0, 3)])
    assert result.front.tolist() == [[10, 3]]
    assert result.all_vectors == {(10, 3): 1}
    assert result.coverage.tolist() == [[True, True, False, False]]


def test_goal_in_the_middle_forces_a_detour():
    # 3x3, goals the centre (cost 100) and the corner (2,2) (cost 1), other costs 0; from (0,0):
    #   to the centre directly: (14, 100)
    #   to (2,2) around the centre: (0,0) (0,1) (1,2) (2,2) or (0,0) (1,0) (2,1) (2,2),
    #   10 + 14 + 10 = 34, cost 1; the corners (0,2), (2,0) only lie on longer detours.
    free = np.ones((3, 3), dtype=bool)
    costs = np.zeros((3, 3))
    costs[1, 1] = 100
    costs[2, 2] = 1
    result = brute_force(free, costs, (0, 0), [(1, 1), (2, 2)])
    assert result.front.tolist() == [[14, 100], [34, 1]]
    assert result.counts == [1, 2]
    expected = np.ones((3, 3), dtype=bool)
    expected[0, 2] = expected[2, 0] = False
    assert np.array_equal(result.coverage, expected)
    # Paths end at the centre (cost 100) or at (2,2) without crossing the centre (cost 1);
    # one crossing the centre would cost 101.
    assert {v[1] for v in result.all_vectors} == {1, 100}


def test_two_cost_layers():
    # 1x2: one move (10), layer 0 costs 1 + 2, layer 1 costs 3 + 4.
    costs = np.array([[[1, 2]], [[3, 4]]])
    result = brute_force(np.ones((1, 2), dtype=bool), costs, (0, 0), [(0, 1)])
    assert result.front.tolist() == [[10, 3, 7]]
    assert result.front.shape == (1, 3)


def test_start_area():
    # 1x3, goal in the middle, start area {(0,0), (0,2)}: (10, 1 + 0) beats (10, 5 + 0).
    free = np.ones((1, 3), dtype=bool)
    result = brute_force(free, np.array([[1, 0, 5]]), [(0, 0), (0, 2)], [(0, 1)])
    assert result.front.tolist() == [[10, 1]]
    assert result.counts == [1]
    assert result.coverage.tolist() == [[True, True, False]]
    # Equal costs on both sides: both one-move paths achieve (10, 2), counted from both starts.
    result = brute_force(free, np.array([[2, 0, 2]]), [(0, 0), (0, 2)], [(0, 1)])
    assert result.front.tolist() == [[10, 2]]
    assert result.counts == [2]
    assert result.coverage.all()


def test_brute_force_refuses_bad_cells():
    free = np.array([[1, 0]], dtype=bool)
    with pytest.raises(ValueError, match='outside the map or an obstacle'):
        brute_force(free, np.zeros((1, 2)), (0, 0), [(0, 1)])
    with pytest.raises(ValueError, match='outside the map or an obstacle'):
        brute_force(free, np.zeros((1, 2)), (0, 5), [(0, 0)])
    with pytest.raises(ValueError, match='do not match'):
        brute_force(free, np.zeros((2, 2)), (0, 0), [(0, 0)])


# --- walk_route ---------------------------------------------------------------------------

FREE3 = np.ones((3, 3), dtype=bool)
COSTS3 = np.arange(9).reshape(3, 3)


def test_walk_route_adds_lengths_and_costs():
    # (0,0) -> (1,1) -> (2,2): two diagonals, costs 0 + 4 + 8.
    assert walk_route(FREE3, COSTS3, [(2, 2)], [(0, 0), (1, 1), (2, 2)]) == (28, 12)
    # (0,0) -> (0,1) -> (1,2) -> (2,2): 10 + 14 + 10, costs 0 + 1 + 5 + 8.
    route = np.array([(0, 0), (0, 1), (1, 2), (2, 2)])
    assert walk_route(FREE3, COSTS3, [(2, 2)], route, start=(0, 0)) == (34, 14)
    # Two layers and other step lengths.
    costs = np.stack([COSTS3, np.ones((3, 3), dtype=int)])
    assert walk_route(FREE3, costs, [(2, 2)], route, straight=3, diagonal=4) == (10, 14, 4)
    # A one-cell route on a goal.
    assert walk_route(FREE3, COSTS3, [(1, 1)], [(1, 1)], start=[(0, 0), (1, 1)]) == (0, 4)


def test_walk_route_refuses_an_empty_route():
    with pytest.raises(AssertionError, match='route is empty'):
        walk_route(FREE3, COSTS3, [(2, 2)], [])
    with pytest.raises(AssertionError, match='route is empty'):
        walk_route(FREE3, COSTS3, [(2, 2)], np.zeros((0, 2), dtype=np.int64))


def test_walk_route_refuses_malformed_arrays():
    with pytest.raises(AssertionError, match=r'\(L, 2\) array'):
        walk_route(FREE3, COSTS3, [(2, 2)], [(0, 0, 0)])
    with pytest.raises(AssertionError, match='must be integers'):
        walk_route(FREE3, COSTS3, [(2, 2)], [(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)])


def test_walk_route_refuses_a_cell_outside_the_map():
    with pytest.raises(AssertionError, match=r'route cell 1 \(0, -1\) is outside the 3 x 3'):
        walk_route(FREE3, COSTS3, [(2, 2)], [(0, 0), (0, -1), (1, 0)])
    with pytest.raises(AssertionError, match=r'\(3, 2\) is outside'):
        walk_route(FREE3, COSTS3, [(2, 2)], [(2, 1), (3, 2), (2, 2)])


def test_walk_route_refuses_an_obstacle():
    free = FREE3.copy()
    free[1, 1] = False
    with pytest.raises(AssertionError, match=r'route cell 1 \(1, 1\) is an obstacle'):
        walk_route(free, COSTS3, [(2, 2)], [(0, 0), (1, 1), (2, 2)])


def test_walk_route_refuses_a_jump():
    with pytest.raises(AssertionError, match=r'move 0 -> 1 from \(0, 0\) to \(2, 2\) is not a '
                                             'move to an 8-neighbour'):
        walk_route(FREE3, COSTS3, [(2, 2)], [(0, 0), (2, 2)])
    # Standing still is not a move either (checked when repeats are allowed).
    with pytest.raises(AssertionError, match='not a move to an 8-neighbour'):
        walk_route(FREE3, COSTS3, [(2, 2)], [(0, 0), (0, 0), (1, 1), (2, 2)], simple=False)


def test_walk_route_refuses_a_goal_before_the_end():
    with pytest.raises(AssertionError, match=r'route cell 1 \(1, 1\) is a goal but the route '
                                             'goes on'):
        walk_route(FREE3, COSTS3, [(1, 1), (2, 2)], [(0, 0), (1, 1), (2, 2)])


def test_walk_route_refuses_an_end_off_the_goals():
    with pytest.raises(AssertionError, match=r'ends at \(1, 1\), which is not a goal'):
        walk_route(FREE3, COSTS3, [(2, 2)], [(0, 0), (1, 1)])


def test_walk_route_refuses_a_wrong_start():
    with pytest.raises(AssertionError, match=r'begins at \(0, 0\), not at a start cell'):
        walk_route(FREE3, COSTS3, [(2, 2)], [(0, 0), (1, 1), (2, 2)], start=[(0, 1), (1, 0)])


def test_walk_route_refuses_a_revisit_unless_allowed():
    route = [(0, 0), (0, 1), (1, 0), (0, 1), (1, 2), (2, 2)]
    with pytest.raises(AssertionError, match=r'route cell 3 \(0, 1\) is visited a second'):
        walk_route(FREE3, COSTS3, [(2, 2)], route)
    # 10 + 14 + 14 + 14 + 10, costs 0 + 1 + 3 + 1 + 5 + 8.
    assert walk_route(FREE3, COSTS3, [(2, 2)], route, simple=False) == (62, 18)


def test_walk_route_agrees_with_brute_force_vectors():
    # Every front vector of the detour case is reproduced by walking its paths by hand.
    free = np.ones((3, 3), dtype=bool)
    costs = np.zeros((3, 3))
    costs[1, 1] = 100
    costs[2, 2] = 1
    goals = [(1, 1), (2, 2)]
    assert walk_route(free, costs, goals, [(0, 0), (1, 1)]) == (14, 100)
    assert walk_route(free, costs, goals, [(0, 0), (0, 1), (1, 2), (2, 2)]) == (34, 1)
    assert walk_route(free, costs, goals, [(0, 0), (1, 0), (2, 1), (2, 2)]) == (34, 1)


# --- generators ---------------------------------------------------------------------------

def test_tiny_problems_respect_their_bounds_and_are_seeded():
    first = list(reference.tiny_problems(3, 300))
    again = list(reference.tiny_problems(3, 300))
    shapes = set()
    for p, q in zip(first, again):
        assert np.array_equal(p.free, q.free) and np.array_equal(p.costs, q.costs)
        assert p.start == q.start and p.goals == q.goals
        h, w = p.free.shape
        shapes.add((h, w))
        assert 2 <= h <= 5 and 2 <= w <= 5
        assert 1 <= p.free.sum() <= reference.MAX_FREE_CELLS
        assert p.costs.ndim == 3 and p.costs.shape[0] in (1, 2)
        assert (p.costs[:, ~p.free] == 0).all() and (p.costs >= 0).all()
        for cell in p.start + p.goals:
            assert p.free[cell]
        assert len(set(p.goals)) == len(p.goals) and len(set(p.start)) == len(p.start)
    assert len(shapes) == 16
    assert any(p.costs.max() > 3 for p in first) and any(p.costs.max() <= 1 for p in first)


def test_random_problem_places_cells_on_free_ground():
    rng = np.random.default_rng(5)
    p = reference.random_problem(rng, 8, 9, obstacle_p=0.3, n_goals=3, n_starts=2, n_layers=2,
                                 cost_max=50)
    assert p.free.shape == (8, 9) and p.costs.shape == (2, 8, 9)
    assert len(p.goals) == 3 and len(p.start) == 2
    assert not set(p.goals) & set(p.start)
    assert all(p.free[c] for c in p.goals + p.start)
    assert p.costs.max() <= 50
    q = reference.random_problem(rng, 4, 4, start_is_goal=True)
    assert q.start[0] in q.goals
    # A map with no free cell still gets one, used as goal and start.
    r = reference.random_problem(rng, 2, 2, obstacle_p=1.0)
    assert r.free.sum() == 1 and r.start == r.goals


def test_smooth_terrain_range_and_smoothness():
    rng = np.random.default_rng(11)
    t = reference.smooth_terrain(rng, 120, 100)
    assert t.shape == (120, 100) and t.dtype == np.int64
    assert t.min() == 0 and t.max() == 100
    # Neighbouring cells differ by a few units on average, not by the white-noise ~33.
    assert np.abs(np.diff(t, axis=0)).mean() < 6 and np.abs(np.diff(t, axis=1)).mean() < 6
    assert np.array_equal(t, reference.smooth_terrain(np.random.default_rng(11), 120, 100))
