"""
The planner node on a real ROS graph (loopback DDS, a ROS domain per module).

The installed ``planner_node`` runs as a child process (see tools/harness.py);
a test node publishes maps, cost grids and goals, sends requests and checks
what comes back against the library run in this process:

* every received path, turned back into cells and re-walked by
  ``reference.walk_route``, gives exactly the library's front for that
  start, in front order, with its path counts and coverage;
* after a goal change only the new goal is answered;
* a goal area (``goal_poses``, ``goal_radius``);
* every failure (start/goal outside the map or occupied, no valid path,
  another frame, malformed grids, a grid above ``max_cells``, a database
  above ``max_labels``) gives a diagnostics status and an empty answer, and
  the node answers the next good request; a valid cost grid of another
  geometry is a warning and is kept until its map comes;
* ``get_plan``, ``initialpose``;
* parameters: the defaults are ``config/planner.yaml``; out of the box the
  node waits for its map (never answers from the demo world), the demo world
  is opt-in; a parameters file is applied; a map file, a cost file and an
  initial goal; costs from the map's own values plus an extra cost layer
  (three objectives);
* the demo (``python -m cellmap_planner.ros.demo``, what ``./run_demo.sh`` runs).

Several tests start a node of their own, in a second ROS domain of this
module, so that two nodes named ``cellmap_planner`` never share a graph.
"""

from functools import partial
import itertools
import math
import os
from pathlib import Path
import subprocess
import sys

from cellmap_planner import memory
from cellmap_planner.answer import front_answer
from cellmap_planner.database import build_database, database_fingerprint
from cellmap_planner.geometry import GridGeometry
from cellmap_planner.ros.convert import path_to_cells
from cellmap_planner.selection import select_route
from diagnostic_msgs.msg import DiagnosticStatus
import harness
from harness import (claim_domain_id, GraphClient, PlannerProcess, publish_world,
                     terrain_world, World)
import numpy as np
import pytest
from reference import walk_route
import yaml

# The harness re-walks every answer's routes with the tests' own reference.
check_answer = partial(harness.check_answer, walk=walk_route)

ROOT = Path(__file__).resolve().parents[2]

# Every test here needs ROS; the ones that start a node process are also slow.
pytestmark = pytest.mark.ros

BASE_PARAMETERS = {'map_yaml': '', 'diagnostics_period': 0.5}
_origins = itertools.count()


def make_world(seed, height=12, width=16, obstacle_p=0.2, resolution=0.5):
    """
    Make a random world with an isolated free cell at (1, 1).

    Each world gets an origin of its own, so that the node's diagnostics
    ('map') tell the worlds apart.
    """
    rng = np.random.default_rng(seed)
    occupancy = np.where(rng.random((height, width)) < obstacle_p, 100, 0).astype(np.int8)
    occupancy[0:3, 0:3] = 100
    occupancy[1, 1] = 0
    cost = rng.integers(0, 101, size=(height, width))
    k = next(_origins)
    return World(occupancy, cost, resolution, (-2.0 + 0.25 * k, 1.0 + 0.5 * k))


def reachable_cells(world, goals):
    """Return the free cells with a non-empty front, in row-major order."""
    db = world.database(goals)
    free = world.free()
    return [(int(r), int(c)) for r, c in zip(*np.nonzero(free)) if len(db.front((r, c)))]


def free_cells(world, occupied_threshold=65):
    """Return the free cells but the isolated (1, 1), in row-major order."""
    free = world.free(occupied_threshold)
    return [(int(r), int(c)) for r, c in zip(*np.nonzero(free)) if (r, c) != (1, 1)]


def check_empty(answer):
    assert answer.paths == []
    assert answer.table is None or answer.table.shape[0] == 0
    assert len(answer.markers.markers) == 1      # only the DELETEALL marker


# --------------------------------------------------------------------------- fixtures

@pytest.fixture(scope='module')
def planner(domain, tmp_path_factory):
    proc = PlannerProcess(domain, tmp_path_factory.mktemp('planner'),
                          parameters=BASE_PARAMETERS).start()
    yield proc
    code = proc.stop()
    assert code == 0, f'the planner node exited with {code}; its log:\n{proc.log()}'


@pytest.fixture
def client(domain, planner):
    with GraphClient(domain) as c:
        c.wait_for_planner(planner)
        yield c
    assert planner.alive(), f'the planner node died; its log:\n{planner.log()}'


@pytest.fixture(scope='module')
def world():
    """Return the world of the failure tests, its goal and three reachable starts."""
    w = make_world(11)
    cells = free_cells(w)
    goal = cells[-1]
    return w, [goal], [c for c in reachable_cells(w, [goal]) if c != goal][:3]


# --------------------------------------------------------------------------- answers

@pytest.mark.slow
def test_answers_rewalk_to_the_library_front(client, planner, world):
    w, goals, starts = world
    publish_world(client, planner, w, goals[0])
    db = w.database(goals)
    assert len(starts) == 3
    for start in starts:
        answer = client.request(*w.centre(start), process=planner)
        assert answer.routes == len(db.front(start)) > 0
        check_answer(w, goals, start, answer, db)


@pytest.mark.slow
def test_a_request_sent_again_is_answered_once(client, planner, world):
    """A client resends a request of which nothing came: the node takes it once."""
    w, goals, starts = world
    publish_world(client, planner, w, goals[0])
    before = int(client.last_values().get('repeated_requests', 0))
    stamp = client.next_stamp()
    mark = len(client.fronts)
    msg = client.pose(*w.centre(starts[0]), 'map', stamp)
    for _ in range(3):
        client.pub['path_request'].publish(msg)
    answer = client.wait_answer(stamp, mark, process=planner)
    check_answer(w, goals, starts[0], answer, w.database(goals))
    client.wait_for_status(lambda s, v: int(v.get('repeated_requests', 0)) >= before + 2,
                           mark=0, what='repeated_requests counted', process=planner)
    # Then a request of its own: still exactly one front named this stamp.
    check_answer(w, goals, starts[1], client.request(*w.centre(starts[1]), process=planner))
    named = [f for f in client.fronts[mark:]
             if tuple(front_answer(f).request or ()) == tuple(stamp)]
    assert len(named) == 1


@pytest.mark.slow
def test_goal_change_answers_only_the_new_goal(client, planner):
    w = make_world(21, height=24, width=28)
    cells = free_cells(w)
    goal_a, goal_b = [cells[-1]], [cells[len(cells) // 2]]
    publish_world(client, planner, w, goal_a[0])
    start = min(set(reachable_cells(w, goal_a)) & set(reachable_cells(w, goal_b))
                - set(goal_a + goal_b))
    check_answer(w, goal_a, start, client.request(*w.centre(start), process=planner))

    mark = client.status_mark()
    client.publish_goal(*w.centre(goal_b[0]))
    # Once the node has taken the goal (building or ready), every answer is for goal B.
    client.wait_for_status(lambda s, v: v.get('goal') == f'[{goal_b[0]}]', mark,
                           what='the node to take goal B', process=planner)
    pending = [client.send_request(*w.centre(start)) for _ in range(3)]
    db_b = w.database(goal_b)
    for stamp, _ in pending:
        check_answer(w, goal_b, start, client.wait_answer(stamp, None, process=planner), db_b)


@pytest.mark.slow
def test_goal_storm_ends_with_the_last_goal(client, planner):
    w = make_world(22, height=24, width=28)
    cells = free_cells(w)
    goals = [cells[-1 - 7 * i] for i in range(6)]
    publish_world(client, planner, w, goals[0])
    common = set.intersection(*(set(reachable_cells(w, [g])) for g in goals))
    start = min(common - set(goals))
    stamps = []
    for goal in goals[1:]:
        client.publish_goal(*w.centre(goal))
        stamps.append(client.send_request(*w.centre(start))[0])
    client.wait_ready(w.fingerprint(goals[-1:]), 0, process=planner)
    databases = {g: w.database([g]) for g in goals}
    # Every answer of the storm comes from one goal's database, never a mix.
    for stamp in stamps:
        answer = client.wait_answer(stamp, None, process=planner)
        end = tuple(path_to_cells(answer.paths[0], w.geometry)[-1])
        assert end in databases
        check_answer(w, [end], start, answer, databases[end])
    check_answer(w, goals[-1:], start, client.request(*w.centre(start), process=planner),
                 databases[goals[-1]])


@pytest.mark.slow
def test_goal_area_from_goal_poses(client, planner):
    w = make_world(31)
    cells = free_cells(w)
    goals = sorted([cells[-1], cells[len(cells) // 3]])
    publish_world(client, planner, w, goals, goal_poses=True)
    db = w.database(goals)
    start = next(c for c in reachable_cells(w, goals) if c not in goals)
    answer = client.request(*w.centre(start), process=planner)
    check_answer(w, goals, start, answer, db)


# --------------------------------------------------------------------------- failures

def _obstacle(w):
    return next((int(r), int(c)) for r, c in zip(*np.nonzero(~w.free())) if (r, c) != (0, 0))


REQUEST_FAILURES = {
    'start_outside_map': ('StartOutsideMap', lambda w: (w.centre((0, w.geometry.width + 3)),
                                                        'map')),
    'start_occupied': ('StartOccupied', lambda w: (w.centre(_obstacle(w)), 'map')),
    'start_in_another_frame': ('FrameMismatch', lambda w: (w.centre((1, 1)), 'odom')),
    'start_not_finite': ('InvalidStart', lambda w: ((float('nan'), 0.0), 'map')),
    'no_valid_path': ('NoValidPath', lambda w: (w.centre((1, 1)), 'map')),
}


@pytest.mark.slow
@pytest.mark.parametrize('case', sorted(REQUEST_FAILURES))
def test_request_failure_reports_answers_empty_and_recovers(client, planner, world, case):
    w, goals, starts = world
    publish_world(client, planner, w, goals[0])
    error, make = REQUEST_FAILURES[case]
    (x, y), frame = make(w)
    mark = client.status_mark()
    check_empty(client.request(x, y, frame, process=planner))
    status, values = client.wait_for_error(error, mark, process=planner)
    assert values['event'] == 'path_request'
    assert error in status.message
    check_answer(w, goals, starts[0], client.request(*w.centre(starts[0]), process=planner))


def _bad_grid(w, **change):
    msg = w.map_msg()
    for key, value in change.items():
        if key == 'data':
            msg.data = value
        else:
            setattr(msg.info, key, value)
    return msg


INPUT_FAILURES = {
    'goal_outside_map': ('GoalOutsideMap', 'goal_pose',
                         lambda c, w: c.publish_goal(*w.centre((-2, 0)))),
    'goal_occupied': ('GoalOccupied', 'goal_pose',
                      lambda c, w: c.publish_goal(*w.centre(_obstacle(w)))),
    'goal_in_another_frame': ('FrameMismatch', 'goal_pose',
                              lambda c, w: c.publish_goal(*w.centre((3, 3)), 'base_link')),
    'empty_goal_poses': ('InvalidGoal', 'goal_poses', lambda c, w: c.publish_goals([])),
    'map_data_length': ('InvalidGrid', 'map',
                        lambda c, w: c.publish_grid('map', _bad_grid(w, data=[0] * 7))),
    'map_resolution_zero': ('InvalidGrid', 'map',
                            lambda c, w: c.publish_grid('map', _bad_grid(w, resolution=0.0))),
    'map_above_max_cells': ('GridTooLarge', 'map', lambda c, w: c.publish_grid(
        'map', _bad_grid(w, width=5000, height=5000, data=[0] * 10))),
}


@pytest.mark.slow
@pytest.mark.parametrize('case', sorted(INPUT_FAILURES))
def test_bad_input_reports_and_keeps_the_database(client, planner, world, case):
    w, goals, starts = world
    publish_world(client, planner, w, goals[0])
    error, event, send = INPUT_FAILURES[case]
    mark = client.status_mark()
    send(client, w)
    status, values = client.wait_for_error(error, mark, process=planner)
    assert values['event'] == event
    assert status.level == DiagnosticStatus.ERROR
    # Still the same database: same fingerprint, same answers.
    client.wait_ready(w.fingerprint(goals), client.status_mark(), process=planner)
    check_answer(w, goals, starts[1], client.request(*w.centre(starts[1]), process=planner))


@pytest.mark.slow
def test_a_cost_grid_of_another_geometry_is_kept_until_its_map_comes(client, planner, world):
    """A valid cost grid that does not match the map: a warning, kept, used with its map."""
    w, goals, starts = world
    publish_world(client, planner, w, goals[0])
    g = w.geometry
    wide = World(np.zeros((g.height, g.width + 1), dtype=np.int8),
                 np.random.default_rng(5).integers(0, 101, (g.height, g.width + 1)),
                 w.resolution, w.origin)
    mark = client.status_mark()
    client.publish_grid('cost_map', wide.cost_msg())
    status, values = client.wait_for_error('InvalidGrid', mark, process=planner)
    assert values['event'] == 'cost_map' and status.level == DiagnosticStatus.WARN
    assert 'kept' in status.message
    # The database of the current map and goal still answers.
    client.wait_ready(w.fingerprint(goals), client.status_mark(), process=planner)
    check_answer(w, goals, starts[1], client.request(*w.centre(starts[1]), process=planner))
    # Its map arrives: the kept cost grid is used, no new cost grid needed.
    mark = client.status_mark()
    client.publish_grid('map', wide.map_msg())
    goal = (g.height - 1, g.width)
    client.wait_map(wide.geometry, mark, process=planner)
    client.publish_goal(*wide.centre(goal))
    client.wait_ready(wide.fingerprint([goal]), mark, process=planner)
    check_answer(wide, [goal], (0, 0), client.request(*wide.centre((0, 0)), process=planner))


# --------------------------------------------------------------------------- get_plan

@pytest.mark.slow
def test_get_plan_returns_the_selected_route_from_a_database_of_its_goal(client, planner):
    w = make_world(41)
    cells = free_cells(w)
    goal_a, goal_b = [cells[-1]], [cells[len(cells) // 2]]
    publish_world(client, planner, w, goal_a[0])
    start = next(c for c in reachable_cells(w, goal_b) if c not in goal_b)
    mark = client.status_mark()
    response = client.call_get_plan(w.centre(start), w.centre(goal_b[0]), process=planner)
    plan = response.plan
    assert plan.header.frame_id == 'map' and plan.poses
    route = path_to_cells(plan, w.geometry)
    front = w.database(goal_b).front(start)
    vector = walk_route(w.free(), w.cost, goal_b, route, start=start)
    assert vector == tuple(int(v) for v in front[select_route(front, 'knee')])
    # The node's goal is still goal_pose's (issue 18); get_plan's database is kept.
    _, values = client.wait_for_status(
        lambda s, v: int(v.get('goal_databases', 0)) >= 1, mark,
        what='a kept database of goal_b', process=planner)
    assert values['fingerprint'] == w.fingerprint(goal_a) and values['state'] == 'ready'

    mark = client.status_mark()
    bad = client.call_get_plan((1e6, 0.0), w.centre(goal_b[0]), process=planner)
    assert bad.plan.poses == []
    client.wait_for_error('StartOutsideMap', mark, process=planner)


# --------------------------------------------------------------------------- memory guard

@pytest.mark.slow
def test_database_too_large_keeps_the_previous_database(tmp_path):
    claim = claim_domain_id()
    proc = PlannerProcess(claim.domain_id, tmp_path,
                          parameters=dict(BASE_PARAMETERS, max_labels=200)).start()
    try:
        with GraphClient(claim.domain_id) as c:
            c.wait_for_planner(proc)
            flat = World(np.zeros((12, 12), dtype=np.int8), np.zeros((12, 12), dtype=np.int64),
                         0.5, (0.0, 0.0))
            goals = [(11, 11)]
            publish_world(c, proc, flat, goals[0])           # 144 labels
            rough = World(flat.occupancy, np.random.default_rng(3).integers(0, 101, (12, 12)),
                          0.5, (0.0, 0.0))
            mark = c.status_mark()
            c.publish_grid('cost_map', rough.cost_msg())   # 305 labels > 200
            status, values = c.wait_for_error('DatabaseTooLarge', mark, process=proc)
            assert values['event'] == 'build'
            assert 'keeping the previous database' in status.message
            c.wait_ready(flat.fingerprint(goals), c.status_mark(), process=proc)
            check_answer(flat, goals, (0, 0), c.request(*flat.centre((0, 0)), process=proc))
    finally:
        code = proc.stop()
        claim.release()
    assert code == 0, proc.log()


# --------------------------------------------------------------------------- parameters

def _yaml_parameters(path):
    doc = yaml.safe_load(path.read_text())
    assert list(doc) == ['/**']
    return doc['/**']['ros__parameters']


def test_config_file_lists_every_parameter_with_its_default():
    from cellmap_planner.ros.params import PARAMETERS

    params = _yaml_parameters(ROOT / 'config' / 'planner.yaml')
    declared = {name: default for name, default, _ in PARAMETERS}
    assert sorted(params) == sorted(declared)
    assert params == declared


@pytest.mark.slow
def test_out_of_the_box_the_node_waits_for_its_map_and_never_serves_another_world(
        own_domain, tmp_path):
    """Issue 11, case 2: no demo world by default; a request waits for the user's map."""
    from cellmap_planner.io.demo_world import load_demo_world

    demo = load_demo_world()
    proc = PlannerProcess(own_domain, tmp_path).start()      # no parameters at all
    try:
        with GraphClient(own_domain) as c:
            c.wait_for_planner(proc)
            names = c.list_parameters(process=proc)
            expected = _yaml_parameters(ROOT / 'config' / 'planner.yaml')
            assert set(expected) <= set(names)
            assert c.get_parameters(sorted(expected), process=proc) == expected
            assert expected['map_yaml'] == ''
            # A request at the demo world's start: nothing answers it from the demo world.
            stamp, mark = c.send_request(*demo.start_xy)
            c.spin_for(2.0)
            assert [m for m in c.markers if m.markers and (m.markers[0].header.stamp.sec,
                                                           m.markers[0].header.stamp.nanosec)
                    == stamp] == []
            values = c.last_values()
            assert values['state'] == 'empty' and values['map'] == 'none'
            assert 'waiting for a map' in values['reason']
            # The user's world arrives: the request that waited is answered from it.
            w = World(np.zeros((40, 40), dtype=np.int8),
                      np.random.default_rng(7).integers(0, 101, (40, 40)), 0.5, (0.0, 0.0))
            publish_world(c, proc, w, (39, 39))
            answer = c.wait_answer(stamp, None, process=proc)
            start = w.geometry.cell_of(*demo.start_xy)
            check_answer(w, [(39, 39)], start, answer)
    finally:
        code = proc.stop()
    assert code == 0, proc.log()


@pytest.mark.slow
def test_the_demo_world_is_opt_in(own_domain, tmp_path):
    from cellmap_planner.io.demo_world import load_demo_world

    demo = load_demo_world()
    proc = PlannerProcess(own_domain, tmp_path, parameters={'map_yaml': 'demo'}).start()
    try:
        with GraphClient(own_domain) as c:
            c.wait_for_planner(proc)
            goals = [tuple(demo.goal_cell)]
            c.wait_ready(database_fingerprint(demo.free, demo.cost, goals), 0, process=proc)
            answer = c.request(*demo.start_xy, process=proc)
            db = build_database(demo.free, demo.cost, goals)
            start = tuple(demo.start_cell)
            cells = [path_to_cells(p, _demo_geometry(demo)) for p in answer.paths]
            walked = [walk_route(demo.free, demo.cost, goals, r, start=start) for r in cells]
            assert walked == [tuple(int(v) for v in row) for row in db.front(start)]
            assert answer.table[:, 2].tolist() == [float(n) for n in db.path_counts(start)]
            assert answer.exact_counts == db.path_counts(start)
    finally:
        code = proc.stop()
    assert code == 0, proc.log()


def _demo_geometry(demo):
    g = demo.grid
    return GridGeometry(g.width, g.height, g.resolution, g.origin[0], g.origin[1], g.origin[2],
                        g.frame_id)


@pytest.mark.slow
def test_parameters_come_from_a_params_file(own_domain, tmp_path):
    params = _yaml_parameters(ROOT / 'config' / 'planner.yaml')
    params.update(map_yaml='', selection='shortest', goal_radius=0.6, occupied_threshold=50,
                  diagnostics_period=0.5, answer_initialpose=True)
    config = tmp_path / 'planner.yaml'
    config.write_text(yaml.safe_dump({'cellmap_planner': {'ros__parameters': params}}))
    proc = PlannerProcess(own_domain, tmp_path, params_files=[config]).start()
    try:
        with GraphClient(own_domain) as c:
            c.wait_for_planner(proc)
            values = c.get_parameters(sorted(params), process=proc)
            assert values == params
            w = make_world(51)
            # Cells of value 55: free with the default threshold 65, obstacles with 50.
            occupancy = w.occupancy.copy()
            occupancy[5, 4:9] = 55
            w = World(occupancy, w.cost, w.resolution, w.origin)
            assert not np.array_equal(w.free(50), w.free(65))
            goal = free_cells(w, 50)[-1]
            # goal_radius 0.6 m with 0.5 m cells: the goal's cell and its straight neighbours.
            steps = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))
            area = [(goal[0] + dr, goal[1] + dc) for dr, dc in steps]
            area = sorted(a for a in area if w.geometry.contains(*a) and w.free(50)[a])
            mark = c.status_mark()
            c.publish_grid('map', w.map_msg())
            c.publish_grid('cost_map', w.cost_msg())
            c.wait_map(w.geometry, mark, process=proc)
            c.publish_goal(*w.centre(goal))
            c.wait_ready(w.fingerprint(area, occupied_threshold=50), mark, process=proc)
            db = w.database(area, occupied_threshold=50)
            start = next(cell for cell in free_cells(w, 50)
                         if cell not in area and len(db.front(cell)))
            plan = c.call_get_plan(w.centre(start), w.centre(goal), process=proc).plan
            route = path_to_cells(plan, w.geometry)
            front = db.front(start)
            assert walk_route(w.free(50), w.cost, area, route, start=start) == \
                tuple(int(v) for v in front[0])          # selection: shortest
            assert math.isclose(values['goal_radius'], 0.6)
            # answer_initialpose: RViz's 2D Pose Estimate is a request too.
            from geometry_msgs.msg import PoseWithCovarianceStamped
            pub = c.node.create_publisher(PoseWithCovarianceStamped, 'initialpose', 10)
            c.spin_until(lambda: pub.get_subscription_count() > 0, what='initialpose',
                         process=proc)
            msg = PoseWithCovarianceStamped()
            msg.header = c.pose(*w.centre(start), stamp=c.next_stamp()).header
            msg.pose.pose.position.x, msg.pose.pose.position.y = w.centre(start)
            stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            mark = len(c.fronts)
            pub.publish(msg)
            answer = c.wait_answer(stamp, mark, process=proc)
            cells = [path_to_cells(p, w.geometry) for p in answer.paths]
            assert [walk_route(w.free(50), w.cost, area, r, start=start) for r in cells] == \
                [tuple(int(v) for v in row) for row in front]
    finally:
        code = proc.stop()
    assert code == 0, proc.log()


@pytest.mark.slow
def test_the_shipped_parameters_file_applies_in_a_namespace(own_domain, tmp_path):
    """
    Issue 18, case 4: the shipped file, edited, takes effect for /robot1/cellmap_planner.

    Its ``/**`` key matches the node in any namespace; integers are taken for floats
    (``max_database_mb: 512``, ``epsilon: 1``); a misspelt key is named in the log.
    """
    doc = yaml.safe_load((ROOT / 'config' / 'planner.yaml').read_text())
    edited = doc['/**']['ros__parameters']
    edited.update(max_database_mb=512, epsilon=1, selection='shortest', goal_radius=0)
    edited['epsilom'] = 0.05
    edited['max_databse_mb'] = 100
    config = tmp_path / 'planner.yaml'
    config.write_text(yaml.safe_dump(doc))
    proc = PlannerProcess(own_domain, tmp_path, params_files=[config],
                          namespace='/robot1').start()
    try:
        with GraphClient(own_domain, namespace='/robot1') as c:
            c.wait_for_planner(proc)
            values = c.get_parameters(['max_database_mb', 'epsilon', 'selection',
                                       'goal_radius'], process=proc)
            assert values == {'max_database_mb': 512.0, 'epsilon': 1.0, 'selection': 'shortest',
                              'goal_radius': 0.0}
            log = proc.log()
            assert 'epsilom (did you mean epsilon?)' in log
            assert 'max_databse_mb (did you mean max_database_mb?)' in log
            assert len([line for line in log.splitlines() if 'does not know' in line]) == 1
            # The node answers in its namespace, from an approximate database (epsilon 1).
            w = make_world(52)
            goal = free_cells(w)[-1]
            publish_world(c, proc, w, goal,
                          database_fingerprint(w.free(), w.cost, [goal], epsilon=1.0))
            start = free_cells(w)[0]
            answer = c.request(*w.centre(start), process=proc)
            assert answer.paths and answer.exact_counts is None
    finally:
        code = proc.stop()
    assert code == 0, proc.log()


@pytest.mark.slow
def test_get_plan_to_another_goal_leaves_the_topic_goal_alone(own_domain, tmp_path):
    """Issue 18, case 2: path_request answers stay on the goal_pose goal after get_plan to B."""
    w = make_world(53, height=14, width=18)
    cells = free_cells(w)
    goal_a, goal_b = cells[-1], cells[len(cells) // 2]
    db_a, db_b = w.database([goal_a]), w.database([goal_b])
    start = next(c for c in cells if len(db_a.front(c)) and len(db_b.front(c))
                 and c not in (goal_a, goal_b))
    proc = PlannerProcess(own_domain, tmp_path, parameters={'selection': 'shortest'}).start()
    try:
        with GraphClient(own_domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, w, goal_a)
            before = c.request(*w.centre(start), process=proc)
            check_answer(w, [goal_a], start, before)
            plan = c.call_get_plan(w.centre(start), w.centre(goal_b), process=proc).plan
            route = path_to_cells(plan, w.geometry)
            assert tuple(route[-1]) == goal_b
            assert walk_route(w.free(), w.cost, [goal_b], route, start=start) == \
                tuple(int(v) for v in db_b.front(start)[0])
            after = c.request(*w.centre(start), process=proc)
            check_answer(w, [goal_a], start, after)
            assert after.tag == before.tag          # the same database answers
            for path in after.paths:
                assert tuple(path_to_cells(path, w.geometry)[-1]) == goal_a
            # get_plan to B again: from the kept database, without a build.
            builds = int(c.last_values()['builds'])
            again = c.call_get_plan(w.centre(start), w.centre(goal_b), process=proc).plan
            assert path_to_cells(again, w.geometry).tolist() == route.tolist()
            c.spin_for(0.5)
            assert int(c.last_values()['builds']) == builds
            assert int(c.last_values()['goal_databases']) == 1
    finally:
        code = proc.stop()
    assert code == 0, proc.log()


@pytest.mark.slow
@pytest.mark.skipif(not memory.reset_peak(), reason='needs /proc/<pid>/clear_refs')
def test_a_build_over_the_budget_is_refused_early_and_the_node_gives_its_memory_back(
        own_domain, tmp_path):
    """
    Issue 18, case 1: max_database_mb bounds the node's peak; a refusal gives the memory back.

    A 1000 x 1000 Nav2-like warehouse costmap (its exact build needs about 360 MB) with
    max_database_mb 64, two goals one after the other: each refused early, the node's
    high-water mark within 1.5 times the budget above its size before the build, and its
    resident size back within 16 MB.  Measured with a cold numba cache: 1.6 MB, then 0;
    before the node compiled the kernels of the epsilon hint's probes with the others (in
    its compile child), the first refusal compiled them in the node and left 24.9 MB.
    """
    from cellmap_planner.io.robot_maps import warehouse_map

    m = warehouse_map((1000, 1000), seed=0)
    w = World(np.where(m.free, 0, 100).astype(np.int8), m.cost, m.resolution, (0.0, 0.0))
    budget = 64 * 2 ** 20
    proc = PlannerProcess(own_domain, tmp_path, parameters={'max_database_mb': 64}).start()
    try:
        with GraphClient(own_domain) as c:
            c.wait_for_planner(proc)
            kernels = ('numba', 'numpy (numba unavailable)')
            # A cold numba cache compiles for a minute or more on a loaded machine.
            c.wait_for_status(lambda s, v: v.get('kernel') in kernels, 0, timeout=300,
                              what='the build kernels', process=proc)
            mark = c.status_mark()
            c.publish_grid('map', w.map_msg())
            c.publish_grid('cost_map', w.cost_msg())
            c.wait_map(w.geometry, mark, process=proc)
            c.spin_for(1.0)
            left = []
            for goal in (m.goal, m.start):
                rest = proc.resources().rss
                assert memory.reset_peak(proc.proc.pid)
                mark = c.status_mark()
                c.publish_goal(*w.centre(goal))
                status, values = c.wait_for_error('DatabaseTooLarge', mark, process=proc)
                assert 'estimated after' in status.message and 'at its peak' in status.message
                assert 'epsilon' in status.message
                c.spin_for(1.0)
                now = proc.resources()
                left.append((now.rss - rest) / 2 ** 20)
                assert now.peak - rest <= 1.5 * budget, (goal, (now.peak - rest) / 2 ** 20)
                assert now.rss - rest <= 16 * 2 ** 20, (goal, left)
            assert c.last_values()['max_database_mb'] == '64'
    finally:
        code = proc.stop()
    assert code == 0, proc.log()


# --------------------------------------------------------------------------- the demo

@pytest.mark.slow
def test_demo_prints_the_front_and_writes_the_pictures(own_domain, tmp_path):
    """Run what ./run_demo.sh runs: the node on the demo world and the demo client."""
    from cellmap_planner.io.demo_world import load_demo_world

    env = dict(os.environ, CELLMAP_ROS_DOMAIN_ID=str(own_domain),
               PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in os.environ.get(
                   'PYTHONPATH', '').split(os.pathsep) if p]))
    out = tmp_path / 'out'
    result = subprocess.run([sys.executable, '-m', 'cellmap_planner.ros.demo', '--out', str(out)],
                            env=env, cwd=str(tmp_path), stdin=subprocess.DEVNULL,
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    demo = load_demo_world()
    db = build_database(demo.free, demo.cost, [demo.goal_cell])
    front = db.front(demo.start_cell)
    lines = result.stdout.splitlines()
    head = next(i for i, line in enumerate(lines) if 'length [m]' in line)
    rows = [line.split() for line in lines[head + 2:head + 2 + len(front)]]
    # Columns: #, length [m], cost 1, optimal paths, route cells.
    assert [int(r[2]) for r in rows] == front[:, 1].tolist()
    # Length printed to 0.01 m: f1 / straight * resolution, the resolution a float32.
    assert all(abs(float(r[1]) - v / 10 * 0.1) <= 0.005 + 1e-6 for r, v in zip(rows, front[:, 0]))
    assert [int(r[3]) for r in rows] == db.path_counts(demo.start_cell)
    assert f'{len(front)} routes' in result.stdout
    assert 'get_plan: route #' in result.stdout
    for name in ('pareto_routes.png', 'pareto_front.png'):
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'database ready' in (out / 'planner_node.log').read_text()


@pytest.mark.slow
def test_occupancy_costs_and_an_extra_cost_layer(own_domain, tmp_path):
    """cost_source 'occupancy' and one extra_cost_topics layer: a 3-objective front."""
    proc = PlannerProcess(own_domain, tmp_path, parameters=dict(
        BASE_PARAMETERS, cost_source='occupancy', extra_cost_topics=['slope_map'])).start()
    try:
        with GraphClient(own_domain) as c:
            c.wait_for_planner(proc)
            rng = np.random.default_rng(61)
            base = make_world(61)
            # Free cells carry their own terrain cost 0..64 in the map itself.
            occupancy = np.where(base.occupancy == 100, 100,
                                 rng.integers(0, 65, base.occupancy.shape)).astype(np.int8)
            world = World(occupancy, base.cost, base.resolution, base.origin)
            free = world.free()
            costs = np.stack([np.where(free, occupancy, 0), base.cost])
            goal = free_cells(world)[-1]
            slope = c.grid_publisher('slope_map', process=proc)
            mark = c.status_mark()
            c.publish_grid('map', world.map_msg())
            slope.publish(world.cost_msg())
            c.wait_map(world.geometry, mark, process=proc)
            c.publish_goal(*world.centre(goal))
            c.wait_ready(database_fingerprint(free, costs, [goal]), mark, process=proc)
            db = build_database(free, costs, [goal])
            start = next(cell for cell in free_cells(world) if len(db.front(cell)) > 1)
            answer = c.request(*world.centre(start), process=proc)
            assert answer.columns == ['length_m', 'cost_1', 'cost_2', 'path_count']
            cells = [path_to_cells(p, world.geometry) for p in answer.paths]
            walked = [walk_route(free, costs, [goal], r, start=start) for r in cells]
            assert walked == [tuple(int(v) for v in row) for row in db.front(start)]
            assert answer.table[:, 1:3].tolist() == db.front(start)[:, 1:].tolist()
    finally:
        code = proc.stop()
    assert code == 0, proc.log()


@pytest.mark.slow
def test_map_file_cost_file_and_initial_goal(own_domain, tmp_path):
    """A map_server map, its cost grid and a goal given as parameters: served at start-up."""
    from cellmap_planner.io.demo_world import load_demo_world

    demo = load_demo_world()
    folder = ROOT / 'config' / 'demo_world'
    proc = PlannerProcess(own_domain, tmp_path, parameters=dict(
        BASE_PARAMETERS, map_yaml=str(folder / 'demo_world.yaml'),
        cost_file=str(folder / 'demo_cost.yaml'), initial_goal=list(demo.start_xy))).start()
    try:
        with GraphClient(own_domain) as c:
            c.wait_for_planner(proc)
            # The goal is the demo's start this time; ask from the demo's goal.
            goals = [tuple(demo.start_cell)]
            c.wait_ready(database_fingerprint(demo.free, demo.cost, goals), 0, process=proc)
            answer = c.request(*demo.goal_xy, process=proc)
            db = build_database(demo.free, demo.cost, goals)
            start = tuple(demo.goal_cell)
            cells = [path_to_cells(p, _demo_geometry(demo)) for p in answer.paths]
            walked = [walk_route(demo.free, demo.cost, goals, r, start=start) for r in cells]
            assert walked == [tuple(int(v) for v in row) for row in db.front(start)]
    finally:
        code = proc.stop()
    assert code == 0, proc.log()


@pytest.mark.slow
def test_full_request_queue_drops_the_oldest(own_domain, tmp_path):
    """Requests during a build wait in a queue of max_queued_requests; the oldest go first."""
    # 300 x 300 free terrain: about 4.6 M labels, a few tenths of a second to build, so that
    # all six requests arrive while it runs (the demo world builds in 20 ms).
    world = terrain_world(300, seed=541, obstacle_p=0.0)
    first, goal, start = (150, 295), (150, 5), (140, 290)
    proc = PlannerProcess(own_domain, tmp_path, parameters={
        'map_yaml': '', 'max_queued_requests': 2, 'diagnostics_period': 0.5}).start()
    try:
        with GraphClient(own_domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, world, first)
            mark = c.status_mark()
            c.publish_goal(*world.centre(goal))
            c.wait_for_status(lambda s, v: v.get('goal') == f'[{goal}]', mark, process=proc)
            stamps = [c.send_request(*world.centre(start))[0] for _ in range(6)]
            answers = [c.wait_answer(s, None, process=proc) for s in stamps]
            # In request order: the four oldest dropped (empty answers, each reported), the
            # two newest, which the queue kept, answered for the new goal.
            assert [bool(a.paths) for a in answers] == [False] * 4 + [True] * 2
            db = world.database([goal])
            for answer in answers[4:]:
                check_answer(world, [goal], start, answer, db=db)
            for answer in answers[:4]:
                check_empty(answer)

            def drop_reports():
                return [s for s in c.statuses[mark:]
                        if any(kv.key == 'error_type' and kv.value == 'RequestDropped'
                               for kv in s.values)]
            c.spin_until(lambda: len(drop_reports()) >= 4, process=proc)
            assert len(drop_reports()) == 4
    finally:
        code = proc.stop()
    assert code == 0, proc.log()
