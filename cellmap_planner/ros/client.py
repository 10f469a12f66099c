"""
A client of the planner node: send a start, get back the whole answer, or a clear timeout.

For nodes that ask ``cellmap_planner`` for routes.  It imports rclpy and the
message packages, the answer format (:mod:`cellmap_planner.answer`) and the
Path reader of :mod:`cellmap_planner.ros.fast_cdr`, never the node::

    import rclpy
    from cellmap_planner.ros.client import PlannerClient

    rclpy.init()
    node = rclpy.create_node('my_client')
    client = PlannerClient(node)
    client.wait_for_planner(timeout=10.0)
    answer = client.plan(1.5, 2.0, timeout=10.0)     # a PlannerAnswer
    answer.table        # one row per route: length_m, cost_1.., path_count
    answer.paths[0]     # (L, 7) float64: x y z qx qy qz qw of the shortest route

How it holds: the answers of every client arrive on the same topics, so
each request gets a stamp of this client's own (strictly increasing) and
only the messages of its pending stamps are kept.  ``pareto_front``
announces how many ``pareto_paths`` messages follow (``paths``) and which
request it answers (``request``); the Paths, taken as raw bytes and read
straight into numpy (:func:`~cellmap_planner.ros.fast_cdr.deserialize_path`:
microseconds for a thousand poses, where rclpy's message objects take tens
of milliseconds), are gathered by their stamp.  A request is complete when
its front and every one of its Paths came; an empty answer (a failure)
raises :class:`EmptyAnswer` with the node's error code and reason; none in
time raises :class:`AnswerTimeout`, which says what was missing.

A request can be lost on its way: the client's publisher sees the node's
subscription before the node's subscription has matched the publisher (DDS
discovery is not symmetric, and a VOLATILE reader drops what came before it
matched the writer), most often when a client asks right after it started.
So while nothing of its answer has come, the client publishes the same
request again every ``resend_period`` seconds (default
:data:`RESEND_PERIOD`; 0: never); the node takes a request once per stamp
and pose, so a resend never costs a second answer.  The
subscriptions use the QoS the README states for whole answers: RELIABLE,
``pareto_paths`` with a history of :data:`PATHS_DEPTH` (at least the Paths
of one answer), ``pareto_front`` of :data:`ANSWER_DEPTH`.

``PlannerClient(node, coverage=True)`` also waits, up to ``coverage_wait``
seconds (default :data:`COVERAGE_WAIT`) once the routes are in, for the answer's
``pareto_set`` grid (the front names its stamp).  That grid is latched and
the node publishes only the newest coverage, so with many clients an older
one may never come: then :attr:`PlannerAnswer.coverage` is None rather than
a timeout.
"""

from dataclasses import dataclass
import threading
import time

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from .convert import decode_grid
from .fast_cdr import deserialize_path
from ..answer import front_answer, parse_inputs, Stamp
from ..errors import NAV2_UNKNOWN, PlannerError, PlannerTimedOut

__all__ = ['ANSWER_DEPTH', 'AnswerTimeout', 'COVERAGE_WAIT', 'EmptyAnswer', 'PATHS_DEPTH',
           'PlannerAnswer', 'PlannerClient', 'RESEND_PERIOD']

#: History of the ``pareto_paths`` subscription: more Paths than any answer holds.
PATHS_DEPTH = 1000
#: History of the ``pareto_front`` subscription and of the request publisher.
ANSWER_DEPTH = 50
#: Seconds a ``coverage=True`` client waits for the coverage once the routes are in.
COVERAGE_WAIT = 2.0
#: Seconds between two sends of a request of which nothing has come back yet.
RESEND_PERIOD = 1.0
_RELIABLE = QoSProfile(depth=ANSWER_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
_PATHS = QoSProfile(depth=PATHS_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
_LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class AnswerTimeout(PlannerTimedOut):
    """No whole answer in time; the message says what had come (front, paths)."""


class EmptyAnswer(PlannerError):
    """
    The node answered with an empty front (a failure).

    ``error_code`` is the node's Nav2 code of the failure (``UNKNOWN`` when
    the node did not say), ``reason`` its text.
    """

    def __init__(self, message, error_code=NAV2_UNKNOWN, reason=''):
        super().__init__(message)
        self.error_code = error_code
        self.reason = reason


@dataclass(frozen=True, eq=False)
class PlannerAnswer:
    """
    One whole answer of the planner node.

    Attributes
    ----------
    stamp : Stamp
        The request's stamp (every Path of the answer carries it).
    frame_id : str
        The frame of the Paths (the map's).
    columns : list of str
        Names of the columns of ``table``: ``length_m``, ``cost_1``...,
        ``path_count``.
    table : ndarray of float64, shape (m, len(columns))
        One row per route, in front order (ascending length).
    counts : list of int or None
        The exact number of optimal paths of each route (None: an
        approximate database).
    paths : tuple of ndarray
        One (L, 7) float64 array per route, in the order of ``table``:
        position x, y, z and orientation x, y, z, w of each pose.
    tag : str
        The answer's tag: the database and the stamps of its inputs.
    inputs : dict
        ``{input name: Stamp}`` read from the tag.
    rows : list of int or None
        With the node's alternatives: each route's row in the full front.
    front_size : int
        Rows of the full front.
    coverage : GridMap or None
        The Pareto set (``coverage=True``): cells of value 100 lie on some
        optimal path.
    seconds : float
        From the request to the whole answer [s].

    """

    stamp: Stamp
    frame_id: str
    columns: list
    table: np.ndarray
    counts: list
    paths: tuple
    tag: str
    inputs: dict
    rows: list
    front_size: int
    coverage: object
    seconds: float

    def xy(self, i):
        """Return the positions of route ``i``: float64 (L, 2) of x, y [m]."""
        return self.paths[i][:, :2]


class _Pending:
    """What has come for one request: the front, the Paths, the coverage."""

    __slots__ = ('sent', 'msg', 'sends', 'last_send', 'front', 'paths', 'grid', 'routed', 'done')

    def __init__(self):
        self.sent = time.monotonic()
        self.msg = None         # the request, sent again while nothing of its answer came
        self.sends = 0
        self.last_send = self.sent
        self.front = None
        self.paths = []
        self.grid = None
        self.routed = None      # time.monotonic() once the front and every Path came
        self.done = threading.Event()


class PlannerClient:
    """
    Request plans from the planner node on ``node``; gather and decode whole answers.

    ``node`` is the caller's rclpy node (its subscriptions and publisher are
    added to it); ``namespace`` prefixes the topic names (the node's, when
    it runs in a namespace).  :meth:`plan` spins an executor until the
    answer is complete: the one given, or one of the client's own for a node
    that nothing else spins.  A node spun elsewhere (another thread's
    executor) uses :meth:`send` and :meth:`wait` instead.  A request of
    which nothing came back is sent again every ``resend_period`` seconds.
    """

    def __init__(self, node, namespace='', coverage=False, coverage_wait=COVERAGE_WAIT,
                 resend_period=RESEND_PERIOD):
        self.node = node
        self.coverage = bool(coverage)
        self.coverage_wait = float(coverage_wait)
        self.resend_period = float(resend_period)
        prefix = namespace.rstrip('/') + '/' if namespace else ''
        self._lock = threading.Lock()
        self._pending = {}
        self._last_stamp = 0
        self._grids = {}
        self._request = node.create_publisher(PoseStamped, prefix + 'path_request', _RELIABLE)
        self._subs = [
            node.create_subscription(Float64MultiArray, prefix + 'pareto_front', self._on_front,
                                     _RELIABLE),
            node.create_subscription(Path, prefix + 'pareto_paths', self._on_path, _PATHS,
                                     raw=True),
        ]
        if self.coverage:
            self._subs.append(node.create_subscription(OccupancyGrid, prefix + 'pareto_set',
                                                       self._on_grid, _LATCHED))
        self._executor = None

    # -- callbacks --------------------------------------------------------------------

    def _on_front(self, msg):
        try:
            answer = front_answer(msg)
        except PlannerError:
            return          # not an answer this client can read
        with self._lock:
            pending = self._pending.get(answer.request)
            if pending is not None and pending.front is None:
                pending.front = answer
                self._check(pending)

    def _on_path(self, data):
        try:
            path = deserialize_path(data)
        except ValueError:
            return
        with self._lock:
            pending = self._pending.get(Stamp(*path.stamp))
            if pending is not None:
                pending.paths.append(path)
                self._check(pending)

    def _on_grid(self, msg):
        stamp = Stamp(int(msg.header.stamp.sec), int(msg.header.stamp.nanosec))
        with self._lock:
            self._grids = {stamp: msg}      # latched: only the newest one is kept
            for pending in self._pending.values():
                self._check(pending)

    def _check(self, pending):
        """Mark ``pending`` done once its front, its Paths (and its coverage) are in."""
        front = pending.front
        if front is None or front.paths is None or len(pending.paths) < front.paths:
            return
        if pending.routed is None:
            pending.routed = time.monotonic()
        if self.coverage and len(front.table) and front.pareto_set is not None:
            pending.grid = self._grids.get(front.pareto_set)
            if pending.grid is None:
                return
        pending.done.set()

    def _settled(self, pending):
        """Return True when ``pending`` is done, or has its routes and waited for coverage."""
        return pending.done.is_set() or (
            pending.routed is not None and time.monotonic() - pending.routed >= self.coverage_wait)

    # -- requests ---------------------------------------------------------------------

    def wait_for_planner(self, timeout=10.0, executor=None):
        """Wait until the node's ``path_request`` and answer topics are matched, or raise."""
        def matched():
            return self._request.get_subscription_count() > 0 and all(
                s.get_publisher_count() > 0 for s in self._subs)
        if not self._spin_until(matched, timeout, executor):
            raise AnswerTimeout(f'no planner node within {timeout:g} s (path_request and '
                                'pareto_* topics unmatched: is planner_node running, on this '
                                'ROS_DOMAIN_ID and namespace?)')

    def send(self, x, y, frame_id='map', yaw=0.0):
        """Publish a start pose [m] in ``frame_id``; return the request's Stamp."""
        now = self.node.get_clock().now().nanoseconds
        with self._lock:
            # Strictly increasing: two requests of one client never share a stamp.
            ns = max(int(now), self._last_stamp + 1)
            self._last_stamp = ns
            stamp = Stamp(ns // 10 ** 9, ns % 10 ** 9)
            pending = self._pending[stamp] = _Pending()
        msg = PoseStamped()
        msg.header.frame_id = frame_id
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation.z, msg.pose.orientation.w = float(np.sin(yaw / 2)), \
            float(np.cos(yaw / 2))
        pending.msg = msg
        self._publish(pending)
        return stamp

    def _publish(self, pending):
        pending.sends += 1
        pending.last_send = time.monotonic()
        self._request.publish(pending.msg)

    def _resend(self, pending):
        """Send ``pending`` again if its period passed and nothing of its answer came."""
        if self.resend_period <= 0:
            return
        with self._lock:
            due = pending.front is None and not pending.paths and \
                time.monotonic() - pending.last_send >= self.resend_period
        if due:
            self._publish(pending)

    def wait(self, stamp, timeout=30.0, executor=None):
        """
        Return the :class:`PlannerAnswer` to request ``stamp`` once whole.

        Spins ``executor`` (or the client's own) unless the node is spun
        elsewhere (``executor=False``: only wait).  Raises
        :class:`AnswerTimeout` or :class:`EmptyAnswer`; either way the
        request is forgotten.
        """
        with self._lock:
            pending = self._pending.get(stamp)
        if pending is None:
            raise PlannerError(f'no pending request of stamp {stamp.text()}')
        try:
            def settled():
                self._resend(pending)
                return self._settled(pending)
            if executor is False:
                deadline = time.monotonic() + timeout
                while not settled() and time.monotonic() < deadline:
                    pending.done.wait(min(0.05, max(0.0, deadline - time.monotonic())))
            else:
                self._spin_until(settled, timeout, executor)
            with self._lock:
                if pending.routed is None:
                    raise AnswerTimeout(self._missing(pending, timeout))
                return self._answer(stamp, pending)
        finally:
            with self._lock:
                self._pending.pop(stamp, None)

    def plan(self, x, y, frame_id='map', yaw=0.0, timeout=30.0, executor=None):
        """Send a start and return its whole answer (:meth:`send` then :meth:`wait`)."""
        return self.wait(self.send(x, y, frame_id, yaw), timeout, executor)

    def destroy(self):
        """Remove the client's publisher and subscriptions from the node."""
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self.node.destroy_publisher(self._request)
        self._subs = []
        if self._executor is not None:
            self._executor.shutdown(timeout_sec=0.0)
            self._executor = None

    # -- helpers ----------------------------------------------------------------------

    def _spin_until(self, predicate, timeout, executor):
        if executor is None:
            if self._executor is None:
                self._executor = SingleThreadedExecutor(context=self.node.context)
                self._executor.add_node(self.node)
            executor = self._executor
        deadline = time.monotonic() + timeout
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0 or not rclpy.ok(context=self.node.context):
                return predicate()
            executor.spin_once(timeout_sec=min(0.05, left))
        return True

    @staticmethod
    def _missing(pending, timeout):
        front = pending.front
        if front is None:
            got = f'no pareto_front for it (sent {pending.sends} times)'
        elif front.paths is None:
            got = 'a pareto_front that announces no Path count (a planner node older than ' \
                  'this client?)'
        else:
            got = f'{len(pending.paths)} of the {front.paths} pareto_paths it announces'
        return (f'no whole answer within {timeout:g} s: {got}; pareto_paths needs a RELIABLE '
                f'subscription with a history of at least the routes of an answer')

    def _answer(self, stamp, pending):
        front = pending.front
        if len(front.table) == 0:
            code, reason = front.error if front.error is not None else (NAV2_UNKNOWN, '')
            raise EmptyAnswer(f'the planner answered the request {stamp.text()} with no route'
                              + (f': {reason}' if reason else ''), code, reason)
        grid = None
        if pending.grid is not None:
            grid = decode_grid(pending.grid, 'pareto_set', None)
        paths = pending.paths[:len(front.table)]
        return PlannerAnswer(stamp, paths[0].frame_id if paths else '', front.columns,
                             front.table, front.counts, tuple(p.poses for p in paths),
                             front.tag, parse_inputs(front.tag), front.rows, front.front_size,
                             grid, time.monotonic() - pending.sent)
