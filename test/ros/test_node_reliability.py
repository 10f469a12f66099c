"""
Reliability of the planner node, in the reduced sizes CI runs (issue 6).

* hostile input: a fuzzing client sends malformed grids, poses and calls in
  random bursts, interleaved with good requests; the node must stay up,
  report each message once (one log line, one diagnostics status naming the
  topic and the error type), keep its database and answer every good request
  correctly (re-walked routes equal the library's front, the markers name the
  library's database);
* a goal storm: the goal changes 30 times in 3 s while requests keep coming;
  builds in progress are cancelled, no answer comes from a superseded
  database (:class:`harness.StaleAnswerCheck`, ``tools/harness.py``), the last goal wins, the
  node's thread count is the same after the storm and its RSS about the same;
* the memory guard: a build over ``max_labels`` stops at ``max_labels + 1``
  labels with DatabaseTooLarge, is reported, and the previous database keeps
  answering, also the requests that waited for the failed build;
* the database cache: a restarted node loads its database instead of
  building it; truncated, corrupted and stale files are reported, removed
  and rebuilt; the cache stays within ``database_cache_max_mb``;
* start-up: with an empty numba cache the kernels compile for seconds (in a
  child process), the node takes its map and goal and answers meanwhile
  (numpy kernels), then builds with the compiled kernels;
* ROS-free parts: the CDR the node writes for paths and markers reads back
  in rclpy as the messages themselves; the database tag; poses too far away
  to index; the stale-answer check catches each kind of stale answer.

bench/bench_node.py runs the full sizes and the sustained load, and prints
the figures.  Every node runs on loopback DDS in a ROS domain of this module.
"""

from functools import partial
import math
import os
import platform
import shutil
import subprocess
import sys

from cellmap_planner import ParetoDatabase
from cellmap_planner.answer import database_tag, markers_tag, parse_database_tag
from cellmap_planner.errors import GoalOutsideMap, StartOutsideMap
from cellmap_planner.geometry import GridGeometry
from cellmap_planner.ros.convert import goal_cells, pose_to_cell, route_markers, route_to_path
from cellmap_planner.ros.fast_cdr import serialize_markers, serialize_path
from cellmap_planner.store.db_cache import cache_file_name, estimate_file_bytes
from geometry_msgs.msg import Pose
import harness
from harness import (Answer, GraphClient, LibraryDatabases, PlannerProcess, publish_world,
                     run_fuzz, run_storm, SentRequest, StaleAnswerCheck, terrain_world, World)
from nav_msgs.msg import Path
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from reference import walk_route
from std_msgs.msg import Header

# The harness re-walks every answer's routes with the tests' own reference.
check_answer = partial(harness.check_answer, walk=walk_route)
# Every test here needs ROS; the ones that start a node process are also slow.
pytestmark = pytest.mark.ros

BASE = {'map_yaml': '', 'diagnostics_period': 0.5}


def stopped(proc):
    code = proc.stop()
    assert code == 0, f'the planner node exited with {code}; its log:\n{proc.log()}'


# --------------------------------------------------------------------------- ROS-free parts

def test_the_harness_rewalks_with_the_walker_it_is_given():
    world = World(np.zeros((2, 3), dtype=np.int8), np.array([[1, 2, 3], [4, 5, 6]]), 0.5,
                  (0.0, 0.0))
    goals, start = [(1, 2)], (0, 0)
    db = world.database(goals)
    stamp = Header().stamp
    stamp.sec = 7
    routes = db.routes(start)
    paths = [route_to_path(r, world.geometry, stamp) for r in routes]
    markers = route_markers(routes, db.front(start), db.path_counts(start), world.geometry, 10,
                            stamp, database=database_tag(db.fingerprint, 1))
    answer = Answer((7, 0), None, None, paths, markers, None)
    walked = []

    def recording(*args, **kwargs):
        walked.append(args[3].tolist())
        return walk_route(*args, **kwargs)
    harness.check_answer(world, goals, start, answer, db, walk=recording)
    assert walked == [r.tolist() for r in routes] and len(walked) >= 1
    with pytest.raises(AssertionError, match='walked'):
        harness.check_answer(world, goals, start, answer, db,
                             walk=lambda *a, **k: (0,) * db.num_objectives)
    with pytest.raises(TypeError, match='walk'):
        harness.check_answer(world, goals, start, answer, db)   # no walker of its own


def test_database_tag_names_fingerprint_and_generation():
    fp = 'ab' * 32
    tag = database_tag(fp, 17)
    g = GridGeometry(3, 2, 0.5, 0.0, 0.0, 0.0, 'map')
    markers = route_markers([np.array([[0, 0], [0, 1]])], np.array([[10, 3]]), [1], g, 10,
                            database=tag)
    assert parse_database_tag(markers_tag(markers)) == (fp, 17)
    assert markers.markers[0].text == markers_tag(markers) == tag
    assert parse_database_tag(markers_tag(route_markers([], np.zeros((0, 2)), [], g, 10))) \
        is None
    assert parse_database_tag(tag + ' map 1.000000000 goal 2.000000000') == (fp, 17)
    for other in ('', 'database', 'database x generation', 'database x generation 1.5'):
        assert parse_database_tag(other) is None


@pytest.mark.parametrize('frame', ['map', 'ab', 'odom_x', '', 'a' * 13, 'kört'])
@pytest.mark.parametrize('yaw', [0.0, 0.7, -2.5])
def test_serialized_answers_are_the_messages_rclpy_would_send(frame, yaw):
    # The node publishes paths and markers as CDR bytes it writes itself: rclpy must read
    # them back as exactly the messages route_to_path and route_markers build.  Frame names
    # of every length mod 8 shift the alignment of what follows them.
    from visualization_msgs.msg import MarkerArray
    rng = np.random.default_rng([len(frame), int(yaw * 10) + 100])
    for m in (0, 1, 4, 11):
        g = GridGeometry(30, 20, 0.05 + rng.random(), float(rng.normal(0, 50)),
                         float(rng.normal(0, 50)), yaw, frame)
        routes = [rng.integers(0, 20, (int(rng.integers(1, 40)), 2)) for _ in range(m)]
        front = np.sort(rng.integers(0, 10 ** 6, (m, 3)), axis=0)
        counts = [int(rng.integers(1, 2 ** 62)) * 1000 for _ in range(m)]   # beyond int64
        stamp = Header().stamp          # builtin_interfaces/Time
        stamp.sec = int(rng.integers(-2 ** 31, 2 ** 31))
        stamp.nanosec = int(rng.integers(0, 10 ** 9))
        tag = database_tag('cd' * 32, int(rng.integers(0, 10 ** 6)))
        for route in routes + [np.zeros((0, 2), dtype=np.int64)]:
            data = serialize_path(route, g, stamp)
            assert deserialize_message(data, Path) == route_to_path(route, g, stamp)
            assert len(data) == len(serialize_message(route_to_path(route, g, stamp)))
        data = serialize_markers(routes, front, counts, g, 10, stamp, database=tag)
        expected = route_markers(routes, front, counts, g, 10, stamp, database=tag)
        # Through rclpy both ways: the colours are float32 on the wire.
        assert deserialize_message(data, MarkerArray) == \
            deserialize_message(serialize_message(expected), MarkerArray)
        assert markers_tag(deserialize_message(data, MarkerArray)) == markers_tag(expected)


def _pose(x, y):
    p = Pose()
    p.position.x, p.position.y = x, y
    return p


@pytest.mark.parametrize('x, y', [(1e308, 0.0), (-1e308, 1e308), (0.0, -1e308)])
def test_astronomically_far_poses_are_outside_the_map(x, y):
    g = GridGeometry(4, 4, 0.5, -1e308, 0.0, 0.0, 'map')
    with pytest.raises(StartOutsideMap, match='outside the grid'):
        pose_to_cell(_pose(x, y), 'map', g)
    free = np.ones((4, 4), dtype=bool)
    with pytest.raises(GoalOutsideMap):
        goal_cells([_pose(x, y)], 'map', g, free)


def test_tiny_resolution_and_huge_goal_radius():
    g = GridGeometry(4, 3, 5e-324, 0.0, 0.0, 0.0, 'map')     # the smallest positive float
    with pytest.raises(StartOutsideMap):
        pose_to_cell(_pose(1.0, 1.0), 'map', g)
    assert pose_to_cell(_pose(0.0, 0.0), 'map', g) == (0, 0)
    free = np.ones((3, 4), dtype=bool)
    assert len(goal_cells([_pose(0.0, 0.0)], 'map', g, free, radius=1e9)) == 12
    g = GridGeometry(4, 3, 0.5, 0.0, 0.0, 0.0, 'map')
    assert len(goal_cells([_pose(0.1, 0.1)], 'map', g, free, radius=1e9)) == 12


class _Markers:
    def __init__(self, text):
        self.markers = [type('M', (), {'text': text})()]


def _answer(fp, generation, received, order):
    return Answer((order, 0), None, None, [], _Markers(database_tag(fp, generation)), None,
                  received, order)


def test_stale_answer_check_catches_every_kind_of_stale_answer():
    a, b, c = 'a' * 64, 'b' * 64, 'c' * 64
    check = StaleAnswerCheck([(1.0, a), (2.0, b)])
    check.note_ready(3, a)
    check.note_ready(5, b)
    good = SentRequest((1, 0), (0, 0), 1.5, 3)
    assert check.problems(good, _answer(a, 3, 1.6, 0)) == []
    # The node had reported generation 5 before the request: generation 3 is superseded.
    assert 'before the request' in check.problems(SentRequest((2, 0), (0, 0), 2.5, 5),
                                                  _answer(a, 3, 2.6, 1))[0]
    assert check.problems(SentRequest((3, 0), (0, 0), 2.7, 5), _answer(b, 5, 2.8, 2)) == []
    # After an answer from 5, one from 3 is stale even if sent early.
    assert 'after an answer' in check.problems(good, _answer(a, 3, 2.9, 3))[0]
    assert 'of no goal sent' in check.problems(good, _answer(c, 6, 3.0, 4))[0]
    # Database of a goal published after the answer came.
    late = StaleAnswerCheck([(1.0, a), (9.0, b)])
    assert 'sent after the answer' in late.problems(good, _answer(b, 4, 3.0, 0))[0]
    # Generation 5 was ready with b, not a.
    mixed = StaleAnswerCheck([(1.0, a), (2.0, b)])
    mixed.note_ready(5, b)
    assert 'reported ready with' in mixed.problems(good, _answer(a, 5, 3.0, 0))[0]
    # An empty answer from no database is the caller's to judge.
    assert check.problems(good, Answer((9, 0), None, None, [], _Markers(''), None, 3.0, 9)) \
        == []


# --------------------------------------------------------------------------- start-up

@pytest.mark.slow
def test_inputs_are_taken_while_the_kernels_compile(domain, tmp_path):
    """A cold numba cache: the node compiles for many seconds, the callbacks run meanwhile."""
    from cellmap_planner.engine import compiled
    if not compiled.AVAILABLE:
        pytest.skip(f'numba is not available: {compiled.IMPORT_ERROR}')
    world = _fuzz_world()
    goal = (29, 29)
    proc = PlannerProcess(domain, tmp_path, parameters=dict(BASE),
                          env={'NUMBA_CACHE_DIR': str(tmp_path / 'numba')}).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc, timeout=120)
            mark = c.status_mark()
            c.publish_grid('map', world.map_msg())
            c.publish_grid('cost_map', world.cost_msg())
            c.publish_goal(*world.centre(goal))
            status, taken = c.wait_for_status(lambda s, v: v.get('goal') == f'[{goal}]', mark,
                                              timeout=120, process=proc)
            db = world.database([goal])
            _, ready = c.wait_ready(db.fingerprint, mark, timeout=300, process=proc)
            if taken['kernel'] != 'numpy (numba compiling)':
                pytest.skip('the kernels compiled before the goal arrived')
            assert taken['warmup_seconds'] == ''
            # The kernels compile in a child process; the numpy kernels build meanwhile.
            start = next(s for s in world.free_cells() if s != goal and len(db.front(s)))
            check_answer(world, [goal], start, c.request(*world.centre(start), process=proc),
                         db)
            _, warm = c.wait_for_status(lambda s, v: v.get('kernel') == 'numba', mark,
                                        timeout=300, process=proc)
            assert float(warm['warmup_seconds']) > 0.0
            # A build with the compiled kernels: the same database.
            mark = c.status_mark()
            other = next(cell for cell in world.free_cells() if cell[1] == 29 and cell != goal)
            c.publish_goal(*world.centre(other))
            db2 = world.database([other])
            _, ready2 = c.wait_ready(db2.fingerprint, mark, timeout=60, process=proc)
            assert ready2['kernel'] == 'numba'
            start = next(s for s in world.free_cells() if s != other and len(db2.front(s)))
            check_answer(world, [other], start, c.request(*world.centre(start), process=proc),
                         db2)
    finally:
        stopped(proc)
    print(f'warmup with an empty numba cache: {float(warm["warmup_seconds"]):.1f} s; the goal '
          f'was taken and answered ({ready["kernel"]}) while the kernels compiled')


# --------------------------------------------------------------------------- hostile input

def _fuzz_world():
    rng = np.random.default_rng(601)
    occupancy = np.where(rng.random((30, 30)) < 0.15, 100, 0).astype(np.int8)
    occupancy[0:3, 0:3] = 100
    occupancy[1, 1] = 0                     # a free cell walled in: no path from it
    occupancy[29, 29] = 0
    return World(occupancy, rng.integers(0, 101, (30, 30)), 0.5, (-3.0, 2.0))


@pytest.mark.slow
def test_hostile_input_is_reported_and_good_requests_are_answered(domain, tmp_path):
    world = _fuzz_world()
    goal = (29, 29)
    proc = PlannerProcess(domain, tmp_path, parameters=dict(BASE, max_cells=100000)).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, world, goal)
            result = run_fuzz(c, proc, world, goal, np.random.default_rng(602), hostile=300,
                              unreachable=(1, 1), walk=walk_route)
            assert proc.alive()
    finally:
        stopped(proc)
    print(f'fuzz: {result.hostile} hostile messages in {result.bursts} bursts '
          f'({len(result.cases)} kinds), {result.good_answered} of {result.good_requests} good '
          f'requests and {result.good_get_plans} get_plan calls answered correctly, '
          f'{result.seconds:.1f} s; node {result.before} -> {result.after}')
    assert result.hostile == 300
    assert result.reported == result.log_lines == result.hostile
    assert result.good_answered == result.good_requests > 0
    # The stream covers every topic.
    topics = {case.split('_')[0] for case in result.cases}
    assert {'map', 'cost', 'goal', 'start', 'get'} <= topics


# --------------------------------------------------------------------------- goal storm

def _patch(free_cells, rows, cols, db):
    return [c for c in free_cells if rows[0] <= c[0] < rows[1] and cols[0] <= c[1] < cols[1]
            and len(db.front(c))]


@pytest.mark.slow
def test_goal_storm_cancels_builds_and_never_answers_from_a_superseded_database(
        domain, tmp_path):
    world = terrain_world(150, seed=611, obstacle_p=0.05, origin=(1.0, -2.0))
    library = LibraryDatabases(world)
    cells = world.free_cells()
    first = next(c for c in cells if c[0] >= 40 and c[1] >= 40)
    db0 = library([first])
    rng = np.random.default_rng(612)
    patch = _patch(cells, (60, 76), (100, 116), db0)
    goals = [patch[i] for i in rng.choice(len(patch), 30, replace=False)]
    starts = _patch(cells, (60, 76), (86, 100), db0)
    proc = PlannerProcess(domain, tmp_path, parameters=dict(BASE)).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, world, first)
            for start in starts[:3]:
                check_answer(world, [first], start, c.request(*world.centre(start),
                                                              process=proc), db0)
            result = run_storm(c, proc, world, first, goals, starts, duration=3.0,
                               request_rate=10.0, rng=rng, library=library, walk=walk_route)
    finally:
        stopped(proc)
    print(f'storm: {result.goals} goals in {result.seconds:.1f} s, {result.requests} requests: '
          f'{result.answered} answered and checked, {result.empty} empty '
          f'({dict(result.empty_reasons)}); builds {result.builds}, cancelled '
          f'{result.cancelled_builds}; stale answers {len(result.stale)}; settled '
          f'{result.settle_seconds:.2f} s after the last goal; node {result.before} -> '
          f'{result.after}')
    assert result.stale == []
    assert result.final_answers == 3
    assert result.cancelled_builds > 0
    assert result.after.threads == result.before.threads
    assert result.after.rss - result.before.rss < 150 * 2 ** 20


# --------------------------------------------------------------------------- memory guard

@pytest.mark.slow
def test_build_over_max_labels_stops_early_and_the_previous_database_answers(domain, tmp_path):
    n = 120
    flat = World(np.zeros((n, n), dtype=np.int8), np.zeros((n, n), dtype=np.int64), 0.2,
                 (5.0, 5.0))
    rough = terrain_world(n, seed=621, obstacle_p=0.0, resolution=0.2, origin=(5.0, 5.0))
    goal = (n // 2, n - 3)
    max_labels = 100_000
    full = rough.database([goal])           # without the guard
    assert full.num_labels > 2 * max_labels
    cache = tmp_path / 'cache'
    proc = PlannerProcess(domain, tmp_path, parameters=dict(
        BASE, max_labels=max_labels, database_cache_dir=str(cache))).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, flat, goal)
            db = flat.database([goal])
            starts = [(3, 4), (n - 1, 0), (n // 2, 2)]
            mark = c.status_mark()
            c.publish_grid('cost_map', rough.cost_msg())
            # Sent while the node takes the new cost grid and builds: they wait for the
            # build, or come before it; either way the flat database answers them.
            stamps = [c.send_request(*flat.centre(s))[0] for s in starts]
            status, values = c.wait_for_error('DatabaseTooLarge', mark, process=proc)
            assert values['event'] == 'build'
            # Stopped early: over the limit, far below the complete build.
            assert max_labels < int(values['labels_at_stop']) < full.num_labels
            assert int(values['max_labels']) == max_labels
            assert 'keeping the previous database' in status.message
            for stamp, start in zip(stamps, starts):
                check_answer(flat, [goal], start, c.wait_answer(stamp, None, process=proc), db)
            _, values = c.wait_ready(db.fingerprint, c.status_mark(), process=proc)
            assert values['failed_builds'] == '1'
            check_answer(flat, [goal], (7, 7), c.request(*flat.centre((7, 7)), process=proc),
                         db)
            # Only the good database went into the cache.
            assert sorted(os.listdir(cache)) == [cache_file_name(db.fingerprint)]
    finally:
        stopped(proc)


# --------------------------------------------------------------------------- database cache

def _cache_files(folder):
    return {name: os.path.getsize(folder / name) for name in os.listdir(folder)
            if name.startswith('pareto-') or name.startswith('.tmp-')}


def _switch(c, proc, world, goal, library, start, mark=None):
    """Change the goal, wait for its database, check one answer; return the ready values."""
    mark = c.status_mark() if mark is None else mark
    c.publish_goal(*world.centre(goal))
    db = library([goal])
    _, values = c.wait_ready(db.fingerprint, mark, process=proc)
    check_answer(world, [goal], start, c.request(*world.centre(start), process=proc), db)
    return values


def _wait_saves(c, proc, count):
    return c.wait_for_status(lambda s, v: int(v.get('cache_saves', -1)) >= count,
                             process=proc, what=f'{count} cache saves')[1]


@pytest.mark.slow
def test_restart_loads_the_saved_database_and_bad_files_are_rebuilt(domain, tmp_path):
    world = terrain_world(100, seed=631, obstacle_p=0.05, origin=(-4.0, 0.0))
    library = LibraryDatabases(world)
    cells = world.free_cells()
    first = cells[len(cells) // 2]
    connected = [s for s in cells if len(library([first]).front(s))]   # reach `first`
    goals = [first] + [connected[len(connected) * k // 5] for k in (1, 2, 3, 4)]
    start = connected[len(connected) // 7]
    assert len(set(goals + [start])) == 6
    cache = tmp_path / 'cache'
    paths = [cache / cache_file_name(library([g]).fingerprint) for g in goals]
    sizes = [estimate_file_bytes(library([g])) for g in goals]

    # A node builds the database and saves it.
    a = PlannerProcess(domain, tmp_path / 'a', parameters=dict(
        BASE, database_cache_dir=str(cache))).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(a)
            values = publish_world(c, a, world, goals[0])
            assert values['database_source'] == 'build'
            # Builds use numpy until the numba kernels are compiled (in a child process).
            assert values['kernel'].split()[0] in ('numba', 'numpy')
            assert values['warmup_seconds'] == '' or float(values['warmup_seconds']) >= 0.0
            built = float(values['database_seconds'])
            _wait_saves(c, a, 1)
    finally:
        stopped(a)
    assert sorted(_cache_files(cache)) == [paths[0].name]
    saved = ParetoDatabase.load(paths[0], fingerprint=library([goals[0]]).fingerprint)
    assert saved.num_labels == library([goals[0]]).num_labels
    size = paths[0].stat().st_size

    # The same inputs again: a new node loads the file.  The cache holds the files of
    # goals 0 and 1 (damaged and rebuilt below) but not three files.
    # No database of an old goal is kept in memory (goal_databases 0): every goal change
    # goes to the files.
    bound_mb = (sizes[0] + sizes[1] + min(sizes) // 2) / 2 ** 20
    b = PlannerProcess(domain, tmp_path / 'b', parameters=dict(
        BASE, database_cache_dir=str(cache), database_cache_max_mb=bound_mb,
        goal_databases=0)).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(b)
            values = publish_world(c, b, world, goals[0])
            assert values['database_source'] == 'cache'
            assert values['builds'] == '0' and values['cache_hits'] == '1'
            loaded = float(values['database_seconds'])
            check_answer(world, goals[:1], start, c.request(*world.centre(start), process=b),
                         library(goals[:1]))
            values = _switch(c, b, world, goals[1], library, start)
            assert values['database_source'] == 'build'
            _wait_saves(c, b, 1)

            damages = [
                ('truncated', 0, 'CorruptDatabase',
                 lambda: paths[0].write_bytes(paths[0].read_bytes()[:size // 3])),
                ('corrupted', 1, 'CorruptDatabase', lambda: _flip(paths[1])),
                ('stale', 1, 'StaleDatabase', lambda: shutil.copy(paths[0], paths[1])),
            ]
            saves = 1
            for what, k, error, damage in damages:
                if what == 'stale':
                    _switch(c, b, world, goals[0], library, start)    # goal 0: a cache hit
                damage()
                mark = c.status_mark()
                values = _switch(c, b, world, goals[k], library, start, mark)
                _, bad = c.wait_for_error(error, mark, process=b)
                assert bad['event'] == 'cache', what
                assert values['database_source'] == 'build', what
                saves += 1
                _wait_saves(c, b, saves)
                ParetoDatabase.load(paths[k], fingerprint=library([goals[k]]).fingerprint)

            # More goals than the bound holds: the oldest files go.
            for goal in goals[2:]:
                _switch(c, b, world, goal, library, start)
                saves += 1
                values = _wait_saves(c, b, saves)
                assert sum(_cache_files(cache).values()) <= bound_mb * 2 ** 20
            assert int(values['cache_evicted']) >= 1
            assert int(values['cache_rejected']) == 3
            assert paths[-1].exists()
    finally:
        stopped(b)
    print(f'cache: database of {saved.num_labels} labels ({size / 2 ** 20:.2f} MiB) built in '
          f'{built:.3f} s, loaded in {loaded:.3f} s by the restarted node')
    assert not math.isnan(built + loaded)


def _flip(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x5A
    path.write_bytes(bytes(data))


def test_the_mmap_threshold_is_fixed_on_glibc():
    """The node keeps large arrays in pages of their own (its RSS follows its databases)."""
    from cellmap_planner.memory import fix_mmap_threshold, HEAP_MMAP_THRESHOLD
    glibc = platform.system() == 'Linux' and platform.libc_ver()[0] == 'glibc'
    code = ('import sys; from cellmap_planner.memory import fix_mmap_threshold as f; '
            'import numpy as np; ok = f(); a = np.ones(20 * 2 ** 20 // 8); del a; '
            'sys.exit(0 if ok else 3)')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert run.returncode == (0 if glibc else 3), run.stderr
    assert fix_mmap_threshold(HEAP_MMAP_THRESHOLD) is glibc
