"""
Speed and peak memory of the two-objective build: before/after, threads, robot maps (issue 12).

Every measurement runs in a fresh Python process of the interpreter given
(``--python``, several to compare a checkout with another, e.g. main's
``.venv/bin/python`` against this one's, side by side in one run): it
compiles the kernels, makes the instance, resets the peak resident size
(``/proc/self/clear_refs``), builds once and reads ``VmHWM`` minus the
resident size before the build (the peak), then builds ``--repeat`` more
times for the median wall time.  ``--threads`` lists the thread counts to
measure (an interpreter whose ``build_database`` has no ``threads``
argument runs each once, single-threaded).

Instances: ``smooth N`` is the N x N all-free grid of ``smooth_terrain((N,
N), seed=0)`` with the goal (N // 2, N - 5), as bench/bench_speed.py;
``warehouse N`` the N x N Nav2-like warehouse costmap of
``cellmap_planner.io.robot_maps.warehouse_map`` (seed 0; a copy of that
generator below stands in while a checkout lacks it).

Run:  .venv/bin/python bench/bench_build.py [--python A B] [--repeat 3] [--threads 1 2]
      [--instances smooth:300 warehouse:1000]
"""

import argparse
from dataclasses import dataclass
import inspect
import json
import math
import os
import statistics
import subprocess
import sys
import time

import numpy as np


def _status_kb(key):
    with open('/proc/self/status', encoding='ascii') as stream:
        for line in stream:
            if line.startswith(key + ':'):
                return int(line.split()[1])
    return 0


def instance(kind, n):
    """Return the map, cost and goal of instance ``kind`` of side ``n`` (see the module)."""
    if kind == 'smooth':
        from cellmap_planner.io.demo_world import smooth_terrain
        return np.ones((n, n), bool), smooth_terrain((n, n), seed=0), (n // 2, n - 5)
    try:
        from cellmap_planner.io.robot_maps import warehouse_map
    except ImportError:
        warehouse_map = _warehouse_map
    m = warehouse_map((n, n), seed=0)
    return m.free, m.cost, m.goal


def child(spec):
    """Run one measurement (``spec``: kind, n, threads, repeat) and print it as JSON."""
    from cellmap_planner import build_database
    from cellmap_planner.engine import compiled
    compiled.warmup()
    free, cost, goal = instance(spec['kind'], spec['n'])
    kwargs = {}
    if 'threads' in inspect.signature(build_database).parameters:
        kwargs['threads'] = spec['threads']
    reset = True
    try:
        with open('/proc/self/clear_refs', 'w', encoding='ascii') as stream:
            stream.write('5')
    except OSError:
        reset = False
    before = _status_kb('VmRSS')
    t0 = time.perf_counter()
    db = build_database(free, cost, [goal], **kwargs)
    first = time.perf_counter() - t0
    peak = _status_kb('VmHWM') - before
    times = [first]
    for _ in range(spec['repeat']):
        db = None
        t0 = time.perf_counter()
        db = build_database(free, cost, [goal], **kwargs)
        times.append(time.perf_counter() - t0)
    print(json.dumps({'labels': db.num_labels, 'nbytes': db.nbytes, 'peak_kb': peak,
                      'reset': reset, 'build': statistics.median(times),
                      'threaded': bool(kwargs)}))


def run_child(python, spec):
    """Run :func:`child` with interpreter ``python``; return its result."""
    proc = subprocess.run([python, os.path.abspath(__file__), '--child', json.dumps(spec)],
                          capture_output=True, text=True, check=False)
    lines = [x for x in proc.stdout.splitlines() if x.startswith('{')]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f'{python} {spec} failed:\n{proc.stderr[-3000:]}')
    return json.loads(lines[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--python', nargs='+', default=[sys.executable])
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--threads', type=int, nargs='+', default=[1, 2])
    ap.add_argument('--instances', nargs='+',
                    default=['smooth:300', 'smooth:500', 'warehouse:400', 'warehouse:1000'])
    ap.add_argument('--child', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(json.loads(args.child))
        return
    with open('/proc/loadavg', encoding='ascii') as stream:
        load = ' '.join(stream.read().split()[:3])
    print(f'{os.cpu_count()} cores; load average before: {load}')
    print(f'{"instance":<16} {"python":<28} {"thr":>3} {"labels":>10} {"build s":>8} '
          f'{"Mlab/s":>7} {"DB MB":>7} {"peak MB":>8} {"peak/DB":>7}', flush=True)
    for item in args.instances:
        kind, n = item.split(':')
        for python in args.python:
            for threads in args.threads:
                r = run_child(python, {'kind': kind, 'n': int(n), 'threads': threads,
                                       'repeat': args.repeat})
                if not r['threaded'] and threads != args.threads[0]:
                    continue
                db_mb, peak_mb = r['nbytes'] / 2 ** 20, r['peak_kb'] / 1024
                print(f'{item:<16} {python[-28:]:<28} {threads if r["threaded"] else 1:>3} '
                      f'{r["labels"]:>10} {r["build"]:>8.3f} '
                      f'{r["labels"] / r["build"] / 1e6:>7.1f} {db_mb:>7.1f} {peak_mb:>8.1f} '
                      f'{peak_mb / db_mb:>7.2f}', flush=True)
    with open('/proc/loadavg', encoding='ascii') as stream:
        print(f'load average after: {" ".join(stream.read().split()[:3])}')


# -- a copy of cellmap_planner.io.robot_maps (warehouse_map) for checkouts without it ------

NAV2_RESOLUTION = 0.05
INSCRIBED_RADIUS = 0.25
COST_SCALING = 3.0
INFLATION_RADIUS = 0.55


@dataclass(frozen=True, eq=False)
class RobotMap:
    """A generated robot map (the fields of ``cellmap_planner.io.robot_maps.RobotMap``)."""

    free: np.ndarray
    cost: np.ndarray
    resolution: float
    goal: tuple
    start: tuple
    name: str


def distance_to_obstacles(obstacles, max_cells):
    """
    Return the Euclidean distance [cells] of every cell to the nearest obstacle cell.

    Exact wherever it is at most ``max_cells``; elsewhere some value above
    ``max_cells`` (cells farther away need not be told apart).  Outside the
    grid counts as free.  Separable: the vertical distance per column by two
    sweeps, then the minimum over the horizontal offsets within the cut-off.
    """
    obstacles = np.asarray(obstacles, dtype=bool)
    h, w = obstacles.shape
    far = max_cells + 1
    vertical = np.where(obstacles, 0, far).astype(np.int64)
    for r in range(1, h):
        np.minimum(vertical[r], vertical[r - 1] + 1, out=vertical[r])
    for r in range(h - 2, -1, -1):
        np.minimum(vertical[r], vertical[r + 1] + 1, out=vertical[r])
    np.minimum(vertical, far, out=vertical)
    square = vertical ** 2
    best = np.full((h, w), far * far, dtype=np.int64)
    for dx in range(-min(max_cells, w - 1), min(max_cells, w - 1) + 1):
        lo, hi = max(0, -dx), min(w, w - dx)
        np.minimum(best[:, lo:hi], square[:, lo + dx:hi + dx] + dx * dx, out=best[:, lo:hi])
    return np.sqrt(best.astype(np.float64))


def inflation_cost(obstacles, resolution=NAV2_RESOLUTION, *, inscribed_radius=INSCRIBED_RADIUS,
                   cost_scaling=COST_SCALING, inflation_radius=INFLATION_RADIUS):
    """
    Return the Nav2-like inflation cost 0..100 of every cell (int64, 0 on obstacles).

    100 where the distance ``d`` [m] to the nearest obstacle is at most
    ``inscribed_radius``, ``floor(99 * exp(-cost_scaling * (d - inscribed_radius)))``
    up to ``inflation_radius`` and 0 beyond it, as Nav2's inflation layer
    does (``None``: no cut-off; the cost then truncates to 0 from about
    1.78 m on with the default scaling).
    """
    if not (resolution > 0 and inscribed_radius >= 0 and cost_scaling > 0
            and (inflation_radius is None or inflation_radius >= inscribed_radius)):
        raise ValueError(f'inflation_cost: resolution {resolution!r} and cost_scaling '
                         f'{cost_scaling!r} must be positive, inscribed_radius '
                         f'{inscribed_radius!r} not negative and inflation_radius '
                         f'{inflation_radius!r} None or not below it')
    obstacles = np.asarray(obstacles, dtype=bool)
    # Beyond this distance the cost is 0: cut off, or truncated.
    reach = inscribed_radius + math.log(99.0) / cost_scaling
    if inflation_radius is not None:
        reach = min(reach, inflation_radius)
    d = distance_to_obstacles(obstacles, int(math.ceil(reach / resolution)) + 1) * resolution
    decayed = np.floor(99.0 * np.exp(-cost_scaling * np.maximum(d - inscribed_radius, 0.0)))
    cost = np.where(d <= inscribed_radius, 100, np.where(d <= reach, decayed, 0))
    cost = cost.astype(np.int64)
    cost[obstacles] = 0
    return cost


def _warehouse_map(shape=(400, 400), *, seed=0, resolution=NAV2_RESOLUTION, rack_depth=1.0,
                   aisle_width=2.5, segment_length=8.0, cross_aisle=3.0, margin=2.5,
                   wall=0.2, pillar_spacing=10.0, clutter_per_100m2=1.5,
                   inflation_radius=INFLATION_RADIUS):
    """
    Return a warehouse floor as a :class:`RobotMap` (deterministic for a seed).

    Parameters
    ----------
    shape : (int, int)
        Rows and columns of the map.
    seed : int
        Seed of the random parts (segment offsets, gaps, clutter).
    resolution : float
        Cell side [m].
    rack_depth, aisle_width : float
        Depth of a rack row and width of the aisle between two rows [m].
    segment_length, cross_aisle : float
        Mean length of a rack segment and width of the cross aisles
        between segments [m].
    margin : float
        Open loading area along the walls [m].
    wall : float
        Thickness of the outer walls [m].
    pillar_spacing : float
        Distance between the building's pillars (0.4 m square) [m].
    clutter_per_100m2 : float
        Pallets and boxes (0.3 to 1.2 m) dropped in the open areas, per 100 m2.
    inflation_radius : float or None
        Cut-off of the inflation cost [m] (see :func:`inflation_cost`).

    """
    h, w = (int(v) for v in shape)
    if h < 40 or w < 40:
        raise ValueError(f'warehouse_map: shape {shape!r} is too small (40 x 40 at least)')
    rng = np.random.default_rng(seed)

    def cells(metres):
        return max(1, int(round(metres / resolution)))

    obstacles = np.zeros((h, w), dtype=bool)
    t = cells(wall)
    obstacles[:t], obstacles[-t:], obstacles[:, :t], obstacles[:, -t:] = True, True, True, True
    m = cells(margin) + t
    depth, period = cells(rack_depth), cells(rack_depth) + cells(aisle_width)
    # Rack rows run along the columns, between the loading areas.
    for top in range(m, h - m - depth + 1, period):
        c = m + int(rng.integers(0, cells(cross_aisle)))
        while c < w - m:
            length = cells(segment_length * rng.uniform(0.6, 1.4))
            obstacles[top:top + depth, c:min(c + length, w - m)] = True
            c += length + cells(cross_aisle * rng.uniform(0.8, 1.2))
    side = cells(0.4)
    step = cells(pillar_spacing)
    for r in range(t + step // 2, h - t - side, step):
        for c in range(t + step // 2, w - t - side, step):
            obstacles[r:r + side, c:c + side] = True
    # Clutter only where it leaves the aisles passable: open cells far from racks.
    open_space = _far_from(obstacles, cells(1.5))
    area = h * w * resolution ** 2
    for _ in range(int(rng.poisson(clutter_per_100m2 * area / 100.0))):
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        if not open_space[r, c]:
            continue
        bh, bw = (cells(rng.uniform(0.3, 1.2)) for _ in range(2))
        obstacles[r:r + bh, c:c + bw] = True
    free = ~obstacles
    cost = inflation_cost(obstacles, resolution, inflation_radius=inflation_radius)
    goal = _open_cell_near(free, cost, (h - 1 - m // 2, m // 2))
    start = _open_cell_near(free, cost, (m // 2, w - 1 - m // 2))
    return RobotMap(free, cost, float(resolution), goal, start,
                    f'warehouse {h} x {w} cells of {resolution:g} m, seed {seed}')


def _far_from(obstacles, cells):
    """Return the cells at least ``cells`` away from every obstacle (Chebyshev)."""
    near = obstacles.copy()
    for _ in range(cells):
        grown = near.copy()
        grown[1:] |= near[:-1]
        grown[:-1] |= near[1:]
        grown[:, 1:] |= near[:, :-1]
        grown[:, :-1] |= near[:, 1:]
        near = grown
    return ~near


def _open_cell_near(free, cost, target):
    """Return the free zero-cost cell nearest ``target`` (else the nearest free cell)."""
    for mask in (free & (cost == 0), free):
        cells = np.argwhere(mask)
        if len(cells):
            i = int(np.argmin(((cells - np.asarray(target)) ** 2).sum(axis=1)))
            return tuple(int(v) for v in cells[i])
    raise ValueError('warehouse_map: the map has no free cell')


if __name__ == '__main__':
    main()
