"""The node's parameter table and its reading (in-process: no node, no DDS)."""

from cellmap_planner.database import database_fingerprint
from cellmap_planner.errors import DatabaseTooLarge, InvalidParameter
from cellmap_planner.ros import params
from cellmap_planner.service import DatabaseBuilder
import numpy as np
import pytest
from reference import walk_route

pytestmark = pytest.mark.ros


def defaults(**changes):
    values = {name: default for name, default, _ in params.PARAMETERS}
    values.update(changes)
    return values


def test_memory_budget_is_read_in_bytes_and_zero_means_none():
    assert params.read(defaults()).max_database_bytes == 1024 * 2 ** 20
    assert params.read(defaults(max_database_mb=0.5)).max_database_bytes == 2 ** 19
    assert params.read(defaults(max_database_mb=0.0)).max_database_bytes is None
    # The label count is a second guard, well above what the default budget holds.
    assert params.read(defaults()).max_labels * 8 > 1024 * 2 ** 20


class _Job:
    def __init__(self, free, costs, goals):
        self.composition = type('C', (), {'free': free, 'costs': costs, 'goals': goals})()

    def cancelled(self):
        return False

    def progress(self, labels):
        pass


def test_a_build_over_the_budget_is_refused_with_its_estimate():
    free = np.ones((12, 12), dtype=bool)
    costs = np.random.default_rng(3).integers(0, 101, (1, 12, 12))
    job = _Job(free, costs, [(11, 11)])
    builder = DatabaseBuilder(None, max_bytes=2000, kernel='numpy')
    with pytest.raises(DatabaseTooLarge) as info:
        builder.obtain(job)
    assert info.value.max_bytes == 2000
    assert info.value.estimated_bytes > 2000
    roomy = DatabaseBuilder(None, max_bytes=2 ** 20, kernel='numpy').obtain(job)
    assert roomy.db.nbytes <= 2 ** 20
    assert roomy.db.num_labels > 0


def test_epsilon_is_read_checked_and_needs_label_setting():
    assert params.read(defaults()).epsilon == 0.0
    assert params.read(defaults(epsilon=0.05)).epsilon == 0.05
    with pytest.raises(InvalidParameter, match='epsilon'):
        params.read(defaults(epsilon=-0.1))
    with pytest.raises(InvalidParameter, match='method label_setting'):
        params.read(defaults(epsilon=0.05, method='iterative'))
    assert params.read(defaults(epsilon=0.0, method='iterative')).method == 'iterative'


def test_an_epsilon_builder_keeps_the_bound_and_real_routes():
    rng = np.random.default_rng(5)
    free = rng.random((14, 14)) > 0.15
    free[0, 0] = free[13, 13] = True
    costs = rng.integers(0, 101, (1, 14, 14))
    job = _Job(free, costs, [(13, 13)])
    exact = DatabaseBuilder(None, kernel='numpy').obtain(job).db
    approx = DatabaseBuilder(None, kernel='numpy', epsilon=0.05).obtain(job).db
    assert approx.epsilon == 0.05 and exact.epsilon == 0.0
    assert approx.fingerprint == database_fingerprint(free, costs, [(13, 13)], epsilon=0.05)
    assert approx.fingerprint != exact.fingerprint
    assert approx.num_labels < exact.num_labels
    cells = [c for c in zip(*np.nonzero(free)) if len(exact.front(c))]
    for cell in cells[::7]:
        result = approx.query(cell)
        assert result.counts is None
        walked = np.array([walk_route(free, costs, [(13, 13)], r, start=cell)
                           for r in result.routes])
        assert (walked == result.front).all()
        for v in exact.front(cell):     # (1 + epsilon) v is covered, v integer: exact test
            assert ((walked * 100 <= v * 105).all(axis=1)).any()
