"""
Benchmark of the planner node: reliability, start-up, live costmaps and load.

Each part starts the planner node (the installed ``planner_node``, or the
sources with ``CELLMAP_PLANNER_FROM_SOURCE=1``) on loopback DDS in a ROS
domain of its own and prints its figures:

* ``warmup``: numba compile time of the node at start-up, cold (an empty
  numba cache, ``NUMBA_CACHE_DIR``) and warm (the same cache again);
* ``restart``: time from the start of a node to its ready database, with
  an empty database cache (a build) and again with the file saved by the
  first node (a load), on the demo world and on an N x N smooth terrain;
* ``fuzz``: malformed messages in bursts, interleaved with good requests
  (``tools/harness.py``: ``run_fuzz``): messages sent, failures reported and logged,
  good requests answered correctly, crashes, threads and RSS before/after;
* ``storm``: goal changes at random times while requests keep coming
  (``tools/harness.py``: ``run_storm``): stale answers, builds and cancelled builds,
  threads and RSS before/after;
* ``live``: a cost grid that changes every second on an N x N map (400 by
  default, builds with the numba kernels) while requests keep coming:
  answers per second, latency p50/p99, builds and cancelled builds (a
  cost-only update never cancels one), how old the cost grid of an answer
  was; a sample of the answers is checked against the library database of
  the very cost grid each names (its inputs tag);
* ``costmap``: the robot's world: a 1000 x 1000 Nav2-like warehouse
  (0.05 m cells) as ``map``, its global costmap (100 lethal, 99 inscribed,
  0..98 inflation; ``cost_format: nav2_costmap``) republished every second
  with a 0.5 m box walking the aisles at 0.5 m/s (``--costmap-motion
  jump``: jumping between random places of open floor), whole-answer
  ``path_request`` and ``get_plan`` calls meanwhile, once with
  ``repair_updates`` on and once off (``--costmap-repair``): the node's CPU
  per wall second, builds and repairs, latencies, how many costmaps behind
  the latest an answer's was, a sample of the answers checked against the
  library database of the costmap each names; with ``--baseline COMMIT``
  the node of that commit and this checkout's in turn, ``--costmap-rounds``
  times each, and their CPU per wall second run by run;
* ``delivery``: whole answers on an N x N Nav2-like warehouse costmap (800
  by default) with and without an RViz-like ``pareto_set`` subscriber (a
  process of its own that takes the grids with RViz's map QoS and decodes
  them in Python), in one run: the node of this checkout and, with
  ``--baseline COMMIT``, the node of that commit (exported with ``git
  archive``), each on the same starts; per phase the latency from the request
  to its last Path (p50/p90/p99) and how many answers came whole within
  ``--delivery-deadline`` seconds, taken with the QoS the README states
  (RELIABLE, a history of 1000 Paths) as raw bytes;
* ``load``: two client nodes (two processes) send requests at a fixed total
  rate for a fixed time against the ready demo database: every request
  answered?  latency p50/p99/max, and RSS and threads of the node over time.
  ``--kind get_plan`` (default) asks the ``get_plan`` service (one route,
  Nav2's way); ``--kind path_request`` asks for the whole answer (every
  Pareto-optimal route as a nav_msgs/Path, markers, the Pareto set).

Every answer is checked against the library (routes re-walked by
``common.walk_route``).  The graph harness (node process, graph client,
answer checks) is the checkout's ``tools/harness.py``, shared with the ROS
tests; this script puts ``tools/`` on its path.

Run:  python bench/bench_node.py [warmup restart fuzz storm live load] [--duration 60] ...
"""

import argparse
import itertools
import json
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import tempfile
import time

from cellmap_planner.answer import front_exact_counts, front_inputs, parse_inputs
from common import machine, TOOLS, walk_route
import numpy as np
from suite.repair import box_places, open_footprints, planner_view

# The graph harness, shared with the ROS tests, is the checkout's tools/harness.py (test and
# benchmark tooling, not installed); its answer checks re-walk routes with walk_route.
sys.path.insert(0, TOOLS)
from harness import (claim_domain_id, GraphClient, LibraryDatabases,  # noqa: E402, I100
                     PlannerProcess, process_resources, publish_world, ros_env, run_fuzz,
                     run_storm, terrain_world, World)

PARTS = ('warmup', 'restart', 'fuzz', 'storm', 'live', 'costmap', 'delivery', 'load')
BASE = {'map_yaml': '', 'diagnostics_period': 0.5}
# Waits of this benchmark [s]: a cold numba compile on a loaded machine takes a while.
LONG = 300.0


def demo():
    """Return the demo world as a ``harness.World``, its goal and start cells."""
    from cellmap_planner.io.demo_world import load_demo_world
    d = load_demo_world()
    g = d.grid
    world = World(np.asarray(g.occupancy, dtype=np.int8), np.asarray(d.cost), g.resolution,
                  (g.origin[0], g.origin[1]), g.frame_id)
    if not np.array_equal(world.free(), d.free):
        raise RuntimeError('the demo world decodes to another free mask')
    return world, tuple(int(v) for v in d.goal_cell), tuple(int(v) for v in d.start_cell)


def percentile(values, q):
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else \
        float('nan')


def ready_values(client, process, fingerprint, timeout=LONG):
    return client.wait_ready(fingerprint, 0, timeout, process)[1]


# --------------------------------------------------------------------------- warmup

def bench_warmup(args, domain, work):
    print('\n== warmup: numba compile time of the node at start-up')
    numba_dir = work / 'numba-cache'
    figures = []
    for run in ('cold', 'warm'):
        proc = PlannerProcess(domain, work / f'warmup-{run}', parameters=dict(BASE),
                              env={'NUMBA_CACHE_DIR': str(numba_dir)}).start()
        try:
            with GraphClient(domain) as c:
                c.wait_for_planner(proc, timeout=LONG)
                _, values = c.wait_for_status(lambda s, v: v.get('warmup_seconds'), 0, LONG,
                                              'the warmup', proc)
                figures.append((run, values['kernel'], float(values['warmup_seconds'])))
        finally:
            proc.stop()
    for run, kernel, seconds in figures:
        print(f'  {run:5s} (numba cache {"empty" if run == "cold" else "filled"}): kernel '
              f'{kernel}, warmup {seconds:.2f} s')
    return figures


# --------------------------------------------------------------------------- restart

def _time_to_ready(domain, work, name, world, goal, cache, params, fingerprint):
    """
    Start a node with the database cache ``cache``; return (values, matched, ready).

    ``world`` None: the node serves the demo world by itself (``map_yaml: demo``).
    ``matched`` and ``ready``: seconds from the start of the process until its
    topics matched ours and until its database was ready.
    """
    proc = PlannerProcess(domain, work / f'{name}-{time.monotonic_ns()}', parameters=dict(
        BASE, database_cache_dir=str(cache), **params)).start()
    t0 = time.monotonic()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc, timeout=LONG)
            matched = time.monotonic() - t0
            if world is None:
                values = ready_values(c, proc, fingerprint)
            else:
                values = publish_world(c, proc, world, goal)
            ready = time.monotonic() - t0
            if values['database_source'] == 'build':
                c.wait_for_status(lambda s, v: int(v.get('cache_saves', 0)) >= 1, 0, LONG,
                                  'the save', proc)
    finally:
        proc.stop()
    return values, matched, ready


def bench_restart(args, domain, work):
    print('\n== restart: a node builds its database and saves it; a new node loads it')
    world, goal, _ = demo()
    n = args.restart_size
    terrain = terrain_world(n, seed=7, obstacle_p=0.0)
    cases = [('demo world (map_yaml demo)', None, None, {'map_yaml': 'demo'},
              world.fingerprint([goal])),
             (f'{n} x {n} smooth terrain', terrain, (n // 2, n - 5), {},
              terrain.fingerprint([(n // 2, n - 5)]))]
    rows = []
    for label, w, g, params, fp in cases:
        cache = Path(tempfile.mkdtemp(prefix='cache-', dir=work))
        out = []
        for run in ('build', 'cache'):
            values, matched, ready = _time_to_ready(domain, work, f'restart-{run}', w, g,
                                                    cache, params, fp)
            if values['database_source'] != run:
                raise RuntimeError(f'{label}: expected a {run}, the node reports '
                                   f'{values["database_source"]}')
            out.append((run, values, matched, ready))
        size = sum(f.stat().st_size for f in cache.iterdir())
        rows.append((label, out, size))
    for label, out, size in rows:
        print(f'  {label}: {out[0][1]["labels"]} labels, cache file {size / 2 ** 20:.1f} MiB')
        for run, values, matched, ready in out:
            print(f'    {run:5s}: database in {float(values["database_seconds"]):.3f} s; '
                  f'node start -> ready {ready:.2f} s (start -> topics matched '
                  f'{matched:.2f} s)')
    return rows


# --------------------------------------------------------------------------- fuzz

def bench_fuzz(args, domain, work):
    print(f'\n== fuzz: {args.fuzz} malformed messages in bursts, with good requests')
    rng = np.random.default_rng(args.seed)
    occupancy = np.where(rng.random((40, 40)) < 0.15, 100, 0).astype(np.int8)
    occupancy[0:3, 0:3] = 100
    occupancy[1, 1] = 0
    occupancy[39, 39] = 0
    world = World(occupancy, rng.integers(0, 101, (40, 40)), 0.5, (-3.0, 2.0))
    goal = (39, 39)
    proc = PlannerProcess(domain, work / 'fuzz', parameters=dict(BASE, max_cells=100000)).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc, timeout=LONG)
            publish_world(c, proc, world, goal)
            result = run_fuzz(c, proc, world, goal, rng, hostile=args.fuzz, unreachable=(1, 1),
                              walk=walk_route)
            alive = proc.alive()
    finally:
        code = proc.stop()
    print(f'  messages fuzzed: {result.hostile} in {result.bursts} bursts, {len(result.cases)} '
          f'kinds, {result.seconds:.1f} s')
    print(f'  failures reported on diagnostics: {result.reported}, failure log lines: '
          f'{result.log_lines}')
    print(f'  good requests answered correctly: {result.good_answered} of {result.good_requests}'
          f' path_request, {result.good_get_plans} get_plan')
    print(f'  crashes: {0 if alive and code == 0 else 1} (node alive after the fuzz: {alive}, '
          f'exit code {code})')
    print(f'  node before: {result.before}; after: {result.after}')
    width = max(len(k) for k in result.cases)
    for case, n in sorted(result.cases.items()):
        print(f'    {case:<{width}} {n:>5}')
    return result


# --------------------------------------------------------------------------- storm

def bench_storm(args, domain, work):
    n = args.storm_size
    print(f'\n== storm: {args.storm_goals} goal changes in {args.storm_seconds:g} s, requests '
          f'at {args.storm_rate:g}/s, {n} x {n} smooth terrain')
    world = terrain_world(n, seed=611, obstacle_p=0.05, origin=(1.0, -2.0))
    library = LibraryDatabases(world)
    cells = world.free_cells()
    first = next(c for c in cells if c[0] >= n // 4 and c[1] >= n // 4)
    t0 = time.perf_counter()
    db0 = library([first])
    print(f'  library build of one goal: {time.perf_counter() - t0:.3f} s, '
          f'{db0.num_labels} labels')
    rng = np.random.default_rng(args.seed)
    r0, c0 = int(0.4 * n), int(0.66 * n)
    side = max(12, int(np.ceil(np.sqrt(2 * args.storm_goals))))
    patch = [x for x in cells if r0 <= x[0] < r0 + side and c0 <= x[1] < c0 + side
             and len(db0.front(x))]
    goals = [patch[i] for i in rng.choice(len(patch), args.storm_goals, replace=False)]
    starts = [x for x in cells if r0 <= x[0] < r0 + side and c0 - side <= x[1] < c0
              and len(db0.front(x))]
    proc = PlannerProcess(domain, work / 'storm', parameters=dict(BASE)).start()
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc, timeout=LONG)
            publish_world(c, proc, world, first)
            result = run_storm(c, proc, world, first, goals, starts, args.storm_seconds,
                               args.storm_rate, rng, library=library, timeout=LONG,
                               walk=walk_route)
            alive = proc.alive()
    finally:
        code = proc.stop()
    print(f'  goals sent: {result.goals} in {result.seconds:.1f} s; builds finished '
          f'{result.builds}, cancelled {result.cancelled_builds}')
    print(f'  requests: {result.requests}; answered with routes (checked): {result.answered}; '
          f'empty: {result.empty} {dict(result.empty_reasons)}')
    print(f'  answers by goal: {len(result.answers_by_goal)} goals answered')
    print(f'  stale answers: {len(result.stale)}')
    for problem in result.stale[:10]:
        print(f'    {problem}')
    print(f'  after the storm: last goal ready {result.settle_seconds:.2f} s after it was sent;'
          f' {result.final_answers} requests answered from it')
    print(f'  node before: {result.before}; after: {result.after} '
          f'(RSS {(result.after.rss - result.before.rss) / 2 ** 20:+.1f} MiB)')
    print(f'  crashes: {0 if alive and code == 0 else 1}')
    return result


# --------------------------------------------------------------------------- live cost grid

class LiveRun:
    """
    Requests sent while cost grids are republished, and when their whole answers came.

    ``run`` publishes cost grid ``k`` (``publish_cost(k)``, k = 1, 2, ...) every
    ``period`` seconds and sends a request every ``1 / rate`` seconds
    (``send(i)`` returns its ``(stamp, start)``; ``extra(i)`` runs after it,
    e.g. a get_plan call), then waits for the missing answers.  Answers arrive
    as bytes (:class:`RawAnswers`): the client measures the node, not rclpy.
    """

    def __init__(self, client, answers):
        self.c = client
        self.answers = answers
        self.sent = {}              # request stamp -> (start, time sent)
        self.received = {}          # request stamp -> time its answer was complete
        self.published = 0          # cost grids published
        self.t0 = self.t_end = None

    def collect(self):
        self.c.drain()
        self.answers.take(self.c)
        now = time.monotonic()
        for stamp in self.sent:
            if stamp not in self.received and self.answers.complete(stamp):
                self.received[stamp] = now

    def run(self, seconds, period, rate, publish_cost, send, extra=None):
        c = self.c
        self.t0 = time.monotonic()
        next_cost = next_request = self.t0
        while time.monotonic() - self.t0 < seconds:
            now = time.monotonic()
            if now >= next_cost:
                self.published += 1
                publish_cost(self.published)
                next_cost += period
            if now >= next_request:
                i = len(self.sent)
                stamp, start = send(i)
                self.sent[stamp] = (start, time.monotonic())
                next_request += 1.0 / rate
                if extra is not None:
                    extra(i)
            c.executor.spin_once(timeout_sec=0.002)
            self.collect()
        self.t_end = time.monotonic()
        deadline = self.t_end + LONG
        while len(self.received) < len(self.sent) and time.monotonic() < deadline:
            c.executor.spin_once(timeout_sec=0.01)
            self.collect()
        c.spin_for(0.5)

    def start(self, proc, fronts):
        """
        Take every ``pareto_front`` into ``fronts``; wait for the node and its numba kernels.

        Returns the diagnostics values that name the kernel.
        """
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray
        c = self.c
        c.node.create_subscription(Float64MultiArray, 'pareto_front', fronts.append,
                                   QoSProfile(depth=1000,
                                              reliability=ReliabilityPolicy.RELIABLE))
        c.wait_for_planner(proc, timeout=LONG)
        # The default fast path: wait for the compiled kernels (a child compiles them).
        return c.wait_for_status(lambda s, v: v.get('kernel', '').startswith('numba')
                                 or 'unavailable' in v.get('kernel', ''), 0, LONG,
                                 'the numba kernels', proc)[1]

    def latencies_ms(self):
        return [(self.received[s] - self.sent[s][1]) * 1e3 for s in self.sent
                if s in self.received]

    def check(self, fronts, goal, library, every):
        """
        Re-walk a sample of answers against the library database of the cost grid they name.

        ``library(sec)`` returns ``(free, cost, database)`` of the cost grid
        stamped ``sec``; each answer goes out (front, paths, markers) under the
        service's lock: the i-th front belongs to the i-th markers array.
        """
        order = list(self.answers.routes)
        checked = 0
        step = max(1, len(order) // max(1, every))
        for stamp, front in list(zip(order, fronts))[::step]:
            start = self.sent[stamp][0]
            inputs = parse_inputs(front_inputs(front))
            if not front.data and 'cost_map' not in inputs:
                continue            # answered empty (dropped from a full queue): no routes
            sec = inputs['cost_map'].sec
            free, cost, ref = library(sec)
            walked = [walk_route(free, cost, [goal], self.answers.cells(p), start=start)
                      for p in self.answers.paths[stamp]]
            if walked != [tuple(int(v) for v in row) for row in ref.front(start)] \
                    or front_exact_counts(front) != ref.path_counts(start):
                raise RuntimeError(f'the answer to {stamp} from {start} differs from the '
                                   f'library database of cost grid {sec}')
            checked += 1
        return checked


def statuses_of(client, key):
    """Return the float values of ``key`` in every diagnostics status received."""
    return [float(kv.value) for st in client.statuses for kv in st.values
            if kv.key == key and kv.value]


def bench_live(args, domain, work):
    n = args.live_size
    print(f'\n== live: a cost grid changing every {args.live_period:g} s on a {n} x {n} map, '
          f'{args.live_rate:g} path_request/s for {args.live_seconds:g} s')
    world = terrain_world(n, seed=args.seed + 40, obstacle_p=0.05)
    goal = (n // 2, n - 3)
    rng = np.random.default_rng(args.seed + 41)
    proc = PlannerProcess(domain, work / 'live', parameters=dict(
        BASE, max_queued_requests=1000)).start()
    costs = {0: world.cost}             # cost_map stamp (sec) -> cost grid
    fronts = []                         # in arrival order
    try:
        with GraphClient(domain, raw_answers=True) as c:
            live = LiveRun(c, RawAnswers(world.geometry))
            warm = live.start(proc, fronts)
            values = publish_world(c, proc, world, goal)
            first_build = float(values['build_seconds'])
            db = world.database([goal])
            near = [cell for cell in world.free_cells() if cell != goal
                    and 40 <= abs(cell[1] - goal[1]) <= 120 and len(db.front(cell))]
            starts = [near[i] for i in rng.choice(len(near), min(50, len(near)), replace=False)]

            def publish_cost(k):
                # Inflation around a moving obstacle: a patch of the grid costs more.
                cost = world.cost.copy()
                r, col = (int(v) for v in rng.integers(0, n - 30, 2))
                cost[r:r + 30, col:col + 30] = np.minimum(cost[r:r + 30, col:col + 30] + 40,
                                                          100)
                msg = World(world.occupancy, cost, world.resolution, world.origin).cost_msg()
                msg.header.stamp.sec = 10_000 + k
                costs[10_000 + k] = cost
                c.publish_grid('cost_map', msg)

            def send(i):
                start = starts[i % len(starts)]
                return c.send_request(*world.centre(start))[0], start

            live.run(args.live_seconds, args.live_period, args.live_rate, publish_cost, send)
            values = c.last_values()
            builds = statuses_of(c, 'build_seconds')
    finally:
        code = proc.stop()
    sent, received, k, t0 = live.sent, live.received, live.published, live.t0
    lat = live.latencies_ms()
    in_time = [s for s in sent if received.get(s, float('inf')) <= live.t_end]
    used = [parse_inputs(front_inputs(f)).get('cost_map') for f in fronts]

    def published_at(t):
        """Return the number of the latest cost grid published before time ``t``."""
        return min(k, int((t - t0) / args.live_period) + 1)

    behind = [max(0, published_at(received[s]) - max(0, u.sec - 10_000))
              for s, u in zip(live.answers.routes, used) if u is not None and s in received]
    library = {}

    def library_of(sec):
        if sec not in library:
            library[sec] = build_database_of(world, costs[sec], goal)
        return library[sec]
    checked = live.check(fronts, goal, library_of, args.live_check)
    print(f'  cost grids published: {k}; first build {first_build:.2f} s ({warm["kernel"]}), '
          f'builds {values["builds"]}, cancelled {values["cancelled_builds"]}, build time '
          f'p50 {percentile(builds, 50):.2f} s, max {max(builds, default=float("nan")):.2f} s')
    empty = sum(1 for f in fronts if not f.data)
    print(f'  requests: {len(sent)} sent, {len(received)} answered ({empty} of them empty: '
          f'dropped from a full queue), {len(in_time) / args.live_seconds:.1f} answers/s while '
          f'the cost grid changed; {checked} checked against the library database of the cost '
          'grid they name')
    print(f'  latency [ms]: p50 {percentile(lat, 50):.1f}, p99 {percentile(lat, 99):.1f}, '
          f'max {max(lat, default=float("nan")):.1f}')
    print(f'  cost grid of an answer: p50 {percentile(behind, 50):.0f}, max '
          f'{max(behind, default=0)} updates behind the latest published when it arrived')
    print(f'  crashes: {0 if code == 0 else 1}')
    return lat


def build_database_of(world, cost, goal):
    """Return ``(free, cost, library database)`` of ``world`` with another cost grid."""
    grid = World(world.occupancy, cost, world.resolution, world.origin)
    return grid.free(), grid.cost, grid.database([goal])


def box_walk(m, side, count, step, rng):
    """
    Return ``count`` places of a box walking the aisles, ``step`` cells a move.

    It starts at a random place of open floor and goes straight on while the
    floor ahead is open; otherwise it turns to a random open direction (back
    only in a dead end).
    """
    ok = open_footprints(m, side)
    cells = np.argwhere(ok)
    place = tuple(int(v) for v in cells[rng.integers(len(cells))])
    moves = [(0, 1), (0, -1), (1, 0), (-1, 0)]
    heading = moves[int(rng.integers(4))]

    def free_at(p, d):
        r, c = p[0] + d[0] * step, p[1] + d[1] * step
        return 0 <= r < ok.shape[0] and 0 <= c < ok.shape[1] and ok[r, c]

    places = [place]
    while len(places) < count:
        if not free_at(place, heading):
            back = (-heading[0], -heading[1])
            turns = [d for d in moves if d not in (heading, back) and free_at(place, d)]
            heading = turns[int(rng.integers(len(turns)))] if turns else back
        if free_at(place, heading):
            place = (place[0] + heading[0] * step, place[1] + heading[1] * step)
        places.append(place)
    return places


def bench_costmap(args, domain, work):
    """Serve a Nav2-like warehouse (0.05 m cells) whose global costmap is republished."""
    from cellmap_planner import build_database
    from cellmap_planner.io.robot_maps import nav2_costmap_grid, warehouse_map

    n = args.costmap_size
    print(f'\n== costmap: a {n} x {n} Nav2-like warehouse (0.05 m cells), its global costmap '
          f'(cost_format nav2_costmap) republished every {args.live_period:g} s with a '
          f'{args.costmap_box:g} m box moving ({args.costmap_motion}), '
          f'{args.costmap_rate:g} path_request/s and '
          f'get_plan calls for {args.live_seconds:g} s; repair_updates '
          f'{" and ".join(args.costmap_repair)}')
    rng = np.random.default_rng(args.seed + 50)
    m = warehouse_map((n, n), seed=args.seed)
    res = m.resolution
    obstacles = ~m.free
    # The moving box: it walks the aisles (one costmap a period) or jumps between a few
    # places of open floor (one costmap each, in turn).
    t0 = time.perf_counter()
    box = max(1, int(round(args.costmap_box / res)))
    variants = []
    if args.costmap_motion == 'walk':
        step = max(1, int(round(args.costmap_speed * args.live_period / res)))
        places = box_walk(m, box, int(args.live_seconds / args.live_period) + 2, step, rng)
        print(f'  the box walks {step} cells a period: {places[0]} -> {places[-1]}, '
              f'{len(set(places))} places')
    else:
        places = box_places(m, box, args.costmap_variants, rng)
        print(f'  the box jumps between {places}')
    for r, c in places:
        moved = obstacles.copy()
        moved[r:r + box, c:c + box] = True
        values = nav2_costmap_grid(moved, res)
        values[m.goal] = min(int(values[m.goal]), 98)   # the goal stays reachable
        variants.append(values)
    print(f'  {len(variants)} costmaps made in {time.perf_counter() - t0:.1f} s')
    static = World(np.where(obstacles, 100, 0).astype(np.int8), np.zeros((n, n), np.int64),
                   res, (0.0, 0.0))
    free0, cost0 = planner_view(variants[0])
    goal = m.goal
    if not free0[goal]:
        raise RuntimeError(f'costmap: the goal {goal} is not free in the first costmap')
    t0 = time.perf_counter()
    db0 = build_database(free0, cost0, [goal], max_labels=2 ** 40)
    print(f'  library build of the first costmap: {time.perf_counter() - t0:.2f} s, '
          f'{db0.num_labels} labels')
    cells = np.argwhere(free0)
    far = [tuple(int(v) for v in cells[i]) for i in rng.choice(len(cells), 400, replace=False)]
    starts = [cell for cell in far if len(db0.front(cell))][:40]
    db0 = None
    library = {}

    def library_of(v):
        if v not in library:
            free, cost = planner_view(variants[v])
            library[v] = (free, cost, build_database(free, cost, [goal], max_labels=2 ** 40))
        return library[v]

    lat = []
    nodes = nodes_to_run(args, work)
    cpu = {}                            # (mode, node label) -> CPU per wall second of each run
    for r in range(args.costmap_rounds):
        for mode in args.costmap_repair:
            # With a baseline, the two nodes in turn: the machine's load falls on both.
            for label, env in nodes:
                if len(nodes) > 1 or args.costmap_rounds > 1:
                    print(f'  == round {r + 1}, {label}, repair_updates {mode} (load '
                          + ', '.join(f'{v:.2f}' for v in os.getloadavg()) + ')')
                run_lat, share = _costmap_run(args, domain, work, mode, static, variants,
                                              goal, starts, library_of, env,
                                              f'{label.split()[0]}-{r}')
                lat += run_lat
                cpu.setdefault((mode, label), []).append(share)
    if len(nodes) > 1 or args.costmap_rounds > 1:
        print('  node CPU per wall second, run by run (alternating):')
        for (mode, label), shares in cpu.items():
            print(f'    repair_updates {mode}, {label}: '
                  + ', '.join(f'{v:.3f}' for v in shares)
                  + f' (mean {sum(shares) / len(shares):.3f})')
    return lat


def _costmap_run(args, domain, work, mode, static, variants, goal, starts, library_of,
                 env=None, tag=''):
    """
    Run a node on the costmap world once (``repair_updates`` on, off, static).

    ``env``: the node's environment (:func:`nodes_to_run`).  Returns the
    answers' latencies [ms] and the node's CPU per wall second.
    """
    res = static.resolution
    env = env or {}
    free0, cost0 = planner_view(variants[0])
    ready_fingerprint = fingerprint_by(env, free0, cost0, goal, work)
    proc = PlannerProcess(domain, work / f'costmap-{mode}{tag}', parameters=dict(
        BASE, cost_format='nav2_costmap', max_queued_requests=1000,
        request_timeout=120.0, get_plan_timeout=120.0,
        repair_updates=mode != 'off'), env=env).start()
    fronts = []
    plans = []                          # (latency [s], start, number of poses)
    published = {}                      # cost_map stamp (sec) -> variant index
    samples = []                        # (seconds, requests sent, node RSS)

    def costmap_msg(k):
        v = 0 if mode == 'static' else k % len(variants)
        msg = World(static.occupancy, variants[v], res, (0.0, 0.0)).cost_msg()
        msg.header.stamp.sec = 10_000 + k
        published[10_000 + k] = v
        return msg
    try:
        with GraphClient(domain, raw_answers=True) as c:
            live = LiveRun(c, RawAnswers(static.geometry))
            warm = live.start(proc, fronts)
            mark = c.status_mark()
            t_first = time.monotonic()
            # The costmap before its map (the node keeps it until a map of its geometry).
            c.publish_grid('cost_map', costmap_msg(0))
            c.publish_grid('map', static.map_msg())
            c.publish_goal(*static.centre(goal))
            _, values = c.wait_ready(ready_fingerprint, mark, LONG, proc)
            first_ready = time.monotonic() - t_first
            first_labels = values.get('labels', '?')
            rss_ready = proc.resources()

            def send(i):
                start = starts[i % len(starts)]
                return c.send_request(*static.centre(start))[0], start

            def extra(i):
                if not samples or time.monotonic() - live.t0 >= 10.0 * (len(samples) + 1):
                    samples.append((time.monotonic() - live.t0, i + 1, proc.resources().rss))
                if i % 4 == 3:      # and a get_plan now and then (Nav2's way: one route)
                    other = starts[(i // 4) % len(starts)]
                    t1 = time.monotonic()
                    answer = c.call_get_plan(static.centre(other), static.centre(goal),
                                             timeout=LONG, process=proc)
                    plans.append((time.monotonic() - t1, other, len(answer.plan.poses)))

            repair_cpu0 = float(c.last_values().get('repair_cpu_seconds') or 0.0)
            cpu0, wall0 = proc.resources().cpu, time.monotonic()
            live.run(args.live_seconds, args.live_period, args.costmap_rate,
                     lambda k: c.publish_grid('cost_map', costmap_msg(k)), send, extra)
            # The node's CPU over the run (its answers to the last requests included).
            cpu, wall = proc.resources().cpu - cpu0, time.monotonic() - wall0
            values = c.last_values()
            builds = statuses_of(c, 'build_seconds')
            rss = proc.resources()
    finally:
        t_stop = time.monotonic()
        code = proc.stop()      # SIGINT while builds and answers run
        stop_seconds = time.monotonic() - t_stop
    checked = live.check(fronts, goal, lambda sec: library_of(published[sec]),
                         args.live_check)
    lat = live.latencies_ms()
    sizes = list(live.answers.routes.values())
    sent, received, k, t0 = live.sent, live.received, live.published, live.t0

    def published_at(t):
        """Return the number of the latest costmap published before time ``t``."""
        return min(k, int((t - t0) / args.live_period) + 1)

    used = [parse_inputs(front_inputs(f)).get('cost_map') for f in fronts]
    behind = [max(0, published_at(received[s]) - (u.sec - 10_000))
              for s, u in zip(live.answers.routes, used) if u is not None and s in received]
    late = [f'{received[s] - t0:.1f} s' for s, u in zip(live.answers.routes, used)
            if u is not None and s in received
            and published_at(received[s]) - (u.sec - 10_000) > 1]
    # The same, at the time the request was sent: how fresh the database that answered was.
    stale = [max(0, published_at(sent[s][1]) - (u.sec - 10_000))
             for s, u in zip(live.answers.routes, used) if u is not None]
    print(f'  -- repair_updates {mode}: first database {first_labels} labels, ready '
          f'{first_ready:.2f} s after the map, costmap and goal were published '
          f'({warm["kernel"]})')
    print(f'  node CPU: {cpu:.1f} s over {wall:.1f} s = {cpu / wall:.2f} of a core on average'
          + (f'; repairs (and the attempts before full builds) '
             f'{float(values["repair_cpu_seconds"]) - repair_cpu0:.1f} s of it'
             if values.get('repair_cpu_seconds') else ''))
    print(f'  costmaps published: {k}; builds {values["builds"]}, repairs '
          f'{values.get("repairs", "-")} (full builds instead: '
          f'{values.get("repair_fallbacks", "-")}), cancelled {values["cancelled_builds"]}, '
          f'time p50 {percentile(builds, 50):.2f} s, max '
          f'{max(builds, default=float("nan")):.2f} s; last repair: '
          f'{values.get("last_repair", "-") or "-"}')
    print(f'  path_request: {len(sent)} sent, {len(received)} answered (whole '
          f'answers: {percentile(sizes, 50):.0f} routes p50, {max(sizes, default=0)} max), '
          f'{checked} checked against the library database of the costmap they name')
    print(f'  costmap of an answer: p50 {percentile(behind, 50):.0f}, max '
          f'{max(behind, default=0)} costmaps behind the latest published when it arrived'
          + (f'; more than one behind at {", ".join(late)} into the run' if late else ''))
    print(f'  costmap of an answer against the latest published when its request was sent: '
          f'p50 {percentile(stale, 50):.0f}, max {max(stale, default=0)} behind')
    print(f'  path_request latency [ms]: p50 {percentile(lat, 50):.1f}, p99 '
          f'{percentile(lat, 99):.1f}, max {max(lat, default=float("nan")):.1f}')
    pl = [p[0] * 1e3 for p in plans]
    print(f'  get_plan: {len(plans)} calls, {sum(1 for p in plans if p[2])} with a path; '
          f'latency [ms] p50 {percentile(pl, 50):.1f}, p99 {percentile(pl, 99):.1f}, max '
          f'{max(pl, default=float("nan")):.1f}')
    print(f'  node with its first database: {rss_ready}; at the end: {rss}')
    print('  node RSS [MiB] over time (s, requests sent): ' + ', '.join(
        f'{t:.0f} s ({n}): {r / 2 ** 20:.0f}' for t, n, r in samples))
    print(f'  SIGINT during builds and answers: exit {code} after {stop_seconds:.2f} s')
    print(f'  crashes: {0 if code == 0 else 1}')
    return lat, cpu / wall


# --------------------------------------------------------------------------- delivery

def rviz_like(argv):
    """
    Run an RViz-like subscriber (a process of its own): ``pareto_set`` with a map display's QoS.

    RViz's map display subscribes RELIABLE, TRANSIENT_LOCAL; this one also
    decodes every grid in Python, then prints how many it got.
    """
    domain, seconds = int(argv[0]), float(argv[1])
    import rclpy
    from nav_msgs.msg import OccupancyGrid
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    rclpy.init(domain_id=domain)
    node = rclpy.create_node('rviz_like')
    got = []
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(OccupancyGrid, 'pareto_set', lambda m: got.append(
        int((np.asarray(m.data, dtype=np.int8) == 100).sum())), qos)
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end and rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    print(f'rviz_like: {len(got)} pareto_set grids', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def delivery_world(n, seed):
    """Return the static Nav2-like warehouse costmap world of the delivery part, goal, starts."""
    from cellmap_planner import build_database
    from cellmap_planner.io.robot_maps import nav2_costmap_grid, warehouse_map
    m = warehouse_map((n, n), seed=seed)
    values = nav2_costmap_grid(~m.free, m.resolution)
    values[m.goal] = min(int(values[m.goal]), 98)
    free, cost = planner_view(values)
    static = World(np.where(~m.free, 100, 0).astype(np.int8), np.zeros((n, n), np.int64),
                   m.resolution, (0.0, 0.0))
    costmap = World(static.occupancy, values, m.resolution, (0.0, 0.0))
    db = build_database(free, cost, [m.goal], max_labels=2 ** 40)
    rng = np.random.default_rng(seed + 19)
    cells = np.argwhere(free)
    picks = [tuple(int(v) for v in cells[i]) for i in rng.choice(len(cells), 600, replace=False)]
    # Far starts first (more routes, longer ones): the answers that stress delivery.
    starts = sorted((c for c in picks if len(db.front(c))), key=lambda c: -len(db.front(c)))
    return static, costmap, m.goal, starts[:40], db


def run_delivery(node_env, label, static, costmap, goal, starts, db, args, domain, work):
    """
    Serve the world with one node; return ``{phase: figures}`` for the two phases.

    ``node_env`` is the node process's extra environment (its package).
    """
    from cellmap_planner import database_fingerprint
    proc = PlannerProcess(domain, work / f'delivery-{label}', parameters=dict(
        BASE, cost_format='nav2_costmap', max_queued_requests=1000, request_timeout=120.0),
        env=node_env).start()
    phases = {}
    try:
        with GraphClient(domain, raw_answers=True) as c:
            c.wait_for_planner(proc, timeout=LONG)
            c.wait_for_status(lambda s, v: v.get('kernel', '').startswith('numba')
                              or 'unavailable' in v.get('kernel', ''), 0, LONG,
                              'the numba kernels', proc)
            mark = c.status_mark()
            c.publish_grid('cost_map', costmap.cost_msg())
            c.publish_grid('map', static.map_msg())
            c.publish_goal(*static.centre(goal))
            free, cost = planner_view(costmap.cost)
            c.wait_ready(database_fingerprint(free, cost, [goal]), mark, LONG, proc)
            answers = RawAnswers(static.geometry)
            for phase in ('without', 'with'):
                viewer = None
                if phase == 'with':
                    env = ros_env(domain, work / 'rviz_log')
                    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
                    viewer = subprocess.Popen(
                        [sys.executable, os.path.abspath(__file__), '--rviz-like', str(domain),
                         str(args.delivery_seconds + args.delivery_deadline + 30)],
                        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                    c.spin_for(3.0)         # matched, and the latched grid taken
                sent, done = {}, {}
                t0 = time.monotonic()
                i = 0
                while True:
                    now = time.monotonic()
                    if now - t0 < args.delivery_seconds and now - t0 >= i / args.delivery_rate:
                        stamp, _ = c.send_request(*static.centre(starts[i % len(starts)]))
                        sent[stamp] = time.monotonic()
                        i += 1
                    elif now - t0 >= args.delivery_seconds and (
                            len(done) == len(sent)
                            or now - t0 > args.delivery_seconds + args.delivery_deadline):
                        break
                    c.executor.spin_once(timeout_sec=0.002)
                    c.drain()
                    answers.take(c)
                    arrived = time.monotonic()
                    for stamp in sent:
                        if stamp not in done and answers.complete(stamp):
                            done[stamp] = arrived
                lat = [(done[s] - sent[s]) * 1e3 for s in sent if s in done]
                whole = sum(1 for s in sent if s in done
                            and done[s] - sent[s] <= args.delivery_deadline)
                routes = [answers.routes[s] for s in sent if s in answers.routes]
                grids = ''
                if viewer is not None:
                    viewer.send_signal(signal.SIGINT)
                    grids = viewer.communicate(timeout=30)[0].strip().splitlines()[-1:]
                    grids = grids[0] if grids else ''
                phases[phase] = {'sent': len(sent), 'whole': whole, 'latency': lat,
                                 'routes': routes, 'viewer': grids}
    finally:
        proc.stop()
    return phases


def nodes_to_run(args, work):
    """
    Return ``[(label, env)]``: the node of this checkout and, with ``--baseline``, that commit's.

    The baseline's package is exported with ``git archive`` into ``work``;
    both then run from their sources, each with a numba cache of its own.
    """
    nodes = [('this checkout', {'NUMBA_CACHE_DIR': str(work / 'numba-after')})]
    if args.baseline:
        before = work / 'before'
        if not before.exists():
            before.mkdir()
            archive = subprocess.run(['git', '-C', str(Path(TOOLS).parent), 'archive',
                                      args.baseline, 'cellmap_planner'], capture_output=True,
                                     check=True).stdout
            subprocess.run(['tar', '-x', '-C', str(before)], input=archive, check=True)
        nodes.insert(0, (f'baseline {args.baseline}', {'PYTHONPATH': str(before),
                                                       'NUMBA_CACHE_DIR': str(work / 'numba-b')}))
        os.environ['CELLMAP_PLANNER_FROM_SOURCE'] = '1'     # both from their sources
    return nodes


def fingerprint_by(env, free, cost, goal, work):
    """Return the database fingerprint of these inputs as the package of node ``env`` has it."""
    from cellmap_planner import database_fingerprint
    if 'PYTHONPATH' not in env:
        return database_fingerprint(free, cost, [goal])
    # Another commit's package may compute it otherwise: ask it, in a process of its own.
    path = work / 'fingerprint-inputs.npz'
    np.savez(path, free=free, cost=cost, goal=np.asarray(goal))
    code = ('import sys, numpy as np; from cellmap_planner import database_fingerprint; '
            'd = np.load(sys.argv[1]); '
            'print(database_fingerprint(d["free"], d["cost"], [tuple(d["goal"].tolist())]))')
    child = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (env['PYTHONPATH'], os.environ.get('PYTHONPATH', '')) if p))
    # Run in ``work``: ``-c`` puts the current folder (maybe a checkout) first on its path.
    out = subprocess.run([sys.executable, '-c', code, str(path)], capture_output=True,
                         text=True, check=True, env=child, cwd=str(work)).stdout
    return out.strip().splitlines()[-1]


def bench_delivery(args, domain, work):
    """Whole answers with and without an RViz-like pareto_set subscriber, old and new node."""
    n = args.delivery_size
    print(f'\n== delivery: a {n} x {n} Nav2-like warehouse costmap (0.05 m cells, nav2_costmap, '
          f'static), {args.delivery_rate:g} path_request/s for {args.delivery_seconds:g} s '
          'without, then with an RViz-like pareto_set subscriber (a process of its own)')
    static, costmap, goal, starts, db = delivery_world(n, args.seed)
    sizes = [len(db.front(s)) for s in starts]
    print(f'  {db.num_labels} labels; {len(starts)} starts, {min(sizes)} to {max(sizes)} routes '
          f'per answer; the pareto_set grid is {n * n / 1e3:.0f} KB')
    nodes = nodes_to_run(args, work)
    rows = {}
    for label, env in nodes:
        os.environ['CELLMAP_PLANNER_FROM_SOURCE'] = '1'     # both from their sources
        rows[label] = run_delivery(env, label.split()[0], static, costmap, goal, starts, db,
                                   args, domain, work)
    headers = ('node', 'subscriber on pareto_set', 'answers',
               f'whole within {args.delivery_deadline:g} s', 'p50 [ms]', 'p90 [ms]', 'p99 [ms]',
               'p90 with / without', 'p99 with / without')
    table = []
    for label, phases in rows.items():
        base = {q: percentile(phases['without']['latency'], q) for q in (90, 99)}
        for phase in ('without', 'with'):
            f = phases[phase]
            lat = f['latency']
            ratio = {q: percentile(lat, q) / base[q] if base[q] else float('nan')
                     for q in (90, 99)}
            table.append((label, f'{phase} {f["viewer"]}'.strip(), f['sent'], f['whole'],
                          f'{percentile(lat, 50):.1f}', f'{percentile(lat, 90):.1f}',
                          f'{percentile(lat, 99):.1f}', f'{ratio[90]:.2f}', f'{ratio[99]:.2f}'))
    print('  | ' + ' | '.join(headers) + ' |')
    print('  |' + '---|' * 2 + '---:|' * (len(headers) - 2))
    for row in table:
        print('  | ' + ' | '.join(str(v) for v in row) + ' |')
    if args.json:
        doc = {'command': 'bench/bench_node.py ' + ' '.join(sys.argv[1:]),
               'machine': machine(), 'date': time.strftime('%Y-%m-%d'),
               'load': ', '.join(f'{v:.2f}' for v in os.getloadavg()),
               'instance': (
                   f'a {n} x {n} Nav2-like warehouse costmap (warehouse_map seed {args.seed}, '
                   f'nav2_costmap), {len(starts)} far starts of {min(sizes)} to {max(sizes)} '
                   f'routes, {args.delivery_rate:g} whole-answer requests/s for '
                   f'{args.delivery_seconds:g} s per phase, answers taken raw with RELIABLE and '
                   'a history of 1000 Paths; the RViz-like subscriber is a process of its own '
                   '(RELIABLE, TRANSIENT_LOCAL, depth 1, grids decoded in Python)'),
               'headers': headers, 'rows': table,
               'caption': 'Latency from the request to the last Path of its answer.'}
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(doc, indent=1) + '\n')
        print(f'  wrote {args.json}')
    return rows


# --------------------------------------------------------------------------- load

def load_client(argv):
    """Run one load client (a process of its own); write its records as JSON."""
    ap = argparse.ArgumentParser()
    ap.add_argument('--domain', type=int, required=True)
    ap.add_argument('--name', required=True)
    ap.add_argument('--kind', required=True)
    ap.add_argument('--rate', type=float, required=True)
    ap.add_argument('--duration', type=float, required=True)
    ap.add_argument('--seed', type=int, required=True)
    ap.add_argument('--folder', required=True)
    args = ap.parse_args(argv)
    from cellmap_planner.ros.convert import path_to_cells
    folder = Path(args.folder)
    world, goal, _ = demo()
    starts = [tuple(s) for s in json.loads((folder / 'starts.json').read_text())]
    rng = np.random.default_rng(args.seed)
    records = []
    answers = RawAnswers(world.geometry)
    # Whole answers arrive as bytes: the client measures the node, not rclpy's decoding.
    with GraphClient(args.domain, name=args.name, raw_answers=True) as c:
        # Both clients see every answer: their stamps must differ.
        c._stamps = itertools.count(10 ** 6 * (1 + args.seed))
        c.wait_for_planner(timeout=LONG)
        (folder / f'{args.name}.ready').write_text('')
        while not (folder / 'go').exists():
            c.executor.spin_once(timeout_sec=0.01)
        t_go = float((folder / 'go').read_text())
        while time.time() < t_go:
            c.executor.spin_once(timeout_sec=0.005)
        t0 = time.monotonic()
        n = int(args.duration * args.rate)
        pending = {}
        i = 0
        # Answers still missing this long after the last request are counted as lost.
        give_up = args.duration + 30.0
        while (i < n or pending) and time.monotonic() - t0 < give_up:
            now = time.monotonic() - t0
            if i < n and now >= i / args.rate:
                start = starts[int(rng.integers(len(starts)))]
                sent = time.monotonic()
                if args.kind == 'get_plan':
                    request = c._msg['GetPlan'].Request()
                    request.start = c.pose(*world.centre(start), stamp=c.next_stamp())
                    request.goal = c.pose(*world.centre(goal))
                    pending[i] = (c.get_plan.call_async(request), start, sent)
                else:
                    stamp, _ = c.send_request(*world.centre(start))
                    pending[i] = (stamp, start, sent)
                i += 1
                continue
            # Sleep in the wait set until the next request is due (a busy client would take
            # the CPU the node needs).
            due = i / args.rate - now if i < n else 0.02
            c.executor.spin_once(timeout_sec=min(0.02, max(0.0005, due)))
            if args.kind != 'get_plan':
                c.drain()
                answers.take(c)
            for k in list(pending):
                item, start, sent = pending[k]
                if args.kind == 'get_plan':
                    if not item.done():
                        continue
                    route = path_to_cells(item.result().plan, world.geometry).tolist()
                    records.append({'start': start, 'sent': sent - t0, 'route': route,
                                    'latency': time.monotonic() - sent})
                elif answers.complete(item):
                    records.append({'start': start, 'sent': sent - t0, 'stamp': item,
                                    'latency': time.monotonic() - sent})
                else:
                    continue
                del pending[k]
        for _, start, sent in pending.values():
            records.append({'start': start, 'sent': sent - t0, 'latency': None})
    if args.kind != 'get_plan':
        answers.verify(world, goal, records)
    (folder / f'{args.name}.json').write_text(json.dumps(records))


class RawAnswers:
    """
    Whole answers received as serialized bytes, indexed by request stamp.

    The planner's ``pareto_paths`` are read back from their CDR (the layout of
    ``ros_convert.serialize_path``, checked against rclpy in the tests); of a
    ``pareto_markers`` array only the number of markers and the stamp of the
    first (the DELETEALL marker) are read.
    """

    def __init__(self, geometry):
        self.geometry = geometry
        self.routes = {}        # stamp -> number of routes the markers announce
        self.paths = {}         # stamp -> [path bytes]
        self._markers_seen = 0
        self._paths_seen = 0

    def take(self, client):
        """Index what ``client`` received since the last call."""
        for data in client.markers[self._markers_seen:]:
            count, sec, nanosec = struct.unpack_from('<IiI', data, 4)
            self.routes[(sec, nanosec)] = (count - 1) // 2     # DELETEALL, 2 per route
        self._markers_seen = len(client.markers)
        for data in client.paths[self._paths_seen:]:
            self.paths.setdefault(struct.unpack_from('<iI', data, 4), []).append(data)
        self._paths_seen = len(client.paths)

    def complete(self, stamp):
        """Return True once the markers and every path of the answer to ``stamp`` came."""
        n = self.routes.get(stamp)
        return n is not None and len(self.paths.get(stamp, ())) >= n

    def cells(self, data):
        """Return the route of one serialized nav_msgs/Path: int (L, 2) of (row, col)."""
        b = memoryview(data)[4:]
        length = struct.unpack_from('<I', b, 8)[0]
        head = 12 + length                      # stamp, frame_id
        off = head + (-head % 4)
        n = struct.unpack_from('<I', b, off)[0]
        off += 4
        if n == 0:
            return np.zeros((0, 2), dtype=np.int64)
        first = off + head
        first += -first % 8
        xy = [struct.unpack_from('<dd', b, first)]
        record = head + (-head % 8) + 56
        if n > 1:
            rest = np.frombuffer(b, dtype=np.uint8, count=(n - 1) * record,
                                 offset=first + 56).reshape(n - 1, record)
            at = head + (-head % 8)
            xy += np.ascontiguousarray(rest[:, at:at + 16]).view('<f8').tolist()
        return np.array([self.geometry.cell_of(x, y) for x, y in xy], dtype=np.int64)

    def verify(self, world, goal, records):
        """Mark each record ``ok``: its routes re-walk to the library's front, in order."""
        db = world.database([goal])
        free = world.free()
        for r in records:
            if r['latency'] is None:
                continue
            start = tuple(r['start'])
            stamp = tuple(r.pop('stamp'))
            walked = [walk_route(free, world.cost, [goal], self.cells(p), start=start)
                      for p in self.paths.get(stamp, [])]
            r['routes'] = len(walked)
            r['ok'] = walked == [tuple(int(v) for v in row) for row in db.front(start)]


def bench_load(args, domain, work):
    world, goal, demo_start = demo()
    total = args.rate
    print(f'\n== load: 2 client nodes, {total:g} {args.kind} requests/s in total for '
          f'{args.duration:g} s, demo world')
    library = LibraryDatabases(world)
    db = library([goal])
    cells = [c for c in world.free_cells() if len(db.front(c)) and c != goal]
    rng = np.random.default_rng(args.seed)
    starts = [cells[i] for i in rng.choice(len(cells), min(500, len(cells)), replace=False)]
    folder = Path(tempfile.mkdtemp(prefix='load-', dir=work))
    (folder / 'starts.json').write_text(json.dumps(starts))
    proc = PlannerProcess(domain, work / 'load', parameters={'diagnostics_period': 1.0,
                                                             'map_yaml': 'demo'}).start()
    clients = []
    samples = []
    try:
        with GraphClient(domain) as c:
            c.wait_for_planner(proc, timeout=LONG)
            ready_values(c, proc, db.fingerprint)
            for k in range(2):
                log = open(folder / f'client{k}.log', 'wb')
                clients.append(subprocess.Popen(
                    [sys.executable, __file__, '--client', '--domain', str(domain), '--name',
                     f'load_client_{k}', '--kind', args.kind, '--rate', str(total / 2),
                     '--duration', str(args.duration), '--seed', str(args.seed + 1 + k),
                     '--folder', str(folder)],
                    stdout=log, stderr=subprocess.STDOUT, env=ros_env(domain, folder)))
            deadline = time.monotonic() + LONG
            while not all((folder / f'load_client_{k}.ready').exists() for k in range(2)):
                if time.monotonic() > deadline or any(p.poll() is not None for p in clients):
                    raise RuntimeError('a load client did not start; see ' + str(folder))
                c.spin_for(0.1)

            client_cpu = [0.0] * len(clients)

            def sample(t):
                for k, p in enumerate(clients):
                    try:
                        client_cpu[k] = process_resources(p.pid).cpu
                    except OSError:
                        pass        # exited: keep its last figure
                samples.append((t, process_resources(proc.proc.pid), sum(client_cpu)))

            sample(0.0)
            t_go = time.time() + 1.0
            (folder / 'go').write_text(repr(t_go))
            t0 = time.monotonic() + 1.0
            # Samples until the last request is answered; then the clients check the answers.
            while time.monotonic() - t0 < args.duration + 2.0:
                c.spin_for(args.sample_every)
                sample(time.monotonic() - t0)
            while any(p.poll() is None for p in clients):
                c.spin_for(0.5)
            alive = proc.alive()
            backlog = max((int(kv.value) for st in c.statuses for kv in st.values
                           if kv.key == 'incoming_requests'), default=0)
    finally:
        for p in clients:
            if p.poll() is None:
                p.kill()
        code = proc.stop()
    records = []
    for k in range(2):
        path = folder / f'load_client_{k}.json'
        if not path.exists():
            raise RuntimeError(f'load client {k} wrote no results; see {folder}')
        records += json.loads(path.read_text())
    answered = [r for r in records if r['latency'] is not None]
    wrong = _check_load(args.kind, world, goal, db, answered)
    lat = [r['latency'] * 1e3 for r in answered]
    sent = len(records)
    empty = sum(1 for r in answered if args.kind == 'path_request' and r['routes'] == 0)
    print(f'  requests sent: {sent} ({sent / args.duration:.1f}/s); answered: {len(answered)}; '
          f'unanswered: {sent - len(answered)}; wrong answers: {wrong} (empty: {empty})')
    print(f'  latency [ms]: p50 {percentile(lat, 50):.1f}, p90 {percentile(lat, 90):.1f}, '
          f'p99 {percentile(lat, 99):.1f}, max {max(lat, default=float("nan")):.1f}')
    if args.kind == 'path_request':
        routes = [r['routes'] for r in answered]
        print(f'  routes per answer: mean {np.mean(routes):.1f}, max {max(routes)}')
    print(f'  most requests waiting in the node (diagnostics, every second): {backlog}')
    print(f'  crashes: {0 if alive and code == 0 else 1}')
    print('  over time:  t [s]  node threads  node RSS [MiB]  node CPU [%]  clients CPU [%]')
    for (t, res, ccpu), (t1, prev, pcpu) in zip(samples, [samples[0]] + samples[:-1]):
        dt = t - t1
        cpu = f'{100.0 * (res.cpu - prev.cpu) / dt:12.0f}' if dt > 0 else f'{"":12s}'
        clients_cpu = f'{100.0 * (ccpu - pcpu) / dt:15.0f}' if dt > 0 else ''
        print(f'           {t:6.1f}  {res.threads:12d}  {res.rss / 2 ** 20:14.1f}  {cpu}  '
              f'{clients_cpu}')
    return answered, samples


def _check_load(kind, world, goal, db, answered):
    """Return the number of answers that disagree with the library."""
    from cellmap_planner.selection import select_route
    wrong = 0
    for r in answered:
        start = tuple(r['start'])
        front = db.front(start)
        if kind == 'get_plan':
            route = np.asarray(r['route'], dtype=np.int64).reshape(-1, 2)
            ok = len(route) > 0 and walk_route(world.free(), world.cost, [goal], route,
                                               start=start) == \
                tuple(int(v) for v in front[select_route(front, 'knee')])
        else:
            ok = r['ok']
        wrong += not ok
    return wrong


# --------------------------------------------------------------------------- main

def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == '--client':
        return load_client(argv[1:])
    if argv and argv[0] == '--rviz-like':
        return rviz_like(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('parts', nargs='*', help=f'what to run: {", ".join(PARTS)} (default: all)')
    ap.add_argument('--seed', type=int, default=6)
    ap.add_argument('--fuzz', type=int, default=1000, help='malformed messages to send')
    ap.add_argument('--storm-goals', type=int, default=100)
    ap.add_argument('--storm-seconds', type=float, default=10.0)
    ap.add_argument('--storm-rate', type=float, default=10.0, help='requests/s in the storm')
    ap.add_argument('--storm-size', type=int, default=200)
    ap.add_argument('--restart-size', type=int, default=300)
    ap.add_argument('--live-size', type=int, default=400, help='live: map side [cells]')
    ap.add_argument('--live-period', type=float, default=1.0,
                    help='live: seconds between cost grids')
    ap.add_argument('--live-rate', type=float, default=20.0, help='live: requests/s')
    ap.add_argument('--live-seconds', type=float, default=30.0, help='live: duration [s]')
    ap.add_argument('--live-check', type=int, default=20,
                    help='live: answers checked against the library')
    ap.add_argument('--costmap-size', type=int, default=1000,
                    help='costmap: warehouse side [cells of 0.05 m]')
    ap.add_argument('--costmap-rate', type=float, default=2.0,
                    help='costmap: path_request/s (whole answers: every route)')
    ap.add_argument('--costmap-motion', default='walk', choices=['walk', 'jump'],
                    help='costmap: the box walks the aisles, or jumps between '
                    '--costmap-variants random places')
    ap.add_argument('--costmap-speed', type=float, default=0.5,
                    help='costmap: speed of the walking box [m/s]')
    ap.add_argument('--costmap-variants', type=int, default=6,
                    help='costmap: places the jumping box visits in turn')
    ap.add_argument('--costmap-box', type=float, default=0.5,
                    help='costmap: side of the moving box [m]')
    ap.add_argument('--costmap-repair', nargs='+', default=['on', 'off'],
                    choices=['on', 'off', 'static'],
                    help='costmap: repair_updates of the node, one run each, in this order '
                    '(static: on, and the box does not move: the cost of all but the '
                    'repairs)')
    ap.add_argument('--costmap-rounds', type=int, default=1,
                    help='costmap: runs of each --costmap-repair mode (with --baseline: of '
                    'each node, the two in turn)')
    ap.add_argument('--delivery-size', type=int, default=800,
                    help='delivery: warehouse side [cells of 0.05 m]')
    ap.add_argument('--delivery-rate', type=float, default=2.0,
                    help='delivery: path_request/s (whole answers)')
    ap.add_argument('--delivery-seconds', type=float, default=30.0,
                    help='delivery: seconds of requests per phase')
    ap.add_argument('--delivery-deadline', type=float, default=10.0,
                    help='delivery: seconds within which an answer counts as whole')
    ap.add_argument('--baseline', default=None, metavar='COMMIT',
                    help='delivery, costmap: also run the node of this commit, in the same '
                    'run (costmap: the two nodes in turn)')
    ap.add_argument('--json', default=None, metavar='FILE',
                    help='delivery: also save the table (the answers section of the suite '
                         'renders docs/figures/delivery.json)')
    ap.add_argument('--kind', default='get_plan', choices=['get_plan', 'path_request'])
    ap.add_argument('--rate', type=float, default=50.0, help='load requests/s, both clients')
    ap.add_argument('--duration', type=float, default=60.0, help='load duration [s]')
    ap.add_argument('--sample-every', type=float, default=5.0, help='RSS sampling period [s]')
    args = ap.parse_args(argv)
    parts = args.parts or list(PARTS)
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        ap.error(f'unknown parts {unknown}: choose from {", ".join(PARTS)}')
    print(f'machine: {machine()}')
    claim = claim_domain_id()
    work = Path(tempfile.mkdtemp(prefix='cellmap_planner-bench-node.'))
    print(f'ROS domain {claim.domain_id}, work folder {work}')
    try:
        for part in PARTS:
            if part in parts:
                globals()[f'bench_{part}'](args, claim.domain_id, work)
                # Other processes on the machine take CPU from the node: say how busy it was.
                print('  load average (1, 5, 15 min) after this part: '
                      + ', '.join(f'{v:.2f}' for v in os.getloadavg()), flush=True)
    finally:
        claim.release()
    return 0


if __name__ == '__main__':
    sys.exit(main())
