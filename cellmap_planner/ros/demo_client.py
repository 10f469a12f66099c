"""
A client of the planner node: one request, the Pareto front it gets back, a picture.

``demo_client`` (console script) publishes a start on ``path_request``,
waits for the whole answer (``pareto_front``, one ``pareto_paths`` message
per route, ``pareto_markers`` and ``pareto_set``), prints the front as a
table, writes ``pareto_routes.png`` and ``pareto_front.png`` with
:mod:`cellmap_planner.io.plotting` and exits: 0 once the answer arrived, 1 on an
empty answer or a timeout (with the node's last diagnostics message), 2 for
bad arguments.  With ``--get-plan`` it also calls the ``get_plan`` service
and prints the route the node's ``selection`` picks.

The start defaults to the built-in demo world's start; the picture shows the
demo world's map and cost when the answer's grid has the demo world's
geometry (a node run with ``map_yaml: demo``), else only the routes and the
Pareto set.  Path counts are printed exactly (the decimal counts the node
publishes in the ``pareto_front`` layout), however many digits they have.
The answer is read with :mod:`cellmap_planner.answer`, as any client can,
without importing the node.
"""

import argparse
import math
import os
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
from nav_msgs.srv import GetPlan
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from .convert import decode_grid, path_to_cells
from ..answer import decode_front, front_exact_counts

__all__ = ['DemoClient', 'main']

_LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
_RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
_PATHS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


class ClientError(Exception):
    """The client could not get an answer (timeout, empty answer)."""


def _stamp_key(stamp):
    return (stamp.sec, stamp.nanosec)


class DemoClient(Node):
    """Sends requests to the planner node and collects its answers."""

    def __init__(self):
        super().__init__('cellmap_demo_client')
        self.fronts, self.paths, self.markers, self.sets = [], [], [], []
        self.last_status = None
        self._request_pub = self.create_publisher(PoseStamped, 'path_request', _RELIABLE)
        self._subs = [
            self.create_subscription(Float64MultiArray, 'pareto_front', self.fronts.append,
                                     _RELIABLE),
            self.create_subscription(Path, 'pareto_paths', self.paths.append, _PATHS),
            self.create_subscription(MarkerArray, 'pareto_markers', self.markers.append,
                                     _RELIABLE),
            self.create_subscription(OccupancyGrid, 'pareto_set', self.sets.append, _LATCHED),
        ]
        self.create_subscription(DiagnosticArray, 'diagnostics', self._on_diagnostics,
                                 _RELIABLE)
        self.get_plan = self.create_client(GetPlan, 'get_plan')

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name.startswith('cellmap_planner'):
                self.last_status = status

    def spin_until(self, predicate, timeout, what):
        """Spin until ``predicate()`` returns a true value; return it or raise ClientError."""
        deadline = time.monotonic() + timeout
        while rclpy.ok():
            value = predicate()
            if value:
                return value
            if time.monotonic() > deadline:
                break
            rclpy.spin_once(self, timeout_sec=0.05)
        status = self.last_status
        said = f"; the node's last status: {status.message}" if status is not None else \
            '; no diagnostics from the node either (is planner_node running, on this ' \
            'ROS_DOMAIN_ID?)'
        raise ClientError(f'timed out after {timeout:g} s waiting for {what}{said}')

    def wait_for_node(self, timeout):
        """Wait until the planner node's request topic and answer topics are matched."""
        self.spin_until(lambda: self._request_pub.get_subscription_count() > 0
                        and all(s.get_publisher_count() > 0 for s in self._subs),
                        timeout, 'the planner node (path_request and pareto_* topics)')

    def request(self, x, y, frame_id, timeout):
        """
        Send one start and wait for its whole answer.

        Returns ``(columns, table, paths, coverage_msg, counts)``: ``counts`` the exact
        number of optimal paths of each route (ints); raises ClientError.
        """
        msg = PoseStamped()
        msg.header.frame_id = frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        key = _stamp_key(msg.header.stamp)
        mark = len(self.fronts)
        self._request_pub.publish(msg)

        def complete():
            markers = [m for m in self.markers
                       if m.markers and _stamp_key(m.markers[0].header.stamp) == key]
            if not markers or len(self.fronts) <= mark:
                return None
            n = sum(1 for m in markers[0].markers
                    if m.type == Marker.LINE_STRIP and m.action == Marker.ADD)
            paths = [p for p in self.paths if _stamp_key(p.header.stamp) == key]
            sets = [g for g in self.sets if _stamp_key(g.header.stamp) == key]
            if len(paths) < n or (n and not sets):
                return None
            return (self.fronts[mark], paths, sets[-1] if sets else None)

        front_msg, paths, coverage = self.spin_until(complete, timeout,
                                                     f'the answer to the start ({x}, {y})')
        columns, table = decode_front(front_msg)
        counts = front_exact_counts(front_msg)
        if counts is None:      # a node that publishes only the float column
            counts = [int(round(c)) for c in table[:, -1]]
        if len(table) == 0:
            status = self.last_status
            why = status.message if status is not None else 'no reason given'
            raise ClientError(f'the node answered the start ({x}, {y}) with an empty front: '
                              f'{why}')
        return columns, table, paths, coverage, counts

    def call_get_plan(self, start, goal, frame_id, timeout):
        """Call get_plan; return the Path (empty when the node found none)."""
        self.spin_until(self.get_plan.service_is_ready, timeout, 'the get_plan service')
        req = GetPlan.Request()
        for pose, (x, y) in ((req.start, start), (req.goal, goal)):
            pose.header.frame_id = frame_id
            pose.header.stamp = self.get_clock().now().to_msg()
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        future = self.get_plan.call_async(req)
        self.spin_until(future.done, timeout, 'the get_plan response')
        return future.result().plan


def _point(text):
    try:
        x, y = (float(v) for v in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected X,Y in metres, got {text!r}') from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f'expected finite X,Y, got {text!r}')
    return (x, y)


def parse_args(argv=None):
    """Parse the command line (ROS arguments are stripped first)."""
    parser = argparse.ArgumentParser(
        prog='demo_client', description='Ask the cellmap_planner node for every '
        'Pareto-optimal route from a start, print the front and draw it.')
    parser.add_argument('--start', type=_point, default=None,
                        help="start X,Y [m] in the map frame (default: the demo world's start)")
    parser.add_argument('--frame', default='map', help="frame of the start (default 'map')")
    parser.add_argument('--out', default='out', help='folder for the pictures (default ./out)')
    parser.add_argument('--timeout', type=float, default=60.0,
                        help='seconds to wait for the node and for its answer (default 60)')
    parser.add_argument('--get-plan', action='store_true',
                        help='also call get_plan and print the route the node selects')
    parser.add_argument('--no-plot', action='store_true', help='do not write pictures')
    return parser.parse_args(argv)


def format_table(columns, table, routes, counts=None):
    """Return the front as text: one line per route (length, costs, paths, cells)."""
    costs = [c for c in columns if c.startswith('cost_')]
    head = ['#', 'length [m]'] + [c.replace('_', ' ') for c in costs] + \
        ['optimal paths', 'route cells']
    rows = []
    for i, row in enumerate(table):
        values = dict(zip(columns, row))
        paths = str(counts[i]) if counts is not None else f"{values['path_count']:.0f}"
        rows.append([str(i), f"{values['length_m']:.2f}"]
                    + [f'{values[c]:.0f}' for c in costs]
                    + [paths, str(len(routes[i]))])
    widths = [max(len(h), *(len(r[j]) for r in rows)) for j, h in enumerate(head)]
    lines = ['  '.join(h.rjust(w) for h, w in zip(head, widths))]
    lines.append('  '.join('-' * w for w in widths))
    lines += ['  '.join(v.rjust(w) for v, w in zip(r, widths)) for r in rows]
    return '\n'.join(lines)


def _pictures(out, world, grid, routes, table, columns, start_cell, title, counts):
    from ..io import plotting

    os.makedirs(out, exist_ok=True)
    g = grid.geometry
    if world is not None and world.grid.shape == g.shape:
        free, cost = world.free, world.cost
    else:
        free, cost = np.ones(g.shape, dtype=bool), None
    coverage = grid.data == 100
    goals = sorted({tuple(int(v) for v in r[-1]) for r in routes})
    frame = (g.origin_x, g.origin_y, g.resolution) if g.origin_yaw == 0.0 else None
    routes_png = os.path.join(out, 'pareto_routes.png')
    plotting.plot_routes(routes_png, free, cost, routes, coverage=coverage, goals=goals,
                         start=start_cell, title=title, frame=frame)
    costs = [c for c in columns if c.startswith('cost_')]
    front = np.column_stack([table[:, 0]] + [table[:, columns.index(c)] for c in costs])
    front_png = os.path.join(out, 'pareto_front.png')
    plotting.plot_front(front_png, front, counts,
                        labels=['length [m]'] + [c.replace('_', ' ') for c in costs])
    return routes_png, front_png


def run(args):
    """Do the client's work in an initialised rclpy; return the exit code."""
    world = None
    start = args.start
    try:
        from ..io.demo_world import load_demo_world
        world = load_demo_world()
    except Exception as exc:  # the demo files are optional for a client with --start
        if start is None:
            print(f'demo_client: cannot load the demo world for the default start ({exc}); '
                  'give --start X,Y', file=sys.stderr)
            return 2
    if start is None:
        start = tuple(float(v) for v in world.start_xy)
    node = DemoClient()
    try:
        t0 = time.monotonic()
        node.wait_for_node(args.timeout)
        columns, table, paths, coverage_msg, counts = node.request(start[0], start[1],
                                                                   args.frame, args.timeout)
        elapsed = time.monotonic() - t0
        grid = decode_grid(coverage_msg, 'pareto_set', None)
        routes = [path_to_cells(p, grid.geometry) for p in paths]
        start_cell = tuple(int(v) for v in routes[0][0])
        print(f'Pareto front from ({start[0]:g}, {start[1]:g}) m = cell {start_cell}: '
              f'{len(table)} routes, {sum(counts)} optimal paths '
              f'(answered in {elapsed:.1f} s)')
        print(format_table(columns, table, routes, counts))
        if args.get_plan:
            goal = grid.geometry.cell_centre(*routes[0][-1])
            plan = node.call_get_plan(start, goal, args.frame, args.timeout)
            if plan.poses:
                cells = path_to_cells(plan, grid.geometry)
                match = [i for i, r in enumerate(routes)
                         if len(r) == len(cells) and (r == cells).all()]
                which = f'route #{match[0]}' if match else 'a route'
                print(f'get_plan: {which} of the front, {len(cells)} cells')
            else:
                print('get_plan: empty plan (see the node log)')
        if not args.no_plot:
            title = (f'{len(table)} Pareto-optimal routes from cell {start_cell} '
                     f'({sum(counts)} optimal paths)')
            for path in _pictures(args.out, world, grid, routes, table, columns, start_cell,
                                  title, counts):
                print(f'wrote {os.path.abspath(path)}')
        return 0
    except ClientError as exc:
        print(f'demo_client: {exc}', file=sys.stderr)
        return 1
    finally:
        node.destroy_node()


def main(argv=None):
    """Console script entry point: run the client once; return the exit code."""
    argv = sys.argv if argv is None else argv
    args = parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    try:
        return run(args)
    except KeyboardInterrupt:
        return 130
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
