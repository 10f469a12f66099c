"""
Memory budgets (issue 18): how fast a build over its budget is refused, its peak, what comes back.

Two parts, each measurement in a fresh process:

* ``library``: ``build_database`` on an N x N Nav2-like warehouse costmap
  (``cellmap_planner.io.robot_maps.warehouse_map``, seed 0, its goal) with
  ``max_bytes`` = ``--budget-mb`` (2000 and 512 by default), against the
  unbounded exact build of the ``--reference`` warehouse (1000) measured in
  the same run: wall time to the refusal, peak resident growth (``VmHWM``
  reset just before the call), resident size after (minus before), and the
  head of the message.  ``--python`` lists interpreters to compare (another
  checkout's ``.venv/bin/python``): each runs every case, alternating.
  ``--check-hint``: the epsilon a refusal names (as one that fits or may fit)
  is then built with the same budget, in a fresh process too.
* ``node``: the planner node with ``max_database_mb`` = ``--budget-mb`` gets
  the same map (``map``) and its cost (``cost_map``, 0..100); once it holds
  them (its resting size), its high-water mark is reset and the goal is
  published: seconds from the goal to the ``DatabaseTooLarge`` status, the
  high-water mark above the resting size, and the resident size 2 s later.

No unbounded exact build of a large map is run: a 2000 x 2000 one passes
13 GB.  Check ``free -g`` first: the library part needs about 2 GB.

Run:  .venv/bin/python bench/bench_memory.py [library node] [--size 2000] [--budget-mb 512]
      [--reference 1000] [--python A B] [--check-hint]
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np


def _load():
    with open('/proc/loadavg', encoding='ascii') as stream:
        return ' '.join(stream.read().split()[:3])


def _status(pid, key):
    with open(f'/proc/{pid}/status', encoding='ascii') as stream:
        for line in stream:
            if line.startswith(key + ':'):
                return int(line.split()[1]) * 1024
    return 0


def child(n, budget, epsilon=0.0):
    """Measure one build in this process (``budget`` 0: none) and print it as JSON."""
    import gc

    from cellmap_planner import build_database
    from cellmap_planner.engine import compiled
    from cellmap_planner.errors import DatabaseTooLarge
    from cellmap_planner.io.robot_maps import warehouse_map
    compiled.warmup()
    # Every kernel a refused build loads (numba's code stays in memory).
    warm = warehouse_map((120, 120), seed=0)
    try:
        build_database(warm.free, warm.cost, [warm.goal], max_bytes=2 ** 20)
    except (DatabaseTooLarge, TypeError):
        pass
    m = warehouse_map((n, n), seed=0)
    gc.collect()
    before = _status('self', 'VmRSS')
    with open('/proc/self/clear_refs', 'w', encoding='ascii') as stream:
        stream.write('5')
    out = {'n': n, 'budget': budget, 'epsilon': epsilon}
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        db = build_database(m.free, m.cost, [m.goal], max_bytes=budget or None, epsilon=epsilon)
        out.update(built=True, labels=db.num_labels, mb=db.nbytes / 2 ** 20)
        del db
    except DatabaseTooLarge as exc:
        out.update(built=False, message=str(exc))
    out['seconds'], out['cpu'] = time.perf_counter() - t0, time.process_time() - c0
    out['peak'] = _status('self', 'VmHWM') - before
    out['after'] = _status('self', 'VmRSS') - before
    print(json.dumps(out))


def run_child(python, n, budget, epsilon=0.0):
    env = dict(os.environ)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    here = os.path.dirname(os.path.abspath(__file__))
    done = subprocess.run([python, os.path.join(here, 'bench_memory.py'), '--child', str(n),
                           str(budget), str(epsilon)], capture_output=True, text=True, env=env,
                          timeout=1800)
    if done.returncode != 0:
        return {'error': done.stderr[-2000:]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def library(args):
    budget = int(args.budget_mb * 2 ** 20)
    print(f'library: warehouse {args.size} x {args.size}, max_bytes {args.budget_mb:g} MiB; '
          f'reference: the exact build of warehouse {args.reference} x {args.reference}')
    for python in args.python:
        for n, b in ((args.reference, 0), (args.size, budget)):
            r = run_child(python, n, b)
            _report(python, r)
            hint = re.search(r'(fits|may fit): epsilon=([0-9.]+) \((checked|not built)',
                             r.get('message', ''))
            if hint is not None:
                print(f'    hint: {hint[0]}...')
                if args.check_hint:
                    _report(python, run_child(python, n, b, float(hint[2])))


def _report(python, r):
    if 'error' in r:
        print(f'  {python}: failed: {r["error"]}')
        return
    what = (f'built {r["labels"]} labels ({r["mb"]:.0f} MB)' if r['built']
            else 'refused: ' + r['message'][:160] + '...')
    print(f'  {python}: warehouse {r["n"]}, budget {r["budget"] / 2 ** 20:g} MiB, epsilon '
          f'{r.get("epsilon", 0):g}: {r["seconds"]:.2f} s ({r.get("cpu", 0):.2f} CPU s), peak '
          f'+{r["peak"] / 2 ** 20:.0f} MB, after {r["after"] / 2 ** 20:+.0f} MB; {what}  '
          f'[load {_load()}]')


def node(args):
    from common import TOOLS
    sys.path.insert(0, TOOLS)
    from harness import claim_domain_id, GraphClient, PlannerProcess, World

    from cellmap_planner.io.robot_maps import warehouse_map
    from cellmap_planner.memory import reset_peak
    m = warehouse_map((args.size, args.size), seed=0)
    w = World(np.where(m.free, 0, 100).astype(np.int8), m.cost, m.resolution, (0.0, 0.0))
    claim = claim_domain_id()
    work = tempfile.mkdtemp(prefix='cellmap-bench-memory-')
    proc = PlannerProcess(claim.domain_id, work,
                          parameters={'max_database_mb': args.budget_mb}).start()
    try:
        with GraphClient(claim.domain_id) as c:
            c.wait_for_planner(proc, timeout=300)
            kernels = ('numba', 'numpy (numba unavailable)')
            c.wait_for_status(lambda s, v: v.get('kernel') in kernels, 0, 300,
                              'the build kernels', proc)
            mark = c.status_mark()
            c.publish_grid('map', w.map_msg())
            c.publish_grid('cost_map', w.cost_msg())
            c.wait_map(w.geometry, mark, timeout=300, process=proc)
            c.spin_for(2.0)
            rest = proc.resources().rss
            reset_peak(proc.proc.pid)
            mark = c.status_mark()
            t0 = time.monotonic()
            c.publish_goal(*w.centre(m.goal))
            status, _ = c.wait_for_error('DatabaseTooLarge', mark, timeout=600, process=proc)
            seconds = time.monotonic() - t0
            peak = proc.resources().peak
            c.spin_for(2.0)
            after = proc.resources().rss
        print(f'node: warehouse {args.size} x {args.size}, max_database_mb {args.budget_mb:g}: '
              f'refused {seconds:.2f} s after the goal; resting {rest / 2 ** 20:.0f} MB (map '
              f'and costmap held), high-water mark +{(peak - rest) / 2 ** 20:.0f} MB '
              f'({(peak - rest) / (args.budget_mb * 2 ** 20):.2f} x the budget), 2 s later '
              f'{(after - rest) / 2 ** 20:+.0f} MB  [load {_load()}]')
        print(f'  status: {status.message[:300]}...')
    finally:
        proc.stop()
        claim.release()


def main(argv=None):
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ['--child']:
        child(int(argv[1]), int(argv[2]), *(float(a) for a in argv[3:4]))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('parts', nargs='*', default=['library', 'node'],
                        choices=['library', 'node'])
    parser.add_argument('--size', type=int, default=2000)
    parser.add_argument('--budget-mb', type=float, default=512.0)
    parser.add_argument('--reference', type=int, default=1000)
    parser.add_argument('--python', nargs='+', default=[sys.executable])
    parser.add_argument('--check-hint', action='store_true',
                        help='build the epsilon a refusal names, with the same budget')
    args = parser.parse_args(argv)
    # Imported here: a child (--child) may run another checkout's package, which this
    # folder's helpers need not fit.
    from common import machine
    print(machine())
    for part in args.parts:
        {'library': library, 'node': node}[part](args)
    return 0


if __name__ == '__main__':
    sys.exit(main())
