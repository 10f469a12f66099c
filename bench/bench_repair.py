"""
Repair against fresh builds: a 0.5 m box appearing, moving, vanishing on Nav2-like warehouses.

The ``repair`` section of the suite (``bench/suite/repair.py``: the
instances, what is measured and how), run here with its own options and its
rows printed as they come: for each size N the N x N warehouse of
``cellmap_planner.io.robot_maps`` (seed ``--seed``) seen as the node sees
its Nav2 costmap, ``--events`` box events (appear, move, vanish, and again),
each repaired from the previous database and built fresh side by side in
this one process on ``--threads`` threads (1 by default: the issue's
yardstick is a one-thread build), and the two compared label by label
(``same_labels``); the script exits with status 1 if any differs.  Then the
median ratio per kind of event.  Before measuring it touches some memory
once, so that both sides see memory the system has given this process
before, as in a long-running node (in this VM a page touched for the first
time costs about 14 us).  A 2000 x 2000 warehouse needs about 3 GB (two
databases and a fresh build at once): check ``free -g``.

Run:  .venv/bin/python bench/bench_repair.py [--sizes 1000 2000] [--events 9]
      [--threads 1] [--box 0.5] [--seed 0]
"""

import argparse
import os
import statistics
import sys

from common import machine
import numpy as np
from suite.repair import measure_events


def _row(item):
    if 'kind' not in item:
        print(f'\n== {item["name"]}: box {item["side"]} x {item["side"]} cells, goal '
              f'{tuple(item["goal"])}; first build {item["first"]:.2f} s, {item["labels"]} '
              f'labels, {item["nbytes"] / 2 ** 20:.0f} MB', flush=True)
        print(f'{"event":<7} {"box at":<12} {"changed":>7} {"path":<9} {"settled":>9} '
              f'{"added":>9} {"removed":>9} {"cells":>7} {"repair s":>8} {"fresh s":>8} '
              f'{"ratio":>6} same', flush=True)
        return
    path = item['reason'] if item['repaired'] else 'full'
    place = tuple(item['place']) if item['place'] else '-'
    print(f'{item["kind"]:<7} {str(place):<12} {item["changed"]:>7} {path:<9} '
          f'{item["settled"]:>9} {item["added"]:>9} {item["removed"]:>9} {item["cells"]:>7} '
          f'{item["repair"]:>8.3f} {item["fresh"]:>8.3f} {item["repair"] / item["fresh"]:>6.3f} '
          f'{"yes" if item["same"] else "NO"}', flush=True)
    if not item['repaired']:
        print(f'        full build: {item["reason"]}', flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--sizes', type=int, nargs='+', default=[1000])
    ap.add_argument('--events', type=int, default=9)
    ap.add_argument('--threads', type=int, default=1)
    ap.add_argument('--box', type=float, default=0.5)
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args(argv)
    from cellmap_planner.engine import compiled, repair
    compiled.warmup()
    repair.warmup()
    touched = [np.ones(1 << 27) for _ in range(3)]      # 3 GB, once
    del touched
    print(machine())
    print('load average before: ' + ' '.join(f'{v:.2f}' for v in os.getloadavg()))
    mismatches = 0
    for n in args.sizes:
        _, evs = measure_events(n, args.seed, args.events, args.box, args.threads, _row)
        mismatches += sum(not e['same'] for e in evs)
        for kind in ('appear', 'move', 'vanish', None):
            sel = [e for e in evs if kind is None or e['kind'] == kind]
            if sel:
                ratio = statistics.median(e['repair'] / e['fresh'] for e in sel)
                print(f'  {kind or "all":<7} median repair / fresh {ratio:.3f}, median repair '
                      f'{statistics.median(e["repair"] for e in sel):.3f} s '
                      f'({len(sel)} events)')
    print('\nload average after: ' + ' '.join(f'{v:.2f}' for v in os.getloadavg())
          + f'; repaired databases differing from fresh builds: {mismatches}')
    return 1 if mismatches else 0


if __name__ == '__main__':
    sys.exit(main())
