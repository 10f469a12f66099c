"""
The ``cellmap`` command line tool.

``cellmap plan`` builds the Pareto database of a map for a goal set, asks it
for a start and prints the front; it also writes ``front.json`` and two
pictures.  With no arguments it plans on the built-in demo world::

    cellmap plan
    cellmap plan --map office.yaml --cost slope.yaml --goal 4.2,1.0 --start 0.5,0.5
    cellmap plan --map config/maps/arena.map --seed 3 --goal 40,40 --start 5,8

Coordinates are world coordinates in metres (``X,Y``; the cell containing
the point is used) or, with ``--cells``, ``ROW,COL`` with row 0 at the
bottom of the map (the lowest y).  A MovingAI ``.map`` file has 1 m cells
by default (``--resolution``) and no terrain cost: give one with ``--cost``
or let ``--terrain smooth --seed N`` make a synthetic one (the default
when no ``--cost`` is given for a map other than the demo world).

Exit status: 0 when a front was found, 1 when the start cannot reach the
goal set (or the build stopped, e.g. at ``--max-labels``), 2 for a usage or
input error (bad file, cell outside the map or on an obstacle), reported
as one line on stderr.
"""

import argparse
import json
import math
import os
import re
import sys
import time

import numpy as np

from .errors import (InvalidGoal, InvalidGrid, InvalidParameter, InvalidStart, MapFileError,
                     PlannerError, ROLE_ERRORS)

__all__ = ['build_parser', 'main']

_INPUT_ERRORS = (MapFileError, InvalidGrid, InvalidParameter, InvalidStart, InvalidGoal)


class _Progress:
    """Show the build's progress on stderr once it has taken more than ``delay`` seconds."""

    def __init__(self, stream, delay=1.0):
        self.stream, self.delay = stream, delay
        self.t0 = time.monotonic()
        self.last = None
        self.tty = hasattr(stream, 'isatty') and stream.isatty()

    def __call__(self, labels):
        now = time.monotonic()
        elapsed = now - self.t0
        if elapsed < self.delay:
            return
        # Redraw one line on a terminal; elsewhere (logs, pipes) write a line every 5 s.
        if not self.tty and self.last is not None and now - self.last < 5.0:
            return
        self.last = now
        text = f'building database: {labels:,} labels, {elapsed:.1f} s'
        self.stream.write(f'\r{text}' if self.tty else f'{text}\n')
        self.stream.flush()

    def done(self):
        if self.tty and self.last is not None:
            self.stream.write('\n')
            self.stream.flush()


class _DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show ``(default: ...)`` only for real defaults: not None, not an off flag."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False or '(default' in action.help:
            return action.help
        return super()._get_help_string(action)


def _add_plan_parser(subparsers):
    p = subparsers.add_parser(
        'plan', help='every Pareto-optimal route from a start to a goal set',
        description='Build the Pareto database of a map for a goal set, query one start (or '
                    'start area), print the front and write front.json, routes.png and '
                    'front.png.  Without --map: the built-in demo world and its goal and '
                    'start.',
        formatter_class=_DefaultsFormatter)
    p.add_argument('--map', metavar='FILE',
                   help='map_server YAML map or MovingAI .map file (default: the demo world)')
    terrain = p.add_mutually_exclusive_group()
    terrain.add_argument('--cost', metavar='FILE', action='append',
                         help='terrain cost grid: map_server YAML (+image, e.g. mode raw: '
                              'pixel = cost 0..100) or .npy of integers, (H, W) or '
                              '(K, H, W); repeat for more cost layers')
    terrain.add_argument('--terrain', choices=('smooth', 'flat'),
                         help='synthetic terrain cost instead of --cost: smooth hills 0..100 '
                              'or flat 0 (default for a map without --cost: smooth)')
    p.add_argument('--seed', type=int, default=0, help='seed of the synthetic terrain')
    p.add_argument('--goal', action='append', metavar='X,Y[;X,Y...]',
                   help='goal point(s), a goal area when several; repeatable')
    p.add_argument('--start', action='append', metavar='X,Y[;X,Y...]',
                   help='start point (several: a start area)')
    p.add_argument('--cells', action='store_true',
                   help='--goal/--start are ROW,COL cells (row 0 = lowest y), not metres')
    p.add_argument('--out', metavar='DIR', default='cellmap_out',
                   help='folder for front.json, routes.png and front.png')
    p.add_argument('--method', choices=('label_setting', 'iterative'), default='label_setting',
                   help="database build: fast label setting or the paper's iterative update")
    p.add_argument('--resolution', type=float, metavar='M',
                   help='cell size [m] of a MovingAI map (default 1)')
    p.add_argument('--occupied-threshold', type=float, default=65.0, metavar='V',
                   help='occupancy values >= V (0..100) are obstacles')
    p.add_argument('--allow-unknown', action='store_true',
                   help='let paths use unknown (-1) cells')
    p.add_argument('--straight', type=int, default=10, help='length of a straight step')
    p.add_argument('--diagonal', type=int, default=14, help='length of a diagonal step')
    p.add_argument('--max-labels', type=int, default=None, metavar='N',
                   help='stop the build beyond N stored labels')
    p.add_argument('--epsilon', type=float, default=0.0, metavar='E',
                   help='approximate database: for every exact Pareto-optimal vector v it '
                        'keeps a real route within (1 + E) v in every objective, far fewer '
                        'labels; no path counts (0: exact)')
    p.add_argument('--alternatives', type=int, default=0, metavar='K',
                   help='also choose at most K Pareto-optimal routes that go different ways '
                        '(pairwise share at most --max-share) and mark them in the pictures '
                        '(0: none)')
    p.add_argument('--max-share', type=float, default=0.5, metavar='S',
                   help='--alternatives: the largest share of two chosen routes, 0..1: the '
                        'fraction of either route within --corridor cells of the other')
    p.add_argument('--corridor', type=int, default=3, metavar='C',
                   help='--alternatives: cells (Chebyshev distance) within which a cell of '
                        'one route counts as shared with the other')
    p.add_argument('--no-plots', action='store_true', help='do not draw the two pictures')
    p.set_defaults(func=_plan)


# Subcommands, in the order `cellmap --help` lists them.
_SUBCOMMANDS = (_add_plan_parser,)


def build_parser():
    """Return the ``cellmap`` argument parser."""
    parser = argparse.ArgumentParser(
        prog='cellmap',
        description='Exact multi-objective (Pareto) route planning on grid maps with the '
                    'cell mapping method.')
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND')
    subparsers.required = True
    for add in _SUBCOMMANDS:
        add(subparsers)
    return parser


def _join_negative_points(argv):
    """
    Turn ``--start -1.5,2`` into ``--start=-1.5,2``.

    argparse takes a value beginning with ``-`` for an option unless it is a
    plain negative number; points with a negative first coordinate are
    common (maps whose origin is negative), so they are joined to their flag.
    """
    argv = list(argv)
    out = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if token in ('--goal', '--start') and i + 1 < len(argv) \
                and re.match(r'-\.?\d', argv[i + 1]):
            out.append(f'{token}={argv[i + 1]}')
            i += 2
            continue
        out.append(token)
        i += 1
    return out


def main(argv=None):
    """Run ``cellmap``; return the exit status (see the module docstring)."""
    parser = build_parser()
    args = parser.parse_args(_join_negative_points(sys.argv[1:] if argv is None else argv))
    try:
        return args.func(args)
    except _INPUT_ERRORS as exc:
        print(f'cellmap {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except PlannerError as exc:
        print(f'cellmap {args.command}: {type(exc).__name__}: {exc}', file=sys.stderr)
        return 1
    except OSError as exc:
        print(f'cellmap {args.command}: error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'cellmap {args.command}: interrupted', file=sys.stderr)
        return 130


# --------------------------------------------------------------------------- plan

def _parse_points(texts, role, as_cells):
    """Parse ``X,Y[;X,Y...]`` arguments into a list of (a, b) number pairs."""
    invalid = ROLE_ERRORS[role][0]
    points = []
    for text in texts:
        for part in text.split(';'):
            if not part.strip():
                continue
            pieces = part.split(',')
            try:
                if len(pieces) != 2:
                    raise ValueError(part)
                a, b = (float(v) for v in pieces)
                if not (math.isfinite(a) and math.isfinite(b)):
                    raise ValueError(part)
                if as_cells and not (a.is_integer() and b.is_integer()):
                    raise ValueError(part)
            except ValueError:
                form = 'ROW,COL (integers)' if as_cells else 'X,Y (metres)'
                raise invalid(f'--{role}: expected {form}[;...], got {part.strip()!r}') \
                    from None
            points.append((int(a), int(b)) if as_cells else (a, b))
    if not points:
        raise invalid(f'--{role}: no point given')
    return points


def _to_cells(points, grid, free, role, as_cells):
    """Return the cells of ``points`` (list of (row, col)), checking bounds and obstacles."""
    _, outside, occupied = ROLE_ERRORS[role]
    cells = []
    for point in points:
        if as_cells:
            cell, where = point, f'cell {point}'
        else:
            cell = grid.world_to_cell(*point)
            where = f'({point[0]:g}, {point[1]:g}) m (cell {cell})'
        if not grid.contains(*cell):
            raise outside(f'--{role}: {where} is outside the {grid.height} x {grid.width} '
                          f'map (x {_span(grid, 1)} m, y {_span(grid, 0)} m)')
        if not free[cell]:
            raise occupied(f'--{role}: {where} is an obstacle')
        cells.append((int(cell[0]), int(cell[1])))
    return cells


def _span(grid, axis):
    lo = grid.origin[1 - axis]
    n = grid.height if axis == 0 else grid.width
    return f'{lo:g}..{lo + n * grid.resolution:g}'


def _load_world(args):
    """
    Load the map and its cost layers.

    Returns ``(name, grid, free, costs (K, H, W), cost names, cost sources,
    default goals, default starts, notes)``; the defaults are None except for
    the demo world, the notes are lines for stderr.
    """
    from .io.demo_world import load_demo_world, smooth_terrain
    from .io.maps import load_cost, load_map, load_movingai

    demo = None
    notes = []
    if args.map is None:
        if args.resolution is not None:
            raise InvalidParameter('--resolution: applies to MovingAI .map files only')
        demo = load_demo_world()
        grid, name = demo.grid, demo.name
    elif args.map.lower().endswith('.map'):
        res = 1.0 if args.resolution is None else args.resolution
        if not (math.isfinite(res) and res > 0):
            raise InvalidParameter(f'--resolution: expected a positive number, got {res}')
        grid, name = load_movingai(args.map, resolution=res), args.map
    else:
        if args.resolution is not None:
            raise InvalidParameter('--resolution: applies to MovingAI .map files only (a '
                                   'YAML map states its own resolution)')
        grid, name = load_map(args.map), args.map
    free = grid.free(args.occupied_threshold, args.allow_unknown)
    if args.cost:
        layers = []
        for path in args.cost:
            cost = load_cost(path, grid, free)
            layers.extend(cost if cost.ndim == 3 else [cost])
        names = ['cost'] if len(layers) == 1 else [f'cost {k + 1}' for k in range(len(layers))]
        sources = list(args.cost)
    elif demo is not None and args.terrain is None:
        layers, names, sources = [demo.cost], ['cost'], ['demo world terrain']
    else:
        terrain = args.terrain or 'smooth'
        if args.terrain is None:
            notes.append(f"no --cost given: synthetic terrain 'smooth' (seed {args.seed}), "
                         'costs 0..100')
        if terrain == 'smooth':
            layer = smooth_terrain(grid.shape, seed=args.seed)
        else:
            layer = np.zeros(grid.shape, dtype=np.int64)
        layers, names = [np.where(free, layer, 0)], ['cost']
        sources = [f'synthetic terrain {terrain} (seed {args.seed})']
    costs = np.stack(layers).astype(np.int64)
    goal = None if demo is None else [demo.goal_cell]
    start = None if demo is None else [demo.start_cell]
    return name, grid, free, costs, names, sources, goal, start, notes


def _endpoints(args, role, grid, free, default):
    texts = getattr(args, role)
    if texts is None:
        return list(default)
    return _to_cells(_parse_points(texts, role, args.cells), grid, free, role, args.cells)


def _plan(args):
    from .database import build_database, DEFAULT_MAX_LABELS

    if args.map is not None:
        for role in ('goal', 'start'):
            if getattr(args, role) is None:
                raise ROLE_ERRORS[role][0](f'--{role}: required with --map')
    name, grid, free, costs, names, sources, goal0, start0, notes = _load_world(args)
    goals = _endpoints(args, 'goal', grid, free, goal0)
    starts = _endpoints(args, 'start', grid, free, start0)
    for note in notes:
        print(f'cellmap plan: {note}', file=sys.stderr)
    progress = _Progress(sys.stderr)
    try:
        db = build_database(free, costs, goals, straight=args.straight, diagonal=args.diagonal,
                            method=args.method, progress=progress,
                            max_labels=(DEFAULT_MAX_LABELS if args.max_labels is None
                                        else args.max_labels), epsilon=args.epsilon)
    finally:
        progress.done()
    t0 = time.perf_counter()
    q = db.query(starts)
    query_seconds = time.perf_counter() - t0
    alt = None
    if args.alternatives:
        alt = db.alternatives(starts, args.alternatives, args.max_share, args.corridor,
                              counts=False)

    xy = _world_points(grid)
    length_m = [float(f) * grid.resolution / args.straight for f in q.front[:, 0]]
    out = sys.stdout
    out.write(f'map: {name}: {grid.height} x {grid.width} cells of {grid.resolution:g} m, '
              f'{int(free.sum())} free\n')
    out.write(f'cost: {", ".join(sources)}\n')
    for role, cells in (('goal', goals), ('start', starts)):
        text = '; '.join(f'({x:g}, {y:g}) m = cell ({r}, {c})'
                         for (r, c), (x, y) in zip(cells, xy(cells)))
        out.write(f'{role}: {text}\n')
    kind = '' if db.exact else f', epsilon {db.epsilon:g} (+{db.num_support} support)'
    out.write(f'database: {db.num_labels} labels{kind} in {db.build_seconds:.2f} s '
              f'({db.method}); query {query_seconds:.3f} s\n')
    total = None if q.counts is None else sum(q.counts)
    if len(q.front) == 0:
        out.write('no path: the start cannot reach the goal set\n')
    elif total is None:
        out.write(f'approximate Pareto front: {len(q.front)} vectors (every exact one within '
                  f'a factor {1 + db.epsilon:g}), {int(q.coverage.sum())} cells covered\n\n')
        _print_table(out, q.front, length_m, None, names)
    else:
        out.write(f'Pareto front: {len(q.front)} vectors, {total} optimal paths, '
                  f'{int(q.coverage.sum())} cells covered\n\n')
        _print_table(out, q.front, length_m, q.counts, names)
    if alt is not None and len(q.front):
        out.write(f'\nalternatives (at most {args.alternatives}, pairwise share <= '
                  f'{args.max_share:g} within {args.corridor} cells): {len(alt.rows)} of '
                  f'{len(q.front)} routes: '
                  + ', '.join(f'#{int(r) + 1}' for r in alt.rows) + '\n')
        top = np.where(np.eye(len(alt.rows), dtype=bool), 0.0, alt.shares).max(axis=1) \
            if len(alt.rows) > 1 else np.zeros(len(alt.rows))
        for k, r in enumerate(alt.rows.tolist()):
            costs_text = ', '.join(f'{n} {int(v)}' for n, v in zip(names, q.front[r, 1:]))
            out.write(f'  {k + 1}: route #{r + 1}, {length_m[r]:.3f} m, {costs_text}, '
                      f'{len(q.routes[r])} cells, largest share {top[k]:.2f}\n')

    os.makedirs(args.out, exist_ok=True)
    doc = {
        'map': {'source': name, 'height': grid.height, 'width': grid.width,
                'resolution': grid.resolution, 'origin': list(grid.origin),
                'frame_id': grid.frame_id},
        'costs': sources,
        'objectives': ['length'] + names,
        'straight': args.straight,
        'diagonal': args.diagonal,
        'length_unit': 'length = sum of steps (straight/diagonal); metres = length * '
                       'resolution / straight',
        'method': db.method,
        'epsilon': db.epsilon,
        'num_labels': db.num_labels,
        'build_seconds': db.build_seconds,
        'goals': {'cells': [list(c) for c in goals], 'xy': [list(p) for p in xy(goals)]},
        'start': {'cells': [list(c) for c in starts], 'xy': [list(p) for p in xy(starts)]},
        'front': q.front.tolist(),
        'length_m': length_m,
        'counts': None if total is None else [int(c) for c in q.counts],
        'total_paths': None if total is None else int(total),
        'coverage_cells': int(q.coverage.sum()),
        'routes': [{'cells': route.tolist(), 'xy': [list(p) for p in xy(route)]}
                   for route in q.routes],
    }
    if alt is not None:
        doc['alternatives'] = {'max_routes': args.alternatives, 'max_share': args.max_share,
                               'corridor_cells': args.corridor, 'rows': alt.rows.tolist(),
                               'shares': alt.shares.tolist()}
    json_path = os.path.join(args.out, 'front.json')
    with open(json_path, 'w', encoding='utf-8') as stream:
        json.dump(doc, stream, indent=1)
        stream.write('\n')
    written = [json_path]
    if not args.no_plots:
        written.extend(_pictures(args.out, name, grid, free, costs, q, goals, starts,
                                 length_m, names, None if alt is None else alt.rows))
    out.write('\nwrote ' + ', '.join(written) + '\n')
    return 0 if len(q.front) else 1


def _world_points(grid):
    def convert(cells):
        return [tuple(round(v, 9) for v in grid.cell_to_world(int(r), int(c)))
                for r, c in cells]
    return convert


def _print_table(out, front, length_m, counts, names):
    headers = ['#', 'length [m]'] + names + ([] if counts is None else ['paths'])
    rows = [[str(i + 1), f'{length_m[i]:.3f}'] + [str(int(v)) for v in front[i, 1:]]
            + ([] if counts is None else [str(int(counts[i]))]) for i in range(len(front))]
    widths = [max(len(h), *(len(r[j]) for r in rows)) for j, h in enumerate(headers)]
    out.write('  '.join(h.rjust(w) for h, w in zip(headers, widths)) + '\n')
    for row in rows:
        out.write('  '.join(v.rjust(w) for v, w in zip(row, widths)) + '\n')


def _pictures(folder, name, grid, free, costs, q, goals, starts, length_m, names,
              alternatives=None):
    from .io.plotting import plot_front, plot_routes
    ox, oy, yaw = grid.origin
    # The picture's axes are the grid's own; with a rotated origin they are labelled in cells.
    frame = (ox, oy, grid.resolution) if yaw == 0.0 else None
    if q.counts is None:
        what = 'vectors of an approximate front'
    else:
        what = f'Pareto-optimal vectors, {sum(q.counts)} paths'

    title = f'{os.path.basename(name)}: {len(q.front)} {what}'
    if alternatives is not None:
        title += f'\n{len(alternatives)} alternatives (thick)'
    routes_png = plot_routes(
        os.path.join(folder, 'routes.png'), free, costs, q.routes, coverage=q.coverage,
        goals=goals, start=starts, frame=frame, title=title, highlight=alternatives)
    pts = q.front.astype(np.float64)
    if len(pts):
        pts[:, 0] = length_m
    # An approximate front has no counts: every point is drawn as one path.
    counts = q.counts if q.counts is not None else [1] * len(q.front)
    front_png = plot_front(os.path.join(folder, 'front.png'), pts, counts,
                           labels=['length [m]'] + names, highlight=alternatives)
    return [routes_png, front_png]


if __name__ == '__main__':
    sys.exit(main())
