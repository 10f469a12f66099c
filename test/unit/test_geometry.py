"""
The one home of cell <-> world geometry (ROS-free): GridGeometry, yaw and quaternions.

Hand-computed cells and centres, the scalar and the vectorised methods
compared value for value on seeded random grids, and every caller (GridMap,
the CLI's points) checked to go through the same code.
"""

import math

from cellmap_planner.conventions import cell_to_world, world_to_cell
from cellmap_planner.errors import InvalidGrid
from cellmap_planner.geometry import (GridGeometry, normalize_yaw, quaternion_of_yaw,
                                      yaw_of_quaternion)
from cellmap_planner.io.maps import GridMap
import numpy as np
import pytest


def random_geometry(rng, yaw=None):
    return GridGeometry(int(rng.integers(1, 60)), int(rng.integers(1, 60)),
                        0.01 + 2.0 * rng.random(), float(rng.normal(0, 100)),
                        float(rng.normal(0, 100)),
                        float(rng.uniform(-math.pi, math.pi)) if yaw is None else yaw, 'map')


def test_unrotated_centres_and_cells_are_the_convention_primitives():
    g = GridGeometry(5, 4, 0.5, -1.0, 2.0, 0.0, 'map')
    for row in range(4):
        for col in range(5):
            assert g.cell_centre(row, col) == cell_to_world(row, col, -1.0, 2.0, 0.5)
            assert g.cell_of(*g.cell_centre(row, col)) == (row, col)
    assert g.cell_centre(0, 0) == (-0.75, 2.25)
    # A point on a border belongs to the upper cell; outside cells are returned as they are.
    assert g.cell_of(-1.0 + 2 * 0.5, 2.0 + 0.5) == (1, 2)
    assert g.cell_of(-1.2, 1.9) == world_to_cell(-1.2, 1.9, -1.0, 2.0, 0.5) == (-1, -1)
    assert not g.contains(-1, -1) and g.contains(3, 4) and not g.contains(4, 0)


def test_rotated_grid_by_hand():
    g = GridGeometry(5, 4, 0.5, 1.0, 2.0, math.pi / 2, 'map')
    # The grid's x axis points along world +y: cell (0, 0)'s centre, local (0.25, 0.25),
    # is at world (1 - 0.25, 2 + 0.25); cell (1, 3), local (1.75, 0.75), at (0.25, 3.75).
    for cell, (x, y) in (((0, 0), (0.75, 2.25)), ((1, 3), (0.25, 3.75))):
        cx, cy = g.cell_centre(*cell)
        assert math.isclose(cx, x) and math.isclose(cy, y)
        assert g.cell_of(x, y) == cell
    assert g.cell_of(1.25, 2.25) == (-1, 0)     # local x 0.25, local y -0.25


@pytest.mark.parametrize('seed', range(6))
def test_vectorised_methods_give_the_scalar_values_exactly(seed):
    rng = np.random.default_rng(seed)
    for yaw in (0.0, None):
        g = random_geometry(rng, yaw)
        rows = rng.integers(-5, g.height + 5, 200)
        cols = rng.integers(-5, g.width + 5, 200)
        xs, ys = g.cell_centres(rows, cols)
        assert xs.dtype == ys.dtype == np.float64
        assert [(float(x), float(y)) for x, y in zip(xs, ys)] == \
            [g.cell_centre(int(r), int(c)) for r, c in zip(rows, cols)]
        # Every centre maps back to its cell, both ways.
        back_rows, back_cols = g.cells_of(xs, ys)
        assert back_rows.dtype == back_cols.dtype == np.int64
        assert back_rows.tolist() == rows.tolist() and back_cols.tolist() == cols.tolist()
        # Arbitrary points, borders included (multiples of the resolution from the origin).
        px = g.origin_x + rng.uniform(-3, 3, 300) * g.width * g.resolution
        py = g.origin_y + rng.uniform(-3, 3, 300) * g.height * g.resolution
        px[:20] = g.origin_x + np.arange(20) * g.resolution
        r, c = g.cells_of(px, py)
        assert list(zip(r.tolist(), c.tolist())) == \
            [g.cell_of(float(x), float(y)) for x, y in zip(px, py)]


def test_cells_of_keeps_the_shape_and_refuses_bad_points():
    g = GridGeometry(4, 4, 0.5, 0.0, 0.0, 0.3, 'map')
    rows, cols = g.cells_of(np.zeros((2, 3)), np.full((2, 3), 0.6))
    assert rows.shape == cols.shape == (2, 3)
    with pytest.raises(ValueError, match='not finite'):
        g.cells_of([0.0, float('nan')], [0.0, 0.0])
    with pytest.raises(ValueError, match='not finite'):
        g.cell_of(0.0, float('inf'))
    for yaw in (0.0, 0.3):
        far = GridGeometry(4, 4, 0.5, -1e308, 0.0, yaw, 'map')
        with pytest.raises(OverflowError):
            far.cell_of(1e308, 0.0)
        with pytest.raises(OverflowError):
            far.cells_of([1e308], [0.0])


def test_step_headings_face_the_next_cell():
    for yaw in (0.0, 0.7, -2.5, math.pi):
        g = GridGeometry(40, 40, 0.3, -1.0, 2.0, yaw, 'map')
        steps = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]
        route = np.cumsum([[20, 20]] + steps + steps[::-1], axis=0)
        jumps = np.array([[3, 4], [10, 30], [0, 0], [39, 1]])
        for cells in (route, jumps):
            qz, qw = g.step_headings(cells)
            xs, ys = g.cell_centres(cells[:, 0], cells[:, 1])
            for i in range(len(cells)):
                a, b = (i, i + 1) if i + 1 < len(cells) else (i - 1, i)
                expected = math.atan2(ys[b] - ys[a], xs[b] - xs[a])
                got = 2.0 * math.atan2(qz[i], qw[i])
                assert abs(math.remainder(got - expected, 2 * math.pi)) < 1e-9
                assert math.isclose(qz[i] ** 2 + qw[i] ** 2, 1.0)
        # One cell faces along the grid's x axis; no cell, no heading.
        qz, qw = g.step_headings([[1, 1]])
        assert (qz[0], qw[0]) == (math.sin(yaw / 2.0), math.cos(yaw / 2.0))
        assert [len(v) for v in g.step_headings(np.zeros((0, 2)))] == [0, 0]


def test_yaw_and_quaternion_math():
    for yaw in (0.0, 0.5, -2.0, math.pi / 2, 3.0):
        assert math.isclose(yaw_of_quaternion(*quaternion_of_yaw(yaw)), yaw, abs_tol=1e-12)
    assert quaternion_of_yaw(0.0) == (0.0, 0.0, 0.0, 1.0)
    assert normalize_yaw(2 * math.pi) == 0.0            # a full turn is no rotation
    assert math.isclose(normalize_yaw(3 * math.pi), math.pi)
    assert math.isclose(normalize_yaw(-0.5 - 4 * math.pi), -0.5)
    with pytest.raises(InvalidGrid, match='origin: .* out of the plane'):
        yaw_of_quaternion(0.3826834, 0.0, 0.0, 0.9238795, 'origin')
    with pytest.raises(InvalidGrid, match='not a unit quaternion'):
        yaw_of_quaternion(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(InvalidGrid, match='not finite'):
        yaw_of_quaternion(0.0, 0.0, float('nan'), 1.0)
    # Near-unit quaternions (float32 from a publisher) are normalised first.
    assert math.isclose(yaw_of_quaternion(0.0, 0.0, 0.0, 1.0004), 0.0)


def test_same_as_and_describe():
    a = GridGeometry(5, 4, 0.05, -1.0, 2.0, 0.0, 'map')
    assert a.same_as(GridGeometry(5, 4, float(np.float32(0.05)), -1.0, 2.0, 0.0, 'map'))
    assert not a.same_as(GridGeometry(5, 4, 0.05, -0.95, 2.0, 0.0, 'map'))
    assert not a.same_as(GridGeometry(5, 4, 0.05, -1.0, 2.0, 0.0, 'odom'))
    assert not a.same_as(GridGeometry(5, 4, 0.05, -1.0, 2.0, 1e-6, 'map'))
    assert a.describe() == "5 x 4 cells of 0.05 m, origin (-1, 2) in frame 'map'"
    assert 'yaw 0.5 rad' in GridGeometry(1, 1, 1.0, 0.0, 0.0, 0.5, 'm').describe()
    assert a.shape == (4, 5)


def test_grid_map_goes_through_its_geometry():
    yaw = 2 * math.pi      # kept as given: GridMap never normalised its yaw
    grid = GridMap(np.zeros((4, 5), dtype=np.int8), 0.5, (1.0, 2.0, yaw), 'odom')
    g = grid.geometry
    assert (g.width, g.height, g.resolution, g.origin_x, g.origin_y, g.origin_yaw,
            g.frame_id) == (5, 4, 0.5, 1.0, 2.0, yaw, 'odom')
    for row in range(-1, 5):
        for col in range(-1, 6):
            assert grid.cell_to_world(row, col) == g.cell_centre(row, col)
            assert grid.contains(row, col) == g.contains(row, col)
            assert grid.world_to_cell(*grid.cell_to_world(row, col)) == (row, col)
    with pytest.raises(ValueError):
        grid.world_to_cell(float('nan'), 0.0)
