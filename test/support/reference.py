"""
Reference answers for the tests: brute-force enumeration and a route checker.

Everything here is written from the problem's definition, shares no code
with the planner and prunes nothing, so that it can be trusted on the tiny
grids it is used on:

* :func:`brute_force` enumerates every simple path from the start cell(s)
  to the goal set (8-connected, any free neighbour, a path stops at the
  first goal cell it reaches) and keeps the non-dominated vectors;
* :func:`walk_route` re-walks a route and re-adds its objectives (the idea
  of networkx's ``validate_path``);
* :func:`random_problem`, :func:`tiny_problems` and :func:`smooth_terrain`
  make seeded problems.

Objectives: ``f1`` = sum of step lengths (straight / diagonal), ``f_{k+1}``
= sum of cost layer ``k`` over every cell of the path, start and goal
included.

Enumeration bounds (measured on this machine, see :data:`MAX_FREE_CELLS`):
the number of simple paths of a king graph explodes with the number of free
cells.  Corner to corner on a full grid: 2 x 2 has 5 paths, 3 x 3 has 235,
3 x 4 has 2,922 (0.05 s), 3 x 5 has 38,169 (0.4 s), 4 x 4 has 96,371
(1.7 s), and a full 5 x 5 is far out of reach.  :func:`tiny_problems` so
caps the free cells at 12: then 1000 tiny problems enumerate in about 1.2 s
in total, the worst one seen having about 2,600 paths (25 ms); with a cap
of 14 the total triples and single problems reach 20,000 paths.
"""

from dataclasses import dataclass

import numpy as np

__all__ = [
    'BruteForceResult', 'KING_MOVES', 'MAX_FREE_CELLS', 'Problem', 'brute_force', 'dominates',
    'pareto_filter',
    'random_problem', 'smooth_terrain', 'spatial_share', 'tiny_problems', 'walk_route',
]

#: The eight king moves (d_row, d_col), written out here on purpose rather
#: than imported, so that the reference does not depend on the planner.
KING_MOVES = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))

#: Largest number of free cells :func:`tiny_problems` puts on a grid.
MAX_FREE_CELLS = 12


@dataclass(frozen=True)
class BruteForceResult:
    """
    The complete answer of a problem, by enumeration.

    Attributes
    ----------
    front : ndarray of int64, shape (m, 1 + K)
        Distinct non-dominated objective vectors, sorted lexicographically.
    counts : list of int
        ``counts[i]``: number of distinct simple cell sequences achieving
        ``front[i]`` (summed over all start cells).
    coverage : ndarray of bool, shape (H, W)
        Cells on at least one path achieving a front vector.
    all_vectors : dict
        Objective vector (tuple of int) -> number of simple paths achieving
        it, over ALL simple paths to the goal set.

    """

    front: np.ndarray
    counts: list
    coverage: np.ndarray
    all_vectors: dict


@dataclass(frozen=True)
class Problem:
    """A planning problem: ``free`` (H, W) bool, ``costs`` (K, H, W) int64, cells as tuples."""

    free: np.ndarray
    costs: np.ndarray
    start: list
    goals: list


def _cell_list(cells):
    """Return ``cells`` (one (row, col) or a sequence of them) as a list of int tuples."""
    arr = np.asarray(cells, dtype=np.int64)
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise ValueError(f'expected a (row, col) cell or a non-empty list of them, got {cells!r}')
    return [(int(r), int(c)) for r, c in arr]


def _layers(costs, shape):
    arr = np.asarray(costs, dtype=np.int64)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.shape[1:] != shape:
        raise ValueError(f'costs of shape {arr.shape} do not match a map of shape {shape}')
    return arr


def dominates(a, b):
    """Return True when vector ``a`` dominates ``b``: a <= b componentwise and a != b."""
    return all(x <= y for x, y in zip(a, b)) and tuple(a) != tuple(b)


def pareto_filter(vectors):
    """Return the distinct non-dominated vectors of ``vectors``, sorted, as tuples of int."""
    distinct = {tuple(int(x) for x in v) for v in vectors}
    kept = [v for v in distinct if not any(dominates(u, v) for u in distinct)]
    return sorted(kept)


def brute_force(free, costs, start, goals, straight=10, diagonal=14):
    """
    Enumerate every simple path from ``start`` to ``goals`` and return the complete answer.

    ``start`` is one (row, col) or a list of cells; paths from every start
    cell are counted.  A start cell that is a goal has exactly one path: the
    cell itself.  No dominance pruning is done anywhere.
    """
    free = np.asarray(free, dtype=bool)
    height, width = free.shape
    layers = _layers(costs, free.shape)
    starts = _cell_list(start)
    goal_set = set(_cell_list(goals))
    for cell in starts + sorted(goal_set):
        if not (0 <= cell[0] < height and 0 <= cell[1] < width) or not free[cell]:
            raise ValueError(f'cell {cell} is outside the map or an obstacle')

    def cell_costs(cell):
        return [int(layer[cell]) for layer in layers]

    counts = {}
    cells_used = {}

    def record(path, length, sums):
        vector = (length, *sums)
        counts[vector] = counts.get(vector, 0) + 1
        cells_used.setdefault(vector, set()).update(path)

    def extend(path, on_path, length, sums):
        row, col = path[-1]
        if (row, col) in goal_set:
            record(path, length, sums)
            return
        for d_row, d_col in KING_MOVES:
            nxt = (row + d_row, col + d_col)
            if not (0 <= nxt[0] < height and 0 <= nxt[1] < width):
                continue
            if not free[nxt] or nxt in on_path:
                continue
            step = diagonal if d_row != 0 and d_col != 0 else straight
            path.append(nxt)
            on_path.add(nxt)
            extend(path, on_path, length + step,
                   [s + c for s, c in zip(sums, cell_costs(nxt))])
            on_path.remove(nxt)
            path.pop()

    for s in sorted(set(starts)):
        extend([s], {s}, 0, cell_costs(s))

    front = pareto_filter(counts)
    coverage = np.zeros(free.shape, dtype=bool)
    for vector in front:
        for cell in cells_used[vector]:
            coverage[cell] = True
    return BruteForceResult(
        front=np.array(front, dtype=np.int64).reshape(-1, 1 + layers.shape[0]),
        counts=[counts[v] for v in front],
        coverage=coverage,
        all_vectors=dict(counts))


def walk_route(free, costs, goals, route, straight=10, diagonal=14, *, start=None,
               simple=True):
    """
    Re-walk ``route`` and return its objective vector as a tuple of int.

    Raises AssertionError, naming the step, when a cell is outside the map
    or an obstacle, a move is not to an 8-neighbour, a goal cell comes
    before the end, the route does not end at a goal, it is empty, it does
    not begin in ``start`` (one cell or a list, if given) or, with
    ``simple``, it visits a cell twice.
    """
    free = np.asarray(free, dtype=bool)
    height, width = free.shape
    layers = _layers(costs, free.shape)
    goal_set = set(_cell_list(goals))
    arr = np.asarray(route)
    if arr.size == 0:
        raise AssertionError('route is empty')
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise AssertionError(f'route must be an (L, 2) array of cells, got shape {arr.shape}')
    if not np.issubdtype(arr.dtype, np.integer):
        raise AssertionError(f'route cells must be integers, got dtype {arr.dtype}')
    cells = [(int(r), int(c)) for r, c in arr]
    if start is not None and cells[0] not in set(_cell_list(start)):
        raise AssertionError(f'route begins at {cells[0]}, not at a start cell {start!r}')
    length = 0
    sums = [0] * layers.shape[0]
    seen = set()
    for i, cell in enumerate(cells):
        row, col = cell
        if not (0 <= row < height and 0 <= col < width):
            raise AssertionError(f'route cell {i} {cell} is outside the {height} x {width} map')
        if not free[row, col]:
            raise AssertionError(f'route cell {i} {cell} is an obstacle')
        if simple and cell in seen:
            raise AssertionError(f'route cell {i} {cell} is visited a second time')
        seen.add(cell)
        if i > 0:
            prev = cells[i - 1]
            d_row, d_col = abs(row - prev[0]), abs(col - prev[1])
            if max(d_row, d_col) != 1:
                raise AssertionError(f'route move {i - 1} -> {i} from {prev} to {cell} is not '
                                     'a move to an 8-neighbour')
            length += diagonal if d_row == d_col == 1 else straight
        if cell in goal_set and i < len(cells) - 1:
            raise AssertionError(f'route cell {i} {cell} is a goal but the route goes on '
                                 f'to cell {len(cells) - 1}')
        for k in range(layers.shape[0]):
            sums[k] += int(layers[k, row, col])
    if cells[-1] not in goal_set:
        raise AssertionError(f'route ends at {cells[-1]}, which is not a goal cell')
    return (length, *sums)


def random_problem(rng, height, width, *, obstacle_p=0.2, n_goals=1, n_starts=1, n_layers=1,
                   cost_max=9, max_free=None, start_is_goal=False, spread=False):
    """
    Return a seeded random :class:`Problem`.

    Each cell is an obstacle with probability ``obstacle_p`` (at most
    ``max_free`` cells are left free, if given; at least one always).  Goals
    and starts are distinct random free cells when there are enough free
    cells (the starts then avoid the goals); with ``start_is_goal`` the first
    start is also a goal.  Costs are uniform integers in ``0..cost_max``
    (zero on obstacles).
    """
    n_cells = height * width
    free = (rng.random((height, width)) >= obstacle_p).ravel()
    if max_free is not None and free.sum() > max_free:
        on = np.flatnonzero(free)
        free[:] = False
        free[rng.choice(on, size=max_free, replace=False)] = True
    if not free.any():
        free[rng.integers(n_cells)] = True
    free = free.reshape(height, width)
    cells = [tuple(int(x) for x in c) for c in np.argwhere(free)]
    if spread:
        cells.sort(key=lambda c: -(c[0] + c[1]))
    else:
        order = rng.permutation(len(cells))
        cells = [cells[i] for i in order]
    goals = cells[:max(1, min(n_goals, len(cells)))]
    rest = cells[len(goals):] or goals
    if spread:
        rest = rest[::-1]
    start = rest[:max(1, min(n_starts, len(rest)))]
    if start_is_goal:
        start = [goals[0]] + start[1:]
    costs = rng.integers(0, cost_max + 1, size=(n_layers, height, width), dtype=np.int64)
    costs[:, ~free] = 0
    return Problem(free=free, costs=costs, start=start, goals=goals)


def tiny_problems(seed, count):
    """
    Yield ``count`` seeded tiny problems for brute-force checks.

    Sizes 2..5 x 2..5, at most :data:`MAX_FREE_CELLS` free cells, one to
    four goal cells, one to three start cells (sometimes a start on a goal),
    one or two cost layers, costs binary (0/1), narrow (0..3) or wide
    (0..1000).  Unreachable goals happen naturally with the obstacles.
    """
    rng = np.random.default_rng(seed)
    for _ in range(count):
        height, width = (int(x) for x in rng.integers(2, 6, size=2))
        cost_max = int(rng.choice([1, 3, 1000]))
        yield random_problem(
            rng, height, width,
            obstacle_p=float(rng.uniform(0.0, 0.5)),
            n_goals=int(rng.choice([1, 1, 2, 3, 4])),
            n_starts=int(rng.choice([1, 1, 1, 2, 3])),
            n_layers=int(rng.choice([1, 1, 2])),
            cost_max=cost_max,
            max_free=MAX_FREE_CELLS,
            start_is_goal=bool(rng.random() < 0.05))


def smooth_terrain(rng, height, width, *, low=0, high=100, waves=6):
    """
    Return a smooth random integer field in ``low..high`` of shape (height, width).

    A sum of ``waves`` sinusoids with random directions, wavelengths
    (between a quarter and the whole of the grid) and phases, rescaled.
    """
    rows, cols = np.mgrid[0:height, 0:width].astype(float)
    size = max(height, width)
    field = np.zeros((height, width))
    for _ in range(waves):
        angle = rng.uniform(0, np.pi)
        wavelength = rng.uniform(size / 4, size)
        phase = rng.uniform(0, 2 * np.pi)
        proj = rows * np.sin(angle) + cols * np.cos(angle)
        field += rng.uniform(0.5, 1.0) * np.sin(2 * np.pi * proj / wavelength + phase)
    span = field.max() - field.min()
    field = (field - field.min()) / (span if span > 0 else 1.0)
    return np.rint(low + field * (high - low)).astype(np.int64)


def spatial_share(a, b, corridor):
    """
    Return the spatial share of two routes by issue 19's definition, cell by cell.

    The larger of the fractions of ``a``'s cells within ``corridor`` cells
    (Chebyshev distance) of some cell of ``b``, and of ``b``'s of ``a``.
    """
    def near(x, y):
        return sum(any(max(abs(int(p[0]) - int(q[0])), abs(int(p[1]) - int(q[1]))) <= corridor
                       for q in y) for p in x) / len(x)
    return max(near(a, b), near(b, a))
