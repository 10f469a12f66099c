"""
Speed and memory of the compiled kernels against the numpy ones (issue 5's targets).

Instances: N x N all-free grids with smooth terrain 0..100
(``demo_world.smooth_terrain``, seed 0), goal (N // 2, N - 5); queries from
the far start (N // 2, 4).  Every measurement runs in a fresh subprocess so
that its peak memory (VmHWM minus the resident size just before the build)
belongs to it alone; times are medians of ``--repeat`` runs in that process
after a warm-up build.  Also measured: the compile time of all numba kernels
with an empty cache (cold) and with numba's on-disk cache (warm).

Three objectives use a second smooth layer (seed 1); their builds run once.

Run:  .venv/bin/python bench/bench_speed.py [--repeat 5] [--skip-3obj-117]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from common import machine


def _rss_kb(field):
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith(field + ':'):
                return int(line.split()[1])
    return 0


def child(spec):
    """Run one measurement described by ``spec`` and print its result as JSON."""
    import numpy as np

    from cellmap_planner import build_database
    from cellmap_planner.engine import compiled
    from cellmap_planner.io.demo_world import smooth_terrain
    n, kernel, layers = spec['n'], spec['kernel'], spec['layers']
    free = np.ones((n, n), bool)
    cost = smooth_terrain((n, n), seed=0)
    if layers == 2:
        cost = np.stack([cost, smooth_terrain((n, n), seed=1)])
    goal, start = (n // 2, n - 5), (n // 2, 4)
    if kernel == 'numba':
        compiled.warmup()
    out = {}
    rss0 = _rss_kb('VmRSS')
    times = []
    db = None
    for _ in range(spec['repeat']):
        db = None
        t0 = time.perf_counter()
        db = build_database(free, cost, [goal], kernel=kernel)
        times.append(time.perf_counter() - t0)
    out['peak_mb'] = (_rss_kb('VmHWM') - rss0) / 1024
    out['build_s'] = statistics.median(times)
    out['labels'] = db.num_labels
    out['bytes_per_label'] = db.nbytes / db.num_labels
    if spec.get('query'):
        db.query(start)
        qt = []
        for _ in range(max(5, spec['repeat'])):
            t0 = time.perf_counter()
            q = db.query(start)
            qt.append(time.perf_counter() - t0)
        out['query_ms'] = statistics.median(qt) * 1e3
        out['front'] = len(q.front)
        out['paths'] = str(sum(q.counts))
    print(json.dumps(out))


def run_child(spec, env=None):
    """Run :func:`child` in a fresh interpreter; return its JSON result."""
    proc = subprocess.run([sys.executable, os.path.abspath(__file__), '--child',
                           json.dumps(spec)], capture_output=True, text=True, env=env,
                          check=False)
    if proc.returncode != 0:
        raise RuntimeError(f'benchmark child {spec} failed:\n{proc.stderr}')
    return json.loads(proc.stdout.strip().splitlines()[-1])


def compile_times():
    """Return (cold, warm) seconds of ``compiled.warmup()`` in fresh processes."""
    code = ('import time; t = time.perf_counter(); from cellmap_planner.engine import compiled; '
            'w = compiled.warmup(); print(time.perf_counter() - t)')
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = []
        for _ in range(2):
            proc = subprocess.run([sys.executable, '-c', code], capture_output=True,
                                  text=True, env=env, check=True)
            out.append(float(proc.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--repeat', type=int, default=5)
    ap.add_argument('--skip-3obj-117', action='store_true',
                    help='skip the 3-objective 117 x 117 instance (74 M labels, minutes)')
    ap.add_argument('--child', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(json.loads(args.child))
        return
    with open('/proc/loadavg') as f:
        load = f.read().split()[:3]
    print(f'machine: {machine()}; load average before: {" ".join(load)}')
    cold, warm = compile_times()
    print(f'numba kernels compile: {cold:.1f} s cold (empty cache), {warm:.2f} s warm '
          '(on-disk cache), incl. import')
    # (N, cost layers, time a query, kernels): numpy would take far too long on the
    # 3-objective 117 x 117 instance, so it runs compiled only; 60 x 60 gives the ratio.
    rows = [(300, 1, True, ('numba', 'numpy')), (500, 1, False, ('numba', 'numpy')),
            (117, 1, True, ('numba', 'numpy')), (60, 2, True, ('numba', 'numpy'))]
    if not args.skip_3obj_117:
        rows.append((117, 2, True, ('numba',)))
    print(f'{"instance":<28} {"kernel":<6} {"labels":>9} {"build s":>8} {"Mlab/s":>7} '
          f'{"peak MB":>8} {"B/label":>7} {"query ms":>8} {"front":>5}')
    for n, layers, query, kernels in rows:
        name = f'{n}x{n} smooth, {1 + layers} objectives'
        result = {}
        for kernel in kernels:
            repeat = args.repeat if layers == 1 else 1
            r = run_child({'n': n, 'kernel': kernel, 'layers': layers, 'repeat': repeat,
                           'query': query})
            result[kernel] = r
            q = f'{r["query_ms"]:>8.2f} {r["front"]:>5}' if query else f'{"-":>8} {"-":>5}'
            print(f'{name:<28} {kernel:<6} {r["labels"]:>9} {r["build_s"]:>8.3f} '
                  f'{r["labels"] / r["build_s"] / 1e6:>7.2f} {r["peak_mb"]:>8.1f} '
                  f'{r["bytes_per_label"]:>7.2f} {q}', flush=True)
        if len(result) == 2:
            ratio = result['numpy']['build_s'] / result['numba']['build_s']
            line = f'{"":<28} numpy/numba build time: {ratio:.1f}x'
            if query:
                q_ratio = result['numpy']['query_ms'] / result['numba']['query_ms']
                line += f', query: {q_ratio:.1f}x'
            print(line)
    with open('/proc/loadavg') as f:
        print(f'load average after: {" ".join(f.read().split()[:3])}')


if __name__ == '__main__':
    main()
