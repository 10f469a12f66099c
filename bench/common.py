"""
Shared helpers of the benchmark scripts: machine description, timing, peak memory.

The scripts import the installed package: run them with the project's
virtual environment (``.venv/bin/python bench/<script>.py``).
"""

import statistics
import time
import tracemalloc

# One description of the machine for every benchmark (the suite's own).
from cellmap_planner.tools.bench_suite import machine

__all__ = ['machine', 'peak_memory', 'timed']


def timed(fn, repeat):
    """Run ``fn`` ``repeat`` times; return (median seconds, last result)."""
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def peak_memory(fn):
    """Return (peak bytes allocated while ``fn`` runs, result), as tracemalloc sees it."""
    tracemalloc.start()
    try:
        result = fn()
        return tracemalloc.get_traced_memory()[1], result
    finally:
        tracemalloc.stop()
