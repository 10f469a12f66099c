"""
The planner node in a robot's graph (issue 11), each case on a node process of its own.

* arrival order: a cost grid before its map (case 1: the node used to drop
  it), a map before its cost grid, the node started after its latched
  publishers (and latched re-deliveries that change nothing), requests
  before any map (they wait and are answered from the map that comes);
* a cost grid republished every 0.5 s while requests arrive, with builds
  longer than that (case 5): no build is cancelled, every request is
  answered, each answer from a consistent set it names (re-walked against a
  library database of exactly the cost grid whose stamp the answer carries);
* a Nav2 costmap as cost input (``cost_format: nav2_costmap``);
* ``epsilon`` > 0: answers from an approximate database (bound checked
  against the exact fronts, routes re-walked, no path counts);
* the lifecycle from a client (case 6): ``get_state``/``change_state``; an
  inactive node answers nothing and keeps its database;
* stops (case 3): SIGINT during the cold numba compile, SIGINT and SIGTERM
  during a build and during a burst of requests, each measured (the bound
  asserted is generous; the issue's target is 1 s, the figures are printed);
* only the ROS card's dependencies (case 4): numba, Pillow and matplotlib
  blocked, the node starts with its defaults, says which kernel runs and
  answers; a map image without Pillow fails in one line naming the package;
* exact counts beyond float64 (case 7): an open strip whose counts have 332
  digits: the float column saturates to inf, the exact counts come as text;
  counts of 4450 digits: exact as text, in scientific notation on the
  marker labels;
* a failed start-up check of the hand-written CDR: answers as message objects.
"""

from functools import partial
import os
from pathlib import Path
import signal
import time

from cellmap_planner.answer import exact_decimal
from cellmap_planner.database import build_database, database_fingerprint
from cellmap_planner.errors import NotReady
from cellmap_planner.ros.convert import path_to_cells
from diagnostic_msgs.msg import DiagnosticStatus
import harness
from harness import (blocked_imports_dir, GraphClient, PlannerProcess, publish_world,
                     terrain_world, World)
import numpy as np
import pytest
from reference import walk_route

# The harness re-walks every answer's routes with the tests' own reference.
check_answer = partial(harness.check_answer, walk=walk_route)

ROOT = Path(__file__).resolve().parents[2]

# Every test here needs ROS and starts a node process.
pytestmark = [pytest.mark.ros, pytest.mark.slow]

BASE = {'map_yaml': '', 'diagnostics_period': 0.5}
#: The bound asserted on a stop [s]: generous for a loaded 2-core machine (target: 1 s).
STOP_BOUND = 3.0


def stopped(proc):
    code = proc.stop()
    assert code == 0, f'the planner node exited with {code}; its log:\n{proc.log()}'


def random_world(seed, height, width, resolution, origin, obstacle_p=0.1):
    rng = np.random.default_rng(seed)
    occupancy = np.where(rng.random((height, width)) < obstacle_p, 100, 0).astype(np.int8)
    occupancy[-1, -1] = 0
    occupancy[0, 0] = 0
    return World(occupancy, rng.integers(0, 101, (height, width)), resolution, origin)


def reachable(world, goal, db=None):
    db = db or world.database([goal])
    return [c for c in world.free_cells() if c != goal and len(db.front(c))]


def stamp_of(msg):
    return (msg.header.stamp.sec, msg.header.stamp.nanosec)


# --------------------------------------------------------------------------- arrival order

def test_a_cost_grid_before_its_map_is_kept_and_used(domain, tmp_path):
    """Case 1: a costmap node and map_server started together, the cost grid first."""
    a = random_world(1, 20, 24, 0.5, (0.0, 0.0))
    b = random_world(2, 41, 53, 0.25, (-3.0, 1.5))       # the 53 x 41 at 0.25 m
    proc = PlannerProcess(domain, tmp_path, parameters=BASE).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, a, (19, 23))         # the node serves world A
            mark = c.status_mark()
            c.publish_grid('cost_map', b.cost_msg())    # B's cost grid before B's map
            status, _ = c.wait_for_error('InvalidGrid', mark, process=proc)
            assert 'kept' in status.message
            c.publish_grid('map', b.map_msg())
            c.wait_map(b.geometry, mark, process=proc)
            goal = (40, 52)
            c.publish_goal(*b.centre(goal))
            c.wait_ready(b.fingerprint([goal]), mark, process=proc)
            start = reachable(b, goal)[0]
            answer = c.request(*b.centre(start), process=proc)
            check_answer(b, [goal], start, answer)
            assert set(answer.inputs) == {'map', 'cost_map', 'goal'}
    finally:
        stopped(proc)


def test_a_map_before_its_cost_grid(domain, tmp_path):
    a = random_world(3, 20, 24, 0.5, (0.0, 0.0))
    b = random_world(4, 30, 35, 0.2, (1.0, 1.0))
    proc = PlannerProcess(domain, tmp_path, parameters=BASE).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, a, (19, 23))
            mark = c.status_mark()
            c.publish_grid('map', b.map_msg())
            c.wait_map(b.geometry, mark, process=proc)
            goal = (29, 34)
            c.publish_goal(*b.centre(goal))
            # B's map with A's cost grid: nothing to build, requests wait (never map A).
            stamp, _ = c.send_request(*b.centre((0, 0)))
            c.spin_for(1.0)
            assert not [m for m in c.markers if m.markers and stamp_of(m.markers[0]) == stamp]
            assert 'geometry' in c.last_values()['reason']
            c.publish_grid('cost_map', b.cost_msg())
            c.wait_ready(b.fingerprint([goal]), mark, process=proc)
            check_answer(b, [goal], (0, 0), c.wait_answer(stamp, None, process=proc))
    finally:
        stopped(proc)


def test_an_approximate_database_from_the_epsilon_parameter(domain, tmp_path):
    """With epsilon 0.05: real routes within (1 + epsilon) of every exact one, no path counts."""
    w = random_world(8, 26, 30, 0.5, (0.0, 0.0))
    goal = (25, 29)
    free, cost = w.free(), w.cost
    exact = build_database(free, cost, [goal])
    proc = PlannerProcess(domain, tmp_path, parameters=dict(BASE, epsilon=0.05)).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, w, goal, database_fingerprint(free, cost, [goal],
                                                                 epsilon=0.05))
            for start in reachable(w, goal, exact)[::97][:3]:
                answer = c.request(*w.centre(start), process=proc)
                assert answer.exact_counts is None
                assert np.isnan(answer.table[:, -1]).all()
                walked = np.array([walk_route(free, cost, [goal], path_to_cells(p, w.geometry),
                                              start=start) for p in answer.paths])
                assert (walked[:, 1:] == answer.table[:, 1:-1]).all()
                for v in exact.front(start):
                    assert (walked * 100 <= np.asarray(v) * 105).all(axis=1).any(), (start, v)
    finally:
        stopped(proc)


def test_the_node_started_after_its_latched_publishers(domain, tmp_path):
    w = random_world(5, 25, 30, 0.4, (2.0, -1.0))
    goal = (24, 29)
    with GraphClient(domain) as c:
        c.publish_grid('map', w.map_msg())
        c.publish_grid('cost_map', w.cost_msg())
        proc = PlannerProcess(domain, tmp_path, parameters=BASE).start()
        try:
            c.wait_for_planner(proc)
            c.wait_map(w.geometry, 0, process=proc)
            c.publish_goal(*w.centre(goal))
            _, values = c.wait_ready(w.fingerprint([goal]), 0, process=proc)
            builds, generation = values['builds'], values['generation']
            start = reachable(w, goal)[0]
            check_answer(w, [goal], start, c.request(*w.centre(start), process=proc))
            # Latched re-deliveries (new stamps, same content) change nothing but the stamps.
            late = w.map_msg()
            late.header.stamp.sec = 4242
            c.publish_grid('map', late)
            c.publish_grid('cost_map', w.cost_msg())
            c.publish_goal(*w.centre(goal))
            c.spin_for(1.0)
            answer = c.request(*w.centre(start), process=proc)
            check_answer(w, [goal], start, answer)
            assert answer.inputs['map'].sec == 4242
            values = c.last_values()
            assert (values['builds'], values['generation']) == (builds, generation)
        finally:
            stopped(proc)


def test_requests_before_any_map_wait_and_are_answered(domain, tmp_path):
    w = random_world(6, 20, 20, 0.5, (0.0, 0.0))
    goal = (19, 19)
    starts = reachable(w, goal)[:3]
    proc = PlannerProcess(domain, tmp_path, parameters=BASE).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            stamps = [c.send_request(*w.centre(s))[0] for s in starts]
            c.spin_for(1.5)
            assert not c.markers, 'a request before any map was answered'
            assert int(c.last_values()['queued_requests']) == 3
            publish_world(c, proc, w, goal)
            db = w.database([goal])
            for stamp, start in zip(stamps, starts):
                check_answer(w, [goal], start, c.wait_answer(stamp, None, process=proc), db)
    finally:
        stopped(proc)


# --------------------------------------------------------------------------- live cost grids

def test_a_cost_grid_republished_every_half_second_never_starves_the_answers(domain, tmp_path):
    """
    Case 5: builds longer than the cost grid's period; every request is answered.

    numba is blocked so that builds run the numpy kernels (about a second on
    this map, longer than the 0.5 s period, and not shortened by a compile
    finishing halfway).
    """
    # 200 x 200: about a second with the successor hints (0.95 CPU s; 220 x 220 took 1.07 s,
    # main's build 0.89 s), so that about three builds fit the 8 s (longer under load).
    n = 200
    base = terrain_world(n, seed=71, obstacle_p=0.05, origin=(0.0, 0.0))
    goal = (n // 2, n - 2)
    rng = np.random.default_rng(72)
    proc = PlannerProcess(domain, tmp_path, parameters=dict(BASE, max_queued_requests=100),
                          env={'PYTHONPATH': str(blocked_imports_dir(tmp_path / 'blocked',
                                                                     ('numba',)))}).start()
    costs = {}                          # cost_map stamp -> cost grid
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, base, goal)
            db = base.database([goal])
            # Starts a few metres from the goal: answers of tens of routes, which a test
            # client takes in time (thousands of paths a second would overflow its reader).
            starts = [s for s in reachable(base, goal, db) if n - 40 <= s[1] < n - 20][::41][:8]
            sent = []
            t0 = time.monotonic()
            next_cost = t0
            k = 0
            # 8 s, and on a loaded machine (slower builds) until three builds finished.
            while time.monotonic() - t0 < 8.0 or (
                    int(c.last_values().get('builds', 0)) < 3 and time.monotonic() - t0 < 90.0):
                now = time.monotonic()
                if now >= next_cost:
                    k += 1
                    # A costmap that changes a little each time (as inflation around a
                    # moving obstacle): each one builds for about as long as the first.
                    cost = base.cost.copy()
                    r, col = int(rng.integers(0, n - 20)), int(rng.integers(0, n - 20))
                    cost[r:r + 20, col:col + 20] = np.clip(cost[r:r + 20, col:col + 20] + 30,
                                                           0, 100)
                    msg = World(base.occupancy, cost, base.resolution, base.origin).cost_msg()
                    msg.header.stamp.sec, msg.header.stamp.nanosec = 1000 + k, 0
                    costs[(1000 + k, 0)] = cost
                    c.publish_grid('cost_map', msg)
                    next_cost += 0.5
                start = starts[len(sent) % len(starts)]
                sent.append((c.send_request(*base.centre(start))[0], start, time.monotonic()))
                c.spin_for(0.25)
                c.drain()
            end = time.monotonic()
            answers = [(c.wait_answer(stamp, None, timeout=60, process=proc), start, t)
                       for stamp, start, t in sent]
            values = c.last_values()
    finally:
        stopped(proc)
    used = {}
    waits = []
    for answer, start, t in answers:
        stamp = answer.inputs['cost_map']
        grid = costs.get(tuple(stamp), base.cost)
        world = World(base.occupancy, grid, base.resolution, base.origin)
        if tuple(stamp) not in used:
            used[tuple(stamp)] = world.database([goal])
        check_answer(world, [goal], start, answer, used[tuple(stamp)])
        waits.append(answer.received - t)
    waits.sort()
    print(f'live cost grid: {len(costs)} cost grids in {end - t0:.0f} s, {len(answers)} '
          f'requests, all answered from {len(used)} distinct cost grids; wait p50 '
          f'{waits[len(waits) // 2]:.2f}'
          f' s, max {waits[-1]:.2f} s; builds {values["builds"]}, cancelled '
          f'{values["cancelled_builds"]}')
    assert len(answers) == len(sent) > 20
    # Answered while the cost grid kept changing, not once it stopped.
    assert all(answer.received < end for answer, _, t in answers if t < end - 3.0)
    assert values['cancelled_builds'] == '0'
    assert int(values['builds']) >= 3 and len(used) >= 3
    # Issue 18: one INFO line for the map and goal's first database, not one per cost grid.
    ready = [line for line in proc.log().splitlines() if 'database ready' in line]
    assert len(ready) == 1, ready


# --------------------------------------------------------------------------- Nav2 costmap

def nav2_costmap(height, width, resolution, seed):
    """Return a synthesised Nav2 global costmap as OccupancyGrid values, and its obstacles."""
    rng = np.random.default_rng(seed)
    lethal = np.zeros((height, width), dtype=bool)
    lethal[0, :] = lethal[-1, :] = lethal[:, 0] = lethal[:, -1] = True     # walls
    for _ in range(6):                                                      # boxes
        r, c = int(rng.integers(5, height - 8)), int(rng.integers(5, width - 8))
        lethal[r:r + 3, c:c + 4] = True
    cells = np.argwhere(lethal)
    rr, cc = np.mgrid[0:height, 0:width]
    d = np.full((height, width), np.inf)
    for r, c in cells:
        d = np.minimum(d, np.hypot(rr - r, cc - c) * resolution)
    inscribed = 0.1
    values = np.where(d == 0, 100, np.where(d <= inscribed, 99, np.floor(
        98 * np.exp(-10.0 * (d - inscribed)))))
    return values.astype(np.int8)


def test_a_nav2_costmap_as_cost_input(domain, tmp_path):
    h, w, res = 40, 60, 0.05
    costmap = nav2_costmap(h, w, res, seed=81)
    assert {0, 99, 100} <= set(np.unique(costmap).tolist())
    assert ((costmap > 0) & (costmap < 99)).any()
    blocked = costmap >= 99
    # What the planner must see: lethal and inscribed cells are obstacles, the rest costs.
    world = World(np.where(blocked, 100, 0).astype(np.int8),
                  np.where(blocked, 0, costmap).astype(np.int64), res, (0.0, 0.0))
    free_map = World(np.zeros((h, w), dtype=np.int8), world.cost, res, (0.0, 0.0))
    proc = PlannerProcess(domain, tmp_path, parameters=dict(
        BASE, cost_format='nav2_costmap')).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            mark = c.status_mark()
            c.publish_grid('map', free_map.map_msg())   # the static map knows no obstacles
            c.publish_grid('cost_map', World(free_map.occupancy, costmap, res,
                                             (0.0, 0.0)).cost_msg())
            c.wait_map(free_map.geometry, mark, process=proc)
            free = world.free_cells()
            goal = min(free, key=lambda cell: abs(cell[0] - h // 2) + abs(cell[1] - (w - 3)))
            c.publish_goal(*world.centre(goal))
            _, values = c.wait_ready(world.fingerprint([goal]), mark, process=proc)
            assert values['cost_format'] == 'nav2_costmap'
            db = world.database([goal])
            start = min((cell for cell in free if len(db.front(cell)) > 1),
                        key=lambda cell: abs(cell[0] - h // 2) + abs(cell[1] - 2))
            check_answer(world, [goal], start, c.request(*world.centre(start), process=proc),
                         db)
    finally:
        stopped(proc)


# --------------------------------------------------------------------------- lifecycle

def markers_for(c, stamp):
    return [m for m in c.markers if m.markers and stamp_of(m.markers[0]) == stamp]


def test_the_lifecycle_from_a_client(domain, tmp_path):
    """Case 6: a managed node; inactive it answers nothing and keeps its database."""
    w = random_world(9, 20, 24, 0.5, (1.0, 1.0))
    goal = (19, 23)
    start = reachable(w, goal)[0]
    proc = PlannerProcess(domain, tmp_path, parameters=dict(BASE, autostart=False)).start()
    try:
        with GraphClient(domain) as c:
            # The first call also waits for the node to start (seconds on a loaded machine).
            assert c.lifecycle_state(timeout=120, process=proc) == 'unconfigured'
            # Issue 18: a transition the state has not is refused at once, and the node
            # goes on as if it had not been asked (rclpy alone never answers it).
            for wrong in ('activate', 'deactivate', 'cleanup'):
                t0 = time.monotonic()
                assert not c.change_state(wrong, timeout=10, process=proc)
                assert time.monotonic() - t0 < 5.0
            assert c.lifecycle_state(process=proc) == 'unconfigured'
            c.publish_grid('map', w.map_msg())
            c.publish_grid('cost_map', w.cost_msg())
            assert c.change_state('configure', process=proc)
            assert c.lifecycle_state(process=proc) == 'inactive'
            assert not c.change_state('configure', timeout=10, process=proc)
            c.wait_for_planner(proc)
            c.wait_map(w.geometry, 0, process=proc)
            c.publish_goal(*w.centre(goal))
            # Inactive: inputs are taken and built, requests are not answered, and the
            # status says so (WARN, not "database ready").
            _, values = c.wait_ready(w.fingerprint([goal]), 0, process=proc)
            assert values['lifecycle'] == 'inactive'
            status = c.statuses[-1]
            assert status.level == DiagnosticStatus.WARN and 'inactive' in status.message
            stamp, _ = c.send_request(*w.centre(start))
            plan = c.call_get_plan(w.centre(start), w.centre(goal), process=proc)
            assert plan.plan.poses == []
            c.spin_for(1.5)
            assert markers_for(c, stamp) == [] and c.paths == []
            assert int(c.last_values()['ignored_requests']) >= 2
            # Said in the log (at most one line every few seconds), with Nav2's code on
            # diagnostics.
            assert 'not answered, the node is inactive' in proc.log()
            assert any(int({v.key: v.value for v in st.values}.get('error_code', -1))
                       == NotReady.error_code for st in c.statuses)
            assert c.change_state('activate', process=proc)
            assert c.lifecycle_state(process=proc) == 'active'
            answer = c.request(*w.centre(start), process=proc)
            check_answer(w, [goal], start, answer)
            # Deactivate: nothing answered; the database is kept for the next activation.
            assert c.change_state('deactivate', process=proc)
            stamp, _ = c.send_request(*w.centre(start))
            c.spin_for(1.0)
            assert markers_for(c, stamp) == []
            assert c.change_state('activate', process=proc)
            again = c.request(*w.centre(start), process=proc)
            check_answer(w, [goal], start, again)
            assert again.tag == answer.tag      # same database, same generation
            assert c.change_state('deactivate', process=proc)
            assert c.change_state('cleanup', process=proc)
            assert c.lifecycle_state(process=proc) == 'unconfigured'
            assert c.change_state('shutdown', process=proc)
        proc.proc.wait(10)
    finally:
        code = proc.stop()
    assert code == 0, proc.log()
    assert 'Traceback' not in proc.log() and 'RCLError' not in proc.log()


# --------------------------------------------------------------------------- stops

def children_of(pid):
    out = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        out += [int(v) for v in (task / 'children').read_text().split()]
    return out


def test_sigint_during_the_cold_compile_stops_at_once(domain, tmp_path):
    """Case 3: an empty numba cache; the compile runs in a child that is killed."""
    pytest.importorskip('numba')
    proc = PlannerProcess(domain, tmp_path, parameters=BASE,
                          env={'NUMBA_CACHE_DIR': str(tmp_path / 'numba')}).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            _, values = c.wait_for_status(lambda s, v: 'numba' in v.get('kernel', ''),
                                          process=proc)
            if 'compiling' not in values['kernel']:
                pytest.skip('the kernels compiled before the node was asked to stop')
            compiling = children_of(proc.proc.pid)
            assert compiling, 'no compile child'
            code, seconds = proc.interrupt(signal.SIGINT, timeout=30)
    finally:
        proc.stop()
    print(f'SIGINT during the cold numba compile: exited in {seconds:.2f} s')
    assert code == 0, proc.log()
    assert seconds <= STOP_BOUND
    assert not [p for p in compiling if os.path.exists(f'/proc/{p}')], 'compile child left'


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_a_build_stops_at_once(domain, tmp_path, sig):
    n = 400
    world = terrain_world(n, seed=91, obstacle_p=0.0)
    proc = PlannerProcess(domain, tmp_path, parameters=BASE, env={
        'PYTHONPATH': str(blocked_imports_dir(tmp_path / 'blocked', ('numba',)))}).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            c.publish_grid('map', world.map_msg())
            c.publish_grid('cost_map', world.cost_msg())
            c.wait_map(world.geometry, 0, process=proc)
            c.publish_goal(*world.centre((n // 2, n - 1)))
            c.wait_for_status(lambda s, v: v.get('state') == 'building'
                              and int(v.get('labels', 0)) > 0, process=proc)
            code, seconds = proc.interrupt(sig, timeout=30)
    finally:
        proc.stop()
    print(f'{signal.Signals(sig).name} during a build: exited in {seconds:.2f} s')
    assert code == 0, proc.log()
    assert seconds <= STOP_BOUND


def test_sigint_during_a_burst_of_requests_stops_at_once(domain, tmp_path):
    world = terrain_world(120, seed=92, obstacle_p=0.05)
    goal = (60, 118)
    proc = PlannerProcess(domain, tmp_path, parameters=BASE).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, world, goal)
            starts = reachable(world, goal)[::50]
            for i in range(300):
                c.send_request(*world.centre(starts[i % len(starts)]))
            c.spin_for(0.3)
            code, seconds = proc.interrupt(signal.SIGINT, timeout=30)
    finally:
        proc.stop()
    print(f'SIGINT during a burst of 300 requests: exited in {seconds:.2f} s')
    assert code == 0, proc.log()
    assert seconds <= STOP_BOUND


# --------------------------------------------------------------------------- dependencies

def test_the_node_runs_with_only_the_cards_dependencies(domain, tmp_path):
    """Case 4: numba, Pillow and matplotlib blocked; default parameters."""
    blocked = blocked_imports_dir(tmp_path / 'blocked')
    w = random_world(10, 20, 20, 0.5, (0.0, 0.0))
    goal = (19, 19)
    proc = PlannerProcess(domain, tmp_path / 'a', parameters={'diagnostics_period': 0.5},
                          env={'PYTHONPATH': str(blocked)}).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            values = publish_world(c, proc, w, goal)
            assert values['kernel'].startswith('numpy')
            # The compile child finds no numba (the blocker): the node says so.
            _, values = c.wait_for_status(
                lambda s, v: v.get('kernel') == 'numpy (numba unavailable)', process=proc)
            assert "No module named 'numba'" in values['numba']
            start = reachable(w, goal)[0]
            check_answer(w, [goal], start, c.request(*w.centre(start), process=proc))
    finally:
        stopped(proc)
    lines = [line for line in proc.log().splitlines() if 'building with the numpy' in line]
    assert len(lines) == 1 and '10 times slower' in lines[0] and 'pip install numba' in lines[0]
    # A map image without Pillow: the node stops at start-up, one line names the package.
    image = PlannerProcess(domain, tmp_path / 'b', parameters=dict(
        BASE, map_yaml=str(ROOT / 'config' / 'demo_world' / 'demo_world.yaml')),
        env={'PYTHONPATH': str(blocked)}).start()
    code = image.proc.wait(60)
    log = image.log()
    assert code == 1, log
    lines = [line for line in log.splitlines() if 'cannot start' in line]
    assert len(lines) == 1 and 'Pillow' in lines[0] and 'Traceback' not in log, log


# --------------------------------------------------------------------------- fast_cdr

def test_a_failed_cdr_check_makes_the_node_publish_message_objects(domain, tmp_path):
    """fast_cdr.verify() fails (forced): a warning, and answers as message objects."""
    patch = tmp_path / 'patch'
    patch.mkdir()
    # Runs at the child's start-up, before the node: its check reports a difference.
    (patch / 'sitecustomize.py').write_text(
        'from cellmap_planner.ros import fast_cdr\n'
        "fast_cdr.verify = lambda: (False, 'hand-written CDR differs (forced by the test)')\n")
    w = random_world(12, 20, 24, 0.5, (0.0, 0.0))
    goal = (19, 23)
    proc = PlannerProcess(domain, tmp_path, parameters=BASE,
                          env={'PYTHONPATH': str(patch)}).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            values = publish_world(c, proc, w, goal)
            assert values['answer_writer'] == 'objects'
            start = reachable(w, goal)[0]
            check_answer(w, [goal], start, c.request(*w.centre(start), process=proc))
    finally:
        stopped(proc)
    assert 'forced by the test): publishing message objects instead' in proc.log()


# --------------------------------------------------------------------------- exact counts

def test_exact_counts_beyond_float_range(domain, tmp_path):
    """Case 7: counts of 332 digits; the float column saturates, the exact ones are text."""
    h, w = 40, 700
    world = World(np.zeros((h, w), dtype=np.int8), np.zeros((h, w), dtype=np.int64), 0.05,
                  (0.0, 0.0))
    goal = (h // 2, w - 1)
    free, cost = world.free(), world.cost
    db = build_database(free, cost, [goal], straight=1, diagonal=1)
    proc = PlannerProcess(domain, tmp_path, parameters=dict(BASE, straight=1,
                                                            diagonal=1)).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, world, goal, database_fingerprint(free, cost, [goal], 1, 1))
            for start in [(h // 2, 0), (h // 2, w - 101)]:
                counts = db.path_counts(start)
                answer = c.request(*world.centre(start), process=proc)
                assert answer.exact_counts == counts
                floats = answer.table[:, -1].tolist()
                for exact, f in zip(counts, floats):
                    assert f == (float(exact) if exact < 2 ** 1024 else float('inf'))
                routes = [path_to_cells(p, world.geometry) for p in answer.paths]
                assert [walk_route(free, cost, [goal], r, 1, 1, start=start)
                        for r in routes] == [tuple(int(v) for v in row)
                                             for row in db.front(start)]
                print(f'exact counts from {start}: {len(str(counts[0]))} digits, float '
                      f'column {floats[0]:g}')
            assert len(str(db.path_counts((h // 2, 0))[0])) > 308
            assert 2 ** 53 < db.path_counts((h // 2, w - 101))[0] < 2 ** 1024

            # Counts beyond str()'s 4300 digits: exact in the front answer, in scientific
            # notation in the marker labels (they used to fail on them).
            long = World(np.zeros((12, 9500), dtype=np.int8),
                         np.zeros((12, 9500), dtype=np.int64), 0.05, (0.0, 0.0))
            far = (6, 9499)
            lfree, lcost = long.free(), long.cost
            ldb = build_database(lfree, lcost, [far], straight=1, diagonal=1)
            publish_world(c, proc, long, far, database_fingerprint(lfree, lcost, [far], 1, 1))
            start = (6, 0)
            answer = c.request(*long.centre(start), process=proc)
            counts = ldb.path_counts(start)
            assert counts[0].bit_length() > 14000            # about 4450 digits
            assert answer.exact_counts == counts
            assert answer.table[:, -1].tolist() == [float('inf')]
            text = exact_decimal(counts[0])
            labels = [m.text for m in answer.markers.markers if m.type == m.TEXT_VIEW_FACING]
            assert len(labels) == 1
            assert labels[0].endswith(f', {text[0]}.{text[1:4]}e{len(text) - 1} paths'), labels
            assert answer.tag is not None
            c.spin_until(lambda: [p for p in c.paths if stamp_of(p) == answer.stamp],
                         process=proc)
            path = next(p for p in c.paths if stamp_of(p) == answer.stamp)
            assert walk_route(lfree, lcost, [far], path_to_cells(path, long.geometry), 1, 1,
                              start=start) == tuple(int(v) for v in ldb.front(start)[0])
    finally:
        stopped(proc)
