"""
The service repairs its served database after cost and obstacle updates (issue 20).

A cost-only update, and an obstacle change of a map of the same geometry,
are repaired from the served database (``source == 'repair'``), identical
to a fresh build, and the answers name the new inputs; another goal or
geometry, or ``repair=False``, builds from scratch.  Builds run
synchronously here (``take_job`` / ``DatabaseBuilder.obtain`` /
``finish_job``), as the build thread does them.  On maps this small the
core's rule would often prefer a full build (a build costs little there):
the rule's work bound is lifted, as in ``test_repair.py``, which tests it.
"""

from cellmap_planner.answer import Stamp
from cellmap_planner.database import build_database
from cellmap_planner.engine import compiled
from cellmap_planner.engine import repair as incremental
from cellmap_planner.geometry import GridGeometry
from cellmap_planner.service import (DatabaseBuilder, Goal, GridInput, PlanningService, Request,
                                     ServiceConfig)
import numpy as np
import pytest

pytestmark = pytest.mark.skipif(not compiled.AVAILABLE, reason='the repair needs numba')


@pytest.fixture(autouse=True)
def lift_the_work_bound(monkeypatch):
    monkeypatch.setattr(incremental, 'MAX_WORK_PER_LABEL', float('inf'))


SIZE = 24
GOAL = (2, 3)
START = (20, 20)
OTHER_GOAL = (21, 19)


def _grid(data, stamp, resolution=1.0):
    data = np.asarray(data, dtype=np.int8)
    geo = GridGeometry(data.shape[1], data.shape[0], resolution, 0.0, 0.0, 0.0, 'map')
    return GridInput(geo, data, Stamp(stamp, 0))


def _world():
    rng = np.random.default_rng(20)
    occupancy = np.where(rng.random((SIZE, SIZE)) < 0.1, 100, 0)
    occupancy[GOAL] = occupancy[START] = occupancy[OTHER_GOAL] = 0
    cost = rng.integers(0, 30, (SIZE, SIZE))
    return occupancy, cost


class _Owner:
    def __init__(self):
        self.outcomes, self.events = [], []


def _service():
    owner = _Owner()
    service = PlanningService(ServiceConfig(), owner.outcomes.append, owner.events.append,
                              lambda: 0.0)
    return service, owner


def _run(service, builder):
    """Build the service's next job as the build thread does; return the BuildResult."""
    job = service.take_job(timeout=0)
    assert job is not None
    result = builder.obtain(job)
    service.finish_job(job, result.db, source=result.source, seconds=result.seconds)
    return job, result


def _started():
    """Return ``(service, owner, builder, occupancy, cost, first)``: the world built once."""
    service, owner = _service()
    builder = DatabaseBuilder(service, kernel='numba')
    occupancy, cost = _world()
    service.set_map(_grid(occupancy, 1))
    service.set_cost('cost_map', _grid(cost, 2))
    service.set_goal(Goal.cells([GOAL]))
    _, first = _run(service, builder)
    return service, owner, builder, occupancy, cost, first


def _fresh(job):
    comp = job.composition
    return build_database(comp.free, comp.costs, list(comp.goals))


def test_a_cost_update_is_repaired_from_the_served_database():
    service, owner, builder, _, cost, first = _started()
    assert first.source == 'build' and first.db.repair is None
    # A box of higher cost appears: a cost-only update.
    boxed = cost.copy()
    boxed[12:16, 12:16] = 90
    service.set_cost('cost_map', _grid(boxed, 3))
    job, second = _run(service, builder)
    assert second.source == 'repair'
    assert second.db.repaired_from == first.db.fingerprint
    assert second.db.same_labels(_fresh(job))
    status = service.status()
    assert status.served.db is second.db and status.served.source == 'repair'
    assert status.counters['repairs'] == 1 and status.counters['builds'] == 1
    assert any('repaired in' in e.message for e in owner.events)
    # An answer comes from the repaired database and names the new cost grid.
    service.submit(Request(START, stamp=Stamp(9, 0)))
    while service.serve_next():
        pass
    answer = owner.outcomes[-1]
    assert answer.ok and answer.served.db is second.db
    assert service.provenance(answer.served).costs == (('cost_map', Stamp(3, 0)),)
    assert np.array_equal(answer.result.front, _fresh(job).front(START))


def test_an_obstacle_change_of_the_same_geometry_is_repaired():
    service, _, builder, occupancy, _, first = _started()
    moved = occupancy.copy()
    moved[8:11, 8:11] = 100          # a pallet
    moved[occupancy == 100] = 0      # and the clutter cleared
    moved[GOAL] = 0
    service.set_map(_grid(moved, 4))
    job, second = _run(service, builder)
    assert second.source == 'repair' and second.db.repaired_from == first.db.fingerprint
    assert second.db.same_labels(_fresh(job))
    assert second.db.repair.changed_cells > 9


def test_another_goal_or_geometry_or_repair_off_builds_from_scratch():
    service, _, builder, occupancy, cost, _ = _started()
    # Another goal: its own databases (issue 18), none of which is there yet, so nothing is
    # offered (the core's own rule for another goal set is test_repair's).
    service.set_goal(Goal.cells([OTHER_GOAL]))
    job = service.take_job(timeout=0)
    assert service.repair_base(job) is None
    result = builder.obtain(job)
    service.finish_job(job, result.db, source=result.source, seconds=result.seconds)
    assert result.source == 'build' and result.db.same_labels(_fresh(job))
    assert result.db.repair is None and builder.counters['repair_fallbacks'] == 0
    # Another geometry (a finer map of the same size): not offered at all.
    service.set_map(_grid(occupancy, 5, resolution=0.5))
    service.set_cost('cost_map', _grid(cost, 6, resolution=0.5))
    job = service.take_job(timeout=0)
    assert service.repair_base(job) is None
    service.finish_job(job, builder.obtain(job).db)
    # repair=False: a cost update is built from scratch.
    off = DatabaseBuilder(service, kernel='numba', repair=False)
    service.set_cost('cost_map', _grid(np.minimum(cost + 1, 99), 7, resolution=0.5))
    job, result = _run(service, off)
    assert result.source == 'build' and result.db.repair is None
