"""
Repair against fresh builds: a 0.5 m box appearing, moving, vanishing on Nav2-like warehouses.

For each size N the N x N warehouse of ``cellmap_planner.io.robot_maps``
(seed ``--seed``, 0.05 m cells) is seen as the node sees its Nav2 costmap
(``cost_format: nav2_costmap``: lethal and inscribed cells are obstacles,
the inflation values 0..98 the cost; the goal in the loading area near a
corner).  A box of ``--box`` m (0.5) then appears in an aisle (a random
place whose footprint is open floor at cost 0), moves to another place,
vanishes, and again, ``--events`` events in all; each costmap is the one
Nav2 would publish (the box inflated like every obstacle).  Every event is
measured side by side in this one process: the database repaired from the
previous one (``build_database(..., previous=db)``) and a fresh build of
the same inputs, both on ``--threads`` threads (1 by default: the issue's
yardstick is a one-thread build).  Each repaired database is compared label
by label with the fresh one (``same_labels``); the script exits with status
1 if any differs.

Per event: the cells whose inputs changed, the path the rule took
(repaired, or full build and why), the labels the repair settled, added and
removed, the cells whose labels changed, both times and their ratio; then
the median ratio per kind of event and overall.  A 2000 x 2000 warehouse
needs about 3 GB (two databases and a fresh build at once): check ``free -g``.

Run:  .venv/bin/python bench/bench_repair.py [--sizes 1000 2000] [--events 9]
      [--threads 1] [--box 0.5] [--seed 0]
"""

import argparse
import os
import statistics
import sys
import time

from common import machine
import numpy as np


def planner_view(values, goal):
    """Return ``(free, cost)`` the node plans on from Nav2 costmap values (99, 100 blocked)."""
    values = values.astype(np.int64)
    values[goal] = min(int(values[goal]), 98)
    blocked = values >= 99
    return ~blocked, np.where(blocked, 0, values)


def box_places(m, side, count, rng):
    """Return ``count`` random (row, col) whose ``side`` x ``side`` footprint is open floor."""
    open_floor = m.free & (m.cost == 0)
    # Footprints entirely open: a 2-D running sum over the box.
    s = np.zeros((open_floor.shape[0] + 1, open_floor.shape[1] + 1), dtype=np.int64)
    s[1:, 1:] = open_floor.cumsum(0).cumsum(1)
    inside = s[side:, side:] - s[:-side, side:] - s[side:, :-side] + s[:-side, :-side]
    cells = np.argwhere(inside == side * side)
    gr, gc = m.goal
    cells = cells[(np.abs(cells[:, 0] - gr) > side) | (np.abs(cells[:, 1] - gc) > side)]
    return [tuple(int(v) for v in cells[i]) for i in rng.choice(len(cells), count, False)]


def events(count):
    """Return the kinds of ``count`` events: appear, move, vanish, and again."""
    return [('appear', 'move', 'vanish')[i % 3] for i in range(count)]


def run_size(n, args, rng):
    from cellmap_planner import build_database
    from cellmap_planner.io.robot_maps import nav2_costmap_grid, warehouse_map
    m = warehouse_map((n, n), seed=args.seed)
    side = max(1, int(round(args.box / m.resolution)))
    kinds = events(args.events)
    places = box_places(m, side, sum(k != 'vanish' for k in kinds), rng)
    obstacles = ~m.free

    def costmap(place):
        o = obstacles.copy()
        if place is not None:
            o[place[0]:place[0] + side, place[1]:place[1] + side] = True
        return planner_view(nav2_costmap_grid(o, m.resolution), m.goal)

    free, cost = costmap(None)
    t0 = time.perf_counter()
    served = build_database(free, cost, [m.goal], threads=args.threads, max_labels=2 ** 40)
    print(f'\n== {m.name}: box {side} x {side} cells ({args.box:g} m), goal {m.goal}; '
          f'first build {time.perf_counter() - t0:.2f} s, {served.num_labels} labels, '
          f'{served.nbytes / 2 ** 20:.0f} MB', flush=True)
    print(f'{"event":<7} {"box at":<12} {"changed":>7} {"path":<9} {"settled":>9} '
          f'{"added":>9} {"removed":>9} {"cells":>7} {"repair s":>8} {"fresh s":>8} '
          f'{"ratio":>6} same', flush=True)
    rows, place, mismatches = [], None, 0
    for kind in kinds:
        place = None if kind == 'vanish' else places.pop()
        free, cost = costmap(place)
        t0 = time.perf_counter()
        repaired = build_database(free, cost, [m.goal], threads=args.threads,
                                  max_labels=2 ** 40, previous=served)
        t_repair = time.perf_counter() - t0
        served = None       # the node keeps the served database and the new one, no more
        t0 = time.perf_counter()
        fresh = build_database(free, cost, [m.goal], threads=args.threads, max_labels=2 ** 40)
        t_fresh = time.perf_counter() - t0
        same = repaired.same_labels(fresh)
        mismatches += not same
        fresh = None
        r = repaired.repair
        path = r.reason if r.reason in ('repaired', 'unchanged') else 'full'
        rows.append((kind, t_repair / t_fresh, t_repair))
        print(f'{kind:<7} {str(place or "-"):<12} {r.changed_cells:>7} {path:<9} '
              f'{r.labels_settled:>9} {r.labels_added:>9} {r.labels_removed:>9} '
              f'{r.cells_changed:>7} {t_repair:>8.3f} {t_fresh:>8.3f} '
              f'{t_repair / t_fresh:>6.3f} {"yes" if same else "NO"}', flush=True)
        if path == 'full':
            print(f'        full build: {r.reason}', flush=True)
        served = repaired
    for kind in ('appear', 'move', 'vanish', None):
        sel = [row for row in rows if kind is None or row[0] == kind]
        if sel:
            ratio = statistics.median(r[1] for r in sel)
            print(f'  {kind or "all":<7} median repair / fresh {ratio:.3f}, median repair '
                  f'{statistics.median(r[2] for r in sel):.3f} s '
                  f'({len(sel)} events)')
    return mismatches


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--sizes', type=int, nargs='+', default=[1000])
    ap.add_argument('--events', type=int, default=9)
    ap.add_argument('--threads', type=int, default=1)
    ap.add_argument('--box', type=float, default=0.5)
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args(argv)
    from cellmap_planner.engine import compiled
    compiled.warmup()
    print(machine())
    print(f'load average before: {" ".join(os.getloadavg().__repr__()[1:-1].split(", "))}')
    rng = np.random.default_rng(args.seed + 20)
    mismatches = sum(run_size(n, args, rng) for n in args.sizes)
    print(f'\nload average after: {" ".join(os.getloadavg().__repr__()[1:-1].split(", "))}; '
          f'repaired databases differing from fresh builds: {mismatches}')
    return 1 if mismatches else 0


if __name__ == '__main__':
    sys.exit(main())
