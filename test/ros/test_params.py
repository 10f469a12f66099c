"""The node's parameter table and its reading (in-process: no node, no DDS)."""

from cellmap_planner.errors import DatabaseTooLarge
from cellmap_planner.ros import params
from cellmap_planner.service import DatabaseBuilder
import numpy as np
import pytest

pytestmark = pytest.mark.ros


def defaults(**changes):
    values = {name: default for name, default, _ in params.PARAMETERS}
    values.update(changes)
    return values


def test_memory_budget_is_read_in_bytes_and_zero_means_none():
    assert params.read(defaults()).max_database_bytes == 2048 * 2 ** 20
    assert params.read(defaults(max_database_mb=0.5)).max_database_bytes == 2 ** 19
    assert params.read(defaults(max_database_mb=0.0)).max_database_bytes is None
    # The label count is a second guard, well above what the default budget holds.
    assert params.read(defaults()).max_labels * 8 > 2048 * 2 ** 20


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
