"""
Shared helpers of the benchmark scripts: machine description, timing, peak memory, route check.

The scripts import the installed package: run them with the project's
virtual environment (``.venv/bin/python bench/<script>.py``); the section
suite is the package ``suite`` beside them, and the graph harness of
``bench_node.py`` (shared with the ROS tests) is ``tools/harness.py`` of the
checkout.  Nothing here or in the scripts comes from ``test/``: the route check below is written
from the problem's definition, like the tests' own reference, and shares no
code with the planner.
"""

import os
import statistics
import time
import tracemalloc

import numpy as np
# One description of the machine for every benchmark (the suite's own).
from suite import machine

__all__ = ['TOOLS', 'machine', 'peak_memory', 'timed', 'walk_route']

#: The checkout's ``tools/`` folder: drivers shared with the tests (the graph harness), not
#: installed.  ``bench_node.py`` puts it on its path.
TOOLS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'tools')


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


def _cells(cells):
    arr = np.asarray(cells, dtype=np.int64)
    return [(int(r), int(c)) for r, c in arr.reshape(-1, 2)]


def walk_route(free, costs, goals, route, straight=10, diagonal=14, *, start=None):
    """
    Re-walk ``route`` and return its objective vector ``(length, cost_1, ...)`` as int.

    ``length`` is the sum of the step lengths (``straight`` / ``diagonal``),
    ``cost_k`` the sum of cost layer ``k`` over every cell of the route, start
    and goal included.  Raises ValueError, naming the step, when the route is
    empty, leaves the map, enters an obstacle, makes a move that is not to an
    8-neighbour, visits a cell twice, passes a goal before its end, does not
    end at a goal or (with ``start``: one cell or a list) does not begin at a
    start cell.
    """
    free = np.asarray(free, dtype=bool)
    height, width = free.shape
    layers = np.asarray(costs, dtype=np.int64)
    layers = layers[None] if layers.ndim == 2 else layers
    if layers.shape[1:] != free.shape:
        raise ValueError(f'costs of shape {layers.shape} do not match the map {free.shape}')
    goal_set = set(_cells(goals))
    arr = np.asarray(route)
    if arr.size == 0 or arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f'route must be a non-empty (L, 2) array of cells, got {arr.shape}')
    if not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f'route cells must be integers, got dtype {arr.dtype}')
    cells = _cells(arr)
    if start is not None and cells[0] not in set(_cells(start)):
        raise ValueError(f'route begins at {cells[0]}, not at a start cell {start!r}')
    length = 0
    seen = set()
    for i, (row, col) in enumerate(cells):
        if not (0 <= row < height and 0 <= col < width):
            raise ValueError(f'route cell {i} {(row, col)} is outside the {height} x {width} map')
        if not free[row, col]:
            raise ValueError(f'route cell {i} {(row, col)} is an obstacle')
        if (row, col) in seen:
            raise ValueError(f'route cell {i} {(row, col)} is visited a second time')
        seen.add((row, col))
        if i:
            d_row, d_col = abs(row - cells[i - 1][0]), abs(col - cells[i - 1][1])
            if max(d_row, d_col) != 1:
                raise ValueError(f'route move {i - 1} -> {i} from {cells[i - 1]} to '
                                 f'{(row, col)} is not a move to an 8-neighbour')
            length += diagonal if d_row == d_col == 1 else straight
        if (row, col) in goal_set and i < len(cells) - 1:
            raise ValueError(f'route cell {i} {(row, col)} is a goal but the route goes on')
    if cells[-1] not in goal_set:
        raise ValueError(f'route ends at {cells[-1]}, which is not a goal cell')
    rows, cols = np.array(cells).T
    return (length, *(int(layer[rows, cols].sum()) for layer in layers))
