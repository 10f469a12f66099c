"""
A client of the planner node: one request, the Pareto front it gets back, a picture.

``demo_client`` (console script) asks for one whole answer with
:class:`cellmap_planner.ros.client.PlannerClient` (the ``pareto_front``,
one ``pareto_paths`` message per route, and the ``pareto_set`` grid of its
coverage), prints the front as a table, writes ``pareto_routes.png`` and
``pareto_front.png`` with :mod:`cellmap_planner.io.plotting` and exits: 0
once the answer arrived, 1 on an empty answer or a timeout (with the node's
reason, or its last diagnostics message), 2 for bad arguments.  With
``--get-plan`` it also calls the ``get_plan`` service and prints the route
the node's ``selection`` picks.

The start defaults to the built-in demo world's start; the picture shows the
demo world's map and cost when the answer's grid has the demo world's
geometry (a node run with ``map_yaml: demo``), else only the routes and the
Pareto set.  Path counts are printed exactly (the decimal counts the node
publishes in the ``pareto_front`` layout), however many digits they have.
The answer is read with :mod:`cellmap_planner.ros.client` and
:mod:`cellmap_planner.answer`, as any client can, without importing the node.
"""

import argparse
import math
import os
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.srv import GetPlan
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args

from .client import AnswerTimeout, EmptyAnswer, PlannerClient
from .convert import path_to_cells

__all__ = ['DemoClient', 'main']

_RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


#: Seconds the demo waits for its answer's pareto_set grid once the routes are in.
_COVERAGE_WAIT = 20.0


class ClientError(Exception):
    """The client could not get an answer (timeout, empty answer)."""


class DemoClient(Node):
    """Sends requests to the planner node and collects its answers."""

    def __init__(self):
        super().__init__('cellmap_demo_client')
        self.last_status = None
        # The only client of its node, so the grid of its answer comes: wait for it even
        # while the node is busy (its pareto_set thread may wait for the GIL for a while).
        self.client = PlannerClient(self, coverage=True, coverage_wait=_COVERAGE_WAIT)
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
        raise ClientError(f'timed out after {timeout:g} s waiting for {what}{self._said()}')

    def _said(self):
        status = self.last_status
        if status is not None:
            return f"; the node's last status: {status.message}"
        return ('; no diagnostics from the node either (is planner_node running, on this '
                'ROS_DOMAIN_ID?)')

    def wait_for_node(self, timeout):
        """Wait until the planner node's request topic and answer topics are matched."""
        try:
            self.client.wait_for_planner(timeout)
        except AnswerTimeout as exc:
            raise ClientError(f'{exc}{self._said()}') from None

    def request(self, x, y, frame_id, timeout):
        """
        Send one start and wait for its whole answer (a PlannerAnswer); raise ClientError.

        An approximate database counts no paths: its counts are then the
        rounded floats of the ``path_count`` column (NaN shows as 0).
        """
        try:
            answer = self.client.plan(x, y, frame_id, timeout=timeout)
        except EmptyAnswer as exc:
            raise ClientError(f'the node answered the start ({x}, {y}) with an empty front: '
                              f'{exc.reason or "no reason given"}') from None
        except AnswerTimeout as exc:
            raise ClientError(f'the answer to the start ({x}, {y}): {exc}{self._said()}') \
                from None
        if answer.coverage is None:
            raise ClientError(f'the answer to the start ({x}, {y}) came without its pareto_set '
                              'grid (a newer answer replaced it?)')
        return answer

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
        answer = node.request(start[0], start[1], args.frame, args.timeout)
        elapsed = time.monotonic() - t0
        grid = answer.coverage
        columns, table = answer.columns, answer.table
        counts = answer.counts if answer.counts is not None else \
            [int(np.nan_to_num(c)) for c in table[:, -1]]
        routes = [np.stack(grid.geometry.cells_of(p[:, 0], p[:, 1]), axis=1)
                  for p in answer.paths]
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
