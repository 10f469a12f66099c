"""
The benchmark maps, each rebuilt from its seed: random paper maps, scaling terrain, the worlds.

* :func:`paper_instance`: random map ``i`` of the paper check;
* :func:`scaling_instance`: the N x N all-free terrain of the scaling section;
* :func:`bench_world`: the map of the many-starts and goal-areas sections;
* :func:`movingai_dir`: the shipped MovingAI maps;
* :func:`reachable_depth` and :func:`pick_pair`: how goals and starts are
  chosen (a goal in a large free region, a start far from it).
"""

from dataclasses import dataclass, field
import math
import os

from cellmap_planner.conventions import MOTIONS
from cellmap_planner.errors import InvalidParameter
from cellmap_planner.io.demo_world import demo_world_dir, load_demo_world, smooth_terrain
import numpy as np


__all__ = ['Instance', 'bench_world', 'movingai_dir', 'paper_instance', 'pick_pair',
           'reachable_depth', 'scaling_instance']


@dataclass(frozen=True, eq=False)
class Instance:
    """A benchmark map: ``free`` (H, W), ``cost`` int64 (H, W), a goal and a start cell."""

    name: str
    free: np.ndarray
    cost: np.ndarray
    goal: tuple
    start: tuple
    info: dict = field(default_factory=dict)


def reachable_depth(free, cell):
    """
    Return the number of moves from ``cell`` to every free cell (-1 where unreachable).

    A breadth-first search over the 8-connected free cells: int64 (H, W).
    """
    free = np.asarray(free, dtype=bool)
    h, w = free.shape
    pw = w + 2
    padded = np.zeros((h + 2) * pw, dtype=bool)
    padded.reshape(h + 2, pw)[1:-1, 1:-1] = free
    depth = np.full(padded.size, -1, dtype=np.int64)
    offsets = np.array([dr * pw + dc for dr, dc in MOTIONS], dtype=np.int64)
    frontier = np.array([(cell[0] + 1) * pw + cell[1] + 1], dtype=np.int64)
    depth[frontier] = 0
    d = 0
    while len(frontier):
        d += 1
        nb = (frontier[:, None] + offsets).ravel()
        nb = np.unique(nb[padded[nb] & (depth[nb] < 0)])
        depth[nb] = d
        frontier = nb
    return depth.reshape(h + 2, pw)[1:-1, 1:-1].copy()


def pick_pair(rng, free, min_region=0.5, far=0.6):
    """
    Pick a goal in a large free region and a start far from it (in moves).

    The goal is a random free cell whose region holds at least
    ``min_region`` of the free cells (the largest region after 20 tries);
    the start a random cell of that region at least ``far`` times the
    largest depth away.  Returns ``(goal, start)`` as (row, col) tuples.
    """
    cells = np.argwhere(free)
    best = None
    for _ in range(20):
        goal = tuple(int(v) for v in cells[rng.integers(len(cells))])
        depth = reachable_depth(free, goal)
        size = int((depth >= 0).sum())
        if best is None or size > best[0]:
            best = (size, goal, depth)
        if size >= min_region * len(cells):
            break
    _, goal, depth = best
    top = int(depth.max())
    candidates = np.argwhere(depth >= max(1, int(math.ceil(far * top))))
    if len(candidates) == 0:
        candidates = np.argwhere(depth == top)
    start = tuple(int(v) for v in candidates[rng.integers(len(candidates))])
    return goal, start


def paper_instance(index, seed=0, sizes=(30, 150), count=100):
    """
    Return random map ``index`` of the paper check: an N x N map of obstacle clusters and terrain.

    ``N = sizes[0] + round((sizes[1] - sizes[0]) * index / (count - 1))``, so
    the ``count`` maps spread evenly over the sizes.  With
    ``rng = np.random.default_rng([seed, index])``: scattered obstacles (0 to
    10 %), 2 to 6 clusters of round boulders, 0 to 3 straight walls, and
    either smooth terrain 0..100 (``demo_world.smooth_terrain``; 3 maps in 4)
    or the paper's binary cost (cost 1 on random rectangles, 0 elsewhere).
    The goal is a random free cell of a large free region, the start a cell
    of that region far from it (:func:`pick_pair`).
    """
    lo, hi = (int(v) for v in sizes)
    size = lo + int(round((hi - lo) * index / max(count - 1, 1)))
    rng = np.random.default_rng([int(seed), int(index)])
    scatter = float(rng.uniform(0.0, 0.10))
    blocked = rng.random((size, size)) < scatter
    rows = np.arange(size)[:, None]
    cols = np.arange(size)[None, :]
    clusters = int(rng.integers(2, 7))
    for _ in range(clusters):
        r0, c0 = rng.uniform(0, size, 2)
        spread = rng.uniform(0.03, 0.10) * size
        for _ in range(int(rng.integers(3, 10))):
            r, c = r0 + rng.normal(0, spread), c0 + rng.normal(0, spread)
            radius = rng.uniform(1.0, 1.0 + 0.04 * size)
            blocked |= (rows - r) ** 2 + (cols - c) ** 2 <= radius ** 2
    walls = int(rng.integers(0, 4))
    for _ in range(walls):
        length = int(rng.integers(size // 5, size // 2 + 1))
        thick = int(rng.integers(1, 3))
        r, c = (int(v) for v in rng.integers(0, size, 2))
        if rng.random() < 0.5:
            blocked[r:r + thick, c:c + length] = True
        else:
            blocked[r:r + length, c:c + thick] = True
    free = ~blocked
    if rng.random() < 0.75:
        kind = 'smooth 0..100'
        cost = smooth_terrain((size, size), seed=int(rng.integers(2 ** 31)), max_cost=100)
    else:
        kind = 'binary 0/1'
        marked = np.zeros((size, size), dtype=bool)
        for _ in range(max(3, size // 4)):
            ph, pw = (int(v) for v in rng.integers(2, max(3, size // 5), size=2))
            r, c = int(rng.integers(0, size - ph)), int(rng.integers(0, size - pw))
            marked[r:r + ph, c:c + pw] = True
        cost = marked.astype(np.int64)
    if not free.any():
        free[size // 2, size // 2] = True
    cost = np.where(free, cost, 0).astype(np.int64)
    goal, start = pick_pair(rng, free)
    info = {'index': int(index), 'seed': int(seed), 'size': size, 'kind': kind,
            'obstacles': float(1.0 - free.mean()), 'clusters': clusters, 'walls': walls}
    return Instance(f'paper map {index} (N={size}, seed {seed})', free, cost, goal, start, info)


def scaling_instance(n, seed=0):
    """
    Return the N x N scaling instance: all free, ``smooth_terrain((n, n), seed)``.

    Goal ``(n // 2, n - 5)``, start ``(n // 2, 4)`` (as ``bench/bench_core.py``).
    """
    n = int(n)
    if n < 10:
        raise InvalidParameter(f'n: expected at least 10, got {n}')
    return Instance(f'{n} x {n} smooth terrain (seed {seed})', np.ones((n, n), dtype=bool),
                    smooth_terrain((n, n), seed=seed), (n // 2, n - 5), (n // 2, 4),
                    {'size': n, 'seed': int(seed)})


def bench_world(kind, seed):
    """Return ``(description, free, cost, goal)`` of the many-starts / goal-areas map."""
    if kind == 'demo':
        world = load_demo_world()
        return (f'the demo world ({world.name}, 117 x 117, terrain 0..100)', world.free,
                world.cost, tuple(world.goal_cell))
    inst = paper_instance(0, seed, sizes=(30, 30), count=1)
    return (f'`paper_instance(0, seed={seed}, sizes=(30, 30), count=1)` (30 x 30, '
            f'{inst.info["kind"]})', inst.free, inst.cost, inst.goal)


def movingai_dir():
    """Return the folder of the shipped MovingAI maps (``config/maps``)."""
    return os.path.join(os.path.dirname(demo_world_dir()), 'maps')
