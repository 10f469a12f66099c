"""
The grid-value rules (``cellmap_planner.grid_values``): free cells and cost layers.

The one occupancy -> free rule (thresholds of every kind, unknown cells, bad
thresholds) and the cost layer of each ``cost_format`` with its unknown cells.
"""

import math

from cellmap_planner.conventions import DEFAULT_OCCUPIED_THRESHOLD
from cellmap_planner.errors import InvalidParameter
from cellmap_planner.grid_values import COST_FORMATS, cost_layer, occupancy_to_free
from cellmap_planner.io.maps import GridMap
import numpy as np
import pytest

VALUES = np.arange(-1, 101, dtype=np.int8).reshape(6, 17)


def expected(threshold, allow_unknown=False):
    return [[(0 <= v < threshold) or (allow_unknown and v == -1) for v in row]
            for row in VALUES.tolist()]


@pytest.mark.parametrize('threshold', [-5, 0, 1, 50, 64, 65, 100, 101, 250,
                                       0.5, 64.5, 65.0, 99.999, 100.5, -0.5, np.int16(65),
                                       np.float32(64.2), 10 ** 30])
def test_known_cells_below_the_threshold_are_free(threshold):
    for allow_unknown in (False, True):
        free = occupancy_to_free(VALUES, threshold, allow_unknown)
        assert free.dtype == bool and free.shape == VALUES.shape
        assert free.tolist() == expected(threshold, allow_unknown)
    # A fraction acts as the next integer up.
    if 0 < threshold <= 101:
        assert occupancy_to_free(VALUES, threshold).tolist() == \
            occupancy_to_free(VALUES, math.ceil(threshold)).tolist()


def test_default_and_grid_map_use_the_same_rule():
    assert DEFAULT_OCCUPIED_THRESHOLD == 65
    assert occupancy_to_free(VALUES).tolist() == expected(65)
    grid = GridMap(VALUES, 1.0, (0.0, 0.0, 0.0))
    for threshold in (65, 65.0, 12.5, 101):
        for allow_unknown in (False, True):
            assert np.array_equal(grid.free(threshold, allow_unknown),
                                  occupancy_to_free(VALUES, threshold, allow_unknown))
    # Any integer array and nested lists alike.
    assert occupancy_to_free([[-1, 0, 70]], 65, True).tolist() == [[True, True, False]]
    assert occupancy_to_free(VALUES.astype(np.int64), 30).tolist() == expected(30)


@pytest.mark.parametrize('bad', [True, False, np.True_, float('nan'), float('inf'),
                                 -float('inf'), '65', None, [65], 10 ** 400, 1j])
def test_a_threshold_that_is_not_a_finite_number_is_refused(bad):
    with pytest.raises(InvalidParameter, match='occupied_threshold'):
        occupancy_to_free(VALUES, bad)


def test_occupancy_cost_layer_values_and_unknown_cells():
    data = np.array([[0, 37, -1, 100]], dtype=np.int8)
    costs, blocked = cost_layer(data)
    assert costs.dtype == np.int64
    assert costs.tolist() == [[0, 37, 100, 100]]
    assert blocked.tolist() == [[False, False, True, False]]
    costs, blocked = cost_layer(data, allow_unknown=True, unknown_cost=20)
    assert costs.tolist() == [[0, 37, 20, 100]]
    assert not blocked.any()


def test_nav2_costmap_lethal_and_inscribed_are_obstacles():
    data = np.array([[0, 1, 50, 98, 99, 100, -1]])
    costs, blocked = cost_layer(data, 'nav2_costmap')
    assert blocked.tolist() == [[False, False, False, False, True, True, True]]
    assert costs[~blocked].tolist() == [0, 1, 50, 98]
    assert costs[blocked].tolist() == [0, 0, 100]
    costs, blocked = cost_layer(data, 'nav2_costmap', allow_unknown=True, unknown_cost=7)
    assert blocked.tolist() == [[False, False, False, False, True, True, False]]
    assert costs[0, -1] == 7


@pytest.mark.parametrize('cost_format', COST_FORMATS)
@pytest.mark.parametrize('bad', [101, -1, 2.5, True, '7', None])
def test_an_unknown_cost_outside_0_to_100_is_refused(cost_format, bad):
    with pytest.raises(InvalidParameter, match='unknown_cost'):
        cost_layer(np.zeros((1, 2), dtype=np.int8), cost_format, unknown_cost=bad)


@pytest.mark.parametrize('bad', ['nav2', '', None, 'OCCUPANCY'])
def test_an_unknown_cost_format_is_refused(bad):
    with pytest.raises(InvalidParameter, match='cost_format'):
        cost_layer(np.zeros((1, 2), dtype=np.int8), bad)
