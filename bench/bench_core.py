"""
Benchmark of the core: database build, query and NAMOA* on N x N smooth terrain.

Instances: N x N all-free grids, smooth random terrain 0..100
(``demo_world.smooth_terrain``, seed 0), goal (N // 2, N - 5), far start
(N // 2, 4).  Prints labels, build time (median), labels/s, peak memory of
the build (tracemalloc), stored bytes per label, full query time (front,
counts, coverage, all routes; median) and NAMOA* from the same start, whose
front must equal the database's.

Run:  python bench/bench_core.py [--sizes 117 200 300] [--repeat 5] [--no-namoa]
"""

import argparse

from cellmap_planner import build_database, namoa_star
from cellmap_planner.io.demo_world import smooth_terrain
from common import machine, peak_memory, timed
import numpy as np


def instance(n):
    """Return ``(free, cost, goal, start)`` of the N x N benchmark instance."""
    return np.ones((n, n), bool), smooth_terrain((n, n), seed=0), (n // 2, n - 5), (n // 2, 4)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--sizes', type=int, nargs='+', default=[117, 200, 300])
    ap.add_argument('--repeat', type=int, default=5)
    ap.add_argument('--method', default='label_setting', choices=['label_setting', 'iterative'])
    ap.add_argument('--kernel', default='auto', choices=['auto', 'numba', 'numpy'],
                    help='engine of the label-setting build and the queries')
    ap.add_argument('--no-namoa', action='store_true', help='skip the NAMOA* runs')
    ap.add_argument('--iterative-check', type=int, default=117,
                    help='also time method=iterative at this size (0: skip)')
    args = ap.parse_args(argv)
    print(f'machine: {machine()}')
    print(f'method: {args.method}, kernel: {args.kernel}, medians of {args.repeat} runs; '
          'peak MB is what tracemalloc sees (numpy allocations; the numba kernels allocate '
          'outside it: see bench_speed.py for resident-memory peaks)')
    head = (f'{"N":>4} {"labels":>10} {"build s":>8} {"Mlab/s":>7} {"peak MB":>8} '
            f'{"B/label":>7} {"front":>5} {"paths":>10} {"query ms":>8} {"NAMOA* s":>8} '
            f'{"NAMOA* ok":>9}')
    print(head)
    for n in args.sizes:
        free, cost, goal, start = instance(n)

        def build():
            return build_database(free, cost, [goal], method=args.method, kernel=args.kernel)

        build_s, db = timed(build, args.repeat)
        peak, _ = peak_memory(build)

        # A database keeps nothing between queries: every call is a fresh query.
        query_s, q = timed(lambda: db.query(start), args.repeat)
        namoa_s, ok = float('nan'), '-'
        if not args.no_namoa:
            namoa_s, (front, _) = timed(lambda: namoa_star(free, cost, start, [goal]), 1)
            ok = 'yes' if np.array_equal(front, q.front) else 'NO'
        paths = sum(q.counts)
        paths_txt = f'{paths:.3g}' if paths >= 10 ** 10 else str(paths)
        print(f'{n:>4} {db.num_labels:>10} {build_s:>8.3f} {db.num_labels / build_s / 1e6:>7.2f} '
              f'{peak / 2 ** 20:>8.1f} {db.nbytes / db.num_labels:>7.2f} {len(q.front):>5} '
              f'{paths_txt:>10} {query_s * 1e3:>8.1f} {namoa_s:>8.2f} {ok:>9}', flush=True)
    if args.iterative_check:
        n = args.iterative_check
        free, cost, goal, _ = instance(n)
        it_s, it = timed(lambda: build_database(free, cost, [goal], method='iterative'), 1)
        ls = build_database(free, cost, [goal])
        same = it.same_labels(ls)
        print(f"iterative (the paper's update) on {n} x {n}: {it_s:.2f} s, "
              f'{it.num_labels} labels, identical to label_setting: {"yes" if same else "NO"}')


if __name__ == '__main__':
    main()
