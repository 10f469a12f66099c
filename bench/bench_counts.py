"""
Full queries on a Nav2-like warehouse costmap, before and after the multi-limb counts.

Instance: ``cellmap_planner.io.robot_maps.warehouse_map((N, N), seed)``
(0.05 m cells, racks 1 m deep, aisles 2.5 m, walls, pillars, clutter,
inflation cost 100 at 0.25 m decaying as 99 exp(-3 (d - 0.25)) up to
0.55 m), goal and start the map's two far-apart open cells.  The same
arrays go to two fresh processes: one imports the package as it was at
``--baseline`` (exported with ``git archive`` into a temporary folder, so
the checkout is untouched), the other the installed package.  Each builds
with the default kernel, answers one warm-up query, then times the full
query (front, counts, routes, coverage; median of ``--repeat``) and each
one-answer method alone.  The two answers must be identical (fronts and
exact counts); the script says so.

Run:  .venv/bin/python bench/bench_counts.py [--size 400] [--seed 0] [--repeat 9]
      [--baseline 539481a]
"""

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile

#: The commit before issue 12's counts: exact counts fall back to Python integers.
BASELINE = '539481a'
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def child(folder, repeat):
    """Measure the package this process imports on the saved instance; print JSON."""
    import statistics
    import time

    import numpy as np

    import cellmap_planner
    from cellmap_planner import build_database
    free = np.load(os.path.join(folder, 'free.npy'))
    cost = np.load(os.path.join(folder, 'cost.npy'))
    with open(os.path.join(folder, 'cells.json')) as f:
        cells = json.load(f)
    goal, start = tuple(cells['goal']), tuple(cells['start'])
    t0 = time.perf_counter()
    db = build_database(free, cost, [goal])
    build = time.perf_counter() - t0
    q = db.query(start)

    def fresh(fn):
        # The baseline caches its last answer in a private attribute: drop it so that
        # each call is timed as a fresh query (the current package keeps no such state).
        def run():
            if hasattr(db, '_last_query'):
                db._last_query = None
            return fn(start)
        return run

    times = {}
    for name, fn in (('query', db.query), ('front', db.front), ('path_counts', db.path_counts),
                     ('routes', db.routes), ('coverage', db.coverage)):
        run = fresh(fn)
        samples = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            run()
            samples.append(time.perf_counter() - t0)
        times[name] = statistics.median(samples)
    counts = [str(c) for c in q.counts]
    print(json.dumps({
        'package': os.path.dirname(cellmap_planner.__file__), 'kernel': db.kernel,
        'labels': db.num_labels, 'build_s': build, 'times': times,
        'front': q.front.tolist(), 'counts': counts,
        'routes': hashlib.sha256(b''.join(r.tobytes() for r in q.routes)).hexdigest(),
        'coverage': int(q.coverage.sum()),
    }))


def _run(folder, repeat, pythonpath, numba_cache):
    env = dict(os.environ, NUMBA_CACHE_DIR=numba_cache)
    env.pop('PYTHONPATH', None)
    if pythonpath:
        env['PYTHONPATH'] = pythonpath
    proc = subprocess.run([sys.executable, os.path.abspath(__file__), '--child', folder,
                           '--repeat', str(repeat)], capture_output=True, text=True, env=env,
                          cwd=folder)
    if proc.returncode != 0:
        raise RuntimeError(f'benchmark child failed:\n{proc.stderr}')
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--size', type=int, default=400)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--repeat', type=int, default=9)
    ap.add_argument('--baseline', default=BASELINE, help='commit of the "before" package')
    ap.add_argument('--child', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args.child, args.repeat)
        return 0
    import numpy as np

    from cellmap_planner.io.robot_maps import warehouse_map
    from common import machine
    m = warehouse_map((args.size, args.size), seed=args.seed)
    print(f'machine: {machine()}; load average {os.getloadavg()[0]:.2f}')
    print(f'instance: {m.name}, goal {m.goal}, start {m.start}, '
          f'{int(m.free.sum())} free cells, {float((m.cost[m.free] == 0).mean()):.0%} '
          'of them at cost 0')
    with tempfile.TemporaryDirectory() as tmp:
        np.save(os.path.join(tmp, 'free.npy'), m.free)
        np.save(os.path.join(tmp, 'cost.npy'), m.cost)
        with open(os.path.join(tmp, 'cells.json'), 'w') as f:
            json.dump({'goal': list(m.goal), 'start': list(m.start)}, f)
        before = os.path.join(tmp, 'before')
        os.mkdir(before)
        archive = subprocess.run(['git', '-C', ROOT, 'archive', args.baseline,
                                  'cellmap_planner'], capture_output=True, check=True).stdout
        subprocess.run(['tar', '-x', '-C', before], input=archive, check=True)
        results = {}
        for label, path in (('before', before), ('after', None)):
            cache = os.path.join(tmp, f'numba-{label}')
            # A first run compiles the kernels into the cache; the second is measured.
            _run(tmp, 1, path, cache)
            results[label] = _run(tmp, args.repeat, path, cache)
    b, a = results['before'], results['after']
    print(f'before: {args.baseline} ({b["package"]}); after: {a["package"]}')
    print(f'labels {a["labels"]} (before {b["labels"]}), build {a["build_s"]:.3f} s '
          f'(before {b["build_s"]:.3f} s), kernel {a["kernel"]}, front {len(a["front"])} '
          f'rows, largest count {max(len(c) for c in a["counts"])} digits, coverage '
          f'{a["coverage"]} cells')
    print(f'{"median of " + str(args.repeat) + " [ms]":<22} {"before":>9} {"after":>9} '
          f'{"speed-up":>9}')
    for name in ('query', 'front', 'path_counts', 'routes', 'coverage'):
        tb, ta = b['times'][name] * 1e3, a['times'][name] * 1e3
        print(f'{name:<22} {tb:>9.2f} {ta:>9.2f} {tb / ta:>8.1f}x')
    same = all(b[k] == a[k] for k in ('front', 'counts', 'routes', 'coverage'))
    print(f'identical answers (front, exact counts, routes, coverage): {"yes" if same else "NO"}')
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main())
