"""
Drive a planner node on loopback DDS: the harness of the ROS tests and of ``bench/bench_node.py``.

It serves ``test/ros/`` and the node benchmark alike (so that ``bench/``
imports nothing from ``test/``), from the checkout's ``tools/`` folder: it is
test and benchmark tooling, not part of the installed package.  Importing it
changes nothing (no environment variable, no global): :class:`GraphClient`
puts this process's DDS on loopback (:func:`use_loopback`) before it starts
rclpy, and the answer checks re-walk routes with the walker their caller
passes (``walk``), code that shares nothing with the planner (the tests'
reference, the benchmark's own).

* :func:`claim_domain_id` picks a ROS domain id in 1..100 that no other run
  holds (the lock files of ``run_tests.sh``), one per test module;
* :class:`PlannerProcess` starts the INSTALLED ``planner_node`` console
  script (or ``python -m cellmap_planner.ros.node`` when the package is
  not installed in this Python) as a child process with its own parameters
  file, SIGINT reset to the default handler, output to a log file and an
  environment on loopback DDS; :meth:`PlannerProcess.stop` sends SIGINT, then
  SIGTERM, then SIGKILL;
* :class:`GraphClient` is the test side: a node in its own rclpy context
  (destroyed with the context after each test, so that no latched message
  outlives its test), publishers for the node's inputs, subscriptions that
  record its outputs, and waiting helpers that spin until a condition holds
  or a timeout expires (no fixed sleeps);
* :func:`process_resources`: threads, RSS and CPU time of a process;
* reliability drivers shared by ``test_node_reliability.py`` (CI sizes) and
  ``bench/bench_node.py`` (full sizes): :class:`World` and
  :func:`check_answer` (answers re-walked against the library),
  :func:`hostile_messages` and :func:`run_fuzz` (malformed input in bursts),
  :func:`run_storm` and :class:`StaleAnswerCheck` (goal storms, answers from
  superseded databases).

Every process here runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a
claimed ``ROS_DOMAIN_ID`` and ``ROS_LOG_DIR`` in a temporary folder.

``walk(free, costs, goals, route, start=start)`` (the ``walk`` argument of
:func:`check_answer`, :func:`run_fuzz` and :func:`run_storm`) re-adds the
objectives of ``route`` (int (L, 2) cells) and returns them as a tuple of
int, or raises on an invalid route.
"""

import array
import collections
from dataclasses import dataclass, field
import itertools
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import time

import cellmap_planner
from cellmap_planner.answer import (decode_front, front_answer, front_exact_counts, markers_tag,
                                    parse_database_tag, parse_inputs, saturating_float)
from cellmap_planner.database import build_database, database_fingerprint
from cellmap_planner.geometry import GridGeometry
from cellmap_planner.grid_values import occupancy_to_free
from cellmap_planner.io.demo_world import smooth_terrain
from cellmap_planner.ros import loopback
from cellmap_planner.ros.loopback import claim_domain_id, DomainClaim
from cellmap_planner.selection import select_route
import numpy as np
import yaml

__all__ = [
    'Answer', 'DomainClaim', 'FuzzResult', 'GraphClient', 'Hostile', 'LibraryDatabases',
    'PlannerProcess', 'Resources', 'SOURCE_ROOT', 'SentRequest', 'StaleAnswerCheck',
    'StormResult', 'TIMEOUT', 'World', 'blocked_imports_dir', 'check_answer',
    'claim_domain_id', 'hostile_messages', 'max_generation', 'planner_command',
    'process_resources', 'publish_world', 'ros_env', 'run_fuzz', 'run_storm',
    'terrain_world', 'use_loopback',
]

#: The folder that holds the ``cellmap_planner`` this process imported (the checkout, or
#: site-packages): a node started as a module runs the same sources as this process.
SOURCE_ROOT = Path(cellmap_planner.__file__).resolve().parents[1]
NODE_NAME = 'cellmap_planner'

#: Default timeout of the waiting helpers [s]: generous, for a loaded 2-core machine.
TIMEOUT = 30.0

_log_dirs = []


def _log_dir():
    """Return this process's ROS log folder: ``ROS_LOG_DIR``, else a temporary one (made once)."""
    if os.environ.get('ROS_LOG_DIR'):
        return os.environ['ROS_LOG_DIR']
    if not _log_dirs:
        _log_dirs.append(tempfile.mkdtemp(prefix='cellmap_planner-test-ros-log.'))
    return _log_dirs[0]


def use_loopback(environ=None):
    """
    Put this process's DDS on loopback; call it before the process's first ``rclpy.init``.

    rcl reads the environment (``environ``, default :data:`os.environ`) at
    that init: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, no static peers
    nor ``ROS_LOCALHOST_ONLY``, and ``ROS_LOG_DIR`` (kept when set, else a
    temporary folder).  :class:`GraphClient` calls it; the scripts' runner
    (``tools/run.py``) has set the same already.
    """
    environ = os.environ if environ is None else environ
    environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    environ.pop('ROS_STATIC_PEERS', None)
    environ.pop('ROS_LOCALHOST_ONLY', None)
    if not environ.get('ROS_LOG_DIR'):
        environ['ROS_LOG_DIR'] = _log_dir()


# --------------------------------------------------------------------------- domain ids

def ros_env(domain_id, log_dir=None, extra=None):
    """Return an environment for a child ROS process: loopback DDS, its domain, its log dir."""
    return loopback.ros_env(domain_id, log_dir or _log_dir(), extra)


# --------------------------------------------------------------------------- the node process

def planner_command():
    """
    Return ``(argv, how)`` to start the planner node with this Python's installation.

    The installed console script (``pip install .`` puts it in the venv's
    ``bin``, colcon under ``lib/cellmap_planner``) when there is one, else
    ``python -m cellmap_planner.ros.node`` with this process's
    ``cellmap_planner`` (:data:`SOURCE_ROOT`; also when
    ``CELLMAP_PLANNER_FROM_SOURCE=1``, to run edited sources, imported
    from the checkout, in a venv that holds an older installation).
    """
    if os.environ.get('CELLMAP_PLANNER_FROM_SOURCE') == '1':
        return [sys.executable, '-m', 'cellmap_planner.ros.node'], 'module'
    prefix = Path(sys.executable).parent
    for candidate in (prefix / 'planner_node', prefix.parent / 'lib' / NODE_NAME / 'planner_node'):
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return [str(candidate)], 'installed'
    return [sys.executable, '-m', 'cellmap_planner.ros.node'], 'module'


def _prepend(entry, path_list):
    """Return ``entry`` + the ``os.pathsep`` list ``path_list`` without duplicates."""
    rest = [p for p in path_list.split(os.pathsep) if p and p != entry]
    return os.pathsep.join([entry] + rest)


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class PlannerProcess:
    """
    The planner node as a child process.

    ``parameters`` go into a parameters file keyed ``cellmap_planner:
    ros__parameters:`` (``/**:`` in a ``namespace``); ``params_files`` are
    passed before it (so ``parameters`` override them).  ``namespace``
    (``'/robot1'``) remaps the node's namespace (``-r __ns:=``).
    """

    def __init__(self, domain_id, workdir, parameters=None, params_files=(), name='planner',
                 env=None, namespace=''):
        self.domain_id = domain_id
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.log_path = self.workdir / f'{name}.log'
        argv, self.how = planner_command()
        args = ['--ros-args']
        for f in params_files:
            args += ['--params-file', str(f)]
        if parameters:
            own = self.workdir / f'{name}-params.yaml'
            key = '/**' if namespace else NODE_NAME
            own.write_text(yaml.safe_dump({key: {'ros__parameters': dict(parameters)}}))
            args += ['--params-file', str(own)]
        if namespace:
            args += ['-r', f'__ns:={namespace}']
        self.argv = argv + args
        extra = {}
        env = dict(env or {})
        path = os.environ.get('PYTHONPATH', '')
        if self.how == 'module':
            path = _prepend(str(SOURCE_ROOT), path)
        else:
            # pip puts the package's share/ (config, demo world) under sys.prefix.
            extra['AMENT_PREFIX_PATH'] = _prepend(sys.prefix,
                                                  os.environ.get('AMENT_PREFIX_PATH', ''))
        if 'PYTHONPATH' in env:         # entries of the test's own go first
            path = os.pathsep.join(p for p in (env.pop('PYTHONPATH'), path) if p)
        if path:
            extra['PYTHONPATH'] = path
        extra.update(env)
        self._env = ros_env(domain_id, self.workdir / 'ros_log', extra)
        self.proc = None

    def start(self):
        """Start the process (output to :attr:`log_path`)."""
        with open(self.log_path, 'wb') as log:
            self.proc = subprocess.Popen(self.argv, stdin=subprocess.DEVNULL, stdout=log,
                                         stderr=subprocess.STDOUT, env=self._env,
                                         cwd=str(self.workdir), preexec_fn=_default_sigint)
        return self

    def alive(self):
        """Return True while the process runs."""
        return self.proc is not None and self.proc.poll() is None

    def resources(self):
        """Return the node process's :class:`Resources` (threads, RSS) now."""
        return process_resources(self.proc.pid)

    def log(self):
        """Return what the process wrote so far."""
        try:
            return self.log_path.read_text(errors='replace')
        except OSError:
            return ''

    def interrupt(self, sig=signal.SIGINT, timeout=10.0):
        """
        Send ``sig`` once and wait up to ``timeout`` seconds; return ``(exit code, seconds)``.

        The code is None (and the process still runs) when it did not exit in time.
        """
        t0 = time.monotonic()
        self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            pass
        return self.proc.poll(), time.monotonic() - t0

    def stop(self, timeout=10.0):
        """Stop the process: SIGINT, then SIGTERM, then SIGKILL; return its exit code."""
        if self.proc is None:
            return None
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 5.0),
                          (signal.SIGKILL, 5.0)):
            if self.proc.poll() is not None:
                break
            self.proc.send_signal(sig)
            try:
                self.proc.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        return self.proc.poll()


def blocked_imports_dir(folder, names=('numba', 'PIL', 'matplotlib')):
    """
    Write packages ``names`` into ``folder`` that refuse to be imported; return ``folder``.

    First on a child's ``PYTHONPATH``, they hide the real packages: the child
    runs as if only the ROS card's dependencies (rclpy, common_interfaces,
    numpy) were installed.
    """
    folder = Path(folder)
    for name in names:
        package = folder / name
        package.mkdir(parents=True, exist_ok=True)
        (package / '__init__.py').write_text(
            f'raise ModuleNotFoundError({f"No module named {name!r} (blocked by the test)"!r},'
            f' name={name!r})\n')
    return folder


@dataclass(frozen=True)
class Resources:
    """What a process holds: threads, resident memory and its high-water mark [bytes], CPU [s]."""

    threads: int
    rss: int
    cpu: float = 0.0
    peak: int = 0

    def __str__(self):
        return f'{self.threads} threads, RSS {self.rss / 2 ** 20:.1f} MiB'


def process_resources(pid):
    """Return :class:`Resources` of process ``pid`` (from ``/proc/<pid>/status``)."""
    values = {}
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            key, _, rest = line.partition(':')
            values[key] = rest.split()
    with open(f'/proc/{pid}/stat') as f:
        # utime and stime: fields 14 and 15, counted after the command name in parentheses.
        fields = f.read().rsplit(')', 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    if 'VmRSS' not in values:
        raise ProcessLookupError(f'process {pid} has exited')   # a zombie: no memory left
    return Resources(int(values['Threads'][0]), int(values['VmRSS'][0]) * 1024, cpu,
                     int(values['VmHWM'][0]) * 1024)


# --------------------------------------------------------------------------- the test side

@dataclass
class Answer:
    """What the node published for one request."""

    stamp: tuple
    columns: list
    table: np.ndarray
    paths: list
    markers: object
    coverage: object
    #: time.monotonic() when its markers arrived, and their place in the arrival order.
    received: float = None
    order: int = None
    #: The pareto_front message (when it was waited for).
    front: object = None

    @property
    def tag(self):
        """Return ``(fingerprint, generation)`` of the database that answered, or None."""
        return parse_database_tag(markers_tag(self.markers))

    @property
    def inputs(self):
        """Return ``{input name: Stamp}`` of what the answer was computed from ({} if none)."""
        return parse_inputs(markers_tag(self.markers))

    @property
    def exact_counts(self):
        """Return the exact path counts of the front (None without the front)."""
        return front_exact_counts(self.front) if self.front is not None else None

    @property
    def routes(self):
        """Return the number of routes of the answer."""
        return len(self.paths)


def _status_values(status):
    return {kv.key: kv.value for kv in status.values}


class GraphClient:
    """
    A test node in a context of its own, talking to the planner node.

    Use as a context manager, or call :meth:`close`: it destroys the node,
    the executor and the context.  ``namespace``: the planner's (its topics
    and services are looked up there).
    """

    _stamps = itertools.count(1000)

    def __init__(self, domain_id, name='planner_test_client', raw_answers=False,
                 namespace=''):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray, PoseStamped
        from nav_msgs.msg import OccupancyGrid, Path as PathMsg
        from nav_msgs.srv import GetPlan
        from std_msgs.msg import Float64MultiArray
        from visualization_msgs.msg import MarkerArray

        use_loopback()
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        # In the planner's namespace: its relative topic names are this node's too.
        self.namespace = namespace.rstrip('/')
        self.node = rclpy.create_node(name, namespace=namespace or None, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        paths_qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = {
            'map': self.node.create_publisher(OccupancyGrid, 'map', latched),
            'cost_map': self.node.create_publisher(OccupancyGrid, 'cost_map', latched),
            'goal_pose': self.node.create_publisher(PoseStamped, 'goal_pose', reliable),
            'goal_poses': self.node.create_publisher(PoseArray, 'goal_poses', reliable),
            'path_request': self.node.create_publisher(PoseStamped, 'path_request', reliable),
        }
        self.fronts, self.paths, self.markers, self.sets, self.statuses = [], [], [], [], []
        # time.monotonic() at the arrival of each entry of markers and of statuses.
        self.marker_times, self.status_times = [], []

        def on_markers(msg):
            self.markers.append(msg)
            self.marker_times.append(time.monotonic())

        def on_diagnostics(msg):
            self.statuses.extend(msg.status)
            self.status_times.extend([time.monotonic()] * len(msg.status))
        # raw_answers: paths and markers arrive as serialized bytes (no deserialization, for
        # load clients), and pareto_front / pareto_set are not subscribed.
        self.subs = [
            self.node.create_subscription(PathMsg, 'pareto_paths', self.paths.append,
                                          paths_qos, raw=raw_answers),
            self.node.create_subscription(MarkerArray, 'pareto_markers', on_markers, reliable,
                                          raw=raw_answers),
        ] + ([] if raw_answers else [
            self.node.create_subscription(Float64MultiArray, 'pareto_front', self.fronts.append,
                                          reliable),
            self.node.create_subscription(OccupancyGrid, 'pareto_set', self.sets.append,
                                          latched),
        ]) + [
            self.node.create_subscription(DiagnosticArray, 'diagnostics', on_diagnostics,
                                          reliable),
        ]
        self._answer_sinks = [(self.subs[0], self.paths.append), (self.subs[1], on_markers)]
        # Deeper than the default 10: with several clients, every client's reader gets
        # every response, and a busy client would lose its own among them.
        self.get_plan = self.node.create_client(GetPlan, 'get_plan', qos_profile=QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self._latched = latched
        self._msg = {'PoseStamped': PoseStamped, 'PoseArray': PoseArray,
                     'GetPlan': GetPlan}

    def drain(self):
        """
        Take every path and marker array waiting in the readers, without the executor.

        What rclpy's executor does for one message (``take_message``), repeated
        until the reader is empty: a load client receiving thousands of paths per
        second would otherwise spend most of its time rebuilding wait sets, one
        per message, and measure itself instead of the planner.
        """
        for sub, sink in self._answer_sinks:
            with sub.handle:
                while True:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                    if taken is None:
                        break
                    sink(taken[0])

    # -- life cycle -------------------------------------------------------------------

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Destroy the node, the executor and the context."""
        if self.node is None:
            return
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown(timeout_sec=1.0)
        self.context.try_shutdown()
        self.node = None

    # -- waiting ----------------------------------------------------------------------

    def spin_until(self, predicate, timeout=TIMEOUT, what='a condition', process=None):
        """
        Spin until ``predicate()`` is true; return its value.

        Raises AssertionError after ``timeout`` seconds, or as soon as the
        planner ``process`` (if given) has exited.
        """
        deadline = time.monotonic() + timeout
        while True:
            value = predicate()
            if value:
                return value
            if process is not None and not process.alive():
                raise AssertionError(f'the planner node exited (code {process.proc.poll()}) '
                                     f'while waiting for {what}; its log:\n{process.log()}')
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for_planner(self, process=None, timeout=TIMEOUT):
        """
        Wait until the planner node's topics and service are matched with ours.

        The latched grids (map, cost_map) need not be: they reach the node when it
        matches them, and a node with ``cost_source: occupancy`` has no cost_map.
        """
        volatile = ('goal_pose', 'goal_poses', 'path_request')

        def matched():
            return (all(self.pub[t].get_subscription_count() > 0 for t in volatile)
                    and all(s.get_publisher_count() > 0 for s in self.subs)
                    and self.get_plan.service_is_ready())
        self.spin_until(matched, timeout, 'the planner node to match our topics', process)

    def spin_for(self, seconds):
        """Spin for ``seconds``, handling whatever arrives."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.05, deadline - time.monotonic())))

    def status_mark(self):
        """Return a mark: the statuses received so far (for :meth:`wait_for_status`)."""
        return len(self.statuses)

    def last_values(self):
        """Return the key/values of the latest status received (``{}`` before any)."""
        return _status_values(self.statuses[-1]) if self.statuses else {}

    def failures(self, mark=0):
        """Return ``[(event, error_type)]`` of the failure statuses received after ``mark``."""
        out = []
        for status in self.statuses[mark:]:
            values = _status_values(status)
            if 'error_type' in values:
                out.append((values.get('event'), values['error_type']))
        return out

    def wait_for_status(self, predicate, mark=0, timeout=TIMEOUT, what='a status',
                        process=None):
        """Return ``(status, values)`` of the first status after ``mark`` that satisfies it."""
        def find():
            for status in self.statuses[mark:]:
                values = _status_values(status)
                if predicate(status, values):
                    return status, values
            return None
        return self.spin_until(find, timeout, what, process)

    def wait_map(self, geometry, mark=0, timeout=TIMEOUT, process=None):
        """Wait for the node to report that it took a map of ``geometry`` (a GridGeometry)."""
        text = geometry.describe()
        return self.wait_for_status(lambda s, v: v.get('map') == text, mark, timeout,
                                    f'the node to take the map {text}', process)

    def wait_ready(self, fingerprint, mark=0, timeout=TIMEOUT, process=None):
        """Wait for the node to report a ready database with this fingerprint."""
        return self.wait_for_status(
            lambda s, v: v.get('state') == 'ready' and v.get('fingerprint') == fingerprint,
            mark, timeout, f'a ready database with fingerprint {fingerprint[:12]}...', process)

    def wait_for_error(self, error_type, mark, timeout=TIMEOUT, process=None):
        """Wait for a failure status of ``error_type`` (a class name) after ``mark``."""
        from diagnostic_msgs.msg import DiagnosticStatus
        return self.wait_for_status(
            lambda s, v: s.level in (DiagnosticStatus.WARN, DiagnosticStatus.ERROR)
            and v.get('error_type') == error_type, mark, timeout,
            f'a diagnostics status reporting {error_type}', process)

    # -- publishing -------------------------------------------------------------------

    def grid_publisher(self, topic, process=None):
        """Return a latched OccupancyGrid publisher on ``topic``, once the node subscribed."""
        from nav_msgs.msg import OccupancyGrid
        pub = self.node.create_publisher(OccupancyGrid, topic, self._latched)
        self.spin_until(lambda: pub.get_subscription_count() > 0, what=f'a subscriber of {topic}',
                        process=process)
        return pub

    def publish_grid(self, topic, grid_msg):
        """Publish an OccupancyGrid on ``map`` or ``cost_map``."""
        self.pub[topic].publish(grid_msg)

    def pose(self, x, y, frame_id='map', stamp=None):
        """Return a PoseStamped at ``(x, y)``."""
        msg = self._msg['PoseStamped']()
        msg.header.frame_id = frame_id
        if stamp is not None:
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        return msg

    def publish_goal(self, x, y, frame_id='map'):
        """Publish a goal on goal_pose."""
        self.pub['goal_pose'].publish(self.pose(x, y, frame_id))

    def publish_goals(self, points, frame_id='map'):
        """Publish a goal set on goal_poses."""
        msg = self._msg['PoseArray']()
        msg.header.frame_id = frame_id
        for x, y in points:
            msg.poses.append(self.pose(x, y).pose)
        self.pub['goal_poses'].publish(msg)

    def next_stamp(self):
        """Return a request stamp ``(sec, nanosec)`` no other request of this run uses."""
        return (next(self._stamps), 0)

    def send_request(self, x, y, frame_id='map'):
        """Publish a start on path_request; return ``(stamp, fronts mark)``."""
        stamp = self.next_stamp()
        mark = len(self.fronts)
        self.pub['path_request'].publish(self.pose(x, y, frame_id, stamp))
        return stamp, mark

    def wait_answer(self, stamp, mark, timeout=TIMEOUT, process=None):
        """
        Wait for the whole answer to the request with ``stamp`` and return an :class:`Answer`.

        The answer is complete when the marker array with that stamp, one path
        per route it shows, its front (the first after ``mark`` that names
        this request, or the first after ``mark`` from a node that names
        none) and the pareto_set the front names (that stamp by default;
        unless the answer is empty) have arrived.  With ``mark=None`` (several
        requests in flight) neither the front nor the pareto_set is waited
        for; :attr:`Answer.table` is then None, and :attr:`Answer.coverage`
        None unless the grid came.
        """
        from visualization_msgs.msg import Marker

        def stamp_of(header):
            return (header.stamp.sec, header.stamp.nanosec)

        def front_of():
            if mark is None:
                return None, stamp
            for front in self.fronts[mark:]:
                said = front_answer(front)
                if said.request is None or tuple(said.request) == stamp:
                    return front, tuple(said.pareto_set or stamp)
            return None, stamp

        def complete():
            found = [i for i, m in enumerate(self.markers)
                     if m.markers and stamp_of(m.markers[0].header) == stamp]
            markers = [self.markers[i] for i in found]
            front, set_stamp = front_of()
            if not markers or (mark is not None and front is None):
                return None
            n = sum(1 for m in markers[0].markers
                    if m.type == Marker.LINE_STRIP and m.action == Marker.ADD)
            paths = [p for p in self.paths if stamp_of(p.header) == stamp]
            sets = [g for g in self.sets if stamp_of(g.header) == set_stamp]
            # pareto_set is latched with depth 1: with several requests in flight only the
            # last answer's grid is sure to arrive.
            if len(paths) < n or (n and mark is not None and not sets):
                return None
            columns, table = decode_front(front) if mark is not None else (None, None)
            coverage = None
            if sets:
                grid = sets[-1]
                coverage = np.asarray(grid.data, dtype=np.int8).reshape(
                    grid.info.height, grid.info.width) == 100
            return Answer(stamp, columns, table, paths, markers[0], coverage,
                          self.marker_times[found[0]], found[0], front)

        return self.spin_until(complete, timeout, f'the answer to the request {stamp}', process)

    def request(self, x, y, frame_id='map', timeout=TIMEOUT, process=None):
        """Send a request and return its :class:`Answer`."""
        stamp, mark = self.send_request(x, y, frame_id)
        return self.wait_answer(stamp, mark, timeout, process)

    def call_get_plan(self, start, goal, frame_id='map', timeout=TIMEOUT, process=None):
        """Call get_plan from ``start`` to ``goal`` (``(x, y)`` each); return the response."""
        request = self._msg['GetPlan'].Request()
        request.start = self.pose(*start, frame_id=frame_id, stamp=self.next_stamp())
        request.goal = self.pose(*goal, frame_id=frame_id)
        future = self.get_plan.call_async(request)
        self.spin_until(future.done, timeout, 'the get_plan response', process)
        return future.result()

    # -- lifecycle --------------------------------------------------------------------

    def lifecycle_state(self, timeout=TIMEOUT, process=None):
        """Return the label of the planner node's lifecycle state (``get_state``)."""
        from lifecycle_msgs.srv import GetState
        response = self._parameter_call(GetState, 'get_state', GetState.Request(), timeout,
                                        process)
        return response.current_state.label

    def change_state(self, transition, timeout=TIMEOUT, process=None):
        """Ask the planner node for a lifecycle transition by label; return its success."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState
        request = ChangeState.Request(transition=Transition(label=transition))
        return self._parameter_call(ChangeState, 'change_state', request, timeout,
                                    process).success

    # -- parameters -------------------------------------------------------------------

    def _parameter_call(self, srv_type, service, request, timeout, process):
        client = self.node.create_client(srv_type, f'{self.namespace}/{NODE_NAME}/{service}')
        try:
            self.spin_until(client.service_is_ready, timeout, f'the {service} service', process)
            future = client.call_async(request)
            self.spin_until(future.done, timeout, f'the {service} response', process)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def list_parameters(self, timeout=TIMEOUT, process=None):
        """Return the names of the planner node's parameters."""
        from rcl_interfaces.srv import ListParameters
        response = self._parameter_call(ListParameters, 'list_parameters',
                                        ListParameters.Request(), timeout, process)
        return list(response.result.names)

    def get_parameters(self, names, timeout=TIMEOUT, process=None):
        """Return ``{name: value}`` of the planner node's parameters (unset -> None)."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        response = self._parameter_call(GetParameters, 'get_parameters',
                                        GetParameters.Request(names=list(names)), timeout,
                                        process)
        values = [parameter_value_to_python(v) for v in response.values]
        return {n: list(v) if isinstance(v, (list, tuple)) else v
                for n, v in zip(names, values)}


# --------------------------------------------------------------------------- worlds and checks

@dataclass(frozen=True, eq=False)
class World:
    """A test map: occupancy (0/100, int8 (H, W)), one cost layer 0..100, its placement."""

    occupancy: np.ndarray
    cost: np.ndarray
    resolution: float
    origin: tuple
    frame_id: str = 'map'

    @property
    def geometry(self):
        h, w = self.occupancy.shape
        return GridGeometry(w, h, self.resolution, self.origin[0], self.origin[1], 0.0,
                            self.frame_id)

    def free(self, occupied_threshold=65):
        return occupancy_to_free(self.occupancy, occupied_threshold)

    def centre(self, cell):
        return self.geometry.cell_centre(*cell)

    def map_msg(self):
        from cellmap_planner.ros.convert import encode_grid
        return encode_grid(self.occupancy, self.geometry)

    def cost_msg(self, geometry=None):
        from cellmap_planner.ros.convert import encode_grid
        return encode_grid(self.cost, geometry or self.geometry)

    def database(self, goals, occupied_threshold=65):
        return build_database(self.free(occupied_threshold), self.cost, goals)

    def fingerprint(self, goals, occupied_threshold=65):
        return database_fingerprint(self.free(occupied_threshold), self.cost, goals)

    def free_cells(self):
        return [(int(r), int(c)) for r, c in zip(*np.nonzero(self.free()))]

    def obstacles(self):
        return [(int(r), int(c)) for r, c in zip(*np.nonzero(~self.free()))]


def terrain_world(n, seed, obstacle_p=0.1, resolution=0.1, origin=(0.0, 0.0)):
    """Return an ``n x n`` world: smooth terrain costs, random obstacles, its own origin."""
    rng = np.random.default_rng(seed)
    occupancy = np.where(rng.random((n, n)) < obstacle_p, 100, 0).astype(np.int8)
    return World(occupancy, smooth_terrain((n, n), seed=seed), resolution, origin)


def publish_world(client, process, world, goal, fingerprint=None, goal_poses=False):
    """
    Publish map, cost grid and goal; wait for the ready database; return its status values.

    ``goal`` is one cell (a ``goal_pose``), or with ``goal_poses`` a list of
    cells (one ``goal_poses`` PoseArray).  The goal goes out once the node
    has taken the map (a goal checked against a previous map could be
    refused).  ``fingerprint`` is the database's (other step lengths,
    epsilon); None: the exact one of ``world`` and the goals with the
    default steps.
    """
    goals = [tuple(g) for g in goal] if goal_poses else [goal]
    mark = client.status_mark()
    client.publish_grid('map', world.map_msg())
    client.publish_grid('cost_map', world.cost_msg())
    client.wait_map(world.geometry, mark, process=process)
    if goal_poses:
        client.publish_goals([world.centre(g) for g in goals], frame_id=world.frame_id)
    else:
        client.publish_goal(*world.centre(goal), frame_id=world.frame_id)
    return client.wait_ready(fingerprint or world.fingerprint(goals), mark,
                             process=process)[1]


def check_answer(world, goals, start, answer, db=None, *, walk):
    """
    Check an answer against the library database ``db`` of ``goals`` (built if None).

    Every path is turned back into cells and re-walked by ``walk`` (see the
    module's docstring): the walked vectors must be ``db.query(start)``'s
    front, in order; the table (when it came) holds the same front and the
    exact path counts; the coverage (when it came) is the query's; the
    markers name ``db``.
    """
    from cellmap_planner.ros.convert import path_to_cells

    db = db or world.database(goals)
    expected = db.query(start)
    g = world.geometry
    cells = [path_to_cells(p, g) for p in answer.paths]
    walked = [walk(world.free(), world.cost, goals, c, start=start) for c in cells]
    assert walked == [tuple(int(v) for v in row) for row in expected.front], \
        f'answer {answer.stamp} from {start}: walked {walked[:3]}..., expected ' \
        f'{expected.front[:3].tolist()}...'
    for path, route in zip(answer.paths, cells):
        assert path.header.frame_id == world.frame_id
        assert (path.header.stamp.sec, path.header.stamp.nanosec) == answer.stamp
        assert tuple(route[0]) == start and tuple(route[-1]) in set(goals)
    if answer.table is not None:
        assert answer.columns == ['length_m'] + [f'cost_{k + 1}' for k in range(
            expected.front.shape[1] - 1)] + ['path_count']
        assert np.allclose(answer.table[:, 0], expected.front[:, 0] / 10 * world.resolution)
        assert answer.table[:, 1].tolist() == expected.front[:, 1].tolist()
        assert answer.table[:, -1].tolist() == [saturating_float(c) for c in expected.counts]
        assert answer.exact_counts == list(expected.counts)
    if answer.coverage is not None:
        assert np.array_equal(answer.coverage, expected.coverage)
    tag = answer.tag
    assert tag is not None and tag[0] == db.fingerprint, \
        f'answer {answer.stamp} names database {tag}, expected {db.fingerprint[:12]}...'


class LibraryDatabases:
    """The library's databases of one world, built once per goal set on demand."""

    def __init__(self, world):
        self.world = world
        self._dbs = {}

    def __call__(self, goals):
        key = tuple(sorted(tuple(g) for g in goals))
        if key not in self._dbs:
            self._dbs[key] = self.world.database(list(key))
        return self._dbs[key]


# --------------------------------------------------------------------------- hostile input

@dataclass(frozen=True)
class Hostile:
    """One malformed message: where it goes and what the node must report."""

    case: str
    topic: str          # map, cost_map, goal_pose, goal_poses, path_request or get_plan
    message: object     # the message; for get_plan, the GetPlan request
    event: str          # the 'event' the diagnostics status must name
    error_type: str     # the error class name it must report


_NASTY_FLOATS = (float('nan'), float('inf'), float('-inf'))


def _bad_grid(msg, rng, name):
    """Spoil a valid OccupancyGrid message ``msg`` in one random way; return (case, error)."""
    n = len(msg.data)
    kind = rng.integers(10)
    if kind == 0:
        msg.data = msg.data[:int(rng.integers(0, n))]
        return f'{name}_data_short', 'InvalidGrid'
    if kind == 1:
        msg.data = list(msg.data) + [0] * int(rng.integers(1, 50))
        return f'{name}_data_long', 'InvalidGrid'
    if kind == 2:
        if rng.random() < 0.5:
            msg.info.width = 0
        else:
            msg.info.height = 0
        msg.data = []
        return f'{name}_empty', 'InvalidGrid'
    if kind == 3:
        huge = int(rng.choice([2 ** 32 - 1, 70000, 5000]))
        msg.info.width, msg.info.height = huge, huge
        msg.data = [0] * int(rng.integers(0, 20))
        return f'{name}_above_max_cells', 'GridTooLarge'
    if kind == 4:
        msg.info.resolution = float(rng.choice([0.0, -0.5, *_NASTY_FLOATS]))
        return f'{name}_resolution', 'InvalidGrid'
    if kind == 5:
        setattr(msg.info.origin.position, str(rng.choice(['x', 'y', 'z'])),
                float(rng.choice(_NASTY_FLOATS)))
        return f'{name}_origin', 'InvalidGrid'
    if kind == 6:
        q = msg.info.origin.orientation
        q.x, q.y, q.z, q.w = [(float('nan'), 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0),
                              (0.0, 0.0, 0.0, 2.0), (0.7071068, 0.0, 0.0, 0.7071068),
                              (0.0, float('inf'), 0.0, 1.0)][int(rng.integers(5))]
        return f'{name}_orientation', 'InvalidGrid'
    if kind == 7:
        data = np.asarray(msg.data, dtype=np.int8).copy()
        bad = int(rng.choice([-128, -2, 101, 127]))
        data[int(rng.integers(n))] = bad
        msg.data = data.tolist()
        return f'{name}_values', 'InvalidGrid'
    if kind == 8:
        # width x height agrees with the data, and exceeds max_cells: refused by size.
        msg.info.width, msg.info.height = 2, 60000
        msg.data = array.array('b', bytes(120000))
        return f'{name}_above_max_cells_full_data', 'GridTooLarge'
    msg.data = list(msg.data)[:-1] + [0, 0]
    return f'{name}_data_off_by_one', 'InvalidGrid'


def hostile_messages(world, goal, rng, unreachable=None):
    """
    Yield an endless random stream of :class:`Hostile` messages for a node serving ``world``.

    ``goal``: the node's goal cell (get_plan calls that must fail use it);
    ``unreachable``: a free cell with no path to the goal (for NoValidPath).
    The node must run with ``max_cells`` below 120000 and above the world's cells.
    """
    from geometry_msgs.msg import Pose, PoseArray, PoseStamped
    from nav_msgs.srv import GetPlan

    g = world.geometry
    obstacles = world.obstacles()
    free = world.free_cells()

    def pose(x, y, frame=None):
        msg = PoseStamped()
        msg.header.frame_id = world.frame_id if frame is None else frame
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        return msg

    def outside():
        # A point just off the grid, or astronomically far (overflows (x - x0) / res).
        if rng.random() < 0.3:
            return float(rng.choice([1e308, -1e308])), float(rng.choice([1e308, 0.0]))
        side = rng.integers(4)
        r, c = int(rng.integers(g.height)), int(rng.integers(g.width))
        r, c = [(-1 - r % 3, c), (g.height + r % 3, c), (r, -1 - c % 3),
                (r, g.width + c % 3)][side]
        return g.cell_centre(r, c)

    def cell_xy(cells):
        return g.cell_centre(*cells[int(rng.integers(len(cells)))])

    def not_finite():
        x, y = cell_xy(free)
        bad = float(rng.choice(_NASTY_FLOATS))
        return (bad, y) if rng.random() < 0.5 else (x, bad)

    def grid_case(topic):
        msg = world.map_msg() if topic == 'map' else world.cost_msg()
        case, error = _bad_grid(msg, rng, topic)
        return Hostile(case, topic, msg, topic, error)

    def cost_geometry():
        kind = int(rng.integers(4))
        w, h, res, ox, oy, frame = g.width, g.height, g.resolution, g.origin_x, g.origin_y, \
            g.frame_id
        if kind == 0:
            w += 1
        elif kind == 1:
            res *= 2.0
        elif kind == 2:
            ox += 0.5 * res
        else:
            frame = 'odom'
        from cellmap_planner.ros.convert import encode_grid
        msg = encode_grid(np.zeros((h, w), dtype=np.int8),
                          GridGeometry(w, h, res, ox, oy, 0.0, frame))
        return Hostile(f'cost_map_geometry_{kind}', 'cost_map', msg, 'cost_map', 'InvalidGrid')

    def goal_case():
        kind = int(rng.integers(5))
        if kind == 0:
            return Hostile('goal_not_finite', 'goal_pose', pose(*not_finite()), 'goal_pose',
                           'InvalidGoal')
        if kind == 1:
            return Hostile('goal_outside', 'goal_pose', pose(*outside()), 'goal_pose',
                           'GoalOutsideMap')
        if kind == 2:
            return Hostile('goal_on_obstacle', 'goal_pose', pose(*cell_xy(obstacles)),
                           'goal_pose', 'GoalOccupied')
        if kind == 3:
            return Hostile('goal_other_frame', 'goal_pose',
                           pose(*cell_xy(free), frame=str(rng.choice(['odom', 'base_link']))),
                           'goal_pose', 'FrameMismatch')
        msg = PoseArray()
        msg.header.frame_id = world.frame_id
        if rng.random() < 0.5:
            return Hostile('goal_poses_empty', 'goal_poses', msg, 'goal_poses', 'InvalidGoal')
        good, bad = Pose(), Pose()
        good.position.x, good.position.y = g.cell_centre(*goal)
        bad.position.x, bad.position.y = outside()
        msg.poses = [good, bad] if rng.random() < 0.5 else [bad, good]
        return Hostile('goal_poses_one_outside', 'goal_poses', msg, 'goal_poses',
                       'GoalOutsideMap')

    def start_case(topic):
        kind = int(rng.integers(5 if unreachable is None else 6))
        if kind == 0:
            msg, case, error = pose(*not_finite()), 'start_not_finite', 'InvalidStart'
        elif kind == 1:
            msg, case, error = pose(*outside()), 'start_outside', 'StartOutsideMap'
        elif kind == 2:
            msg, case, error = pose(*cell_xy(obstacles)), 'start_on_obstacle', 'StartOccupied'
        elif kind == 3:
            msg, case, error = pose(*cell_xy(free), frame='odom'), 'start_other_frame', \
                'FrameMismatch'
        elif kind == 4:
            msg, case, error = pose(*outside()), 'start_outside', 'StartOutsideMap'
        else:
            msg, case, error = pose(*g.cell_centre(*unreachable)), 'start_unreachable', \
                'NoValidPath'
        if topic == 'path_request':
            return Hostile(case, topic, msg, topic, error)
        request = GetPlan.Request()
        request.start = msg
        request.goal = pose(*g.cell_centre(*goal))
        if rng.random() < 0.3:
            # A bad goal: refused before the start is looked at.
            request.start = pose(*cell_xy(free))
            request.goal = pose(*cell_xy(obstacles))
            case, error = 'goal_on_obstacle', 'GoalOccupied'
        return Hostile(f'get_plan_{case}', topic, request, topic, error)

    makers = [lambda: grid_case('map'), lambda: grid_case('cost_map'), cost_geometry,
              goal_case, goal_case, lambda: start_case('path_request'),
              lambda: start_case('path_request'), lambda: start_case('get_plan')]
    while True:
        yield makers[int(rng.integers(len(makers)))]()


# --------------------------------------------------------------------------- the fuzz

#: A failure log line of the node: one per refused message.
FAILURE_LINE = re.compile(r'^\[(WARN|ERROR)\] \[[0-9.]+\] \[cellmap_planner\]: '
                          r'(map|cost_map|goal_pose|goal_poses|path_request|get_plan|'
                          r'initialpose): [A-Za-z]+: ', re.MULTILINE)


@dataclass
class FuzzResult:
    """What a fuzz run sent and what came back."""

    hostile: int = 0                    # malformed messages sent
    cases: collections.Counter = field(default_factory=collections.Counter)
    good_requests: int = 0              # good path_request messages sent
    good_answered: int = 0              # ... answered, and correct
    good_get_plans: int = 0             # good get_plan calls, answered and correct
    reported: int = 0                   # failures the node counted ('errors' in diagnostics)
    log_lines: int = 0                  # failure lines in the node's log
    bursts: int = 0
    seconds: float = 0.0
    before: Resources = None
    after: Resources = None


def _errors(client):
    return int(client.last_values().get('errors', -1))


def run_fuzz(client, process, world, goal, rng, hostile, burst=8, good_per_burst=2,
             unreachable=None, timeout=TIMEOUT, *, walk):
    """
    Send ``hostile`` malformed messages in random bursts, interleaved with good requests.

    The node must already serve ``world`` with ``goal``.  After each burst:
    the node's failure count grew by exactly the burst's hostile messages, the
    failure statuses received name exactly their (event, error type), every
    hostile request got an empty answer, every good request an answer that
    re-walks (``walk``) to the library's front and names the library's
    database.  Raises AssertionError on the first difference; returns a
    :class:`FuzzResult`.
    """
    from cellmap_planner.ros.convert import path_to_cells

    db = world.database([goal])
    starts = [c for c in world.free_cells() if c != goal and len(db.front(c))]
    stream = hostile_messages(world, goal, rng, unreachable)
    result = FuzzResult(before=process.resources())
    client.spin_until(lambda: _errors(client) >= 0, timeout, 'a status', process)
    expected = _errors(client)
    log_start = len(FAILURE_LINE.findall(process.log()))
    t0 = time.monotonic()
    while result.hostile < hostile:
        k = min(int(rng.integers(1, burst + 1)), hostile - result.hostile)
        items, latched = [], set()
        while len(items) < k:
            h = next(stream)
            if h.topic in ('map', 'cost_map'):
                # Latched topics keep one message: a second one could replace the first
                # before the node read it.
                if h.topic in latched:
                    continue
                latched.add(h.topic)
            items.append(('hostile', h))
        for _ in range(int(rng.integers(0, good_per_burst + 1))):
            items.append(('good', starts[int(rng.integers(len(starts)))]))
        if rng.random() < 0.2:
            items.append(('good_get_plan', starts[int(rng.integers(len(starts)))]))
        order = [items[i] for i in rng.permutation(len(items))]
        mark = client.status_mark()
        goods, empties, futures, plans = [], [], [], []
        for kind, item in order:
            if kind == 'good':
                goods.append((client.send_request(*world.centre(item))[0], item))
            elif kind == 'good_get_plan':
                request = client._msg['GetPlan'].Request()
                request.start = client.pose(*world.centre(item), stamp=client.next_stamp())
                request.goal = client.pose(*world.centre(goal))
                plans.append((client.get_plan.call_async(request), item))
            elif item.topic == 'get_plan':
                item.message.start.header.stamp.sec = client.next_stamp()[0]
                futures.append(client.get_plan.call_async(item.message))
            elif item.topic == 'path_request':
                stamp = client.next_stamp()
                item.message.header.stamp.sec, item.message.header.stamp.nanosec = stamp
                client.pub['path_request'].publish(item.message)
                empties.append(stamp)
            else:
                client.pub[item.topic].publish(item.message)
        sent = [item for kind, item in order if kind == 'hostile']
        expected += len(sent)
        result.hostile += len(sent)
        result.cases.update(h.case for h in sent)
        result.bursts += 1
        client.spin_until(
            lambda: _errors(client) >= expected and all(f.done() for f in futures)
            and all(f.done() for f, _ in plans), timeout,
            f'the node to report burst {result.bursts} ({len(sent)} messages)', process)
        assert _errors(client) == expected, \
            f'burst {result.bursts}: the node counted {_errors(client)} failures, ' \
            f'{expected} expected; sent {[h.case for h in sent]}'
        got = collections.Counter(client.failures(mark))
        want = collections.Counter((h.event, h.error_type) for h in sent)
        assert got == want, f'burst {result.bursts}: reported {dict(got)}, expected {dict(want)}'
        for f in futures:
            assert f.result().plan.poses == []
        for f, start in plans:
            route = path_to_cells(f.result().plan, world.geometry)
            front = db.front(start)
            assert walk(world.free(), world.cost, [goal], route, start=start) == \
                tuple(int(v) for v in front[select_route(front, 'knee')])
            result.good_get_plans += 1
        for stamp in empties:
            answer = client.wait_answer(stamp, None, timeout, process)
            assert answer.paths == [] and len(answer.markers.markers) == 1
        for stamp, start in goods:
            result.good_requests += 1
            check_answer(world, [goal], start, client.wait_answer(stamp, None, timeout, process),
                         db, walk=walk)
            result.good_answered += 1
    result.seconds = time.monotonic() - t0
    # Leave the good grids latched again (the node ignores them: nothing changed).
    client.publish_grid('map', world.map_msg())
    client.publish_grid('cost_map', world.cost_msg())
    status, values = client.wait_ready(db.fingerprint, client.status_mark(), timeout, process)
    result.reported = int(values['errors'])
    assert result.reported == expected, (result.reported, expected)
    deadline = time.monotonic() + timeout
    while True:
        result.log_lines = len(FAILURE_LINE.findall(process.log())) - log_start
        if result.log_lines >= result.hostile or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    result.after = process.resources()
    return result


# --------------------------------------------------------------------------- goal storms

@dataclass
class SentRequest:
    """A request of a storm: its stamp, start, when it was sent and what the node had said."""

    stamp: tuple
    start: tuple
    sent: float             # time.monotonic()
    min_generation: int     # the highest generation the node had reported before the send


def max_generation(client, upto=None):
    """Return the highest ``generation`` in the statuses received (the first ``upto``)."""
    best = -1
    for status in client.statuses[:upto]:
        for kv in status.values:
            if kv.key == 'generation':
                best = max(best, int(kv.value))
    return best


class StaleAnswerCheck:
    """
    Tell answers that may come from a superseded database.

    Every answer names its database (fingerprint, generation).  It is stale
    when:

    * its generation is lower than one the node had already reported before
      the request was sent (the node had moved on, it must answer from the
      newer inputs or not at all);
    * its generation is lower than that of an answer received before it
      (the node publishes answers only from its current generation, and
      generations only grow);
    * it names a database whose goal had not been published when the answer
      arrived, or a database of none of the goals published;
    * its generation is one the node reported ready with another fingerprint.

    ``goals`` is ``[(publish time, fingerprint)]`` in publication order.
    """

    def __init__(self, goals):
        self.first_published = {}
        for t, fp in goals:
            self.first_published.setdefault(fp, t)
        self.ready = {}             # generation -> fingerprint, from the node's statuses
        self.last_generation = -1

    def note_ready(self, generation, fingerprint):
        """Record that the node reported ``generation`` ready with ``fingerprint``."""
        self.ready[int(generation)] = fingerprint

    def problems(self, request, answer):
        """
        Return what is wrong with ``answer`` to ``request`` (an empty list when nothing).

        Answers must be passed in the order they arrived (``answer.order``).
        ``answer.tag`` None (an empty answer from no database) is not checked here.
        """
        tag = answer.tag
        if tag is None:
            return []
        fp, generation = tag
        out = []
        if fp not in self.first_published:
            out.append(f'{request.stamp}: answered from database {fp[:12]}..., of no goal sent')
        elif self.first_published[fp] > answer.received:
            out.append(f'{request.stamp}: answered from database {fp[:12]}... of a goal sent '
                       'after the answer arrived')
        if generation < request.min_generation:
            out.append(f'{request.stamp}: answered from generation {generation}, the node '
                       f'had reported generation {request.min_generation} before the request')
        if generation < self.last_generation:
            out.append(f'{request.stamp}: answered from generation {generation} after an '
                       f'answer from generation {self.last_generation}')
        if self.ready.get(generation, fp) != fp:
            out.append(f'{request.stamp}: generation {generation} was reported ready with '
                       f'{self.ready[generation][:12]}..., the answer names {fp[:12]}...')
        self.last_generation = max(self.last_generation, generation)
        return out


@dataclass
class StormResult:
    """What a goal storm sent and what came back."""

    goals: int = 0
    seconds: float = 0.0
    requests: int = 0
    answered: int = 0           # answers with routes, each checked against the library
    empty: int = 0              # empty answers (dropped from the full queue, no database)
    empty_reasons: collections.Counter = field(default_factory=collections.Counter)
    stale: list = field(default_factory=list)
    answers_by_goal: collections.Counter = field(default_factory=collections.Counter)
    final_generation: int = 0
    final_answers: int = 0
    builds: int = 0
    cancelled_builds: int = 0
    settle_seconds: float = 0.0     # from the last goal sent to its database ready
    before: Resources = None
    after: Resources = None


def run_storm(client, process, world, initial_goal, goals, starts, duration, request_rate, rng,
              library=None, timeout=TIMEOUT, final_requests=3, *, walk):
    """
    Change the goal ``len(goals)`` times in ``duration`` seconds while requests keep coming.

    The node must already serve ``world`` with ``initial_goal`` (not in ``goals``).
    Goals go out at random times (uniform over ``duration``), requests from
    random ``starts`` at ``request_rate`` per second.  Then the last goal's
    database must become ready, ``final_requests`` more requests must be
    answered from it, and every answer is checked: content against the
    library (``library``: a :class:`LibraryDatabases`; routes re-walked by
    ``walk``), staleness with
    :class:`StaleAnswerCheck`.  Thread count and RSS of the node are taken
    before and after.  Returns a :class:`StormResult`; stale answers are
    listed in ``stale`` (not raised), content errors raise AssertionError.
    """
    library = library or LibraryDatabases(world)
    fps = [world.fingerprint([g]) for g in goals]
    initial = world.fingerprint([initial_goal])
    assert len(set(fps + [initial])) == len(fps) + 1, 'the storm goals must be distinct'
    # A burst first: the executor's thread pool starts its threads on demand, and those
    # must not count as grown during the storm.
    burst = [client.send_request(*world.centre(starts[i % len(starts)]),
                                 frame_id=world.frame_id)[0] for i in range(10)]
    for stamp in burst:
        client.wait_answer(stamp, None, timeout, process)
    client.spin_for(0.5)
    result = StormResult(goals=len(goals), before=process.resources())
    goal_at = np.sort(rng.uniform(0.0, duration, len(goals)))
    request_at = np.arange(0.0, duration, 1.0 / request_rate) if request_rate > 0 else []
    events = sorted([(t, 'goal', i) for i, t in enumerate(goal_at)]
                    + [(t, 'request', None) for t in request_at], key=lambda e: e[0])
    published, sent = [(0.0, initial)], []
    t0 = time.monotonic()
    for t, kind, i in events:
        while time.monotonic() - t0 < t:
            client.executor.spin_once(timeout_sec=max(0.0, min(0.01, t - (time.monotonic()
                                                                          - t0))))
        if not process.alive():
            raise AssertionError(f'the planner node died during the storm:\n{process.log()}')
        if kind == 'goal':
            client.publish_goal(*world.centre(goals[i]), frame_id=world.frame_id)
            published.append((time.monotonic(), fps[i]))
        else:
            start = starts[int(rng.integers(len(starts)))]
            min_gen = max_generation(client)
            stamp, _ = client.send_request(*world.centre(start), frame_id=world.frame_id)
            sent.append(SentRequest(stamp, start, time.monotonic(), min_gen))
    result.seconds = time.monotonic() - t0
    status, values = client.wait_ready(fps[-1], 0, timeout, process)
    ready_at = client.status_times[next(i for i, s in enumerate(client.statuses) if s is status)]
    result.settle_seconds = ready_at - published[-1][0]
    result.final_generation = int(values['generation'])
    finals = []
    for _ in range(final_requests):
        start = starts[int(rng.integers(len(starts)))]
        min_gen = max_generation(client)
        stamp, _ = client.send_request(*world.centre(start), frame_id=world.frame_id)
        finals.append(SentRequest(stamp, start, time.monotonic(), min_gen))
    answers = [(req, client.wait_answer(req.stamp, None, timeout, process))
               for req in sent + finals]
    client.spin_for(0.5)    # late statuses
    check = StaleAnswerCheck(published)
    for status in client.statuses:
        v = _status_values(status)
        if v.get('state') == 'ready' and v.get('fingerprint'):
            check.note_ready(v['generation'], v['fingerprint'])
    goal_of = {fp: goals[i] for i, fp in enumerate(fps)}
    goal_of[initial] = initial_goal
    for req, answer in sorted(answers, key=lambda ra: ra[1].order):
        result.stale += check.problems(req, answer)
        result.requests += 1
        tag = answer.tag
        if not answer.paths:
            result.empty += 1
            result.empty_reasons['from a database' if tag else 'no database'] += 1
            if tag is not None and tag[0] in goal_of:
                # An empty answer from a database: that database has no path from there.
                assert len(library([goal_of[tag[0]]]).front(req.start)) == 0, \
                    f'{req.stamp}: empty answer from {tag}, the library has a front'
            continue
        goal = goal_of.get(tag[0]) if tag else None
        assert goal is not None, f'{req.stamp}: answer from an unknown database {tag}'
        check_answer(world, [goal], req.start, answer, library([goal]), walk=walk)
        result.answered += 1
        result.answers_by_goal[goal] += 1
    for req in finals:
        answer = next(a for r, a in answers if r is req)
        tag = answer.tag
        assert tag is not None and tag[0] == fps[-1] and tag[1] >= result.final_generation, \
            f'{req.stamp}: after the storm, answered from {tag}, not the last goal'
        result.final_answers += 1
    values = client.last_values()
    result.builds = int(values.get('builds', 0))
    result.cancelled_builds = int(values.get('cancelled_builds', 0))
    time.sleep(0.5)     # let the executor threads go idle before the count
    result.after = process.resources()
    return result
