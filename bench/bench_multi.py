"""
Build speed of the compiled kernel with three or more objectives (issue 12's target).

Instance ``N:L`` (default ``60:2``, the target's): N x N all free, L cost
layers ``smooth_terrain((N, N), seed=k)`` for k = 1..L (from
``cellmap_planner.io.demo_world``), goal (N // 2, N - 3).  Every build runs
in a fresh process (a warm-up build on a tiny grid first, so that numba's
compile or cache load is not timed): wall and CPU seconds of
``build_database(..., kernel='numba')``, labels per second, peak resident
memory of the build (VmHWM minus the resident size before it) and a digest
of the database.  Figures are medians over ``--repeat`` processes.

``--before PYTHON`` runs the same measurements with another interpreter
(e.g. the virtual environment of the main branch) in the same run,
alternating with this one, so that both see the same load; the digests
must then agree (the databases are identical), or the script exits with
status 1.  The CPU seconds are the figure to compare on a loaded machine:
wall time there also counts the time the build waits for a core.

Run:  .venv/bin/python bench/bench_multi.py [--instances 60:2 30:2 25:3] [--repeat 3]
      [--before /path/to/main/.venv/bin/python]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile


def _rss_kb(field):
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith(field + ':'):
                return int(line.split()[1])
    return 0


def child(spec):
    """Build one instance (after a tiny warm-up build) and print the figures as JSON."""
    import hashlib
    import time

    import numpy as np

    from cellmap_planner import build_database
    from cellmap_planner.io.demo_world import smooth_terrain
    n, layers = spec['n'], spec['layers']
    costs = np.stack([smooth_terrain((n, n), seed=k) for k in range(1, layers + 1)])
    free = np.ones((n, n), bool)
    build_database(free[:4, :5], costs[:, :4, :5], [(0, 4)], kernel='numba')
    rss0 = _rss_kb('VmRSS')
    t0, c0 = time.perf_counter(), time.process_time()
    db = build_database(free, costs, [(n // 2, n - 3)], kernel='numba', max_labels=10 ** 10)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    digest = hashlib.sha256(str(db.columns.dtype).encode() + db.offsets.tobytes()
                            + db.columns.tobytes()).hexdigest()
    print(json.dumps({'labels': db.num_labels, 'wall': wall, 'cpu': cpu,
                      'peak_mb': (_rss_kb('VmHWM') - rss0) / 1024, 'digest': digest[:16]}))


def run_child(python, spec):
    """Run :func:`child` with interpreter ``python`` in a fresh process; return its figures."""
    # From a scratch directory, so that the interpreter imports its own installed package.
    with tempfile.TemporaryDirectory() as cwd:
        proc = subprocess.run([python, os.path.abspath(__file__), '--child', json.dumps(spec)],
                              capture_output=True, text=True, cwd=cwd, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f'benchmark child {python} {spec} failed:\n{proc.stderr}')
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _load():
    with open('/proc/loadavg') as f:
        return ' '.join(f.read().split()[:3])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--instances', nargs='+', default=['60:2'], metavar='N:L',
                    help='N x N grids with L cost layers (default: 60:2)')
    ap.add_argument('--repeat', type=int, default=3, help='fresh processes per figure')
    ap.add_argument('--before', metavar='PYTHON',
                    help='interpreter of the "before" installation, run alternately')
    ap.add_argument('--child', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(json.loads(args.child))
        return 0
    # Not at the top: a child may run under another installation, which common.py need not
    # match.
    from common import machine
    print(f'machine: {machine()}; load average before: {_load()}')
    versions = [('after', sys.executable)]
    if args.before:
        versions.insert(0, ('before', args.before))
    print(f'{"instance":<26} {"version":<7} {"labels":>9} {"wall s":>7} {"cpu s":>7} '
          f'{"M/s wall":>8} {"M/s cpu":>8} {"peak MB":>8}  digest')
    mismatches = 0
    for instance in args.instances:
        n, layers = (int(x) for x in instance.split(':'))
        spec = {'n': n, 'layers': layers}
        runs = {name: [] for name, _ in versions}
        for _ in range(args.repeat):
            for name, python in versions:
                runs[name].append(run_child(python, spec))
        digests = set()
        for name, _ in versions:
            rs = runs[name]
            labels = rs[0]['labels']
            wall = statistics.median(r['wall'] for r in rs)
            cpu = statistics.median(r['cpu'] for r in rs)
            peak = statistics.median(r['peak_mb'] for r in rs)
            digests.update(r['digest'] for r in rs)
            title = f'{n}x{n}, {1 + layers} objectives'
            print(f'{title:<26} {name:<7} {labels:>9} {wall:>7.3f} '
                  f'{cpu:>7.3f} {labels / wall / 1e6:>8.2f} {labels / cpu / 1e6:>8.2f} '
                  f'{peak:>8.1f}  {rs[0]["digest"]}', flush=True)
        if len(digests) > 1:
            mismatches += 1
            print(f'MISMATCH: the databases of {instance} differ: {sorted(digests)}')
        elif len(versions) == 2:
            ratio = (statistics.median(r['wall'] for r in runs['before'])
                     / statistics.median(r['wall'] for r in runs['after']))
            print(f'{"":<26} identical databases; before/after wall time: {ratio:.1f}x')
    print(f'load average after: {_load()}')
    return 1 if mismatches else 0


if __name__ == '__main__':
    sys.exit(main())
