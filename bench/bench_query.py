"""
Queries against a one-thread build of the same database, before and after a change.

Issue 19's targets: on Nav2-like warehouse costmaps a full query (front,
exact counts, routes, coverage) within 1 % and a routes-only query
(``query(start, counts=False, coverage=False)``, what ``get_plan`` asks)
within 0.5 % of a one-thread build of the same database, with answers
identical to the code before.

Instances ``KIND:N``: ``warehouse`` is
``cellmap_planner.io.robot_maps.warehouse_map((N, N), seed)`` (0.05 m cells,
inflation cost, goal and start its two far-apart open cells); ``smooth2``
is N x N all free with two smooth layers (three objectives, the instance of
issue 19's "routes-only slower than full" figure).  "before" is the package
at ``--baseline`` (exported with ``git archive`` into a temporary folder),
"after" the package this process imports.  For each instance the two run
in fresh processes, alternately, ``--rounds`` times each: a process
compiles the kernels, builds the database on one thread (numba, wall and
CPU time), answers one warm-up query, then times the full query, the
routes-only query and each one-answer method (median of ``--repeat``, wall
and CPU time of the thread).  The answers (fronts, exact counts, routes,
coverage) of every process must be identical; the script says so and exits
with status 1 otherwise.  Each figure is the median over the rounds.

Run:  .venv/bin/python bench/bench_query.py [--instances warehouse:400 warehouse:1000]
      [--rounds 2] [--repeat 15] [--baseline 7cc8670] [--before-python PYTHON]
"""

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

#: Main before the third session on issue 19 (before: 2fc979c, main before the successor
#: hints).
BASELINE = '7cc8670'
BEFORE_PYTHON = '/work/main/.venv/bin/python'
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: What is timed: label -> (method, keyword arguments).
QUERIES = {
    'full query': ('query', {}),
    'routes only': ('query', {'counts': False, 'coverage': False}),
    'front': ('front', {}),
    'path_counts': ('path_counts', {}),
    'routes': ('routes', {}),
    'coverage': ('coverage', {}),
}


def instance(kind, n, seed):
    """Return the name, map, costs, goal and start of one ``KIND:N`` of the module docstring."""
    # suite.approx.approx_instance's two kinds, written again: the baseline package of the
    # "before" processes cannot import the current suite (it imports the new modules).
    import numpy as np
    if kind == 'warehouse':
        from cellmap_planner.io.robot_maps import warehouse_map
        m = warehouse_map((n, n), seed=seed)
        return m.name, m.free, m.cost, m.goal, m.start
    if kind == 'smooth2':
        from cellmap_planner.io.demo_world import smooth_terrain
        costs = np.stack([smooth_terrain((n, n), seed=k) for k in (1, 2)])
        return (f'{n} x {n} free, two smooth layers', np.ones((n, n), bool), costs,
                (n // 2, n - 3), (n // 2, 2))
    raise SystemExit(f'unknown instance kind {kind!r}')


def child(kind, n, seed, repeat):
    """Build and time the queries with the package this process imports; print JSON."""
    import cellmap_planner
    from cellmap_planner import build_database
    from cellmap_planner.engine import compiled
    compiled.warmup()
    name, free, costs, goal, start = instance(kind, n, seed)
    t0, c0 = time.perf_counter(), time.process_time()
    db = build_database(free, costs, [goal], threads=1, kernel='numba', max_labels=2 ** 40)
    build = (time.perf_counter() - t0, time.process_time() - c0)
    q = db.query(start)
    times = {}
    for label, (method, kwargs) in QUERIES.items():
        fn = getattr(db, method)
        wall, cpu = [], []
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.thread_time()
            fn(start, **kwargs)
            cpu.append(time.thread_time() - c0)
            wall.append(time.perf_counter() - t0)
        times[label] = (statistics.median(wall), statistics.median(cpu))
    quick = db.query(start, counts=False, coverage=False)
    digest = hashlib.sha256()
    for route in q.routes:
        digest.update(route.astype('<i8').tobytes())
    quick_digest = hashlib.sha256()
    for route in quick.routes:
        quick_digest.update(route.astype('<i8').tobytes())
    print(json.dumps({
        'package': os.path.dirname(cellmap_planner.__file__), 'name': name,
        'labels': db.num_labels, 'nbytes': db.nbytes, 'build': build, 'times': times,
        'front': q.front.tolist(), 'counts': [str(c) for c in q.counts],
        'routes': digest.hexdigest(), 'routes_only': quick_digest.hexdigest(),
        'coverage': hashlib.sha256(q.coverage.tobytes()).hexdigest(),
        'covered': int(q.coverage.sum()),
    }))


def _run(python, kind, n, seed, repeat, pythonpath, numba_cache):
    env = dict(os.environ, NUMBA_CACHE_DIR=numba_cache)
    env.pop('PYTHONPATH', None)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    if pythonpath:
        env['PYTHONPATH'] = pythonpath
    proc = subprocess.run([python, os.path.abspath(__file__), '--child', kind, str(n),
                           str(seed), str(repeat)], capture_output=True, text=True, env=env,
                          cwd=pythonpath or ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f'benchmark child failed:\n{proc.stderr}')
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _median(results, key, index):
    return statistics.median(r[key][index] for r in results)


def measure(kind, n, args, packages):
    """Run one instance before and after, alternately; print its table, return True if same."""
    runs = {label: [] for label in packages}
    for _ in range(args.rounds):
        for label, (python, pythonpath, cache) in packages.items():
            runs[label].append(_run(python, kind, n, args.seed, args.repeat, pythonpath, cache))
    every = [r for label in runs for r in runs[label]]
    same = all(r[k] == every[0][k] for r in every
               for k in ('front', 'counts', 'routes', 'routes_only', 'coverage'))
    a, b = runs['after'][0], runs['before'][0]
    print(f'\ninstance {kind}:{n} (seed {args.seed}): {a["name"]}; {a["labels"]} labels, '
          f'database {b["nbytes"] / 2 ** 20:.1f} MB before, {a["nbytes"] / 2 ** 20:.1f} MB '
          f'after ({a["nbytes"] / b["nbytes"] - 1:+.1%}); front {len(a["front"])} rows, '
          f'largest count {max(len(c) for c in a["counts"])} digits, coverage '
          f'{a["covered"]} cells; load average {os.getloadavg()[0]:.2f}')
    builds = {label: (_median(runs[label], 'build', 0), _median(runs[label], 'build', 1))
              for label in runs}
    print(f'one-thread build [s]: before {builds["before"][0]:.3f} wall, '
          f'{builds["before"][1]:.3f} CPU; after {builds["after"][0]:.3f} wall, '
          f'{builds["after"][1]:.3f} CPU ({builds["after"][1] / builds["before"][1] - 1:+.1%} '
          'CPU)')
    print(f'| median of {args.repeat} x {args.rounds} rounds | before [ms] | after [ms] | '
          'speed-up | before / build | after / build | CPU before [ms] | CPU after [ms] |')
    print('|---|---:|---:|---:|---:|---:|---:|---:|')
    for label in QUERIES:
        wb, wa = _time(runs['before'], label, 0), _time(runs['after'], label, 0)
        cb, ca = _time(runs['before'], label, 1), _time(runs['after'], label, 1)
        print(f'| {label} | {wb * 1e3:.2f} | {wa * 1e3:.2f} | {wb / wa:.1f}x | '
              f'{cb / builds["before"][1]:.2%} | {ca / builds["after"][1]:.2%} | '
              f'{cb * 1e3:.2f} | {ca * 1e3:.2f} |')
    print('identical answers (fronts, exact counts, routes of both queries, coverage): '
          f'{"yes" if same else "NO"}')
    return same


def _time(results, label, index):
    return statistics.median(r['times'][label][index] for r in results)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--instances', nargs='+', default=['warehouse:400', 'warehouse:1000'])
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--rounds', type=int, default=2)
    ap.add_argument('--repeat', type=int, default=15)
    ap.add_argument('--baseline', default=BASELINE, help='commit of the "before" package')
    ap.add_argument('--before-python', default=BEFORE_PYTHON if os.path.exists(BEFORE_PYTHON)
                    else sys.executable, help='interpreter of the "before" process')
    ap.add_argument('--child', nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        kind, n, seed, repeat = args.child
        child(kind, int(n), int(seed), int(repeat))
        return 0
    from common import machine
    print(f'machine: {machine()}; load average {os.getloadavg()[0]:.2f}')
    print('ratios: CPU time of the query over CPU time of the one-thread build; targets '
          'full query <= 1 %, routes only <= 0.5 %')
    with tempfile.TemporaryDirectory() as tmp:
        before = os.path.join(tmp, 'before')
        os.mkdir(before)
        archive = subprocess.run(['git', '-C', ROOT, 'archive', args.baseline, 'cellmap_planner'],
                                 capture_output=True, check=True).stdout
        subprocess.run(['tar', '-x', '-C', before], input=archive, check=True)
        packages = {'before': (args.before_python, before, os.path.join(tmp, 'numba-before')),
                    'after': (sys.executable, ROOT, os.path.join(tmp, 'numba-after'))}
        same = []
        for spec in args.instances:
            kind, n = spec.split(':')
            same.append(measure(kind, int(n), args, packages))
    return 0 if all(same) else 1


if __name__ == '__main__':
    sys.exit(main())
