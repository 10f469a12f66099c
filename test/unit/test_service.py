"""
The ROS-free planning service (issue 11): inputs in any order, builds, answers.

Plain data only (no DDS): grids are numpy arrays with their
:class:`~cellmap_planner.geometry.GridGeometry`, goals and starts are cells,
builds run where the test says (synchronously, with the numpy kernels), the
clock is a fake one.

* targeted cases of the issue: a cost grid before the map is kept and used;
  a cost-only update never cancels the running build, a map or goal change
  does; a request waits for the database of the current map and goal and
  is never answered from an older map; answers name their inputs;
  malformed grids never replace good ones; timeouts; the queue bound;
* a Nav2 costmap (lethal, inscribed, inflation, unknown) as a cost layer;
* exact counts as text of any size, saturating floats;
* a ``hypothesis.stateful`` machine: arbitrary interleavings of valid and
  invalid maps, cost grids of matching and other geometries, goals,
  requests (also bound to a goal, as get_plan), build completions and
  failures and clock ticks, checked against a model: every answer comes
  from the latest valid map with a cost grid received for its geometry and
  the goal it names (re-walked and compared with a fresh library build);
  no request is lost once a consistent input set exists; malformed input
  never replaces a good one.
"""

import math

from cellmap_planner.answer import (exact_decimal, exact_int, inputs_text, parse_inputs,
                                    saturating_float, Stamp)
from cellmap_planner.database import build_database
from cellmap_planner.errors import (BuildCancelled, DatabaseTooLarge, GoalOccupied,
                                    GoalOutsideMap, InvalidGrid, InvalidParameter, NotReady,
                                    NoValidPath, PlannerError, PlannerTimedOut, RequestDropped,
                                    StartOccupied, StartOutsideMap)
from cellmap_planner.geometry import GridGeometry
from cellmap_planner.service import (DatabaseBuilder, Goal, GridInput, PlanningService,
                                     Provenance, Request, ServiceConfig)
from hypothesis import event, HealthCheck, settings, strategies as st
from hypothesis.stateful import (initialize, invariant, precondition, rule,
                                 RuleBasedStateMachine)
import numpy as np
import pytest
from reference import walk_route

OCCUPIED = 65
UNKNOWN_COST = 100


def Geo(width, height, resolution=1.0, origin_x=0.0, origin_y=0.0, origin_yaw=0.0,  # noqa: N802
        frame_id='map'):
    """Return a GridGeometry with defaults (a grid of 1 m cells at the origin)."""
    return GridGeometry(width, height, resolution, origin_x, origin_y, origin_yaw, frame_id)


# The tests' own model of what grid values mean with ServiceConfig's defaults
# (occupied_threshold 65, unknown cells obstacles that cost 100).
def free_rule(data):
    data = np.asarray(data)
    return (data >= 0) & (data < OCCUPIED)


def cost_rule(data):
    data = np.asarray(data)
    return np.where(data < 0, UNKNOWN_COST, data).astype(np.int64), data < 0


class Recorder:
    """Owner side of a service: outcomes and events as they come."""

    def __init__(self):
        self.outcomes = []
        self.events = []

    def deliver(self, outcome):
        self.outcomes.append(outcome)

    def notify(self, event):
        self.events.append(event)


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def make_service(config=None, **kwargs):
    rec, clock = Recorder(), Clock()
    service = PlanningService(config or ServiceConfig(**kwargs), rec.deliver, rec.notify,
                              clock)
    return service, rec, clock


def grid(data, geo=None, stamp=0):
    data = np.asarray(data, dtype=np.int8)
    geo = geo or Geo(data.shape[1], data.shape[0])
    return GridInput(geo, data, Stamp(stamp, 0))


def set_world(service, map_stamp=0, cost_stamp=0):
    """Give the service MAP, COST and the goal (0, 3): the world of most tests here."""
    service.set_map(grid(MAP, stamp=map_stamp))
    service.set_cost('cost_map', grid(COST, stamp=cost_stamp))
    service.set_goal(Goal.cells([(0, 3)]))


def job_database(job):
    """Return the database of ``job``'s composition (numpy kernels), as a builder would."""
    comp = job.composition
    return build_database(comp.free, comp.costs, list(comp.goals), kernel='numpy')


def build_all(service, fail=None):
    """Build every job the service has for us (numpy kernels); return how many."""
    n = 0
    while True:
        job = service.take_job(timeout=0)
        if job is None:
            return n
        n += 1
        if fail is not None:
            service.finish_job(job, error=fail)
            continue
        service.finish_job(job, job_database(job))


def serve_all(service):
    while service.serve_next():
        pass


def get_plan(service, cells, start=(2, 0), settle=False):
    """Submit a request with a goal of its own (as get_plan); ``settle``: build and answer."""
    req = Request(start, source='get_plan')
    service.submit(req, goal=Goal.cells(cells))
    if settle:
        build_all(service)
        serve_all(service)
    return req


MAP = np.array([[0, 0, 0, 0],
                [0, 100, 100, 0],
                [0, 0, 0, 0]])
COST = np.array([[1, 2, 3, 4],
                 [5, 6, 7, 8],
                 [9, 10, 11, 12]])


def expected_front(map_data, cost_data, goals, start):
    free = free_rule(map_data) & ~cost_rule(cost_data)[1]
    db = build_database(free, cost_rule(cost_data)[0], goals, kernel='numpy')
    return db.query(start)


# --------------------------------------------------------------------------- arrival order

def test_cost_grid_before_the_map_is_kept_and_used():
    service, rec, _ = make_service()
    service.set_cost('cost_map', grid(COST, stamp=5))       # before any map: kept
    service.set_goal(Goal.cells([(0, 3)]))
    service.submit(Request((2, 0)))                         # before any map: waits
    assert service.status().state == 'empty'
    service.set_map(grid(MAP, stamp=7))
    assert service.status().state == 'building'
    assert build_all(service) == 1
    serve_all(service)
    [out] = rec.outcomes
    assert out.ok
    expected = expected_front(MAP, COST, [(0, 3)], (2, 0))
    assert out.result.front.tolist() == expected.front.tolist()
    assert list(out.result.counts) == list(expected.counts)
    assert service.provenance(out.served) == Provenance(Stamp(7, 0), (('cost_map', Stamp(5, 0)),))


def test_a_cost_grid_of_another_geometry_waits_for_its_map():
    service, rec, _ = make_service()
    service.set_map(grid(MAP))
    service.set_goal(Goal.cells([(0, 3)]))
    other = Geo(4, 3, origin_x=2.0)
    service.set_cost('cost_map', grid(COST, other, stamp=3))   # kept, with a warning
    assert [e.level for e in rec.events if e.where == 'cost_map'] == ['warn']
    assert service.status().state == 'empty'
    assert 'one geometry' in service.status().reason
    assert build_all(service) == 0
    service.set_map(grid(MAP, other, stamp=4))               # now they agree
    assert build_all(service) == 1
    service.submit(Request((2, 0)))
    serve_all(service)
    assert rec.outcomes[0].ok and rec.outcomes[0].served.geometry == other


def test_latched_redeliveries_change_nothing_but_the_stamps():
    service, rec, _ = make_service()
    set_world(service, map_stamp=1, cost_stamp=1)
    assert build_all(service) == 1
    generation = service.status().generation
    assert not service.set_map(grid(MAP, stamp=2))
    assert not service.set_cost('cost_map', grid(COST, stamp=3))
    service.set_goal(Goal.cells([(0, 3)]))
    assert build_all(service) == 0
    assert service.status().generation == generation
    assert service.status().answers_from == 'map 2.000000000 cost_map 3.000000000 goal ' \
        '0.000000000'


def test_a_grid_back_to_the_served_content_reuses_the_database():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    other = Geo(4, 3, origin_x=9.0)
    service.set_cost('cost_map', grid(COST, other))         # kept, not matching
    service.set_cost('cost_map', grid(COST, stamp=8))       # the served content again
    assert build_all(service) == 0
    assert service.status().state == 'ready'


@pytest.mark.parametrize('taken', [False, True])
def test_a_cost_grid_back_to_the_served_content_drops_the_builds_of_others(taken):
    # Found by the stateful machine: costs A (built), B (queued), A again.  The
    # database of A answers; B's build is dropped (queued) or, running, goes on (a
    # cost-only update never cancels a build) but never replaces the database of the
    # latest inputs.
    service, rec, _ = make_service()
    set_world(service, map_stamp=1, cost_stamp=2)
    assert build_all(service) == 1
    service.set_cost('cost_map', grid(COST + 1, stamp=3))
    running = service.take_job(timeout=0) if taken else None
    service.set_cost('cost_map', grid(COST, stamp=4))
    if taken:
        assert not running.cancelled()
        service.finish_job(running, job_database(running))
    assert build_all(service) == 0
    status = service.status()
    assert status.state == 'ready'
    assert status.answers_from == status.inputs == \
        'map 1.000000000 cost_map 4.000000000 goal 0.000000000'
    service.submit(Request((2, 0)))
    serve_all(service)
    [out] = rec.outcomes
    assert out.result.front.tolist() == expected_front(MAP, COST, [(0, 3)], (2, 0)).front.tolist()
    if taken:
        assert status.counters['superseded_builds'] == 1


def test_a_running_build_serves_when_its_costs_are_the_latest_again():
    # A costmap flickering between two contents (a door, a pallet put back): A served,
    # B building, A again, B again.  B's build was never cancelled and now serves.
    service, rec, _ = make_service()
    set_world(service, map_stamp=1, cost_stamp=2)
    assert build_all(service) == 1
    service.set_cost('cost_map', grid(COST + 1, stamp=3))
    running = service.take_job(timeout=0)
    service.set_cost('cost_map', grid(COST, stamp=4))
    service.set_cost('cost_map', grid(COST + 1, stamp=5))
    assert not running.cancelled()
    service.finish_job(running, job_database(running))
    assert build_all(service) == 0
    status = service.status()
    assert status.answers_from == status.inputs == \
        'map 1.000000000 cost_map 5.000000000 goal 0.000000000'
    assert status.counters.get('cancelled_builds', 0) == 0


# --------------------------------------------------------------------------- supersede

def test_cost_only_updates_never_cancel_the_running_build():
    service, rec, _ = make_service()
    set_world(service, cost_stamp=1)
    running = service.take_job(timeout=0)
    for k in range(2, 6):       # a live costmap: four updates during the build
        service.set_cost('cost_map', grid(COST + k, stamp=k))
    assert not running.cancelled()
    service.submit(Request((2, 0)))
    service.finish_job(running, job_database(running))
    # The request is answered from the database just built (older costs, same map and goal).
    serve_all(service)
    [out] = rec.outcomes
    assert out.ok and service.provenance(out.served).costs == (('cost_map', Stamp(1, 0)),)
    # Only the newest pending update is built next (coalesced).
    nxt = service.take_job(timeout=0)
    assert service.take_job(timeout=0) is None
    assert nxt.composition.costs[0].tolist() == (COST + 5).tolist()
    service.finish_job(nxt, job_database(nxt))
    assert service.status().answers_from.split()[3] == '5.000000000'
    assert service.status().counters.get('cancelled_builds', 0) == 0


@pytest.mark.parametrize('change', ['map', 'goal'])
def test_a_map_or_goal_change_supersedes_the_running_build(change):
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    service.submit(Request((2, 0)))
    serve_all(service)
    running = (service.set_cost('cost_map', grid(COST + 1)), service.take_job(timeout=0))[1]
    if change == 'map':
        changed = MAP.copy()
        changed[2, 1] = 100
        service.set_map(grid(changed))
    else:
        service.set_goal(Goal.cells([(2, 3)]))
    assert running.cancelled()
    # Requests now wait: the served database is of the old map or goal.
    service.submit(Request((2, 0)))
    serve_all(service)
    assert len(rec.outcomes) == 1
    service.finish_job(running, error=BuildCancelled('superseded'))
    assert service.status().counters['cancelled_builds'] == 1
    assert build_all(service) == 1
    serve_all(service)
    assert len(rec.outcomes) == 2 and rec.outcomes[1].ok
    assert rec.outcomes[1].served.generation > rec.outcomes[0].served.generation


def test_a_database_finished_after_its_map_changed_never_answers():
    service, rec, _ = make_service()
    set_world(service)
    job = service.take_job(timeout=0)
    service.submit(Request((2, 0)))
    changed = MAP.copy()
    changed[0, 1] = 100
    service.set_map(grid(changed))
    service.finish_job(job, job_database(job))     # ignored the cancel
    serve_all(service)
    assert rec.outcomes == []
    assert service.status().state == 'building'


def test_an_answer_computed_while_the_map_changes_waits_for_the_next_database():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    changed = MAP.copy()
    changed[2, 1] = 100

    def render(req, served, result):
        service.set_map(grid(changed))      # a new map arrives during the conversion
        return 'messages'
    service.submit(Request((2, 0)))
    assert service.serve_next(render)
    assert rec.outcomes == []               # not delivered from the old map
    build_all(service)
    serve_all(service)
    [out] = rec.outcomes
    assert out.ok and np.array_equal(out.served.db.free, free_rule(changed))


# --------------------------------------------------------------------------- requests

def test_a_routes_only_request_gets_the_front_and_its_routes():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    service.submit(Request((2, 0)))
    service.submit(Request((2, 0), source='get_plan', routes_only=True))
    serve_all(service)
    full, short = (o.result for o in rec.outcomes)
    assert short.counts is None and short.coverage is None and full.counts is not None
    assert short.start.tolist() == full.start.tolist() == [[2, 0]]
    assert short.front.tolist() == full.front.tolist()
    assert [r.tolist() for r in short.routes] == [r.tolist() for r in full.routes]
    for route, row in zip(short.routes, short.front):
        assert walk_route(free_rule(MAP), COST, [(0, 3)], route, start=(2, 0)) == tuple(row)


def test_a_start_asked_again_of_a_database_reuses_its_query():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    for start in [(2, 0), (2, 0), (0, 0), (2, 0)]:
        service.submit(Request(start))
    service.submit(Request((2, 0), source='get_plan', routes_only=True))
    serve_all(service)
    first, again, other, third, short = (o.result for o in rec.outcomes)
    # The same read-only query for the same start and kind, whoever asked.
    assert again is first and third is first and other is not first and short is not first
    assert not first.front.flags.writeable and not first.coverage.flags.writeable
    assert first.front.tolist() == expected_front(MAP, COST, [(0, 3)], (2, 0)).front.tolist()
    assert service.status().counters['answers_reused'] == 2
    # A new database (a new cost grid) computes its own.
    service.set_cost('cost_map', grid(COST + 1, stamp=5))
    build_all(service)
    service.submit(Request((2, 0)))
    serve_all(service)
    fresh = rec.outcomes[-1].result
    assert fresh is not first
    assert fresh.front.tolist() == expected_front(MAP, COST + 1, [(0, 3)], (2, 0)).front.tolist()
    assert service.status().counters['answers_reused'] == 2


def test_a_request_of_a_key_taken_before_is_ignored():
    """A client resends a request of which nothing came back: one answer per key."""
    service, rec, _ = make_service()
    set_world(service)
    # Waiting for a database, then sent again: still one request in the queue.
    service.submit(Request((2, 0), key='a'))
    service.submit(Request((2, 0), key='a'))
    assert service.status().queued == 1
    build_all(service)
    serve_all(service)
    # Answered, then sent again; requests without a key are all taken.
    for req in (Request((2, 0), key='a'), Request((0, 0), key='b'), Request((2, 0)),
                Request((2, 0))):
        service.submit(req)
    serve_all(service)
    assert [o.request.key for o in rec.outcomes] == ['a', 'b', None, None]
    assert all(o.ok for o in rec.outcomes)
    assert service.status().counters['repeated_requests'] == 2


def test_requests_fail_with_typed_errors():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    for start in [(5, 0), (1, 1), (-1, 2)]:
        service.submit(Request(start))
    serve_all(service)
    assert [type(o.error) for o in rec.outcomes] == [StartOutsideMap, StartOccupied,
                                                     StartOutsideMap]
    # An isolated start: no valid path.
    walled = np.array([[0, 100, 0, 0], [100, 100, 0, 0], [0, 0, 0, 0]])
    service.set_map(grid(walled))
    build_all(service)
    service.submit(Request((0, 0)))
    serve_all(service)
    assert isinstance(rec.outcomes[-1].error, NoValidPath)
    assert rec.outcomes[-1].error.error_code == NoValidPath.error_code


def test_requests_before_any_input_wait_and_time_out():
    service, rec, clock = make_service(request_timeout=5.0)
    service.submit(Request((2, 0)))
    service.submit(Request((2, 0), timeout=20.0))
    clock.now = 6.0
    assert service.expire() == 1
    assert isinstance(rec.outcomes[0].error, PlannerTimedOut)
    assert rec.outcomes[0].error.error_code == PlannerTimedOut.error_code
    assert 'within 5 s (waiting for a map)' in str(rec.outcomes[0].error)
    set_world(service)
    build_all(service)
    serve_all(service)
    assert rec.outcomes[1].ok


def test_the_queue_drops_the_oldest():
    service, rec, _ = make_service(max_queued=2)
    for k in range(5):
        service.submit(Request((2, k % 4)))
    assert [type(o.error) for o in rec.outcomes] == [RequestDropped] * 3
    assert [o.request.start for o in rec.outcomes] == [(2, 0), (2, 1), (2, 2)]
    set_world(service)
    build_all(service)
    serve_all(service)
    assert [o.request.start for o in rec.outcomes[3:]] == [(2, 3), (2, 0)]


def test_a_request_with_its_own_goal_never_changes_the_service_goal():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    plan = get_plan(service, [(2, 3)])
    topic = Request((2, 0))
    service.submit(topic)
    serve_all(service)
    # The service goal's request is answered at once; the other one waits for its build.
    assert topic.outcome.ok and topic.outcome.served.composition.goals == ((0, 3),)
    assert plan.outcome is None and service.status().goal == ((0, 3),)
    assert build_all(service) == 1
    serve_all(service)
    assert plan.outcome.ok and plan.outcome.served.composition.goals == ((2, 3),)
    after = Request((2, 0))
    service.submit(after)
    serve_all(service)
    assert after.outcome.ok and after.outcome.served.composition.goals == ((0, 3),)
    assert service.status().goal == ((0, 3),) and service.status().goal_databases == 1
    # A goal refused fails its request only.
    bad = get_plan(service, [(1, 1)])
    assert isinstance(bad.outcome.error, GoalOccupied)
    # The kept database answers the next request of its goal without a build.
    again = get_plan(service, [(2, 3)], start=(2, 1))
    assert build_all(service) == 0
    serve_all(service)
    assert again.outcome.ok and again.outcome.served is plan.outcome.served
    # A request whose goal is the service goal's cells is answered from its database.
    same = get_plan(service, [(0, 3)])
    serve_all(service)
    assert same.outcome.ok and same.outcome.served is topic.outcome.served


def test_the_service_goal_changes_set_goal_only_and_kept_databases_follow():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    plan = get_plan(service, [(2, 3)], settle=True)
    first = service.status().served
    # The goal of a kept database becomes the service goal: it answers at once, and the
    # old goal's database is kept in turn.
    service.set_goal(Goal.cells([(2, 3)]))
    assert service.status().state == 'ready' and build_all(service) == 0
    assert service.status().served is plan.outcome.served
    back = get_plan(service, [(0, 3)])
    assert build_all(service) == 0
    serve_all(service)
    assert back.outcome.served is first


def test_a_kept_database_answers_at_once_after_a_cost_change_and_is_rebuilt():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    plan = get_plan(service, [(2, 3)], settle=True)
    service.set_cost('cost_map', grid(COST * 2, stamp=5))
    assert build_all(service) == 1          # the service goal only: no one asked for (2, 3)
    again = get_plan(service, [(2, 3)])
    serve_all(service)
    # Answered from the kept database of the current map (older costs), like the service
    # goal while a newer cost grid is built; the request queued a build of the new costs.
    assert again.outcome.served is plan.outcome.served
    assert build_all(service) == 1
    fresh = get_plan(service, [(2, 3)])
    serve_all(service)
    assert fresh.outcome.ok and fresh.outcome.served is not plan.outcome.served
    assert service.provenance(fresh.outcome.served).costs[0][1] == Stamp(5, 0)
    # A new map drops the kept databases (they belong to the old map).
    changed = MAP.copy()
    changed[2, 1] = 100
    service.set_map(grid(changed, stamp=6))
    assert service.status().goal_databases == 0


def test_a_costmap_that_keeps_changing_never_starves_a_request_goal():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    plan = get_plan(service, [(2, 3)])
    goals = []
    for k in range(3):
        # A new cost grid before every build: the service goal always has a job waiting.
        service.set_cost('cost_map', grid(COST + k + 1, stamp=10 + k))
        job = service.take_job(timeout=0)
        goals.append(job.composition.goals)
        service.finish_job(job, job_database(job))
        serve_all(service)
    # The oldest job first: the request goal's, then the service goal's newest cost grid.
    assert goals[0] == ((2, 3),) and plan.outcome.ok
    assert goals[1:] == [((0, 3),), ((0, 3),)]


def test_goal_databases_are_kept_within_their_bounds_least_recent_first():
    service, rec, _ = make_service(goal_databases=2)
    set_world(service)
    build_all(service)
    for cells in ([(2, 3)], [(2, 2)], [(2, 3)], [(1, 3)]):
        get_plan(service, cells, settle=True)
    status = service.status()
    # (2, 3) was used after (2, 2): (2, 2) went first.
    assert status.goal_databases == 2 and status.counters['evicted_goal_databases'] == 1
    assert status.counters['builds'] == 4
    get_plan(service, [(2, 3)])
    assert build_all(service) == 0
    get_plan(service, [(2, 2)])
    assert build_all(service) == 1
    serve_all(service)
    # A bound in bytes: none fits, so none is kept once its requests are answered.
    tight, _, _ = make_service(goal_databases=4, goal_databases_bytes=0)
    set_world(tight)
    build_all(tight)
    req = get_plan(tight, [(2, 3)], settle=True)
    assert req.outcome.ok and tight.status().goal_databases == 0


def test_a_failed_build_keeps_the_database_of_the_same_map_and_goal():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    service.set_cost('cost_map', grid(COST * 2))
    build_all(service, fail=DatabaseTooLarge('too many labels', labels=10, max_labels=5))
    [event] = [e for e in rec.events if e.where == 'build']
    assert 'keeping the previous database' in event.message and event.level == 'error'
    service.submit(Request((2, 0)))
    serve_all(service)
    assert rec.outcomes[0].ok and rec.outcomes[0].served.composition.costs[0].tolist() == \
        COST.tolist()
    assert service.status().state == 'ready'
    # A new map whose build fails: requests fail at once, never from the old map.
    changed = MAP.copy()
    changed[2, 1] = 100
    service.set_map(grid(changed))
    build_all(service, fail=DatabaseTooLarge('too many labels', labels=10, max_labels=5))
    service.submit(Request((2, 0)))
    assert isinstance(rec.outcomes[-1].error, NotReady)
    assert 'build of the current inputs failed' in str(rec.outcomes[-1].error)
    assert service.status().state == 'failed'


def test_stop_fails_every_waiting_request():
    service, rec, _ = make_service()
    service.submit(Request((0, 0)))
    set_world(service)
    job = service.take_job(timeout=0)
    service.stop()
    assert job.cancelled()
    assert isinstance(rec.outcomes[0].error, NotReady)
    service.submit(Request((0, 0)))
    assert 'shutting down' in str(rec.outcomes[1].error)
    assert service.take_job(timeout=0) is None and service.status().state == 'stopped'


# --------------------------------------------------------------------------- inputs

@pytest.mark.parametrize('bad', [
    GridInput(Geo(4, 3), np.zeros((3, 5), np.int8)),
    GridInput(Geo(4, 3), np.full((3, 4), 101)),
    GridInput(Geo(4, 3), np.full((3, 4), -2)),
    GridInput(Geo(4, 3), np.zeros((3, 4), float)),
    GridInput(Geo(4, 3, resolution=0.0), np.zeros((3, 4), np.int8)),
    GridInput(Geo(4, 3, origin_x=math.nan), np.zeros((3, 4), np.int8)),
    GridInput(Geo(0, 3), np.zeros((3, 0), np.int8)),
])
def test_malformed_grids_never_replace_good_ones(bad):
    service, rec, _ = make_service(max_cells=100)
    set_world(service)
    build_all(service)
    for setter in (service.set_map, lambda g: service.set_cost('cost_map', g)):
        with pytest.raises(InvalidGrid):
            setter(bad)
    with pytest.raises(InvalidGrid, match='max_cells'):
        service.set_map(grid(np.zeros((11, 10))))
    with pytest.raises(InvalidParameter):
        service.set_cost('slope', grid(COST))
    assert build_all(service) == 0 and service.status().state == 'ready'


def test_a_goal_refused_by_the_map_changes_nothing():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    with pytest.raises(GoalOccupied):
        service.set_goal(Goal.cells([(1, 2)]))
    with pytest.raises(GoalOutsideMap):
        service.set_goal(Goal.cells([(3, 0)]))
    assert build_all(service) == 0 and service.status().goal == ((0, 3),)


def test_a_goal_made_invalid_by_a_new_map_is_kept_for_the_next_one():
    service, rec, _ = make_service()
    set_world(service)
    build_all(service)
    blocked = MAP.copy()
    blocked[0, 3] = 100
    service.set_map(grid(blocked))
    status = service.status()
    assert status.state == 'empty' and 'GoalOccupied' in status.reason
    [warning] = [e for e in rec.events if e.where == 'goal']
    assert warning.level == 'warn' and isinstance(warning.error, GoalOccupied)
    assert 'the goal is kept' in warning.message
    service.set_map(grid(blocked, stamp=3))     # the same map again: no second warning
    assert len([e for e in rec.events if e.where == 'goal']) == 1
    service.set_map(grid(MAP))      # the goal is free again: the goal was kept, and the
    assert build_all(service) == 0  # database of this very map and goal answers again
    assert service.status().state == 'ready'
    service.submit(Request((2, 0)))
    serve_all(service)
    assert rec.outcomes[0].ok and rec.outcomes[0].served.composition.goals == ((0, 3),)


def test_extra_layers_and_the_maps_own_costs():
    service, rec, _ = make_service(cost_layers=('slope',), map_costs=True)
    occupancy = np.array([[0, 10, 20, 30], [40, 100, 100, 50], [60, 0, 0, -1]])
    service.set_map(grid(occupancy))
    service.set_goal(Goal.cells([(0, 3)]))
    assert 'slope' in service.status().reason
    service.set_cost('slope', grid(COST))
    build_all(service)
    service.submit(Request((2, 0)))
    serve_all(service)
    [out] = rec.outcomes
    assert out.served.composition.costs.shape == (2, 3, 4)
    free = free_rule(occupancy) & ~(occupancy < 0)
    costs = np.stack([cost_rule(occupancy)[0], COST])
    db = build_database(free, costs, [(0, 3)], kernel='numpy')
    assert out.result.front.tolist() == db.front((2, 0)).tolist()
    assert [n for n, _ in service.provenance(out.served).costs] == ['map', 'slope']


def test_a_synthesised_nav2_costmap_plans_around_the_inflation():
    """Obstacles with Nav2's exponential inflation: routes avoid lethal and inscribed cells."""
    h, w, res = 30, 40, 0.05
    occupancy = np.zeros((h, w), np.int8)
    occupancy[10:20, 18:22] = 100                   # a pillar
    rr, cc = np.mgrid[0:h, 0:w]
    pillar = np.argwhere(occupancy == 100)
    d = np.min(np.hypot(rr[..., None] - pillar[:, 0], cc[..., None] - pillar[:, 1]),
               axis=-1) * res
    inscribed, decay = 0.1, 12.0
    cost = np.where(d == 0, 100, np.where(d <= inscribed, 99, np.floor(
        98 * np.exp(-decay * (d - inscribed))))).astype(np.int8)
    assert {100, 99}.issubset(set(cost.ravel().tolist())) and cost.min() == 0
    rec = Recorder()
    service = PlanningService(ServiceConfig(cost_formats={'cost_map': 'nav2_costmap'}),
                              rec.deliver, rec.notify)
    service.set_map(grid(np.zeros((h, w))))      # the map knows no obstacles: the costmap does
    service.set_cost('cost_map', grid(cost))
    service.set_goal(Goal.cells([(15, 39)]))
    build_all(service)
    service.submit(Request((15, 0)))
    serve_all(service)
    [out] = rec.outcomes
    free = cost < 99
    for route, vec in zip(out.result.routes, out.result.front):
        assert all(free[r, c] for r, c in route)
        assert walk_route(free, np.where(free, cost, 0), [(15, 39)], route,
                          start=(15, 0)) == tuple(int(v) for v in vec)
    assert len(out.result.front) > 1     # a short route near the pillar, a cheap one around


def test_grid_values_come_from_the_configuration():
    """Threshold, unknown cells and cost formats are plain settings of the service."""
    occupancy = np.array([[0, 40, -1, 70]], dtype=np.int8)
    cost = np.array([[5, -1, 99, 100]], dtype=np.int8)
    config = ServiceConfig(cost_layers=('cost_map', 'slope'), occupied_threshold=50,
                           allow_unknown=True, unknown_cost=7,
                           cost_formats={'cost_map': 'nav2_costmap'})
    assert config.cost_formats == (('cost_map', 'nav2_costmap'),)
    assert config.free_cells(occupancy).tolist() == [[True, True, True, False]]
    costs, blocked = config.layer_costs('cost_map', cost)
    assert costs.tolist() == [[5, 7, 0, 0]] and blocked.tolist() == [[False, False, True, True]]
    costs, blocked = config.layer_costs('slope', cost)
    assert costs.tolist() == [[5, 7, 99, 100]] and not blocked.any()
    service, rec, _ = make_service(config)
    service.set_map(grid(np.zeros((1, 4))))
    service.set_cost('cost_map', grid(cost))
    service.set_cost('slope', grid(np.zeros((1, 4))))
    service.set_goal(Goal.cells([(0, 0)]))
    build_all(service)
    comp = service.status().served.composition
    assert comp.free.tolist() == [[True, True, False, False]]
    assert comp.costs[0].tolist() == [[5, 7, 0, 0]]


@pytest.mark.parametrize('settings, match', [
    ({'occupied_threshold': float('nan')}, 'occupied_threshold'),
    ({'occupied_threshold': True}, 'occupied_threshold'),
    ({'unknown_cost': 101}, 'unknown_cost'),
    ({'cost_formats': {'cost_map': 'nav2'}}, 'cost_format'),
    ({'cost_formats': {'slope': 'nav2_costmap'}}, 'not a cost layer'),
    ({'cost_formats': {'map': 'nav2_costmap'}}, 'not a cost layer'),
])
def test_bad_grid_value_settings_are_refused(settings, match):
    with pytest.raises(InvalidParameter, match=match):
        ServiceConfig(**settings)


def test_the_map_own_costs_may_have_a_format_of_their_own():
    config = ServiceConfig(cost_layers=(), map_costs=True, cost_formats={'map': 'nav2_costmap'})
    costs, blocked = config.layer_costs('map', np.array([[3, 99, 100]]))
    assert costs.tolist() == [[3, 0, 0]] and blocked.tolist() == [[False, True, True]]


# --------------------------------------------------------------------------- texts

def test_exact_counts_as_text_and_saturating_floats():
    big = 3 ** 20000                        # 9543 digits: beyond str()'s default limit
    text = exact_decimal(big)
    assert len(text) == 9543 and int(text[:20]) == int(str(big // 10 ** 9523))
    assert exact_decimal(-big)[0] == '-' and exact_decimal(0) == '0'
    assert exact_decimal(10 ** 4500) == '1' + '0' * 4500
    for value in (0, 7, -12, 2 ** 64, big, -big, 10 ** 4500):
        assert exact_int(exact_decimal(value)) == value
    for bad in ('', '-', '1.5', '12a', '\u0661'):
        with pytest.raises(ValueError):
            exact_int(bad)
    assert saturating_float(2 ** 53 + 1) == 2.0 ** 53
    assert saturating_float(10 ** 400) == math.inf and saturating_float(-10 ** 400) == -math.inf


def test_inputs_text_reads_back():
    prov = Provenance(Stamp(12, 5), (('cost_map', Stamp(3, 999999999)), ('slope', Stamp(-1, 0))),
                      Stamp(7, 0))
    text = inputs_text(prov)
    assert parse_inputs(text) == {'map': Stamp(12, 5), 'cost_map': Stamp(3, 999999999),
                                  'slope': Stamp(-1, 0), 'goal': Stamp(7, 0)}
    assert parse_inputs('database ' + 'a' * 64 + ' generation 3 ' + text)['map'] == Stamp(12, 5)
    assert parse_inputs('database abc generation 3') == {}


# --------------------------------------------------------------------------- the stateful test

GEOS = (Geo(4, 3), Geo(4, 3, origin_x=1.0), Geo(3, 3))
# Mostly the first geometry and free cells, so that consistent input sets are common.
GEO = st.sampled_from(GEOS[:1] * 4 + GEOS[1:])
VALUES = st.sampled_from([0] * 8 + [5, 30, 64, 65, 100, -1])
COSTS = st.sampled_from([0, 0, 1, 2, 7, 40, 100, -1])
MAX_QUEUED = 4
TIMEOUT = 10.0


def cells_of(geo):
    return st.tuples(st.integers(-1, geo.height), st.integers(-1, geo.width))


class ServiceMachine(RuleBasedStateMachine):
    """
    The service against a model of what it must answer.

    Model: the latest valid map, the latest valid cost grid, the latest goal the
    service accepted, every cost grid ever received and each request's fate.
    """

    @initialize()
    def setup(self):
        self.clock = Clock()
        self.service = PlanningService(
            ServiceConfig(max_queued=MAX_QUEUED, request_timeout=TIMEOUT), self.on_outcome,
            lambda event: None, self.clock)
        self.map = None             # (Geo, data, stamp)
        self.cost = None
        self.goal = None            # tuple of goal cells
        self.costs_seen = []        # (Geo, data, stamp) of every valid cost grid
        self.stamps = 0
        self.requests = {}          # Request -> dict(submitted, goal, outstanding at submit)
        self.failures = 0           # builds failed on purpose
        self.failed_since_input = False
        self.outcomes = 0

    # -- model helpers --------------------------------------------------------------

    def next_stamp(self):
        self.stamps += 1
        return Stamp(self.stamps, 0)

    def composed_free(self):
        geo, data, _ = self.map
        free = free_rule(data)
        if self.cost is not None and self.cost[0] == geo:
            free &= ~cost_rule(self.cost[1])[1]
        return free

    def goal_ok(self, cells, free):
        return all(0 <= r < free.shape[0] and 0 <= c < free.shape[1] and free[r, c]
                   for r, c in cells)

    def consistent(self):
        """Return True when the model holds map, matching cost grid and a valid goal."""
        return (self.map is not None and self.cost is not None and self.goal is not None
                and self.cost[0] == self.map[0] and self.goal_ok(self.goal, self.composed_free()))

    def outstanding(self):
        return [r for r in self.requests if r.outcome is None]

    def take_goal(self, cells):
        """Set the model's goal (the requests with a goal of their own keep theirs)."""
        self.goal = cells

    # -- what the service delivers --------------------------------------------------

    def on_outcome(self, outcome):
        self.outcomes += 1
        event('answer' if outcome.ok else type(outcome.error).__name__)
        req = outcome.request
        info = self.requests.get(req)
        assert info is not None, 'an outcome for a request never submitted'
        assert req.outcome is outcome
        if outcome.ok:
            self.check_answer(outcome, info)
            return
        err = outcome.error
        if isinstance(err, RequestDropped):
            # The request being submitted waits too (it has no outcome yet).
            assert len(self.outstanding()) >= MAX_QUEUED, 'dropped from a queue not full'
        elif isinstance(err, NotReady):
            text = str(err)
            if 'within' in text:
                assert self.clock.now >= info['submitted'] + TIMEOUT
            else:
                assert 'failed' in text and self.failures > 0, text
        elif isinstance(err, (StartOutsideMap, StartOccupied, NoValidPath)):
            self.check_answer(outcome, info, error=err)
        elif isinstance(err, (GoalOccupied, GoalOutsideMap)):
            assert info['goal'] is not None
        else:
            raise AssertionError(f'unexpected outcome {err!r} {outcome.trace}')

    def check_answer(self, outcome, info, error=None):
        served = outcome.served
        comp = served.composition
        geo, data, stamp = self.map
        # The latest valid map: its geometry and its obstacles.
        assert comp.geometry == geo and np.array_equal(served.db.free, comp.free)
        goals = info['goal'] if info['goal'] is not None else self.goal
        assert comp.goals == tuple(sorted(goals)), (comp.goals, goals)
        # A cost grid received for this geometry (not necessarily the latest one).
        used = [c for c in self.costs_seen if c[0] == geo
                and np.array_equal(cost_rule(c[1])[0], comp.costs[0])
                and np.array_equal(free_rule(data) & ~cost_rule(c[1])[1], comp.free)]
        assert used, 'answered from a cost grid never received for this map'
        prov = self.service.provenance(served)
        assert prov.map_stamp == stamp
        assert prov.costs[0][1] in [c[2] for c in used]
        # A fresh library database of those inputs gives the same answer.
        free = free_rule(data) & ~cost_rule(used[0][1])[1]
        db = build_database(free, cost_rule(used[0][1])[0], list(goals), kernel='numpy')
        start = outcome.request.start
        if error is not None:
            with pytest.raises(type(error)):
                q = db.query(start)
                if len(q.front) == 0:
                    raise NoValidPath('no path')
            return
        expected = db.query(start)
        result = outcome.result
        assert result.front.tolist() == expected.front.tolist()
        assert list(result.counts) == list(expected.counts)
        for route, vec in zip(result.routes, result.front):
            assert walk_route(free, cost_rule(used[0][1])[0], goals, route, start=start) == \
                tuple(int(v) for v in vec)

    # -- rules ----------------------------------------------------------------------

    # The model takes each valid input before the service does: outcomes the service
    # delivers while it takes the input are checked against the new state.

    @rule(geo=GEO, data=st.data())
    def valid_map(self, geo, data):
        values = data.draw(st.lists(VALUES, min_size=geo.width * geo.height,
                                    max_size=geo.width * geo.height))
        arr = np.array(values, np.int8).reshape(geo.shape)
        self.map = (geo, arr, self.next_stamp())
        self.failed_since_input = False
        self.service.set_map(GridInput(*self.map))

    @rule(geo=GEO, data=st.data())
    def valid_cost(self, geo, data):
        values = data.draw(st.lists(COSTS, min_size=geo.width * geo.height,
                                    max_size=geo.width * geo.height))
        arr = np.array(values, np.int8).reshape(geo.shape)
        self.cost = (geo, arr, self.next_stamp())
        self.costs_seen.append(self.cost)
        self.failed_since_input = False
        self.service.set_cost('cost_map', GridInput(*self.cost))

    @rule(geo=GEO, data=st.data(), order=st.permutations(['map', 'cost', 'goal']))
    def whole_world(self, geo, data, order):
        """Send a consistent input set at once (its three messages in any order)."""
        n = geo.width * geo.height
        world = np.array(data.draw(st.lists(VALUES, min_size=n, max_size=n)),
                         np.int8).reshape(geo.shape)
        cost = np.array(data.draw(st.lists(COSTS, min_size=n, max_size=n)),
                        np.int8).reshape(geo.shape)
        free = free_rule(world) & ~cost_rule(cost)[1]
        cells = [tuple(int(v) for v in c) for c in np.argwhere(free)]
        if not cells:
            return
        goal = (data.draw(st.sampled_from(cells)),)
        self.failed_since_input = False
        for what in order:
            if what == 'map':
                self.valid_map_of(geo, world)
            elif what == 'cost':
                self.cost = (geo, cost, self.next_stamp())
                self.costs_seen.append(self.cost)
                self.service.set_cost('cost_map', GridInput(*self.cost))
            elif self.map is None or self.goal_ok(goal, self.composed_free()):
                self.take_goal(goal)
                self.service.set_goal(Goal.cells(goal))
        if self.goal != goal:       # refused against the previous map: send it again
            self.take_goal(goal)
            self.service.set_goal(Goal.cells(goal))

    def valid_map_of(self, geo, arr):
        self.map = (geo, arr, self.next_stamp())
        self.service.set_map(GridInput(*self.map))

    @rule(which=st.sampled_from(['map', 'cost']), kind=st.integers(0, 3))
    def malformed_grid(self, which, kind):
        geo = GEOS[0]
        bad = [GridInput(geo, np.zeros((2, 4), np.int8)),
               GridInput(geo, np.full(geo.shape, 120, np.int16)),
               GridInput(Geo(4, 3, resolution=-1.0), np.zeros((3, 4), np.int8)),
               GridInput(geo, np.zeros(geo.shape, np.float32))][kind]
        with pytest.raises(InvalidGrid):
            if which == 'map':
                self.service.set_map(bad)
            else:
                self.service.set_cost('cost_map', bad)

    @rule(data=st.data())
    def redeliver(self, data):
        """Deliver a latched grid again: the same content, a new stamp."""
        which = data.draw(st.sampled_from(['map', 'cost']))
        held = self.map if which == 'map' else self.cost
        if held is None:
            return
        new = (held[0], held[1], self.next_stamp())
        if which == 'map':
            self.map = new
            self.service.set_map(GridInput(*new))
        else:
            self.cost = new
            self.costs_seen.append(new)
            self.service.set_cost('cost_map', GridInput(*new))

    def draw_cells(self, data, count):
        """Draw cells: mostly free ones of the composed inputs, else anywhere (or outside)."""
        geo = self.map[0] if self.map is not None else GEOS[0]
        free = [tuple(int(v) for v in c) for c in np.argwhere(self.composed_free())] \
            if self.map is not None else []
        anywhere = cells_of(geo)
        pick = st.sampled_from(free) if free else anywhere
        cells = data.draw(st.lists(st.one_of(pick, pick, pick, anywhere), min_size=count,
                                   max_size=count))
        return tuple(sorted(set(cells)))

    @rule(data=st.data(), count=st.integers(1, 2))
    def goal(self, data, count):
        cells = self.draw_cells(data, count)
        if self.map is None:
            if not all(0 <= r < 3 and 0 <= c < 3 for r, c in cells):
                return      # the model cannot tell before a map; keep to cells every map has
            self.take_goal(cells)
            self.service.set_goal(Goal.cells(cells))
        elif self.goal_ok(cells, self.composed_free()):
            self.take_goal(cells)
            self.service.set_goal(Goal.cells(cells))
        else:
            with pytest.raises((GoalOccupied, GoalOutsideMap)):
                self.service.set_goal(Goal.cells(cells))

    @rule(data=st.data(), with_goal=st.booleans())
    def request(self, data, with_goal):
        start = self.draw_cells(data, 1)[0]
        req = Request(start)
        info = {'submitted': self.clock.now, 'goal': None}
        self.requests[req] = info
        if with_goal and self.map is not None:
            cells = self.draw_cells(data, 1)
            ok = self.goal_ok(cells, self.composed_free())
            info['goal'] = cells
            self.service.submit(req, goal=Goal.cells(cells))
            if not ok:
                assert isinstance(req.outcome.error, (GoalOccupied, GoalOutsideMap))
            return
        self.service.submit(req)

    @rule(fail=st.booleans())
    def build_one(self, fail):
        job = self.service.take_job(timeout=0)
        if job is None:
            return
        if fail:
            self.failures += 1
            self.failed_since_input = True
            self.service.finish_job(job, error=DatabaseTooLarge('on purpose', labels=2,
                                                                max_labels=1))
            return
        self.service.finish_job(job, job_database(job))

    @rule()
    def answer(self):
        while self.service.serve_next():
            pass

    @rule(dt=st.sampled_from([0.5, 4.0, 11.0]))
    def tick(self, dt):
        self.clock.now += dt
        self.service.expire()

    @precondition(lambda self: self.consistent())
    @rule()
    def settle(self):
        """Build and answer until nothing moves: no request is lost, the newest inputs serve."""
        failed_before = self.failures
        while True:
            job = self.service.take_job(timeout=0)
            if job is None:
                break
            self.service.finish_job(job, job_database(job))
        while self.service.serve_next():
            pass
        status = self.service.status()
        if status.state == 'failed':
            assert failed_before > 0
            assert self.outstanding() == []
            return
        assert status.state == 'ready', status
        event('settled ready')
        assert self.outstanding() == [], [(r.start, r.deadline) for r in self.outstanding()]
        # Quiet: the database that answers is the one of the latest inputs (unless the
        # build of those failed: then an older cost grid's database of this map answers).
        if not self.failed_since_input:
            assert status.answers_from == status.inputs
        assert parse_inputs(status.inputs)['map'] == self.map[2]
        assert parse_inputs(status.inputs)['cost_map'] == self.cost[2]
        assert parse_inputs(status.answers_from)['map'] == self.map[2]

    @invariant()
    def bounded(self):
        if hasattr(self, 'service'):
            status = self.service.status()
            assert status.queued <= MAX_QUEUED
            if self.map is not None:
                assert status.map_text == self.map[0].describe()


ServiceMachine.TestCase.settings = settings(
    max_examples=200, stateful_step_count=50, deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
test_service_against_its_model = ServiceMachine.TestCase


def test_database_builder_uses_the_cache(tmp_path):
    from cellmap_planner.store.db_cache import DatabaseCache

    service, rec, _ = make_service()
    builder = DatabaseBuilder(service, kernel='numpy',
                              cache=DatabaseCache(tmp_path, 2 ** 30, 'numpy'))
    set_world(service)
    job = service.take_job(timeout=0)
    first = builder.obtain(job)
    assert first.source == 'build'
    builder.save(first.db)
    again = builder.obtain(job)
    assert again.source == 'cache' and again.db.fingerprint == first.db.fingerprint
    assert builder.counters['cache_saves'] == 1


def test_planner_errors_carry_codes():
    # What the node reports: every error the service raises is a typed PlannerError.
    for exc in (NotReady('x'), PlannerTimedOut('x'), RequestDropped('x')):
        assert isinstance(exc, PlannerError) and isinstance(exc.error_code, int)
    assert PlannerTimedOut.error_code != NotReady.error_code     # Nav2's TIMEOUT
