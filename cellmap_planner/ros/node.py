"""
The ROS 2 node ``cellmap_planner``: a managed (lifecycle) node over the planning service.

What the node knows and decides lives in :class:`cellmap_planner.service.PlanningService`
(ROS-free, tested without DDS); this module only turns messages into its plain data
and its answers into messages, and owns the ROS side: parameters
(:mod:`cellmap_planner.ros.params`), subscriptions, publishers, the lifecycle.

Interface (relative names, so namespaces and remapping work):

* subscriptions: ``map`` and ``cost_map`` (``nav_msgs/OccupancyGrid``,
  reliable + transient local, depth 1, as map_server and Nav2's costmap
  publish), one more grid per entry of ``extra_cost_topics``, ``goal_pose``
  (``geometry_msgs/PoseStamped``), ``goal_poses`` (``geometry_msgs/PoseArray``),
  ``path_request`` (``geometry_msgs/PoseStamped``) and, with
  ``answer_initialpose``, ``initialpose``
  (``geometry_msgs/PoseWithCovarianceStamped``);
* per answered request: ``pareto_front`` (``std_msgs/Float64MultiArray``,
  naming the request and how many Paths follow), then one ``pareto_paths``
  (``nav_msgs/Path``) per Pareto-optimal route (with ``max_alternatives``:
  per alternative), ``pareto_markers`` (``visualization_msgs/MarkerArray``,
  the whole answer at once) and ``pareto_set`` (``nav_msgs/OccupancyGrid``,
  latched: published apart, see below);
* ``diagnostics`` (``diagnostic_msgs/DiagnosticArray``): on every change
  of state, on every failure and every ``diagnostics_period`` seconds;
* service ``get_plan`` (``nav_msgs/srv/GetPlan``): one route of the front,
  picked by ``selection``;
* the lifecycle services (``change_state``, ``get_state``...) of a managed node.

Lifecycle (as Nav2's planner server): *configure* reads the parameters,
opens the database cache, loads ``map_yaml``, creates the subscriptions
and starts building; *activate* starts answering (the answer publishers
are lifecycle publishers); *deactivate* stops answering (requests are
ignored, get_plan answers an empty path at once) and keeps the inputs and
the database (inputs still arrive and are built); *cleanup* and *shutdown*
stop everything.  ``autostart`` (default true) configures and activates at
start-up, so that ``ros2 run`` alone gives an active node.

What waits, what is kept, what answers carry: see
:mod:`cellmap_planner.service`.  In short: inputs may come in any order
and are kept until they agree; a cost-only update never cancels a build;
requests are answered from the newest database of the current map and goal
or wait (``request_timeout``, ``get_plan_timeout``, ``max_queued_requests``)
and fail with Nav2's code; ``map_yaml: ''`` (the default) waits for the
map topic, the demo world is opt-in (``map_yaml: demo``).

What an answer carries (the front array and its labels, the tag naming the
database and the stamps of its inputs, the exact counts) is documented, written
and read back by :mod:`cellmap_planner.answer`: clients read answers with it
without importing this module.  An empty answer (a failure) is a
``pareto_front`` with no rows, no ``pareto_paths``, a ``pareto_markers``
holding only the DELETEALL marker and an all-zero ``pareto_set``; the
failure is one log line and a WARN or ERROR status on ``diagnostics`` with
its Nav2 error code.

Each field of an answer is converted on its own: one that cannot be
converted is reported and the others are published.  Paths and markers go
out as CDR bytes written by :mod:`cellmap_planner.ros.fast_cdr` (message
objects of thousands of poses would cost 20 times more); at *configure*
:func:`~cellmap_planner.ros.fast_cdr.verify` compares them with rclpy's own
serialisation, and on any difference the node logs a warning and publishes
message objects instead (``diagnostics``: ``answer_writer``).

``pareto_set`` grids go out from a thread of their own
(:class:`~cellmap_planner.ros.executor.LatestOnly`), only when the coverage
changed, and only the newest one: a grid of a large map to a slow subscriber
(RViz) never holds up the next answers (measured: ``bench/bench_node.py
delivery``).

Threads: callbacks run in a pool of three threads
(:class:`~cellmap_planner.ros.executor.CallbackPool`: inputs; requests, which
are only handed over; get_plan, which waits); answers are computed and
published by a thread of the node's own; builds run in the service's
:class:`~cellmap_planner.service.BuildWorker` (compute only); the numba
kernels compile in a child process (:class:`~cellmap_planner.service.KernelWarmup`)
while the numpy kernels build.  Shutdown is ordered: the service stops
(waiting calls are released), the compile child is killed, a gate closes
behind which every ROS call of the node's threads is made, the threads
and the callback pool are joined (bounded), then the node and the context
are destroyed.  SIGINT/SIGTERM stop the node within about a second at any
moment.
"""

import faulthandler
from functools import partial
import math
import os
import signal
import sys
import threading
import time
import traceback

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, PoseWithCovarianceStamped
from lifecycle_msgs.msg import State
from nav_msgs.msg import OccupancyGrid, Path
from nav_msgs.srv import GetPlan
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.logging import LoggingSeverity
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import uninstall_signal_handlers
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from . import params
from .convert import (clear_markers, coverage_to_grid, decode_grid, diagnostic_array,
                      front_to_array, goal_cells, grid_from_array, pose_to_cell, route_markers,
                      route_to_path)
from .executor import CallbackPool, LatestOnly
from .fast_cdr import Writers
from ..answer import answer_tag, Stamp
from ..errors import (DatabaseTooLarge, InvalidGoal, InvalidGrid, InvalidParameter,
                      NAV2_UNKNOWN, NotReady, PlannerError, PlannerTimedOut)
from ..grid_values import occupancy_to_free
from ..memory import fix_mmap_threshold
from ..selection import select_route
from ..service import (BuildWorker, DatabaseBuilder, Goal, GridInput, KernelWarmup,
                       PlanningService, Request, ServiceConfig)

__all__ = ['MAP_QOS', 'NODE_NAME', 'PlannerNode', 'main']

NODE_NAME = 'cellmap_planner'
DEMO_MAP = params.DEMO_MAP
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
# Seconds the node's own threads and the callback pool get at shutdown.
_JOIN_SECONDS = 0.5
# Seconds between two log lines of one repeated report (requests to an inactive node).
_THROTTLE_SECONDS = 5.0
# Python packages behind optional features, with what installs them.
_OPTIONAL = {
    'PIL': ('Pillow', 'pip install pillow', 'python3-pil'),
    'yaml': ('PyYAML', 'pip install pyyaml', 'python3-yaml'),
}


#: Labels of the primary lifecycle states (``lifecycle_msgs/State``), on diagnostics.
_STATE_LABELS = {
    State.PRIMARY_STATE_UNCONFIGURED: 'unconfigured',
    State.PRIMARY_STATE_INACTIVE: 'inactive',
    State.PRIMARY_STATE_ACTIVE: 'active',
    State.PRIMARY_STATE_FINALIZED: 'finalized',
}


def _numpy_only(detail):
    """Return the one line that says the builds run without numba: what it costs, the fix."""
    return (f'numba kernels unavailable ({detail}): building with the numpy kernels, about 10 '
            'times slower; install numba (pip install numba, or pip install '
            "'cellmap_planner[fast]'; rosdep key python3-numba)")


def _repair_text(report):
    """Return one line on the latest repair attempt (a RepairReport), '' before one."""
    if report is None:
        return ''
    if not report.repaired:
        return f'full build: {report.reason}'
    return (f'{report.reason}: {report.changed_cells} cells changed, {report.labels_settled} '
            f'labels settled, +{report.labels_added} -{report.labels_removed} in '
            f'{report.seconds:.3f} s ({report.cpu_seconds:.3f} s CPU)')


def _stamp(header_stamp):
    return Stamp(int(header_stamp.sec), int(header_stamp.nanosec))


class _Call:
    """What the node keeps with a request: its message stamp; for get_plan, a waiter."""

    __slots__ = ('stamp', 'service', 'done', 'outcome')

    def __init__(self, stamp, service=False):
        self.stamp = stamp
        self.service = service
        self.done = threading.Event() if service else None
        self.outcome = None


class PlannerNode(LifecycleNode):
    """
    The ``cellmap_planner`` node (a lifecycle node).

    Parameters are declared at construction and read at *configure*;
    :func:`main` configures and activates it when ``autostart`` is true.
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        try:
            params.declare(self)
        except (PlannerError, ParameterException) as exc:
            # Logged here, under the node's own (namespaced) name.
            self.get_logger().fatal(f'cannot start: {type(exc).__name__}: {exc}')
            raise _CannotStart(str(exc), logged=True) from None
        unknown = params.unknown_parameters(self)
        if unknown:
            self.get_logger().warning(
                f'parameters given to {self.get_fully_qualified_name()} that it does not know, '
                f'ignored: {", ".join(unknown)} (a misspelt key, or a parameters file keyed for '
                'another node)')
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # rclpy's change_state raises for a transition the current state has not, and the
        # call is never answered: check first, answer success=false at once.
        self._change_state = self._service_change_state.callback
        self._service_change_state.callback = self._on_change_state
        self._throttle = {}
        self._stopping = False
        # Every ROS call of the node's own threads (publish, log) is made holding this lock
        # while _io_open is true; closing it is the first step of a stop.
        self._io = threading.Lock()
        self._io_open = False
        # The pareto_set thread's own gate (a slow grid must not hold up the answers' one).
        self._set_io = threading.Lock()
        self._set_open = False
        self._sets = None
        self._last_set = None
        self._set_lock = threading.Lock()
        self._reports = threading.Lock()
        self._active = False
        self._p = None
        self._service = None
        self._builder = None
        self._writers = None
        self._warmup = None
        self._worker = None
        self._answerer = None
        self._entities = []
        self._counters = {'errors': 0, 'ignored_requests': 0}
        self._last_error = ''
        self._configure_error = None
        self._lifecycle = _STATE_LABELS[State.PRIMARY_STATE_UNCONFIGURED]

    @property
    def finalized(self):
        """Return True once the node went through its shutdown transition."""
        return self._lifecycle == _STATE_LABELS[State.PRIMARY_STATE_FINALIZED]

    @property
    def autostart(self):
        """Return the ``autostart`` parameter."""
        return bool(self.get_parameter('autostart').value)

    # -- lifecycle -------------------------------------------------------------------

    def _on_change_state(self, request, response):
        """Answer ``change_state``: ``success=false`` at once for a transition not available."""
        wanted = request.transition
        state = self._state_machine.current_state[1]
        available = [(tid, label) for tid, label, *_ in self._state_machine.available_transitions]
        if not any((label == wanted.label) if wanted.label else (tid == wanted.id)
                   for tid, label in available):
            self._log('warn', f'change_state: no transition '
                      f'{wanted.label or wanted.id!r} from the {state} state (available: '
                      f'{", ".join(label for _, label in available) or "none"})', always=True)
            response.success = False
            return response
        try:
            return self._change_state(request, response)
        except Exception as exc:  # the state machine refused it after all: still an answer
            self._log('warn', f'change_state: {type(exc).__name__}: {exc}', always=True)
            response.success = False
            return response

    def on_configure(self, state):
        """Read the parameters, load ``map_yaml``, subscribe and start building."""
        self._configure_error = None
        try:
            values = {name: self.get_parameter(name).value for name, _, _ in params.PARAMETERS}
            self._setup(params.read(values))
        except (PlannerError, ParameterException, NameValidationException) as exc:
            self._configure_error = f'{type(exc).__name__}: {exc}'
        except Exception as exc:  # a bug: the transition fails, with the trace in the log
            self._configure_error = f'{type(exc).__name__}: {exc}'
            self.get_logger().error(traceback.format_exc())
        if self._configure_error is not None:
            self.get_logger().error(f'configure: {self._configure_error}')
            self._teardown(destroy=True)
            return TransitionCallbackReturn.FAILURE
        self._lifecycle = _STATE_LABELS[State.PRIMARY_STATE_INACTIVE]
        self._publish_status()
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        """Start answering."""
        result = super().on_activate(state)
        self._active = True
        self._lifecycle = _STATE_LABELS[State.PRIMARY_STATE_ACTIVE]
        self.get_logger().info('active: answering requests')
        self._publish_status()
        return result

    def on_deactivate(self, state):
        """Stop answering; the inputs and the database are kept."""
        self._active = False
        self._lifecycle = _STATE_LABELS[State.PRIMARY_STATE_INACTIVE]
        result = super().on_deactivate(state)
        self.get_logger().info('inactive: requests are not answered')
        self._publish_status()
        return result

    def on_cleanup(self, state):
        """Stop the work and release what configure created."""
        self._teardown(destroy=True)
        self._lifecycle = _STATE_LABELS[State.PRIMARY_STATE_UNCONFIGURED]
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        """Stop the work and release what configure created."""
        self._teardown(destroy=True)
        self._lifecycle = _STATE_LABELS[State.PRIMARY_STATE_FINALIZED]
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state):
        """Stop the work after a failed transition (the node goes back to unconfigured)."""
        self._teardown(destroy=True)
        self._lifecycle = _STATE_LABELS[State.PRIMARY_STATE_UNCONFIGURED]
        return TransitionCallbackReturn.SUCCESS

    # -- configure -------------------------------------------------------------------

    def _setup(self, p):
        self._p = p
        self._selection = p.selection
        # cost_format is the format of the cost_map topic; extra layers hold terrain costs.
        formats = {'cost_map': p.cost_format} if 'cost_map' in p.cost_layers else {}
        config = ServiceConfig(cost_layers=p.cost_layers, map_costs=p.cost_source == 'occupancy',
                               max_queued=p.max_queued_requests, max_ready=_REQUEST_QOS.depth,
                               request_timeout=p.request_timeout, max_cells=p.max_cells,
                               occupied_threshold=p.occupied_threshold,
                               allow_unknown=p.allow_unknown, unknown_cost=p.unknown_cost,
                               cost_formats=formats, goal_databases=p.goal_databases,
                               goal_databases_bytes=p.max_database_bytes,
                               alternatives=p.max_alternatives,
                               alternative_max_share=p.alternative_max_share,
                               alternative_corridor=p.alternative_corridor)
        self._service = PlanningService(config, self._deliver, self._on_event)
        # The hand-written CDR of paths and markers, checked against rclpy once: on any
        # difference the answers go out as message objects (slower, always right).
        self._writers = Writers.checked()
        if not self._writers.verified:
            self.get_logger().warning(f'{self._writers.detail}: publishing message objects '
                                      'instead of the hand-written CDR')
        cache = self._open_cache(p)
        self._warmup = KernelWarmup(config.num_costs)
        if self._warmup.state == 'unavailable':
            self.get_logger().warning(_numpy_only(self._warmup.detail))
        self._builder = DatabaseBuilder(self._service, p.straight, p.diagonal, p.method,
                                        p.max_labels, 'numpy', cache, p.build_threads,
                                        p.max_database_bytes, p.epsilon, p.repair_updates)
        self._worker = BuildWorker(self._service, self._builder, self._warmup,
                                   on_kernel=self._on_kernel)

        self._pub_front = self._lifecycle_publisher(Float64MultiArray, 'pareto_front',
                                                    _ANSWER_QOS)
        self._pub_paths = self._lifecycle_publisher(Path, 'pareto_paths', _PATHS_QOS)
        self._pub_markers = self._lifecycle_publisher(MarkerArray, 'pareto_markers',
                                                      _ANSWER_QOS)
        self._pub_set = self._lifecycle_publisher(OccupancyGrid, 'pareto_set', MAP_QOS)
        # Diagnostics also while inactive: a lifecycle manager and its users see the state.
        self._pub_diag = self._keep(self.create_publisher(DiagnosticArray, 'diagnostics',
                                                          _ANSWER_QOS))

        self._subscribe(OccupancyGrid, 'map', self._on_map, MAP_QOS)
        for topic in p.cost_layers:
            self._subscribe(OccupancyGrid, topic, partial(self._on_cost, topic), MAP_QOS)
        self._subscribe(PoseStamped, 'goal_pose', self._on_goal_pose, _REQUEST_QOS)
        self._subscribe(PoseArray, 'goal_poses', self._on_goal_poses, _REQUEST_QOS)
        # Request callbacks only hand the request over; in a group of their own, a map being
        # decoded does not hold them up.  Mutually exclusive: requests reach the service in
        # the order they arrived.
        requests = MutuallyExclusiveCallbackGroup()
        self._subscribe(PoseStamped, 'path_request', self._on_path_request, _REQUEST_QOS,
                        requests)
        if p.answer_initialpose:
            self._subscribe(PoseWithCovarianceStamped, 'initialpose', self._on_initialpose,
                            _REQUEST_QOS, requests)
        # get_plan waits for a database: its own group keeps the topics flowing.
        self._keep(self.create_service(GetPlan, 'get_plan', self._on_get_plan,
                                       qos_profile=_SERVICE_QOS,
                                       callback_group=MutuallyExclusiveCallbackGroup()))
        self._keep(self.create_timer(p.diagnostics_period,
                                     self._guard(self._publish_status, 'timer')))

        with self._io:
            self._io_open = True
        with self._set_io:
            self._set_open = True
        self._last_set = None
        self._sets = LatestOnly(self._publish_set, 'cellmap_planner_pareto_set').start()
        self._warmup.start()
        self._worker.start()
        self._answerer = threading.Thread(target=self._answer_loop,
                                          name='cellmap_planner_answers', daemon=True)
        self._answerer.start()
        self._load_startup_inputs(p)

    def _keep(self, entity):
        self._entities.append(entity)
        return entity

    def _lifecycle_publisher(self, msg_type, topic, qos):
        return self._keep(self.create_lifecycle_publisher(msg_type, topic, qos))

    def _subscribe(self, msg_type, topic, callback, qos, group=None):
        self._keep(self.create_subscription(msg_type, topic, self._guard(callback, topic), qos,
                                            callback_group=group))

    def _open_cache(self, p):
        """Open the database cache; a cache that cannot be used is reported, not fatal."""
        if not p.database_cache_dir:
            return None
        from ..store.db_cache import DatabaseCache
        try:
            cache = DatabaseCache(p.database_cache_dir, p.database_cache_max_bytes, 'numpy')
        except PlannerError as exc:
            self._fail('cache', exc, text=f'cache: {type(exc).__name__}: {exc} (running '
                       'without a database cache)')
            return None
        self.get_logger().info(
            f'database cache {cache.directory}: {len(cache.entries())} files, '
            f'{cache.total_bytes() / 2 ** 20:.1f} of {p.database_cache_max_bytes / 2 ** 20:g} '
            'MiB')
        return cache

    def _on_set_parameters(self, changes):
        values = {'selection': None, 'selection_weights': None}
        for change in changes:
            if change.name in values:
                values[change.name] = change.value
        if all(v is None for v in values.values()):
            return SetParametersResult(successful=True)
        name = values['selection'] if values['selection'] is not None \
            else self.get_parameter('selection').value
        weights = values['selection_weights'] if values['selection_weights'] is not None \
            else self.get_parameter('selection_weights').value
        topics = self.get_parameter('extra_cost_topics').value or []
        try:
            self._selection = params.selection_from(name, weights, 2 + len(topics))
        except PlannerError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # -- start-up inputs -------------------------------------------------------------

    def _import_io(self, module, p):
        """Import a map-file module, or say in one line which package it needs."""
        try:
            if module == 'demo_world':
                from ..io import demo_world
                return demo_world
            from ..io import maps
            return maps
        except ImportError as exc:
            name, pip, rosdep = _OPTIONAL.get((exc.name or '').split('.')[0],
                                              (exc.name, f'pip install {exc.name}', exc.name))
            raise InvalidParameter(
                f'map_yaml: {p.map_yaml!r} needs the Python package {name} ({pip}, or pip '
                f"install 'cellmap_planner[maps]'; rosdep key {rosdep})") from None

    def _load_startup_inputs(self, p):
        if p.map_yaml == '':
            return
        stamp = _stamp(self.get_clock().now().to_msg())
        if p.map_yaml == DEMO_MAP:
            world = self._import_io('demo_world', p).load_demo_world()
            gm = world.grid
            grid = grid_from_array(gm.occupancy, gm.resolution, gm.origin, gm.frame_id,
                                   'demo map', p.max_cells)
            cost = grid_from_array(world.cost, gm.resolution, gm.origin, gm.frame_id,
                                   'demo cost grid', p.max_cells)
            goal_xy = grid.geometry.cell_centre(*(int(v) for v in world.goal_cell))
            source = 'the demo world'
        else:
            maps = self._import_io('maps', p)
            gm = maps.load_map(p.map_yaml)
            grid = grid_from_array(gm.occupancy, gm.resolution, gm.origin, gm.frame_id,
                                   p.map_yaml, p.max_cells)
            cost = None
            if p.cost_file:
                free = occupancy_to_free(gm.occupancy, p.occupied_threshold, p.allow_unknown)
                values = maps.load_cost(p.cost_file, gm, free=free)
                if values.ndim != 2 or values.max(initial=0) > 100:
                    raise InvalidGrid(f'{p.cost_file}: expected one cost layer of values '
                                      f'0..100, got shape {values.shape} and values up to '
                                      f'{int(values.max(initial=0))}')
                cost = grid_from_array(values, gm.resolution, gm.origin, gm.frame_id,
                                       p.cost_file, p.max_cells)
            goal_xy = None
            source = f"'{p.map_yaml}'"
        if p.initial_goal is not None:
            goal_xy = p.initial_goal
        self._service.set_map(GridInput(grid.geometry, grid.data, stamp))
        if cost is not None and 'cost_map' in p.cost_layers:
            self._service.set_cost('cost_map', GridInput(cost.geometry, cost.data, stamp))
        if goal_xy is not None:
            pose = Pose()
            pose.position.x, pose.position.y = float(goal_xy[0]), float(goal_xy[1])
            self._service.set_goal(self._goal((pose,), grid.geometry.frame_id, 'initial goal',
                                              stamp))
        self.get_logger().info(f'loaded {source}: {grid.geometry.describe()}')

    # -- callbacks -------------------------------------------------------------------

    def _guard(self, fn, where):
        """Wrap a callback so that nothing it raises can stop the node."""
        def callback(*args):
            if self._service is None or self._service.stopped:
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
        return callback

    def _on_map(self, msg):
        grid = decode_grid(msg, 'map', self._p.max_cells)
        if self._service.set_map(GridInput(grid.geometry, grid.data, _stamp(msg.header.stamp))):
            self._publish_status()

    def _on_cost(self, topic, msg):
        grid = decode_grid(msg, topic, self._p.max_cells)
        if self._service.set_cost(topic, GridInput(grid.geometry, grid.data,
                                                   _stamp(msg.header.stamp))):
            self._publish_status()

    def _goal(self, poses, frame_id, source, stamp):
        """Return the service's Goal of some poses (checked against each map)."""
        poses = tuple(poses)
        if not poses:
            raise InvalidGoal(f'{source}: no pose given (empty goal set)')
        for i, pose in enumerate(poses):
            p = pose.position
            if not all(math.isfinite(v) for v in (p.x, p.y, p.z)):
                label = source if len(poses) == 1 else f'{source}[{i}]'
                raise InvalidGoal(f'{label}: position ({p.x}, {p.y}, {p.z}) is not finite')
        radius = self._p.goal_radius
        key = ('poses', frame_id, radius,
               tuple((p.position.x, p.position.y, p.position.z) for p in poses))

        def resolve(geometry, free):
            return goal_cells(poses, frame_id, geometry, free, radius, source)
        return Goal(resolve, key, source, stamp)

    def _on_goal_pose(self, msg):
        self._set_goal((msg.pose,), msg.header, 'goal_pose')

    def _on_goal_poses(self, msg):
        self._set_goal(msg.poses, msg.header, 'goal_poses')

    def _set_goal(self, poses, header, source):
        stamp = _stamp(header.stamp)
        before = self._service.status().generation
        self._service.set_goal(self._goal(poses, header.frame_id, source, stamp))
        if self._service.status().generation != before:
            self._publish_status()

    def _request(self, pose, header, source, service=False, timeout=None):
        frame_id = header.frame_id

        def start(geometry, free):
            return pose_to_cell(pose, frame_id, geometry, 'start', source, free)
        call = _Call(header.stamp, service)
        stamp = _stamp(header.stamp)
        # A topic request is taken once per stamp and pose: a client sends one again while
        # nothing of its answer came (DDS may drop a request sent right after matching).
        # Unstamped requests are all answered.
        key = None
        if not service and stamp != (0, 0):
            p, q = pose.position, pose.orientation
            key = (source, frame_id, stamp, p.x, p.y, p.z, q.x, q.y, q.z, q.w)
        # get_plan returns one route of the front: no counts nor coverage to compute.
        return Request(start, source, stamp, timeout, call, routes_only=service, key=key), call

    def _on_path_request(self, msg):
        self._submit(msg.pose, msg.header, 'path_request')

    def _on_initialpose(self, msg):
        self._submit(msg.pose.pose, msg.header, 'initialpose')

    def _submit(self, pose, header, source):
        if not self._active:
            self._not_answered(source)
            return
        self._service.submit(self._request(pose, header, source)[0])

    def _not_answered(self, source):
        """
        Report a request that comes while the node is not active.

        A topic request gets no answer messages (the answer publishers are
        lifecycle publishers, inactive too), get_plan an empty path: one WARN
        line every few seconds with the count, and a diagnostics status with
        Nav2's code.
        """
        self._counters['ignored_requests'] += 1
        if self._stopping:
            return              # the node is going away: nothing to say to anyone
        n = self._counters['ignored_requests']
        exc = NotReady(f'{source}: not answered, the node is {self._lifecycle}')
        self._fail(source, exc, level='warn',
                   text=f'{source}: NotReady: not answered, the node is {self._lifecycle} '
                   f'({n} requests not answered so far; activate it to answer requests)',
                   throttle='inactive')

    def _on_get_plan(self, request, response):
        response.plan = Path()
        response.plan.header.stamp = request.start.header.stamp
        service = self._service
        if service is None or service.stopped:
            return response
        try:
            if not self._active:
                self._not_answered('get_plan')
                return response
            goal = self._goal((request.goal.pose,), request.goal.header.frame_id,
                              'get_plan goal', _stamp(request.goal.header.stamp))
            req, call = self._request(request.start.pose, request.start.header, 'get_plan',
                                      service=True, timeout=self._p.get_plan_timeout)
            service.submit(req, goal=goal)
            # The service fails the request at its timeout; this bound is a last resort.
            if not call.done.wait(self._p.get_plan_timeout + 5.0):
                service.withdraw(req, PlannerTimedOut('get_plan: no answer in time'))
            outcome, call.outcome = call.outcome, None
            if outcome is not None:
                outcome.request.outcome = None      # see _deliver
                if outcome.ok:
                    response.plan = outcome.payload
        except PlannerError as exc:
            self._fail('get_plan', exc, level='warn')
        except Exception as exc:  # never let a bug kill the service
            self._fail('get_plan', exc, trace=traceback.format_exc())
        return response

    # -- answers ---------------------------------------------------------------------

    def _answer_loop(self):
        service = self._service
        while not service.stopped:
            try:
                service.serve_next(self._render, timeout=0.2)
            except Exception as exc:  # a bug must not stop the answers: report it
                try:
                    self._fail('answers', exc, trace=traceback.format_exc())
                except Exception:
                    traceback.print_exc()

    def _tag(self, served):
        return answer_tag(served.db.fingerprint, served.generation,
                          self._service.provenance(served))

    def _render(self, req, served, result):
        """Turn a query into what is published (in the answer thread, without locks)."""
        call = req.payload
        geometry = served.geometry
        if call.service:
            index = select_route(result.front, self._selection)
            self._debug(lambda: f'get_plan: route {index} of {len(result.front)} '
                        f'({params.selection_text(self._selection)}), objectives '
                        f'{[int(v) for v in result.front[index]]}')
            return route_to_path(result.routes[index], geometry, call.stamp)
        tag = self._tag(served)
        set_stamp, fields = self._coverage_stamp(result.coverage, geometry, call.stamp)
        rows = getattr(result, 'rows', None)
        for name, make in (
                ('pareto_front', lambda: self._front_message(
                    result.front, result.counts, geometry.resolution, tag, call.stamp,
                    paths=len(result.routes), pareto_set=set_stamp, rows=rows,
                    front_size=getattr(result, 'front_size', None))),
                ('pareto_paths', lambda: [self._path_bytes(r, geometry, call.stamp)
                                          for r in result.routes]),
                ('pareto_markers', lambda: self._markers(result, geometry, call.stamp, tag))):
            try:
                fields[name] = make()
            except Exception as exc:  # one field lost, the others still go out
                exc.trace = traceback.format_exc()
                fields[name] = exc
        return fields

    def _coverage_stamp(self, coverage, geometry, stamp):
        """
        Return ``(stamp, fields)``: the ``pareto_set`` grid that will hold ``coverage``.

        The stamp of the last grid handed over when the coverage is the same
        (nothing new to publish: ``fields`` is empty), else ``stamp``, and
        ``fields`` holds the new grid under ``'pareto_set'``: it goes to the
        pareto_set thread only if the answer is delivered
        (:meth:`_hand_over_set`), since an answer computed from a database
        that the inputs left meanwhile is computed again.
        """
        with self._set_lock:
            last = self._last_set
            if last is not None and last[0] == geometry and np.array_equal(last[1], coverage):
                return last[2], {}
            item = (geometry, coverage, _stamp(stamp))
            return item[2], {'pareto_set': item}

    def _hand_over_set(self, item):
        """Make ``item`` the last grid handed over and give it to the pareto_set thread."""
        with self._set_lock:
            self._last_set = item
            self._sets.put(item)

    def _publish_set(self, item):
        """Publish one ``pareto_set`` grid (the pareto_set thread)."""
        geometry, coverage, stamp = item
        msg = coverage_to_grid(coverage, geometry, stamp)
        with self._set_io:
            if not self._set_open:
                return
            try:
                self._pub_set.publish(msg)
            except Exception as exc:  # the context went away under a stop
                if rclpy.ok():
                    traceback.print_exception(type(exc), exc, exc.__traceback__)

    def _front_message(self, front, counts, resolution, tag, stamp, **more):
        """
        Return the ``pareto_front`` array: floats (inf beyond range) and exact counts.

        An approximate database (``counts`` None) gives NaN counts and no exact ones;
        ``more`` are the other dimensions of :func:`cellmap_planner.answer.front_layout`.
        """
        return front_to_array(front, counts, self._p.straight, resolution, tag,
                              num_costs=self._service.config.num_costs, request=_stamp(stamp),
                              **more)

    def _path_bytes(self, route, geometry, stamp):
        try:
            return self._writers.path(route, geometry, stamp)
        except Exception:  # the message objects then (slower, same message)
            return route_to_path(route, geometry, stamp)

    def _markers(self, result, geometry, stamp, tag):
        args = (result.routes, result.front, result.counts, geometry, self._p.straight, stamp)
        try:
            return self._writers.markers(*args, database=tag)
        except Exception:
            return route_markers(*args, database=tag)

    def _deliver(self, outcome):
        """
        Publish an outcome (the service calls this with its lock held).

        The request and its outcome point to each other (``req.outcome``): the
        node breaks that cycle once the answer is out, so that the answer's
        arrays and the database it holds are freed at once, not at the next
        full garbage collection (measured: 0.7 to 2 GB resident on a 1000 x
        1000 costmap republished every second, answered twice a second).
        """
        try:
            self._publish_outcome(outcome)
        finally:
            if not outcome.request.payload.service:
                outcome.request.outcome = None

    def _publish_outcome(self, outcome):
        req = outcome.request
        call = req.payload
        if call.service:
            call.outcome = outcome
            if not outcome.ok:
                self._fail(req.source, outcome.error, level='warn', trace=outcome.trace)
            call.done.set()
            return
        if not outcome.ok:
            self._fail(req.source, outcome.error, level='warn', trace=outcome.trace)
            self._publish_empty(req, outcome.served, outcome.error)
            return
        fields = outcome.payload
        if isinstance(fields.get('pareto_set'), tuple):
            self._hand_over_set(fields['pareto_set'])
        lost = {name: value for name, value in fields.items() if isinstance(value, Exception)}
        markers = fields['pareto_markers']
        if 'pareto_markers' in lost:    # still the answer's stamp and tag, without routes
            markers = clear_markers(outcome.served.geometry.frame_id, call.stamp,
                                    self._tag(outcome.served))
        with self._io:
            if not self._io_open:
                return
            try:
                if 'pareto_front' not in lost:
                    self._pub_front.publish(fields['pareto_front'])
                if 'pareto_paths' not in lost:
                    for path in fields['pareto_paths']:
                        self._pub_paths.publish(path)
                self._pub_markers.publish(markers)
            except Exception as exc:  # the context went away under a stop
                if rclpy.ok():
                    traceback.print_exception(type(exc), exc, exc.__traceback__)
        for name, exc in lost.items():
            self._fail(name, exc, trace=getattr(exc, 'trace', None),
                       text=f'{name}: {type(exc).__name__}: {exc} (the other fields of the '
                       'answer were published)')
        self._debug(lambda: f'{req.source}: answered start cell '
                    f'{tuple(int(v) for v in outcome.result.start[0])} with '
                    f'{len(outcome.result.front)} Pareto-optimal routes')

    def _publish_empty(self, req, served, error=None):
        """Publish the empty answer of a failed request (lock of the service held)."""
        call = req.payload
        status = self._service.status()
        geometry = served.geometry if served is not None else None
        if geometry is None and status.served is not None:
            geometry = status.served.geometry
        tag = self._tag(served) if served is not None else ''
        k = self._service.config.num_costs
        if error is not None:
            error = (getattr(error, 'error_code', NAV2_UNKNOWN),
                     f'{type(error).__name__}: {error}')
        set_stamp = None
        if geometry is not None:
            set_stamp, grid = self._coverage_stamp(np.zeros(geometry.shape, dtype=bool),
                                                   geometry, call.stamp)
            if grid:
                self._hand_over_set(grid['pareto_set'])
        front = self._front_message(np.zeros((0, 1 + k), dtype=np.int64), [], 1.0, tag,
                                    call.stamp, paths=0, pareto_set=set_stamp, error=error)
        frame = geometry.frame_id if geometry is not None else ''
        with self._io:
            if not self._io_open or self._service.stopped:
                return
            try:
                self._pub_front.publish(front)
                self._pub_markers.publish(clear_markers(frame, call.stamp, tag))
            except Exception as exc:  # the context went away under a stop
                if rclpy.ok():
                    traceback.print_exception(type(exc), exc, exc.__traceback__)

    # -- reporting -------------------------------------------------------------------

    def _on_event(self, event):
        """Report what the service, its builder or its cache says (service lock held)."""
        if event.level == 'info':
            if event.values.get('repeat'):
                # A new cost grid of the same map and goal (a live costmap: every second).
                self._debug(lambda: event.message)
            else:
                self._log('info', event.message)
            self._publish_status()
        else:
            self._fail(event.where, event.error, level=event.level, text=event.message,
                       trace=getattr(event.error, 'trace', None))

    def _on_kernel(self):
        w = self._warmup
        if w.state == 'loaded':
            self._log('info', f'numba kernels compiled and loaded in {w.seconds:.2f} s: '
                      'building with them from now on')
        else:
            self._log('warn', _numpy_only(w.detail))
        self._publish_status()

    def _log(self, level, text, always=False, throttle=None):
        """
        Log one line (unless the node is stopping; ``always``: even then).

        ``throttle``: a key; the lines of one key come at most every
        ``_THROTTLE_SECONDS``, the others are dropped.  Return False for a
        line dropped so.
        """
        if throttle is not None:
            now = time.monotonic()
            if now < self._throttle.get(throttle, -math.inf):
                return False
            self._throttle[throttle] = now + _THROTTLE_SECONDS
        if always:
            self._emit(level, text)
            return True
        with self._io:
            if self._io_open:
                self._emit(level, text)
        return True

    def _emit(self, level, text):
        log = self.get_logger()
        # One call site per severity: rclpy refuses two severities from one line of code.
        if level == 'warn':
            log.warning(text)
        elif level == 'error':
            log.error(text)
        else:
            log.info(text)

    def _debug(self, message):
        """
        Log ``message()`` at debug level; the text is built only when it is shown.

        At tens of requests per second, rclpy's logging (it inspects its caller)
        would cost about a millisecond per answer at info level.
        """
        logger = self.get_logger()
        if logger.is_enabled_for(LoggingSeverity.DEBUG):
            with self._io:
                if self._io_open:
                    logger.debug(message())

    def _fail(self, where, exc, level='error', trace=None, text=None, throttle=None):
        """
        Report one failure: one log line and a status on diagnostics.

        ``throttle``: see :meth:`_log`; a failure whose line is dropped gets no
        status either (a burst of requests to an inactive node publishes one).
        """
        text = text or f'{where}: {type(exc).__name__}: {exc}'
        if not self._log(level, text, throttle=throttle):
            return
        if trace:
            self._debug(lambda: trace)
        code = getattr(exc, 'error_code', 200)
        event = {'event': where, 'error_type': type(exc).__name__, 'error_code': code}
        if isinstance(exc, DatabaseTooLarge):
            event.update(labels_at_stop=exc.labels, max_labels=exc.max_labels)
        self._publish_status(level=DiagnosticStatus.WARN if level == 'warn'
                             else DiagnosticStatus.ERROR, message=text, event=event,
                             error=text)

    def _kernel_text(self):
        w, b = self._warmup, self._builder
        if w is None or b is None:
            return ''
        if w.state == 'compiling' or w.state == 'compiled':
            return f'{b.kernel} (numba compiling)'
        if w.state in ('unavailable', 'failed') and b.kernel == 'numpy':
            return 'numpy (numba unavailable)'
        return b.kernel

    def _status_values(self, status):
        served = status.served
        db = served.db if served is not None else None
        w, b = self._warmup, self._builder
        counters = status.counters
        cache = b.cache if b is not None else None
        return {
            'state': status.state,
            'lifecycle': self._lifecycle,
            'reason': status.reason,
            'generation': status.generation,
            'goal': self._service.describe_goal(status.goal),
            'map': status.map_text,
            'inputs': status.inputs,
            'answers_from': status.answers_from,
            'labels': db.num_labels if db is not None else status.labels,
            'build_seconds': f'{db.build_seconds:.3f}' if db is not None else '',
            'database_mb': f'{db.nbytes / 2 ** 20:.1f}' if db is not None else '',
            'build_peak_mb': f'{db.build_bytes / 2 ** 20:.1f}'
            if db is not None and db.build_bytes is not None else '',
            'max_database_mb': f'{self._p.max_database_bytes / 2 ** 20:g}'
            if self._p.max_database_bytes is not None else '0',
            'goal_databases': status.goal_databases,
            'goal_databases_mb': f'{status.goal_databases_bytes / 2 ** 20:.1f}',
            'fingerprint': db.fingerprint if db is not None else '',
            'database_source': served.source if served is not None else '',
            'database_seconds': f'{served.seconds:.3f}' if served is not None else '',
            'building_generation': status.building,
            'pending_generation': status.pending,
            'queued_requests': status.queued,
            'incoming_requests': status.ready,
            'answered_requests': counters.get('answered', 0),
            'failed_requests': counters.get('failed_requests', 0),
            'answers_reused': counters.get('answers_reused', 0),
            'repeated_requests': counters.get('repeated_requests', 0),
            'ignored_requests': self._counters['ignored_requests'],
            'errors': self._counters['errors'],
            'last_error': self._last_error,
            'selection': params.selection_text(self._selection),
            'answer_writer': ('cdr' if self._writers.verified else 'objects')
            if self._writers is not None else '',
            'cost_format': self._p.cost_format,
            'kernel': self._kernel_text(),
            'build_threads': b.threads if b is not None else '',
            'numba': w.detail if w is not None and w.state in ('unavailable', 'failed')
            else (w.state if w is not None else ''),
            'warmup_seconds': f'{w.seconds:.3f}' if w is not None and w.seconds is not None
            else ('0.000' if w is not None and w.state in ('unavailable', 'failed') else ''),
            'builds': counters.get('builds', 0),
            'repairs': counters.get('repairs', 0),
            'repair_fallbacks': b.counters['repair_fallbacks'] if b is not None else 0,
            'last_repair': _repair_text(b.last_repair) if b is not None else '',
            'repair_cpu_seconds': f'{b.repair_cpu_seconds:.3f}' if b is not None else '',
            'cancelled_builds': counters.get('cancelled_builds', 0),
            'superseded_builds': counters.get('superseded_builds', 0),
            'failed_builds': counters.get('failed_builds', 0),
            'cache': cache.directory if cache is not None else 'off',
            'cache_bytes': b.cache_bytes if b is not None else 0,
            'cache_hits': counters.get('cache_hits', 0),
            'cache_rejected': b.counters['cache_rejected'] if b is not None else 0,
            'cache_saves': b.counters['cache_saves'] if b is not None else 0,
            'cache_skipped': b.counters['cache_skipped'] if b is not None else 0,
            'cache_evicted': b.counters['cache_evicted'] if b is not None else 0,
        }

    def _publish_status(self, level=None, message=None, event=None, error=None):
        """
        Publish the state on diagnostics; with ``error`` (its text), count one failure.

        Counting and publishing happen under one lock, so that the status that
        first shows ``errors = n`` comes after the one of the n-th failure.
        The service's snapshot is taken first, outside that lock (lock order:
        service, then reports, then the gate).
        """
        service = self._service
        if service is None or self._p is None:
            return
        status = service.status()
        if level is None:
            level = {'ready': DiagnosticStatus.OK, 'failed': DiagnosticStatus.ERROR}.get(
                status.state, DiagnosticStatus.WARN)
            message = 'database ready' if status.state == 'ready' else (
                status.reason or status.state)
            if not self._active and self._lifecycle != 'finalized':
                # A node that does not answer is not OK, whatever its database.
                level = max(level, DiagnosticStatus.WARN)
                message = f'{self._lifecycle}: not answering requests ({message})'
        with self._reports:
            if error is not None:
                self._counters['errors'] += 1
                self._last_error = error
            values = self._status_values(status)
            if event:
                values.update(event)
            self._send_status(level, message, values)

    def _send_status(self, level, message, values):
        with self._io:
            if not self._io_open:
                return
            try:
                msg = diagnostic_array([(level, _STATUS_NAME, message, values)],
                                       self.get_clock().now().to_msg())
                self._pub_diag.publish(msg)
            except Exception as exc:  # the context went away under a stop
                if rclpy.ok():
                    traceback.print_exception(type(exc), exc, exc.__traceback__)

    # -- stopping --------------------------------------------------------------------

    def stop(self):
        """
        Stop the node's own work before it is destroyed; return True when all of it ended.

        In this order: the service stops (builds are cancelled, waiting
        requests fail and waiting get_plan calls return), the compile child
        is killed, the gate of the node's ROS calls closes, the answer and
        build threads are joined (bounded).  Idempotent.
        """
        return self._teardown(destroy=False)

    def _teardown(self, destroy):
        self._stopping = True
        self._active = False
        if self._service is not None:
            self._service.stop()
        if self._warmup is not None:
            self._warmup.stop()
        with self._io:
            self._io_open = False
        with self._set_io:
            self._set_open = False
        ended = True
        deadline = time.monotonic() + _JOIN_SECONDS
        if self._sets is not None:
            ended &= self._sets.stop(_JOIN_SECONDS)
        for thread in (self._answerer, self._worker):
            if thread is None:
                continue
            if isinstance(thread, BuildWorker):
                ended &= thread.stop(max(0.0, deadline - time.monotonic()))
            elif thread.ident is not None:
                thread.join(max(0.0, deadline - time.monotonic()))
                ended &= not thread.is_alive()
        if destroy:
            for entity in reversed(self._entities):
                self._destroy(entity)
            self._entities = []
        return ended

    def _destroy(self, entity):
        try:
            if entity in self._managed_entities:
                self.destroy_lifecycle_publisher(entity)
            elif hasattr(entity, 'timer_period_ns'):
                self.destroy_timer(entity)
            elif hasattr(entity, 'srv_type'):
                self.destroy_service(entity)
            elif hasattr(entity, 'msg_type') and hasattr(entity, 'callback'):
                self.destroy_subscription(entity)
            else:
                self.destroy_publisher(entity)
        except Exception:  # already gone with the context
            pass

    def destroy_node(self):
        """Stop the node's work, then destroy the node."""
        self.stop()
        return super().destroy_node()


def main(args=None):
    """Run the node until Ctrl-C, SIGTERM or shutdown; return the exit code."""
    # A crash in native code (DDS, numpy) then leaves a Python traceback in the log.
    faulthandler.enable()
    fix_mmap_threshold()
    rclpy.init(args=args)
    node = executor = None
    code = 0
    try:
        node = PlannerNode()
        executor = CallbackPool(num_threads=3)
        executor.add_node(node)
        if node.autostart:
            configured = node.trigger_configure() == TransitionCallbackReturn.SUCCESS
            if not configured:
                raise _CannotStart(node._configure_error or 'configure failed')
            node.trigger_activate()
        while rclpy.ok() and not node.finalized:
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _CannotStart as exc:
        if not exc.logged:
            _logger(node).fatal(f'cannot start: {exc}')
        code = 1
    except (PlannerError, ParameterException, NameValidationException) as exc:
        _logger(node).fatal(f'cannot start: {type(exc).__name__}: {exc}')
        code = 1
    finally:
        # rclpy's signal handlers run a thread of their own: stop it now, not in the
        # interpreter's teardown.  A second signal must not cut the (bounded) stop short.
        uninstall_signal_handlers()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
        ended = True
        if node is not None:
            ended = node.stop()
        if executor is not None:
            ended &= executor.join(_JOIN_SECONDS)
        if node is not None:
            node.destroy_node()
        if executor is not None:
            executor.shutdown(timeout_sec=0.0)
        rclpy.try_shutdown()
        # The middleware's participant and its threads go now, in this thread, rather than
        # whenever the interpreter's teardown collects the context.
        rclpy.get_default_context().destroy()
    if not ended:
        # A thread of ours still computes (a numba compile that cannot be interrupted): leave
        # without the interpreter's teardown, which would run under it.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


class _CannotStart(Exception):
    """The node could not start (parameters, or configure); ``logged``: it said so already."""

    def __init__(self, text, logged=False):
        super().__init__(text)
        self.logged = logged


def _logger(node):
    """Return the node's logger (its namespaced name), or the bare name's without a node."""
    return node.get_logger() if node is not None else rclpy.logging.get_logger(NODE_NAME)


if __name__ == '__main__':
    sys.exit(main())
