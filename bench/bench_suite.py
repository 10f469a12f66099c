"""
The benchmark suite: regenerate ``docs/results.md`` and its figures.

Run it with the project's virtual environment from the checkout::

    .venv/bin/python bench/bench_suite.py --out docs            # the full suite (~14 min)
    .venv/bin/python bench/bench_suite.py --quick --out /tmp/b  # a few small maps (seconds)
    .venv/bin/python bench/bench_suite.py --sections paper approx --out /tmp/b

The sections (the paper's check on random maps, many starts, goal areas,
the paper's two scenes, scaling, MovingAI maps, Nav2-like robot maps,
approximate databases) are the package ``suite`` next to this file (see
``suite/__init__.py``).  Exit status: 0, 1 when a cross-check found a
mismatch, 2 for bad arguments.
"""

import argparse
import os
import sys

from cellmap_planner.errors import InvalidParameter
from suite import run, SECTIONS

__all__ = ['build_parser', 'main']


def build_parser():
    """Return the argument parser of the suite."""
    parser = argparse.ArgumentParser(
        prog='bench/bench_suite.py',
        description="Run the benchmark suite (the paper's check on random maps, many starts, "
                    "goal areas, the paper's two scenes, scaling, MovingAI maps, robot maps, "
                    'approximate databases) and write DIR/results.md and DIR/figures/*.png.  '
                    'The full run takes about 14 minutes on 2 cores; --quick runs a few small '
                    'maps per section in seconds.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--sections', nargs='+', choices=SECTIONS + ('all',), default=['all'],
                        metavar='NAME',
                        help=f'sections to run: all, or some of {", ".join(SECTIONS)}')
    parser.add_argument('--quick', action='store_true',
                        help='a few small maps per section (seconds; for CI), not the full suite')
    parser.add_argument('--out', metavar='DIR', default='docs',
                        help='folder for results.md (figures go to DIR/figures)')
    parser.add_argument('--seed', type=int, default=0, help='base seed of every random instance')
    parser.add_argument('--quiet', action='store_true', help='no progress lines on stderr')
    return parser


def main(argv=None):
    """Run the sections the arguments name; return the exit status."""
    args = build_parser().parse_args(argv)

    def log(text):
        print(f'bench_suite: {text}', file=sys.stderr, flush=True)

    sections = SECTIONS if 'all' in args.sections else args.sections
    try:
        report = run(sections, args.out, quick=args.quick, seed=args.seed,
                     log=None if args.quiet else log)
    except InvalidParameter as exc:
        print(f'bench_suite: error: {exc}', file=sys.stderr)
        return 2
    print(f'wrote {report.path} and {len(report.figures)} figures in '
          f'{os.path.join(args.out, "figures")}; {report.checks} answers cross-checked, '
          f'{report.mismatches} mismatches; {report.seconds:.0f} s')
    if report.mismatches:
        for section in report.sections:
            for problem in section.problems:
                print(f'bench_suite: mismatch: {problem}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
