"""
The ROS 2 node ``cellmap_planner``: a Pareto route database served over topics.

A thin layer over the core: the map, the cost grid(s) and the goal go into
:func:`cellmap_planner.build_database` (in a worker thread); each request's
start goes into :meth:`ParetoDatabase.query`; the answer goes out as
messages (:mod:`cellmap_planner.ros.convert`).

Interface (relative names, so namespaces and remapping work):

* subscriptions: ``map`` and ``cost_map`` (``nav_msgs/OccupancyGrid``,
  reliable + transient local, depth 1, as map_server publishes), one more
  grid per entry of ``extra_cost_topics``, ``goal_pose``
  (``geometry_msgs/PoseStamped``), ``goal_poses`` (``geometry_msgs/PoseArray``),
  ``path_request`` (``geometry_msgs/PoseStamped``) and, with
  ``answer_initialpose``, ``initialpose``
  (``geometry_msgs/PoseWithCovarianceStamped``);
* per answered request: ``pareto_front`` (``std_msgs/Float64MultiArray``),
  then one ``pareto_paths`` (``nav_msgs/Path``) per Pareto-optimal route,
  ``pareto_markers`` (``visualization_msgs/MarkerArray``, the whole answer at
  once) and ``pareto_set`` (``nav_msgs/OccupancyGrid``, latched);
* ``diagnostics`` (``diagnostic_msgs/DiagnosticArray``): on every change
  of state, on every failure and every ``diagnostics_period`` seconds;
* service ``get_plan`` (``nav_msgs/srv/GetPlan``): one route of the front,
  picked by ``selection``.

Behaviour:

* Every accepted change of the map, a cost grid or the goal starts a new
  generation; its database is built in a worker thread, and a newer change
  cancels a build in progress (the core's ``cancel`` callback).  An answer is
  published only while the database it was computed from is still the one
  of the current generation; requests that arrive during a build wait in a
  bounded queue (the oldest dropped, with a warning, when it is full).
* A bad message (malformed grid, pose in another frame, goal outside the map
  or on an obstacle, cost grid of another geometry...) is refused: one log
  line, an ERROR status on ``diagnostics``, an empty answer for a request,
  and nothing else changes.  A map always takes over: a cost grid of
  another geometry or a goal that is no longer valid in it is dropped (and
  reported), and the node waits for a new one.  A build that fails
  (``DatabaseTooLarge``) is reported and the node goes back to its last good
  inputs and database.
* An empty answer is a ``pareto_front`` with no rows, no ``pareto_paths``,
  a ``pareto_markers`` holding only a DELETEALL marker with the request's
  stamp, and an all-zero ``pareto_set``.
* Topic requests are answered by a thread of the node's own (the executor's
  callbacks only hand them over), and paths and markers go out as CDR bytes
  written by :func:`~cellmap_planner.ros.convert.serialize_path` and
  :func:`~cellmap_planner.ros.convert.serialize_markers`: building and
  converting message objects of thousands of poses would cost 20 times more.
* Every answer names the database it was computed from: the text of the
  DELETEALL marker that opens its ``pareto_markers`` is
  ``database <fingerprint> generation <n>``
  (:func:`~cellmap_planner.ros.convert.parse_database_tag`), empty when no
  database was involved.
* Start-up: the worker thread compiles the numba kernels
  (:func:`cellmap_planner.compiled.warmup`) before its first build; the
  callbacks run meanwhile (inputs are taken, requests wait in the queue).
  ``diagnostics`` reports ``kernel`` and ``warmup_seconds``.
* With ``database_cache_dir``, a finished build is saved there under its
  fingerprint (:mod:`cellmap_planner.db_cache`, bounded by
  ``database_cache_max_mb``) and a database whose file is there is loaded
  instead of built; a file that is stale, truncated or corrupted is
  reported, removed and rebuilt.  ``diagnostics`` reports
  ``database_source`` (build or cache), ``database_seconds`` and the
  cache's counters.
"""

import collections
from dataclasses import dataclass, replace
import faulthandler
import math
import sys
import threading
import time
import traceback

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Path
from nav_msgs.srv import GetPlan
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from .convert import (clear_markers, cost_layer, coverage_to_grid, database_tag,
                      decode_grid, DEFAULT_MAX_CELLS, diagnostic_array, front_to_array,
                      goal_cells, grid_from_array, pose_to_cell, route_to_path)
from .fast_cdr import serialize_markers, serialize_path
from ..conventions import occupancy_to_free
from ..database import build_database, database_fingerprint
from ..db_cache import DatabaseCache
from ..engine import compiled
from ..errors import (BuildCancelled, DatabaseTooLarge, InvalidGrid, InvalidParameter,
                      NotReady, NoValidPath, PlannerError, RequestDropped)
from ..selection import select_route, SELECTIONS, validate_selection

__all__ = ['MAP_QOS', 'NODE_NAME', 'PlannerNode', 'main']

NODE_NAME = 'cellmap_planner'
#: ``map_yaml`` value that selects the built-in demo world.
DEMO_MAP = 'demo'
#: QoS of map-like topics, as map_server and Nav2's costmap publisher use.
MAP_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Volatile topics: deep enough for a burst (one Path per route of a large front).
_REQUEST_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
_PATHS_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
_ANSWER_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
# get_plan calls wait in this history while one is answered (the default keeps 10: a tenth
# of a second of calls at 100 per second, lost without a word when it overflows).
_SERVICE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
_STATUS_NAME = 'cellmap_planner: database'
_MAX_GOALS_SHOWN = 4


# --------------------------------------------------------------------------- parameters

def _descriptor(description, read_only=True, int_range=None, float_range=None,
                dynamic_typing=False):
    d = ParameterDescriptor(description=description, read_only=read_only,
                            dynamic_typing=dynamic_typing)
    if int_range is not None:
        d.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1], step=1)]
    if float_range is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float_range[0],
                                                     to_value=float_range[1], step=0.0)]
    return d


#: Every parameter: (name, default, descriptor).  List parameters are dynamically typed:
#: rclpy cannot give an empty list a type, and so that [1, 2] works as well as [1.0, 2.0].
PARAMETERS = (
    ('map_yaml', DEMO_MAP, _descriptor(
        "Map at start-up: 'demo' = the built-in demo world (map, cost grid and goal), '' = "
        'none (wait for the map topic), else a map_server YAML file. A map received on the '
        'map topic always takes over.')),
    ('cost_file', '', _descriptor(
        'Cost grid file for a map_yaml file (map_server YAML or .npy, values 0..100, same '
        "geometry); '' = none. Ignored for the demo world.")),
    ('initial_goal', [], _descriptor(
        'Goal [x, y] in metres in the map frame for a map_yaml file; [] = none (the demo '
        'world brings its own goal).', dynamic_typing=True)),
    ('occupied_threshold', 65, _descriptor(
        'Map cells with a value >= this are obstacles.', int_range=(1, 100))),
    ('allow_unknown', False, _descriptor(
        'Let paths use unknown (-1) cells of the map and the cost grids.')),
    ('unknown_cost', 100, _descriptor(
        'Terrain cost of an unknown cell when allow_unknown is true.', int_range=(0, 100))),
    ('cost_source', 'cost_map', _descriptor(
        "Terrain cost: 'cost_map' = the cost_map topic (the node waits for it), 'occupancy' "
        "= the map's own values of its free cells.")),
    ('extra_cost_topics', [], _descriptor(
        'More cost grid topics (OccupancyGrid, same geometry, 0..100), one more objective '
        'each; the node waits for all of them.', dynamic_typing=True)),
    ('goal_radius', 0.0, _descriptor(
        'A goal pose stands for its cell and every cell whose centre is within this many '
        'metres.', float_range=(0.0, 1e9))),
    ('answer_initialpose', False, _descriptor(
        "Also answer 'initialpose' (RViz's 2D Pose Estimate) as a request.")),
    ('selection', 'knee', _descriptor(
        "Route get_plan returns: 'shortest', 'cheapest', 'knee' or 'weights' (then "
        'selection_weights).', read_only=False)),
    ('selection_weights', [1.0, 1.0], _descriptor(
        'With selection = weights: one non-negative weight per objective (length, cost_1, '
        '...) on the objectives normalised to [0, 1] over the front.', read_only=False,
        dynamic_typing=True)),
    ('straight', 10, _descriptor('Length of a straight move (one cell).',
                                 int_range=(1, 2 ** 20))),
    ('diagonal', 14, _descriptor('Length of a diagonal move.', int_range=(1, 2 ** 20))),
    ('method', 'label_setting', _descriptor(
        "Build method: 'label_setting' or 'iterative' (the paper's update).")),
    ('max_labels', 20_000_000, _descriptor(
        'A build that would store more labels stops with DatabaseTooLarge (memory guard).',
        int_range=(1, 2 ** 62))),
    ('max_cells', DEFAULT_MAX_CELLS, _descriptor(
        'Grids with more cells are refused before anything is allocated.',
        int_range=(1, 2 ** 62))),
    ('max_queued_requests', 16, _descriptor(
        'Requests waiting for a build; when full, the oldest is dropped.',
        int_range=(1, 100000))),
    ('get_plan_timeout', 30.0, _descriptor(
        'Seconds get_plan waits for a build before it answers an empty path.',
        float_range=(0.0, 1e6))),
    ('diagnostics_period', 1.0, _descriptor(
        'Seconds between periodic diagnostics messages.', float_range=(0.01, 3600.0))),
    ('database_cache_dir', '', _descriptor(
        'Directory where finished databases are saved, one file per fingerprint of map, '
        'costs, goals and step lengths; a node started again with the same inputs loads the '
        "file instead of building. '' = no cache.")),
    ('database_cache_max_mb', 1024.0, _descriptor(
        'Bound on the size of the database cache files [MiB]; the least recently used '
        'files are removed to stay within it.', float_range=(0.0, 1e9))),
)

_COST_SOURCES = ('cost_map', 'occupancy')
_METHODS = ('label_setting', 'iterative')


def _as_weights(value, name):
    if value is None or isinstance(value, (str, bytes, bool)) or not hasattr(value, '__len__'):
        raise InvalidParameter(f'{name}: expected a list of numbers, got {value!r}')
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InvalidParameter(f'{name}: expected a list of numbers, got {list(value)!r}')
        out.append(float(v))
    return out


def _selection_from(name, weights, num_objectives):
    """Return the selection ``select_route`` takes from the two parameters."""
    if name == 'weights':
        return validate_selection(_as_weights(weights, 'selection_weights'), num_objectives)
    if name not in SELECTIONS:
        raise InvalidParameter(f"selection: expected one of {', '.join(SELECTIONS)} or "
                               f"'weights', got {name!r}")
    return name


# --------------------------------------------------------------------------- state

@dataclass(frozen=True)
class _GoalSpec:
    """A goal as received: poses (``geometry_msgs/Pose``) in a frame, and where it came from."""

    poses: tuple
    frame_id: str
    source: str


@dataclass(frozen=True)
class _Inputs:
    """Everything a database is built from (grids decoded, goal as received)."""

    grid: object = None         # Grid: the map
    cost: object = None         # Grid (cost_map) or None
    extras: tuple = ()          # ((topic, Grid or None), ...)
    goal: object = None         # _GoalSpec


@dataclass(frozen=True, eq=False)
class _Composed:
    """Inputs turned into the core's arrays."""

    free: np.ndarray
    costs: np.ndarray
    goals: tuple
    geometry: object


@dataclass(frozen=True, eq=False)
class _Served:
    """A built database, the inputs it was built from and the generation it serves."""

    db: object
    composed: _Composed
    inputs: _Inputs
    generation: int


class _Waiting(Exception):
    """Internal: the inputs are incomplete (no map, cost grid or goal yet)."""


class _Request:
    """One start to answer, from a topic or from get_plan."""

    def __init__(self, pose, frame_id, stamp, source, service=False):
        self.pose = pose
        self.frame_id = frame_id
        self.stamp = stamp
        self.source = source
        self.service = service
        self.done = threading.Event()
        self.result = None      # (served, query) for get_plan
        self.error = None


# --------------------------------------------------------------------------- the node

class PlannerNode(Node):
    """
    The ``cellmap_planner`` node.

    Raises :class:`~cellmap_planner.errors.PlannerError` from ``__init__`` for
    invalid parameters or an unreadable ``map_yaml`` / ``cost_file``.
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._read_parameters({name: self._declare(name, default, descriptor)
                               for name, default, descriptor in PARAMETERS})
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._cond = threading.Condition()
        self._inputs = _Inputs(extras=tuple((t, None) for t in self._extra_topics))
        self._generation = 0
        self._served = None         # _Served of the current generation, or None
        self._last_good = None      # the latest _Served ever built (kept for a revert)
        self._job = None            # (generation, _Composed, _Inputs) waiting for the worker
        self._building = None       # generation being built by the worker, or None
        self._state = 'empty'
        self._waiting = 'waiting for a map'
        self._last_error = ''
        self._goal_cells = ()       # goal cells of the current inputs, once composed
        self._queue = collections.deque()       # requests waiting for a build
        self._incoming = collections.deque()    # topic requests waiting for the answer thread
        self._progress_labels = 0
        self._stats = collections.Counter()
        self._stopping = False
        self._active = 0            # callbacks running now (waited for by stop())
        # Kernels: numba when it imports (compiled by the worker before its first build).
        self._kernel = 'numba' if compiled.AVAILABLE else 'numpy'
        self._warmup_seconds = None     # None while compiling
        self._source = ''           # where the served database came from: build or cache
        self._obtain_seconds = None     # seconds the worker took to build or load it
        self._cache = None
        self._cache_bytes = 0

        self._pub_front = self.create_publisher(Float64MultiArray, 'pareto_front', _ANSWER_QOS)
        self._pub_paths = self.create_publisher(Path, 'pareto_paths', _PATHS_QOS)
        self._pub_markers = self.create_publisher(MarkerArray, 'pareto_markers', _ANSWER_QOS)
        self._pub_set = self.create_publisher(OccupancyGrid, 'pareto_set', MAP_QOS)
        self._pub_diag = self.create_publisher(DiagnosticArray, 'diagnostics', _ANSWER_QOS)

        self.create_subscription(OccupancyGrid, 'map', self._guard(self._on_map, 'map'),
                                 MAP_QOS)
        if self._cost_source == 'cost_map':
            self.create_subscription(OccupancyGrid, 'cost_map',
                                     self._guard(self._on_cost, 'cost_map'), MAP_QOS)
        for topic in self._extra_topics:
            self.create_subscription(
                OccupancyGrid, topic,
                self._guard(lambda msg, t=topic: self._on_extra(msg, t), topic), MAP_QOS)
        self.create_subscription(PoseStamped, 'goal_pose',
                                 self._guard(self._on_goal_pose, 'goal_pose'), _REQUEST_QOS)
        self.create_subscription(PoseArray, 'goal_poses',
                                 self._guard(self._on_goal_poses, 'goal_poses'), _REQUEST_QOS)
        # Request callbacks only hand the request to the answer thread; in a group of their
        # own, a map being decoded does not hold them up.  Mutually exclusive: requests reach
        # the answer thread in the order they arrived (reentrant callbacks race each other).
        requests = MutuallyExclusiveCallbackGroup()
        self.create_subscription(PoseStamped, 'path_request',
                                 self._guard(self._on_path_request, 'path_request'),
                                 _REQUEST_QOS, callback_group=requests)
        if self._answer_initialpose:
            self.create_subscription(PoseWithCovarianceStamped, 'initialpose',
                                     self._guard(self._on_initialpose, 'initialpose'),
                                     _REQUEST_QOS, callback_group=requests)
        # get_plan blocks while it waits for a build: its own group keeps the topics flowing.
        self.create_service(GetPlan, 'get_plan', self._on_get_plan, qos_profile=_SERVICE_QOS,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.create_timer(self._diagnostics_period, self._guard(self._publish_status, 'timer'))

        self._open_cache()
        self._worker = threading.Thread(target=self._work, name='cellmap_planner_build',
                                        daemon=True)
        self._worker.start()
        self._answerer = threading.Thread(target=self._answer_loop,
                                          name='cellmap_planner_answers', daemon=True)
        self._answerer.start()
        self._load_startup_inputs()
        self._publish_status()

    def _open_cache(self):
        """Open the database cache; a cache that cannot be used is reported, not fatal."""
        if not self._cache_dir:
            return
        try:
            self._cache = DatabaseCache(self._cache_dir, self._cache_max_bytes, self._kernel)
        except PlannerError as exc:
            self._fail('cache', exc, extra=' (running without a database cache)')
            return
        self._cache_bytes = self._cache.total_bytes()
        self.get_logger().info(
            f'database cache {self._cache.directory}: {len(self._cache.entries())} files, '
            f'{self._cache_bytes / 2 ** 20:.1f} of {self._cache_max_bytes / 2 ** 20:g} MiB')

    # -- parameters ------------------------------------------------------------------

    def _declare(self, name, default, descriptor):
        """Declare one parameter; return its value."""
        if not isinstance(default, list):
            return self.declare_parameter(name, default, descriptor).value
        # rcl reads a YAML `[]` as "not set", which would leave the parameter uninitialized
        # (and make get_parameters fail for it): declare it writable first, look, then
        # declare it for good with the value found or, for `[]`, its default.
        probe = ParameterDescriptor(description=descriptor.description, dynamic_typing=True)
        value = self.declare_parameter(name, default, probe).value
        self.undeclare_parameter(name)
        value = default if value is None else value
        return self.declare_parameter(name, value, descriptor, ignore_override=True).value

    def _read_parameters(self, p):
        self._map_yaml = p['map_yaml']
        self._cost_file = p['cost_file']
        goal = p['initial_goal']
        if isinstance(goal, list) and not goal:
            goal = None
        else:
            goal = _as_weights(goal, 'initial_goal')
            if len(goal) != 2 or not all(math.isfinite(v) for v in goal):
                raise InvalidParameter(f'initial_goal: expected [x, y] (finite, metres), got '
                                       f'{goal!r}')
        self._initial_goal = goal
        self._occupied_threshold = p['occupied_threshold']
        self._allow_unknown = p['allow_unknown']
        self._unknown_cost = p['unknown_cost']
        if p['cost_source'] not in _COST_SOURCES:
            raise InvalidParameter(f"cost_source: expected one of {', '.join(_COST_SOURCES)}, "
                                   f"got {p['cost_source']!r}")
        self._cost_source = p['cost_source']
        topics = p['extra_cost_topics']
        if isinstance(topics, str) or not isinstance(topics, list) \
                or not all(isinstance(t, str) for t in topics):
            raise InvalidParameter(f'extra_cost_topics: expected a list of topic names, got '
                                   f'{topics!r}')
        bad = [t for t in topics if not t or t in ('map', 'cost_map') or topics.count(t) > 1]
        if bad:
            raise InvalidParameter(f'extra_cost_topics: topics must be distinct, non-empty and '
                                   f"neither 'map' nor 'cost_map', got {topics!r}")
        self._extra_topics = tuple(topics)
        self._goal_radius = float(p['goal_radius'])
        self._answer_initialpose = p['answer_initialpose']
        # Objectives: the length, the terrain cost, one per extra cost layer.
        self._num_objectives = 2 + len(self._extra_topics)
        self._selection = _selection_from(p['selection'], p['selection_weights'],
                                          self._num_objectives)
        self._straight, self._diagonal = p['straight'], p['diagonal']
        if p['method'] not in _METHODS:
            raise InvalidParameter(f"method: expected one of {', '.join(_METHODS)}, got "
                                   f"{p['method']!r}")
        self._method = p['method']
        self._max_labels = p['max_labels']
        self._max_cells = p['max_cells']
        self._max_queued = p['max_queued_requests']
        self._get_plan_timeout = float(p['get_plan_timeout'])
        self._diagnostics_period = float(p['diagnostics_period'])
        self._cache_dir = p['database_cache_dir']
        self._cache_max_bytes = int(float(p['database_cache_max_mb']) * 2 ** 20)
        if self._cache_dir and self._cache_max_bytes < 1:
            raise InvalidParameter('database_cache_max_mb: expected a positive size [MiB], got '
                                   f"{p['database_cache_max_mb']!r}")
        # Checked here so that a bad value stops the node at start-up, not at the first map.
        occupancy_to_free(np.zeros((1, 1), dtype=np.int8), self._occupied_threshold)
        cost_layer(np.zeros((1, 1), dtype=np.int8), self._allow_unknown, self._unknown_cost)

    def _on_set_parameters(self, params):
        values = {'selection': None, 'selection_weights': None}
        for p in params:
            if p.name in values:
                values[p.name] = p.value
        if all(v is None for v in values.values()):
            return SetParametersResult(successful=True)
        name = values['selection'] if values['selection'] is not None \
            else self.get_parameter('selection').value
        weights = values['selection_weights'] if values['selection_weights'] is not None \
            else self.get_parameter('selection_weights').value
        try:
            self._selection = _selection_from(name, weights, self._num_objectives)
        except PlannerError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # -- start-up inputs -------------------------------------------------------------

    def _load_startup_inputs(self):
        if self._map_yaml == '':
            return
        if self._map_yaml == DEMO_MAP:
            from ..io import demo_world
            world = demo_world.load_demo_world()
            gm = world.grid
            grid = grid_from_array(gm.occupancy, gm.resolution, gm.origin, gm.frame_id, 'demo map',
                                   self._max_cells)
            cost = grid_from_array(world.cost, gm.resolution, gm.origin, gm.frame_id,
                                   'demo cost grid', self._max_cells)
            goal_cell = tuple(int(v) for v in world.goal_cell)
            goal_xy = grid.geometry.cell_centre(*goal_cell)
            source = 'the demo world'
        else:
            from ..io import maps
            gm = maps.load_map(self._map_yaml)
            grid = grid_from_array(gm.occupancy, gm.resolution, gm.origin, gm.frame_id,
                                   self._map_yaml, self._max_cells)
            cost = None
            if self._cost_file:
                free = occupancy_to_free(gm.occupancy, self._occupied_threshold,
                                         self._allow_unknown)
                values = maps.load_cost(self._cost_file, gm, free=free)
                if values.ndim != 2 or values.max(initial=0) > 100:
                    raise InvalidGrid(f'{self._cost_file}: expected one cost layer of values '
                                      f'0..100, got shape {values.shape} and values up to '
                                      f'{int(values.max(initial=0))}')
                cost = grid_from_array(values, gm.resolution, gm.origin, gm.frame_id,
                                       self._cost_file, self._max_cells)
            goal_xy = self._initial_goal
            source = f"'{self._map_yaml}'"
        goal = None
        if self._initial_goal is not None:
            goal_xy = self._initial_goal
        if goal_xy is not None:
            pose = Pose()
            pose.position.x, pose.position.y = float(goal_xy[0]), float(goal_xy[1])
            goal = _GoalSpec((pose,), grid.geometry.frame_id, 'initial goal')
        inputs = replace(self._inputs, grid=grid,
                         cost=cost if self._cost_source == 'cost_map' else None, goal=goal)
        with self._cond:
            self._apply(inputs, 'map')
        self.get_logger().info(f'loaded {source}: {grid.geometry.describe()}')

    # -- callbacks -------------------------------------------------------------------

    def _guard(self, fn, where):
        """Wrap a callback so that nothing it raises can stop the node."""
        def callback(*args):
            if not self._enter():
                return
            try:
                try:
                    fn(*args)
                except PlannerError as exc:
                    self._fail(where, exc)
                except Exception as exc:  # a bug must not take the node down: report it
                    self._fail(where, exc, trace=traceback.format_exc())
            except Exception:  # even reporting failed: the last resort is stderr
                traceback.print_exc()
            finally:
                self._leave()
        return callback

    def _enter(self):
        """Count a callback in, unless the node is stopping."""
        with self._cond:
            if self._stopping:
                return False
            self._active += 1
            return True

    def _leave(self):
        with self._cond:
            self._active -= 1
            self._cond.notify_all()

    def _on_map(self, msg):
        grid = decode_grid(msg, 'map', self._max_cells)
        with self._cond:
            cur = self._inputs
            if grid.same_as(cur.grid):
                return
            new = replace(cur, grid=grid)
            dropped = []
            if new.cost is not None and not new.cost.geometry.same_as(grid.geometry):
                new = replace(new, cost=None)
                dropped.append('cost_map')
            extras = []
            for topic, g in new.extras:
                if g is not None and not g.geometry.same_as(grid.geometry):
                    dropped.append(topic)
                    g = None
                extras.append((topic, g))
            new = replace(new, extras=tuple(extras))
            self.get_logger().info(f'map received: {grid.geometry.describe()}')
            for topic in dropped:
                self._fail('map', InvalidGrid(
                    f'{topic}: dropped, its geometry differs from the new map '
                    f'({grid.geometry.describe()}); waiting for a new one'), level='warn')
            self._apply(new, 'map')

    def _on_cost(self, msg):
        self._set_layer(decode_grid(msg, 'cost_map', self._max_cells), 'cost_map')

    def _on_extra(self, msg, topic):
        self._set_layer(decode_grid(msg, topic, self._max_cells), topic)

    def _set_layer(self, grid, topic):
        with self._cond:
            cur = self._inputs
            if cur.grid is not None and not grid.geometry.same_as(cur.grid.geometry):
                raise InvalidGrid(f'{topic}: geometry {grid.geometry.describe()} differs from '
                                  f'the map ({cur.grid.geometry.describe()})')
            if topic == 'cost_map':
                if grid.same_as(cur.cost):
                    return
                new = replace(cur, cost=grid)
            else:
                if grid.same_as(dict(cur.extras)[topic]):
                    return
                new = replace(cur, extras=tuple((t, grid if t == topic else g)
                                                for t, g in cur.extras))
            self._apply(new, topic)

    def _on_goal_pose(self, msg):
        self._set_goal(_GoalSpec((msg.pose,), msg.header.frame_id, 'goal_pose'))

    def _on_goal_poses(self, msg):
        self._set_goal(_GoalSpec(tuple(msg.poses), msg.header.frame_id, 'goal_poses'))

    def _set_goal(self, spec):
        with self._cond:
            cur = self._inputs
            if cur.grid is not None:
                cells = self._goal_of(spec, cur.grid.geometry, self._compose_free(cur))
                # The same goal again (RViz, get_plan): keep the database or the build.
                if self._state in ('building', 'ready') and tuple(cells) == self._goal_cells:
                    return
            self._apply(replace(cur, goal=spec), spec.source)

    def _goal_of(self, spec, geometry, free):
        return goal_cells(spec.poses, spec.frame_id, geometry, free, self._goal_radius,
                          spec.source)

    def _on_path_request(self, msg):
        self._submit(_Request(msg.pose, msg.header.frame_id, msg.header.stamp, 'path_request'))

    def _on_initialpose(self, msg):
        self._submit(_Request(msg.pose.pose, msg.header.frame_id, msg.header.stamp,
                              'initialpose'))

    def _on_get_plan(self, request, response):
        response.plan = Path()
        response.plan.header.stamp = request.start.header.stamp
        if not self._enter():
            return response
        try:
            with self._cond:
                response.plan.header.frame_id = (self._inputs.grid.geometry.frame_id
                                                 if self._inputs.grid is not None else '')
            self._set_goal(_GoalSpec((request.goal.pose,), request.goal.header.frame_id,
                                     'get_plan goal'))
            req = _Request(request.start.pose, request.start.header.frame_id,
                           request.start.header.stamp, 'get_plan', service=True)
            self._handle(req)
            if not req.done.wait(self._get_plan_timeout):
                with self._cond:
                    if req in self._queue:
                        self._queue.remove(req)
                raise NotReady(f'get_plan: no database within get_plan_timeout '
                               f'({self._get_plan_timeout:g} s)')
            if req.error is not None:
                return response
            served, result = req.result
            index = select_route(result.front, self._selection)
            response.plan = route_to_path(result.routes[index], served.composed.geometry,
                                          request.start.header.stamp)
            self._debug(lambda: f'get_plan: route {index} of {len(result.front)} '
                        f'({self._selection_text()}), objectives '
                        f'{[int(v) for v in result.front[index]]}')
        except PlannerError as exc:
            self._fail('get_plan', exc)
        except Exception as exc:  # never let a bug kill the service
            self._fail('get_plan', exc, trace=traceback.format_exc())
        finally:
            self._leave()
        return response

    def _selection_text(self):
        sel = self._selection
        return sel if isinstance(sel, str) else f'weights {list(sel)}'

    # -- inputs -> builds (call with self._cond held) --------------------------------

    def _compose_free(self, inputs):
        free = occupancy_to_free(inputs.grid.data, self._occupied_threshold, self._allow_unknown)
        for grid in [inputs.cost] + [g for _, g in inputs.extras]:
            if grid is not None:
                free &= ~cost_layer(grid.data, self._allow_unknown, self._unknown_cost)[1]
        return free

    def _compose(self, inputs):
        """Return the core's arrays for ``inputs``; raise _Waiting when something is missing."""
        if inputs.grid is None:
            raise _Waiting('waiting for a map')
        geometry = inputs.grid.geometry
        grids = []
        if self._cost_source == 'cost_map':
            if inputs.cost is None:
                raise _Waiting('waiting for a cost grid on cost_map')
            grids.append(inputs.cost)
        else:
            grids.append(inputs.grid)
        for topic, grid in inputs.extras:
            if grid is None:
                raise _Waiting(f'waiting for a cost grid on {topic}')
            grids.append(grid)
        for grid in grids:
            if not grid.geometry.same_as(geometry):
                raise InvalidGrid(f'cost grid geometry {grid.geometry.describe()} differs from '
                                  f'the map ({geometry.describe()})')
        free = self._compose_free(inputs)
        costs = np.stack([cost_layer(g.data, self._allow_unknown, self._unknown_cost)[0]
                          for g in grids])
        if inputs.goal is None:
            raise _Waiting('waiting for a goal on goal_pose or goal_poses')
        goals = tuple(self._goal_of(inputs.goal, geometry, free))
        free.setflags(write=False)
        return _Composed(free, costs, goals, geometry)

    def _apply(self, inputs, source):
        """Make ``inputs`` current if they are acceptable, and start their build."""
        try:
            composed = self._compose(inputs)
        except _Waiting as waiting:
            self._accept(inputs)
            self._state, self._waiting, self._goal_cells = 'empty', str(waiting), ()
            self._fail_queue(NotReady(f'no database: {waiting}'))
            self._publish_status()
            return
        except PlannerError as exc:
            if inputs.goal is None or inputs.goal.source == source:
                raise       # the message is refused; nothing changes
            # A new grid always takes over; a goal it makes invalid is dropped.
            self._fail(source, type(exc)(f'goal dropped: {exc}'), level='warn')
            self._apply(replace(inputs, goal=None), source)
            return
        self._accept(inputs)
        self._goal_cells = composed.goals
        self._job = (self._generation, composed, inputs)
        self._state, self._waiting = 'building', ''
        self._progress_labels = 0
        self._cond.notify_all()
        self._publish_status()

    def _accept(self, inputs):
        self._inputs = inputs
        self._generation += 1
        self._served = None
        self._job = None

    # -- the worker ------------------------------------------------------------------

    def _work(self):
        self._warm_up()
        while True:
            with self._cond:
                while self._job is None and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
                generation, composed, inputs = self._job
                self._job = None
                self._building = generation
            t0 = time.perf_counter()
            try:
                db, source = self._obtain_database(generation, composed)
            except BuildCancelled:
                with self._cond:
                    self._building = None   # superseded: the newer job is waiting
                    self._stats['cancelled_builds'] += 1
                continue
            except Exception as exc:
                self._build_failed(generation, exc)
                continue
            seconds = time.perf_counter() - t0
            db.fingerprint     # computed (and cached) here, outside the lock
            served = _Served(db, composed, inputs, generation)
            with self._cond:
                self._building = None
                if generation != self._generation or self._stopping:
                    continue
                self._served = self._last_good = served
                self._state = 'ready'
                self._source, self._obtain_seconds = source, seconds
                self._stats['builds' if source == 'build' else 'cache_hits'] += 1
                self._requeue()
                how = (f'built in {db.build_seconds:.2f} s' if source == 'build' else
                       f'loaded from the cache in {seconds:.3f} s (built in '
                       f'{db.build_seconds:.2f} s)')
                self.get_logger().info(
                    f'database ready: {db.num_labels} labels {how}, goal '
                    f'{self._goal_text(composed.goals)}, generation {generation}')
                self._publish_status()
            if source == 'build':
                self._save(served)

    def _warm_up(self):
        """Compile the numba kernels (on a tiny grid) before the first build."""
        if self._kernel != 'numba':
            self._warmup_seconds = 0.0
            self.get_logger().warning(f'numba is not available ({compiled.IMPORT_ERROR}): '
                                      'building with the numpy kernels')
            self._publish_status()
            return
        try:
            seconds = compiled.warmup()
        except Exception as exc:  # a broken numba installation: the numpy kernels still work
            with self._cond:
                self._kernel, self._warmup_seconds = 'numpy', 0.0
                if self._cache is not None:
                    self._cache.kernel = 'numpy'
            self._fail('warmup', exc, trace=traceback.format_exc(),
                       extra=' (building with the numpy kernels)')
            return
        with self._cond:
            self._warmup_seconds = seconds
            if self._stopping:
                return
            self.get_logger().info(f'numba kernels compiled in {seconds:.2f} s')
            self._publish_status()

    def _obtain_database(self, generation, composed):
        """
        Return ``(database, source)`` for one generation: from the cache, else built.

        ``source`` is ``'cache'`` or ``'build'``.  A cache file that cannot be
        used (stale, truncated, corrupted) is reported, removed and rebuilt.
        """
        def cancel():
            return self._stopping or self._generation != generation

        def progress(labels):
            self._progress_labels = int(labels)

        goals = list(composed.goals)
        if self._cache is not None:
            fingerprint = database_fingerprint(composed.free, composed.costs, goals,
                                               self._straight, self._diagonal)
            try:
                found = self._cache.load(fingerprint, max_labels=self._max_labels)
            except DatabaseTooLarge:
                raise       # as a build over max_labels would: keep the previous database
            except Exception as exc:  # a cache that fails must not stop the build
                self._fail('cache', exc, level='warn', trace=traceback.format_exc(),
                           extra=' (building instead)')
                found = None
            if found is not None and found.rejected is not None:
                with self._cond:
                    self._stats['cache_rejected'] += 1
                    self._cache_bytes = self._cache.total_bytes()
                self._fail('cache', found.rejected, level='warn', extra=' (rebuilding it)')
            if found is not None and found.database is not None:
                return found.database, 'cache'
        db = build_database(composed.free, composed.costs, goals, straight=self._straight,
                            diagonal=self._diagonal, method=self._method,
                            max_labels=self._max_labels, cancel=cancel, progress=progress,
                            kernel=self._kernel)
        return db, 'build'

    def _save(self, served):
        """Save a database just built to the cache, unless it is superseded already."""
        if self._cache is None:
            return
        with self._cond:
            if self._stopping or self._job is not None \
                    or served.generation != self._generation:
                self._stats['cache_skipped'] += 1   # a newer build waits: it goes first
                return
        try:
            stored = self._cache.store(served.db)
        except PlannerError as exc:
            self._fail('cache', exc, level='warn', extra=' (the database is served, not saved)')
            return
        with self._cond:
            self._cache_bytes = self._cache.total_bytes()
            if stored.path is None:
                self._stats['cache_skipped'] += 1
                self.get_logger().warning(
                    f'database not saved: {served.db.num_labels} labels do not fit in '
                    f'database_cache_max_mb ({self._cache_max_bytes / 2 ** 20:g} MiB)')
                return
            self._stats['cache_saves'] += 1
            self._stats['cache_evicted'] += len(stored.evicted)
            self.get_logger().info(
                f'database saved: {stored.path} ({stored.nbytes / 2 ** 20:.2f} MiB in '
                f'{stored.seconds:.3f} s, {len(stored.evicted)} older files removed)')
            self._publish_status()

    def _build_failed(self, generation, exc):
        trace = None if isinstance(exc, PlannerError) else traceback.format_exc()
        with self._cond:
            self._building = None
            if generation != self._generation or self._stopping:
                return
            self._stats['failed_builds'] += 1
            good = self._last_good
            if good is not None:
                self._fail('build', exc, trace=trace,
                           extra=' (keeping the previous database and its inputs)')
                self._accept(good.inputs)
                self._served = self._last_good = replace(good, generation=self._generation)
                self._goal_cells = good.composed.goals
                self._state = 'ready'
            else:
                self._fail('build', exc, trace=trace)
                self._state = 'failed'
            self._requeue()
            self._publish_status()

    # -- requests --------------------------------------------------------------------

    def _submit(self, req):
        """
        Hand a topic request to the answer thread.

        The executor's callback returns at once: rclpy's multi-threaded executor
        spins while a callback it dispatched waits for the GIL, so the answers
        (and their message encoding) run in a thread of the node's own.
        """
        with self._cond:
            # As many as the subscription's history holds: what a callback that answered
            # by itself would have had waiting.
            if len(self._incoming) >= _REQUEST_QOS.depth:
                old = self._incoming.popleft()
                self._deliver_error(old, RequestDropped(
                    f'{old.source}: dropped, {_REQUEST_QOS.depth} newer requests wait to be '
                    'answered'), level='warn')
            self._incoming.append(req)
            self._cond.notify_all()

    def _requeue(self):
        """Pass the requests that waited for a build to the answer thread, oldest first."""
        self._incoming.extendleft(reversed(self._queue))
        self._queue.clear()
        self._cond.notify_all()

    def _answer_loop(self):
        while True:
            with self._cond:
                while not self._incoming and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
                req = self._incoming.popleft()
            try:
                self._handle(req)
            except Exception as exc:  # a bug must not stop the answers: report it
                try:
                    self._fail(req.source, exc, trace=traceback.format_exc())
                except Exception:
                    traceback.print_exc()

    def _handle(self, req):
        """Answer ``req`` from the current database, or queue it while one is being built."""
        while True:
            with self._cond:
                if self._stopping:
                    req.error = NotReady('the node is shutting down')
                    req.done.set()
                    return
                served = self._served
                if served is None:
                    if self._job is not None or self._building == self._generation:
                        self._enqueue(req)
                        return
                    why = self._waiting or f'the last build failed: {self._last_error}'
                    self._deliver_error(req, NotReady(f'{req.source}: no database ({why})'))
                    return
            answer = self._compute(req, served)
            with self._cond:
                if served.generation == self._generation:
                    self._deliver(req, served, answer)
                    return
            # The inputs changed while we computed: answer from the next database.

    def _enqueue(self, req):
        if len(self._queue) >= self._max_queued:
            old = self._queue.popleft()
            self._deliver_error(old, RequestDropped(
                f'{old.source}: dropped from the full request queue '
                f'(max_queued_requests {self._max_queued})'), level='warn')
        self._queue.append(req)

    def _fail_queue(self, exc):
        pending = list(self._queue)
        self._queue.clear()
        for req in pending:
            self._deliver_error(req, exc)

    def _compute(self, req, served):
        """Return the query of ``req`` (or the error it raises); run without the lock."""
        try:
            start = pose_to_cell(req.pose, req.frame_id, served.composed.geometry, 'start',
                                 req.source, served.composed.free)
            result = served.db.query(start)
            if len(result.front) == 0:
                raise NoValidPath(f'{req.source}: no path from cell {start} to the goal '
                                  f'{self._goal_text(served.composed.goals)}')
            if req.service:
                return result
            geometry = served.composed.geometry
            msgs = (
                front_to_array(result.front, result.counts, self._straight,
                               geometry.resolution),
                # Serialized here: message objects of thousands of poses and rclpy's
                # conversion of them would cost about 20 times more.
                [serialize_path(r, geometry, req.stamp) for r in result.routes],
                serialize_markers(result.routes, result.front, result.counts, geometry,
                                  self._straight, req.stamp, database=self._tag(served)),
                coverage_to_grid(result.coverage, geometry, req.stamp),
            )
            return (result, msgs)
        except PlannerError as exc:
            return exc
        except Exception as exc:
            exc.trace = traceback.format_exc()
            return exc

    def _deliver(self, req, served, answer):
        """Publish an answer (call with the lock held, after checking the generation)."""
        if isinstance(answer, Exception):
            self._deliver_error(req, answer, trace=getattr(answer, 'trace', None),
                                served=served)
            return
        self._stats['answered'] += 1
        if req.service:
            req.result = (served, answer)
            req.done.set()
            return
        result, (front, paths, markers, coverage) = answer
        self._pub_front.publish(front)
        for path in paths:
            self._pub_paths.publish(path)
        self._pub_markers.publish(markers)
        self._pub_set.publish(coverage)
        self._debug(lambda: f'{req.source}: answered start cell '
                    f'{tuple(int(v) for v in result.start[0])} with {len(result.front)} '
                    'Pareto-optimal routes')

    def _debug(self, message):
        """
        Log ``message()`` at debug level; the text is built only when it is shown.

        One line per answer, as Nav2's planner server logs its plans: at tens of
        requests per second, rclpy's logging (it inspects its caller) would cost
        about a millisecond per answer at info level.
        """
        logger = self.get_logger()
        if logger.is_enabled_for(LoggingSeverity.DEBUG):
            logger.debug(message())

    def _deliver_error(self, req, exc, level='warn', trace=None, served=None):
        """
        Report a failed request and publish its empty answer (call with the lock held).

        ``served``: the database the answer was computed from, if any (its tag
        goes into the markers).
        """
        self._stats['failed_requests'] += 1
        self._fail(req.source, exc, level=level, trace=trace)
        if req.service:
            req.error = exc
            req.done.set()
            return
        if self._stopping:
            return
        tag = self._tag(served) if served is not None else ''
        served = served or self._served or self._last_good
        geometry = served.composed.geometry if served is not None else (
            self._inputs.grid.geometry if self._inputs.grid is not None else None)
        k = served.composed.costs.shape[0] if served is not None else 1
        self._pub_front.publish(front_to_array(np.zeros((0, 1 + k), dtype=np.int64), [],
                                               self._straight, 1.0))
        frame = geometry.frame_id if geometry is not None else ''
        self._pub_markers.publish(clear_markers(frame, req.stamp, tag))
        if geometry is not None:
            self._pub_set.publish(coverage_to_grid(np.zeros(geometry.shape, dtype=bool),
                                                   geometry, req.stamp))

    # -- reporting -------------------------------------------------------------------

    def _fail(self, where, exc, level='error', trace=None, extra=''):
        """Report one failure: one log line and an ERROR/WARN status on diagnostics."""
        text = f'{where}: {type(exc).__name__}: {exc}{extra}'
        log = self.get_logger()
        # Two call sites: rclpy refuses two severities from one line of code.
        if level == 'warn':
            log.warning(text)
        else:
            log.error(text)
        if trace:
            log.debug(trace)
        code = getattr(exc, 'error_code', 200)
        event = {'event': where, 'error_type': type(exc).__name__, 'error_code': code}
        if isinstance(exc, DatabaseTooLarge):
            event.update(labels_at_stop=exc.labels, max_labels=exc.max_labels)
        with self._cond:
            self._last_error = text
            self._stats['errors'] += 1
            self._publish_status(
                level=DiagnosticStatus.WARN if level == 'warn' else DiagnosticStatus.ERROR,
                message=text, event=event)

    @staticmethod
    def _tag(served):
        return database_tag(served.db.fingerprint, served.generation)

    def _goal_text(self, cells):
        shown = ', '.join(f'({r}, {c})' for r, c in cells[:_MAX_GOALS_SHOWN])
        more = f' and {len(cells) - _MAX_GOALS_SHOWN} more' if len(cells) > _MAX_GOALS_SHOWN \
            else ''
        return f'[{shown}{more}]' if cells else 'none'

    def _publish_status(self, level=None, message=None, event=None):
        if self._stopping:
            return
        with self._cond:
            served = self._served
            state = self._state
            if level is None:
                level = {'ready': DiagnosticStatus.OK, 'failed': DiagnosticStatus.ERROR}.get(
                    state, DiagnosticStatus.WARN)
                message = {'ready': 'database ready', 'building': 'building the database',
                           'failed': f'build failed: {self._last_error}'}.get(
                    state, self._waiting or state)
            values = {
                'state': state,
                'generation': self._generation,
                'goal': self._goal_text(self._goal_cells),
                'map': self._inputs.grid.geometry.describe() if self._inputs.grid else 'none',
                'labels': served.db.num_labels if served else self._progress_labels,
                'build_seconds': f'{served.db.build_seconds:.3f}' if served else '',
                'fingerprint': served.db.fingerprint if served else '',
                'database_source': self._source if served else '',
                'database_seconds': f'{self._obtain_seconds:.3f}' if served else '',
                'queued_requests': len(self._queue),
                'incoming_requests': len(self._incoming),
                'answered_requests': self._stats['answered'],
                'failed_requests': self._stats['failed_requests'],
                'errors': self._stats['errors'],
                'last_error': self._last_error,
                'selection': self._selection_text(),
                'kernel': self._kernel if self._warmup_seconds is not None
                else f'{self._kernel} (compiling)',
                'warmup_seconds': '' if self._warmup_seconds is None
                else f'{self._warmup_seconds:.3f}',
                'builds': self._stats['builds'],
                'cancelled_builds': self._stats['cancelled_builds'],
                'failed_builds': self._stats['failed_builds'],
                'cache': self._cache.directory if self._cache is not None else 'off',
                'cache_bytes': self._cache_bytes,
                'cache_hits': self._stats['cache_hits'],
                'cache_rejected': self._stats['cache_rejected'],
                'cache_saves': self._stats['cache_saves'],
                'cache_skipped': self._stats['cache_skipped'],
                'cache_evicted': self._stats['cache_evicted'],
            }
            if event:
                values.update(event)
            msg = diagnostic_array([(level, _STATUS_NAME, message, values)],
                                   self.get_clock().now().to_msg())
            self._pub_diag.publish(msg)

    # -- shutdown --------------------------------------------------------------------

    def stop(self, timeout=10.0):
        """
        Stop the node's own work before it is destroyed.

        Cancels a build in progress, answers waiting get_plan calls with an
        empty path, waits (up to ``timeout`` seconds) for running callbacks and
        the worker thread, so that nothing publishes on a destroyed node.
        """
        with self._cond:
            self._stopping = True
            pending = list(self._queue) + list(self._incoming)
            self._queue.clear()
            self._incoming.clear()
            self._cond.notify_all()
        for req in pending:
            req.error = NotReady('the node is shutting down')
            req.done.set()
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._active and time.monotonic() < deadline:
                self._cond.wait(0.1)
        self._answerer.join(max(0.0, deadline - time.monotonic()))
        self._worker.join(max(0.0, deadline - time.monotonic()))

    def destroy_node(self):
        """Stop the worker, then destroy the node."""
        self.stop()
        return super().destroy_node()


def main(args=None):
    """Run the node until Ctrl-C or shutdown; return the exit code."""
    # A crash in native code (DDS, numpy) then leaves a Python traceback in the log.
    faulthandler.enable()
    rclpy.init(args=args)
    node = None
    executor = None
    code = 0
    try:
        node = PlannerNode()
        executor = MultiThreadedExecutor(num_threads=3)
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (PlannerError, ParameterException, NameValidationException) as exc:
        # Bad parameters, topic names or map files: one clear line, no traceback.
        rclpy.logging.get_logger(NODE_NAME).fatal(f'cannot start: {type(exc).__name__}: {exc}')
        code = 1
    finally:
        if node is not None:
            node.stop()
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
