"""
Full queries on Nav2-like warehouse costmaps, before and after the fast query paths (issue 12).

Instance: ``cellmap_planner.io.robot_maps.warehouse_map((N, N), seed)``
(0.05 m cells, inflation cost as Nav2's), goal and start the map's two
far-apart open cells.  The database is built once, with the package this
process imports, and saved to a temporary file; two fresh processes load
it: "before" imports the package as it was at ``--baseline`` (exported
with ``git archive`` into a temporary folder, so the checkout is untouched;
its interpreter is ``--before-python``, by default main's virtual
environment), "after" the package this process imports.  Each answers one
warm-up query, then times the full query (front, exact counts, routes,
coverage) and each one-answer method alone: the median of ``--repeat``
runs, wall clock and CPU time of the thread (the machine is shared, and
the CPU time is what a query costs when it has a core to itself).  The
two answers must be identical (fronts, exact counts, routes, coverage);
the script says so and exits with status 1 otherwise.

Run:  .venv/bin/python bench/bench_query.py [--size 400 1000] [--seed 0] [--repeat 15]
      [--baseline 69c3b0b] [--before-python /work/main/.venv/bin/python]
A 1000 x 1000 build takes about 10 s and a few GB: run that size once, in the background.
"""

import argparse
import gc
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time

#: Main before issue 12's query work: the fused walk, the route walk and the new counts.
BASELINE = '69c3b0b'
BEFORE_PYTHON = '/work/main/.venv/bin/python'
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
METHODS = ('query', 'front', 'path_counts', 'routes', 'coverage')


def child(path, start, repeat):
    """Time the queries of the package this process imports on the saved database; print JSON."""
    import statistics

    import cellmap_planner
    from cellmap_planner import ParetoDatabase
    db = ParetoDatabase.load(path)
    q = db.query(start)
    times = {}
    for name in METHODS:
        fn = getattr(db, name)
        wall, cpu = [], []
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.thread_time()
            fn(start)
            cpu.append(time.thread_time() - c0)
            wall.append(time.perf_counter() - t0)
        times[name] = (statistics.median(wall), statistics.median(cpu))
    digest = hashlib.sha256()
    for route in q.routes:
        digest.update(route.astype('<i8').tobytes())
    print(json.dumps({
        'package': os.path.dirname(cellmap_planner.__file__), 'kernel': db.kernel,
        'times': times, 'front': q.front.tolist(), 'counts': [str(c) for c in q.counts],
        'routes': digest.hexdigest(),
        'coverage': hashlib.sha256(q.coverage.tobytes()).hexdigest(),
        'covered': int(q.coverage.sum()),
    }))


def _run(python, path, start, repeat, pythonpath, numba_cache):
    env = dict(os.environ, NUMBA_CACHE_DIR=numba_cache)
    env.pop('PYTHONPATH', None)
    if pythonpath:
        env['PYTHONPATH'] = pythonpath
    proc = subprocess.run([python, os.path.abspath(__file__), '--child', path, '--start',
                           json.dumps(list(start)), '--repeat', str(repeat)],
                          capture_output=True, text=True, env=env, cwd=os.path.dirname(path))
    if proc.returncode != 0:
        raise RuntimeError(f'benchmark child failed:\n{proc.stderr}')
    return json.loads(proc.stdout.strip().splitlines()[-1])


def measure(size, seed, repeat, baseline, before_python, tmp):
    """Build one instance, time both packages on it; print the table, return True if same."""
    from cellmap_planner import build_database
    from cellmap_planner.engine.compiled import warmup
    from cellmap_planner.io.robot_maps import warehouse_map
    warmup()  # the build time below is the build, not numba's compilation
    m = warehouse_map((size, size), seed=seed)
    print(f'\ninstance: {m.name}, goal {m.goal}, start {m.start}, {int(m.free.sum())} free '
          f'cells, {float((m.cost[m.free] == 0).mean()):.0%} of them at cost 0')
    t0 = time.perf_counter()
    db = build_database(m.free, m.cost, [m.goal])
    build = time.perf_counter() - t0
    labels, nbytes = db.num_labels, db.nbytes
    path = os.path.join(tmp, f'warehouse{size}.npz')
    db.save(path)
    del db
    gc.collect()
    before = os.path.join(tmp, 'before')
    if not os.path.isdir(before):
        os.mkdir(before)
        archive = subprocess.run(['git', '-C', ROOT, 'archive', baseline, 'cellmap_planner'],
                                 capture_output=True, check=True).stdout
        subprocess.run(['tar', '-x', '-C', before], input=archive, check=True)
    results = {}
    for label, python, pythonpath in (('before', before_python, before),
                                      ('after', sys.executable, None)):
        cache = os.path.join(tmp, f'numba-{label}')
        # A first run compiles the kernels into the cache; the second is measured.
        _run(python, path, m.goal, 1, pythonpath, cache)
        results[label] = _run(python, path, m.start, repeat, pythonpath, cache)
    os.remove(path)
    b, a = results['before'], results['after']
    print(f'before: {baseline} ({b["package"]}); after: {a["package"]}')
    print(f'labels {labels} ({nbytes / 2 ** 20:.0f} MB), build {build:.2f} s, kernel '
          f'{a["kernel"]}, front {len(a["front"])} rows, largest count '
          f'{max(len(c) for c in a["counts"])} digits, coverage {a["covered"]} cells; '
          f'load average {os.getloadavg()[0]:.2f}')
    print(f'{"median of " + str(repeat) + " [ms]":<20} {"before":>9} {"after":>9} '
          f'{"speed-up":>9} {"CPU before":>11} {"CPU after":>10} {"speed-up":>9}')
    for name in METHODS:
        (wb, cb), (wa, ca) = b['times'][name], a['times'][name]
        print(f'{name:<20} {wb * 1e3:>9.2f} {wa * 1e3:>9.2f} {wb / wa:>8.1f}x '
              f'{cb * 1e3:>11.2f} {ca * 1e3:>10.2f} {cb / max(ca, 1e-9):>8.1f}x')
    same = all(b[k] == a[k] for k in ('front', 'counts', 'routes', 'coverage'))
    print(f'identical answers (front, exact counts, routes, coverage): {"yes" if same else "NO"}')
    return same


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--size', type=int, nargs='+', default=[400])
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--repeat', type=int, default=15)
    ap.add_argument('--baseline', default=BASELINE, help='commit of the "before" package')
    ap.add_argument('--before-python', default=BEFORE_PYTHON if os.path.exists(BEFORE_PYTHON)
                    else sys.executable, help='interpreter of the "before" process')
    ap.add_argument('--child', help=argparse.SUPPRESS)
    ap.add_argument('--start', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args.child, tuple(json.loads(args.start)), args.repeat)
        return 0
    from common import machine
    print(f'machine: {machine()}; load average {os.getloadavg()[0]:.2f}')
    with tempfile.TemporaryDirectory() as tmp:
        same = [measure(size, args.seed, args.repeat, args.baseline, args.before_python, tmp)
                for size in args.size]
    return 0 if all(same) else 1


if __name__ == '__main__':
    sys.exit(main())
