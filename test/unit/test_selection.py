"""
Choosing one route of a front: hand-computed fronts, the knee's geometric meaning, errors.

The hand front used below, length and cost, normalised over the front::

    row  f1  cost   f1 norm  cost norm  sum
    0    10  100    0        1          1
    1    20   50    0.2      0.5        0.7   <- knee
    2    30   45    0.4      0.45       0.85
    3    60    0    1        0          1
"""

import math

from cellmap_planner.errors import InvalidParameter, NoValidPath
from cellmap_planner.selection import select_route, SELECTIONS, validate_selection
import numpy as np
import pytest

FRONT = np.array([[10, 100], [20, 50], [30, 45], [60, 0]])


def test_named_selections_on_the_hand_front():
    assert select_route(FRONT, 'shortest') == 0
    assert select_route(FRONT, 'cheapest') == 3
    assert select_route(FRONT, 'knee') == 1
    assert set(SELECTIONS) == {'shortest', 'cheapest', 'knee'}


def test_weights_on_the_normalised_objectives():
    assert select_route(FRONT, [1.0, 0.0]) == 0
    assert select_route(FRONT, [0.0, 1.0]) == 3
    # Weighted sums with (1, 3): 3, 1.7, 1.75, 1.
    assert select_route(FRONT, [1.0, 3.0]) == 3
    # (3, 1): 1, 1.1, 1.65, 3.
    assert select_route(FRONT, (3, 1)) == 0
    # Equal weights are the knee.
    assert select_route(FRONT, [2.5, 2.5]) == select_route(FRONT, 'knee')


def test_exact_ties_go_to_the_lexicographically_smallest_row():
    symmetric = np.array([[10, 20], [15, 15], [20, 10]])     # sums 1, 1, 1
    assert select_route(symmetric, 'knee') == 0
    # With thirds, float sums of 1/3 + 2/3 style values could break the tie; exact ones don't.
    thirds = np.array([[0, 3], [1, 2], [2, 1], [3, 0]])
    assert select_route(thirds, 'knee') == 0
    assert select_route(thirds, [1.0, 1.0]) == 0


def test_ties_with_two_cost_layers():
    # Equal length: the shortest is the lexicographically smallest row.
    assert select_route(np.array([[10, 6, 1], [10, 5, 9]]), 'shortest') == 1
    # Equal first cost: the cheapest is the shorter, then the lower second cost.
    assert select_route(np.array([[10, 5, 9], [20, 5, 1]]), 'cheapest') == 0
    assert select_route(np.array([[20, 5, 9], [20, 5, 1]]), 'cheapest') == 1


def test_knee_with_three_objectives_is_the_least_normalised_sum():
    front = np.array([[10, 9, 9], [12, 1, 8], [30, 0, 0], [11, 8, 1]])
    # Normalised: (0, 1, 1) = 2, (0.1, 1/9, 8/9) = 1.1, (1, 0, 0) = 1, (0.05, 8/9, 1/9) = 1.05.
    assert select_route(front, 'knee') == 2
    assert select_route(front, [1.0, 1.0, 0.0]) == 1


def test_knee_is_farthest_below_the_line_through_the_extremes():
    rng = np.random.default_rng(5)
    for _ in range(50):
        m = int(rng.integers(3, 12))
        f1 = np.sort(rng.choice(np.arange(10, 500), size=m, replace=False))
        cost = np.sort(rng.choice(np.arange(0, 500), size=m, replace=False))[::-1]
        front = np.column_stack([f1, cost])
        x = (f1 - f1[0]) / (f1[-1] - f1[0])
        y = (cost - cost[-1]) / (cost[0] - cost[-1])
        # Signed distance to the line x + y = 1 through (0, 1) and (1, 0), towards (0, 0).
        dist = (1.0 - x - y) / math.sqrt(2.0)
        best = np.flatnonzero(dist >= dist.max() - 1e-12)
        assert select_route(front, 'knee') in best.tolist()


def test_a_single_route_is_always_chosen():
    for selection in ('shortest', 'cheapest', 'knee', [0.0, 1.0]):
        assert select_route(np.array([[40, 3]]), selection) == 0


def test_empty_front_has_nothing_to_select():
    with pytest.raises(NoValidPath, match='empty'):
        select_route(np.zeros((0, 2), dtype=np.int64), 'knee')


@pytest.mark.parametrize('selection, message', [
    ('fastest', 'expected one of shortest, cheapest, knee'),
    ([1.0, -1.0], 'non-negative'),
    ([1.0, float('nan')], 'non-negative finite'),
    ([0.0, 0.0], 'at least one weight must be positive'),
    ([], 'at least one weight must be positive'),
    ([1.0, 1.0, 1.0], '3 weights for 2 objectives'),
    ([True, 1.0], 'non-negative finite numbers'),
    (['1', 1.0], 'non-negative finite numbers'),
    (3, 'expected one of'),
])
def test_bad_selections(selection, message):
    with pytest.raises(InvalidParameter, match=message):
        select_route(FRONT, selection)


def test_bad_fronts():
    with pytest.raises(InvalidParameter, match='expected an array'):
        select_route(np.array([1, 2]), 'knee')
    with pytest.raises(InvalidParameter, match='integer objectives'):
        select_route(np.array([[1.5, 2.0]]), 'knee')
    with pytest.raises(InvalidParameter, match='cost column'):
        select_route(np.array([[10], [20]]), 'cheapest')


def test_validate_selection():
    assert validate_selection('knee') == 'knee'
    assert validate_selection([1, 2]) == (1.0, 2.0)
    assert validate_selection((0.5, 0.0, 2.0), num_objectives=3) == (0.5, 0.0, 2.0)
    with pytest.raises(InvalidParameter, match='2 weights for 3 objectives'):
        validate_selection([1.0, 1.0], num_objectives=3)
