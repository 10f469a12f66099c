"""Tests of the Nav2-like robot maps: distance transform, inflation cost, warehouse floors."""

import math

from cellmap_planner.errors import InvalidParameter
from cellmap_planner.grid_values import cost_layer
from cellmap_planner.io.robot_maps import (distance_to_obstacles, inflation_cost,
                                           nav2_costmap_grid, RobotMap, warehouse_map)
import numpy as np
import pytest


def brute_distance(obstacles):
    """Return the Euclidean distance [cells] of every cell to the nearest obstacle."""
    h, w = obstacles.shape
    rows, cols = np.nonzero(obstacles)
    out = np.full((h, w), np.inf)
    for r in range(h):
        for c in range(w):
            if len(rows):
                out[r, c] = math.sqrt(float(((rows - r) ** 2 + (cols - c) ** 2).min()))
    return out


@pytest.mark.parametrize('seed', range(6))
def test_distance_is_exact_within_the_cut_off(seed):
    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(5, 30, size=2))
    obstacles = rng.random((h, w)) < rng.uniform(0.005, 0.2)
    cut = int(rng.integers(1, 12))
    got = distance_to_obstacles(obstacles, cut)
    want = brute_distance(obstacles)
    near = want <= cut
    assert np.allclose(got[near], want[near])
    assert (got[~near] > cut).all()
    assert (got[obstacles] == 0).all()


def test_inflation_cost_follows_the_nav2_rule():
    obstacles = np.zeros((41, 41), bool)
    obstacles[20, 20] = True
    obstacles[0, :5] = True
    res = 0.05
    cost = inflation_cost(obstacles, res, inflation_radius=None)
    d = brute_distance(obstacles) * res
    for (r, c), dm in np.ndenumerate(d):
        if obstacles[r, c]:
            assert cost[r, c] == 0
        elif dm <= 0.25:
            assert cost[r, c] == 100
        else:
            assert cost[r, c] == math.floor(99 * math.exp(-3.0 * (dm - 0.25)))
    # The cut-off of Nav2's inflation radius: 0 beyond it, the same rule within.
    cut = inflation_cost(obstacles, res)
    assert (cut[d > 0.55] == 0).all()
    assert np.array_equal(cut[d <= 0.55], cost[d <= 0.55])
    assert cost.dtype == np.int64 and cost.max() == 100 and cost.min() == 0
    with pytest.raises(InvalidParameter):
        inflation_cost(obstacles, 0.0)
    with pytest.raises(InvalidParameter):
        inflation_cost(obstacles, res, inflation_radius=0.1)


def test_nav2_costmap_grid_is_what_nav2_publishes():
    obstacles = np.zeros((30, 40), bool)
    obstacles[10:13, 5:20] = True
    obstacles[25, 33] = True
    d = brute_distance(obstacles) * 0.05
    grid = nav2_costmap_grid(obstacles, 0.05)
    assert grid.dtype == np.int8
    assert (grid[obstacles] == 100).all()
    inscribed = ~obstacles & (d <= 0.25)
    assert (grid[inscribed] == 99).all()
    rest = ~obstacles & ~inscribed
    assert np.array_equal(grid[rest], inflation_cost(obstacles, 0.05)[rest])
    assert grid[rest].max() <= 98 and grid[rest].min() == 0
    # What the node reads back: obstacles and inscribed cells blocked, the rest its cost.
    costs, blocked = cost_layer(grid, 'nav2_costmap')
    assert np.array_equal(blocked, obstacles | inscribed)
    assert np.array_equal(costs[rest], grid[rest])


def test_warehouse_is_deterministic_and_nav2_like():
    a = warehouse_map((160, 200), seed=4)
    b = warehouse_map((160, 200), seed=4)
    c = warehouse_map((160, 200), seed=5)
    assert isinstance(a, RobotMap) and a.resolution == 0.05
    assert np.array_equal(a.free, b.free) and np.array_equal(a.cost, b.cost)
    assert a.goal == b.goal and a.start == b.start
    assert not np.array_equal(a.free, c.free)
    assert a.free.shape == a.cost.shape == (160, 200) and a.free.dtype == bool
    # Walls all round (0.2 m = 4 cells), racks and clutter inside, most of the floor free.
    assert not a.free[:4].any() and not a.free[-4:].any()
    assert not a.free[:, :4].any() and not a.free[:, -4:].any()
    assert 0.6 < a.free.mean() < 0.95
    # Inflation: 0 on obstacles, 100 next to them, zero-cost open floor.
    assert (a.cost[~a.free] == 0).all() and a.cost.max() == 100
    next_to_wall = a.free[4:-4, 4]
    assert (a.cost[4:-4, 4][next_to_wall] == 100).all()
    assert 0.3 < (a.cost[a.free] == 0).mean() < 0.95
    for cell in (a.goal, a.start):
        assert a.free[cell] and a.cost[cell] == 0
    assert abs(a.goal[0] - a.start[0]) + abs(a.goal[1] - a.start[1]) > 150
    assert '160 x 200' in a.name and 'seed 4' in a.name


def test_warehouse_refuses_a_tiny_map():
    with pytest.raises(InvalidParameter, match='too small'):
        warehouse_map((20, 100))
