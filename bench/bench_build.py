"""
Speed and peak memory of the two-objective build: before/after, threads, robot maps (issue 12).

Every measurement runs in a fresh Python process of the interpreter given
(``--python``, several to compare a checkout with another, e.g. main's
``.venv/bin/python`` against this one's, side by side in one run): it
compiles the kernels, makes the instance, resets the peak resident size
(``/proc/self/clear_refs``), builds once and reads ``VmHWM`` minus the
resident size before the build (the peak), then builds ``--repeat`` more
times for the median wall time (and CPU time of the process).
``--threads`` lists the thread counts to measure (an interpreter whose
``build_database`` has no ``threads`` argument runs each once, single-threaded).

Instances: ``smooth N`` is the N x N all-free grid of ``smooth_terrain((N,
N), seed=0)`` with the goal (N // 2, N - 5), as bench/bench_speed.py;
``warehouse N`` and ``office N`` the N x N Nav2-like costmaps of
``cellmap_planner.io.robot_maps`` (seed 0; the interpreters compared must
all have that module).

Run:  .venv/bin/python bench/bench_build.py [--python A B] [--repeat 3] [--threads 1 2]
      [--instances smooth:300 warehouse:1000]
"""

import argparse
import inspect
import json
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
    from cellmap_planner.io import robot_maps
    m = (robot_maps.warehouse_map if kind == 'warehouse' else robot_maps.office_map)((n, n),
                                                                                     seed=0)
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
    t0, c0 = time.perf_counter(), time.process_time()
    db = build_database(free, cost, [goal], **kwargs)
    times, cpu = [time.perf_counter() - t0], [time.process_time() - c0]
    peak = _status_kb('VmHWM') - before
    for _ in range(spec['repeat']):
        db = None
        t0, c0 = time.perf_counter(), time.process_time()
        db = build_database(free, cost, [goal], **kwargs)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    print(json.dumps({'labels': db.num_labels, 'nbytes': db.nbytes, 'peak_kb': peak,
                      'reset': reset, 'build': statistics.median(times),
                      'cpu': statistics.median(cpu), 'threaded': bool(kwargs)}))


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
          f'{"CPU s":>7} {"Mlab/s":>7} {"DB MB":>7} {"peak MB":>8} {"peak/DB":>7}', flush=True)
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
                      f'{r["labels"]:>10} {r["build"]:>8.3f} {r["cpu"]:>7.3f} '
                      f'{r["labels"] / r["build"] / 1e6:>7.1f} {db_mb:>7.1f} {peak_mb:>8.1f} '
                      f'{peak_mb / db_mb:>7.2f}', flush=True)
    with open('/proc/loadavg', encoding='ascii') as stream:
        print(f'load average after: {" ".join(stream.read().split()[:3])}')


if __name__ == '__main__':
    main()
