"""
Approximate databases against the exact one, one fresh process per row.

Instances ``KIND:N`` (default ``warehouse:1000 smooth2:60 demo2:117``):
``warehouse`` is ``warehouse_map((N, N), seed)`` (two objectives), ``smooth2``
N x N all free with two smooth layers, ``demo2`` the demo world with a second
smooth layer (three objectives); see
``suite.approx.approx_instance`` (``bench/suite/approx.py``).  Per (instance,
epsilon): which build ran, labels (visible, support), wall and CPU seconds of the build (numba,
one thread), peak resident memory of the build, one full query from the
instance's start and its front size, and the ratios to the exact build.

Run:  .venv/bin/python bench/bench_approx.py [--instances warehouse:1000 demo2:117]
      [--epsilons 0 0.001 0.01 0.05 0.1] [--seed 0]
"""

import argparse
import sys

from suite.common import run_package_child


def measure(kind, n, seed, epsilon):
    """Run one (instance, epsilon) in a fresh process; return its figures (a dict)."""
    return run_package_child('suite.approx', 'approx_child',
                             (kind, int(n), int(seed), float(epsilon)))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--instances', nargs='+',
                        default=['warehouse:1000', 'smooth2:60', 'demo2:117'])
    parser.add_argument('--epsilons', nargs='+', type=float,
                        default=[0.0, 0.001, 0.01, 0.05, 0.1])
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    print('| instance | epsilon | build | labels | support | labels / exact | build [s] | '
          'CPU [s] | CPU / exact | peak RSS +MB | query [ms] | front |')
    print('|' + '---|' * 12)
    for spec in args.instances:
        kind, n = spec.split(':')
        exact = None
        for eps in args.epsilons:
            r = measure(kind, int(n), args.seed, eps)
            if 'error' in r:
                print(f'| {spec} | {eps:g} | failed: {r["error"]} |' + ' |' * 9, flush=True)
                continue
            if eps == 0:
                exact = r
            lab = f'{r["labels"] / exact["labels"]:.3f}' if exact and eps else '-'
            tim = f'{r["cpu"] / exact["cpu"]:.3f}' if exact and eps else '-'
            print(f'| {spec} | {eps:g} | {r["kind"]} | {r["labels"]} | {r["support"]} | {lab} | '
                  f'{r["build"]:.2f} | {r["cpu"]:.2f} | {tim} | {r["peak_kb"] / 1024:.0f} | '
                  f'{r["query"] * 1e3:.3g} | {r["front"]} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
