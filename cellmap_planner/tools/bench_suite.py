"""
The benchmark suite behind ``cellmap bench``: the paper's experiments, measured.

:func:`run` runs the sections named in :data:`SECTIONS` and writes
``<out>/results.md`` (tables, the instances, the machine, the command) and
``<out>/figures/*.png``.  Each section is a function ``section_<name>(cfg,
ctx)`` that returns a :class:`Section` (its text, tables, figures, the
number of answers it cross-checked and how many of them disagreed):

``paper``
    The paper's check: random complex maps of growing size, fronts of the
    database (label setting, both kernels), of the paper's iterative update
    and of NAMOA* compared on every map; CPU time of one database build
    against one NAMOA* query.
``many_starts``
    One database and k queries against k NAMOA* runs, k = 1 .. 1000.
``goal_areas``
    Two or three disjoint goal areas of growing size: the build does not
    get slower with more goal cells.
``scenes``
    The paper's two scenes: the 117 x 117 terrain (the demo world) and the
    binary scene.
``scaling``
    N x N all-free smooth terrain up to 500 x 500, each build in a fresh
    process: labels, CPU time, peak memory (max RSS), query time, and the
    fitted exponent of build time against labels.
``real_maps``
    The MovingAI maps shipped in ``config/maps/`` with synthetic terrain.

Times are CPU seconds of the process doing the work (``time.process_time``;
every kernel is single-threaded), so other programs on the machine disturb
them less than wall-clock times.  The numba kernels are compiled before the
first measurement.  Instances are generated from seeds by functions of this
module (:func:`paper_instance`, :func:`scaling_instance`, ...), so every row
can be rebuilt from the seed and cells the report prints.

matplotlib is imported only to draw figures; ROS is never imported.
"""

from dataclasses import dataclass, field, replace
import datetime
import glob
import json
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import time

import numpy as np

from ..conventions import MOTIONS
from ..database import build_database
from ..engine import compiled
from ..errors import InvalidParameter
from ..io.demo_world import binary_scene, demo_world_dir, load_demo_world, smooth_terrain
from ..io.maps import cell_to_movingai, load_movingai
from ..namoa import namoa_star

__all__ = [
    'Config', 'Figure', 'Instance', 'Report', 'SECTIONS', 'Section', 'Table', 'break_even',
    'fit_power', 'machine', 'paper_instance', 'reachable_depth', 'run', 'scaling_instance',
    'section_goal_areas', 'section_many_starts', 'section_paper', 'section_real_maps',
    'section_scaling', 'section_scenes',
]

#: Section names, in the order they run and appear in the report.
SECTIONS = ('paper', 'many_starts', 'goal_areas', 'scenes', 'scaling', 'real_maps')

_NAMOA_HEURISTIC = 'dijkstra'


# --------------------------------------------------------------------------- configuration

@dataclass(frozen=True)
class Config:
    """
    Sizes and counts of every section; :meth:`full` and :meth:`quick` are the two presets.

    Attributes
    ----------
    seed : int
        Base seed of every random instance.
    quick : bool
        True for the short preset (CI).
    paper_maps : int
        Number of random maps of the paper check.
    paper_sizes : tuple of int
        Smallest and largest side N of those (N x N) maps, spread evenly.
    paper_iterative_max : int
        The iterative (paper) build runs on the maps with N <= this.
    many_world : str
        ``'demo'`` (the demo world) or ``'small'`` (a 30 x 30 random map).
    many_ks : tuple of int
        Numbers of starts k of the many-starts section.
    many_namoa : int
        NAMOA* runs measured there (the first ``many_namoa`` starts).
    goal_world : str
        ``'demo'`` or ``'small'``, as ``many_world``.
    goal_sides : tuple of int
        Sides of the square goal areas (three areas each).
    goal_starts : int
        Starts checked against NAMOA* per goal setting.
    goal_repeat : int
        Builds per goal setting (the median is reported).
    goal_iterative : bool
        Also time the iterative build per goal setting.
    scene_iterative : bool
        Also run the iterative build on the two scenes.
    scaling_sizes : tuple of int
        Sides N of the scaling grids.
    scaling_repeat : int
        Builds per size (median CPU time).
    scaling_namoa_max : int
        NAMOA* cross-check on the scaling grids with N <= this.
    scaling_fit_min : int
        The exponent is fitted over the sizes with N >= this.
    real_pairs : int
        Goal/start pairs per MovingAI map.

    """

    seed: int = 0
    quick: bool = False
    paper_maps: int = 100
    paper_sizes: tuple = (30, 150)
    paper_iterative_max: int = 150
    many_world: str = 'demo'
    many_ks: tuple = (1, 10, 100, 1000)
    many_namoa: int = 1000
    goal_world: str = 'demo'
    goal_sides: tuple = (1, 2, 4, 6, 9, 12)
    goal_starts: int = 3
    goal_repeat: int = 5
    goal_iterative: bool = True
    scene_iterative: bool = True
    scaling_sizes: tuple = (50, 100, 150, 200, 250, 300, 350, 400, 450, 500)
    scaling_repeat: int = 3
    scaling_namoa_max: int = 500
    scaling_fit_min: int = 150
    real_pairs: int = 5

    @classmethod
    def full(cls, seed=0):
        """Return the full preset (the one docs/results.md is made with)."""
        return cls(seed=seed)

    @classmethod
    def quick_preset(cls, seed=0):
        """Return the short preset: a few small maps per section, seconds in all."""
        return cls(seed=seed, quick=True, paper_maps=6, paper_sizes=(16, 40),
                   paper_iterative_max=40, many_world='small', many_ks=(1, 10),
                   many_namoa=10, goal_world='small', goal_sides=(1, 3), goal_starts=2,
                   goal_repeat=1, goal_iterative=True, scene_iterative=False,
                   scaling_sizes=(16, 24, 32), scaling_repeat=1, scaling_namoa_max=32,
                   scaling_fit_min=0, real_pairs=1)


# --------------------------------------------------------------------------- results

@dataclass(frozen=True)
class Table:
    """A markdown table: ``headers`` and ``rows`` of strings; ``collapsed`` folds it away."""

    headers: tuple
    rows: tuple
    caption: str = ''
    collapsed: bool = False


@dataclass(frozen=True)
class Figure:
    """A PNG written by a section: ``path`` (absolute) and its caption."""

    path: str
    caption: str


@dataclass(frozen=True)
class Section:
    """
    What one section measured.

    Attributes
    ----------
    key, title : str
        Name in :data:`SECTIONS` and heading.
    text : str
        Markdown: what was run, on which instances, and what it shows.
    tables : tuple of Table
    figures : tuple of Figure
    checks : int
        Number of answers compared between independent methods.
    mismatches : int
        How many of those disagreed (must be 0).
    problems : tuple of str
        One line per mismatch: the instance and the start, to reproduce it.
    summary : tuple of (str, str)
        Key figures for the report's summary.
    seconds : float
        Wall-clock time the section took.

    """

    key: str
    title: str
    text: str
    tables: tuple = ()
    figures: tuple = ()
    checks: int = 0
    mismatches: int = 0
    problems: tuple = ()
    summary: tuple = ()
    seconds: float = 0.0


@dataclass(frozen=True)
class Report:
    """
    The outcome of :func:`run`.

    ``sections`` (tuple of :class:`Section`), ``path`` of ``results.md``,
    ``figures`` (paths of the PNGs) and ``seconds`` (wall time of the run).
    """

    sections: tuple
    path: str
    figures: tuple
    seconds: float

    @property
    def mismatches(self):
        """Return the number of disagreeing answers over all sections."""
        return sum(s.mismatches for s in self.sections)

    @property
    def checks(self):
        """Return the number of cross-checked answers over all sections."""
        return sum(s.checks for s in self.sections)


@dataclass(frozen=True, eq=False)
class Instance:
    """A benchmark map: ``free`` (H, W), ``cost`` int64 (H, W), a goal and a start cell."""

    name: str
    free: np.ndarray
    cost: np.ndarray
    goal: tuple
    start: tuple
    info: dict = field(default_factory=dict)


class _Context:
    """Where a section writes its figures, how it logs, and the stamp every figure carries."""

    def __init__(self, out_dir, stamp, log):
        self.out_dir = os.path.abspath(out_dir)
        self.figures_dir = os.path.join(self.out_dir, 'figures')
        self.stamp = stamp
        self._log = log

    def figure(self, name):
        """Return the path of figure ``name`` (a file name) in the figures folder."""
        os.makedirs(self.figures_dir, exist_ok=True)
        return os.path.join(self.figures_dir, name)

    def log(self, text):
        if self._log is not None:
            self._log(text)


class _Checker:
    """Count cross-checks and mismatches, remembering how to reproduce each mismatch."""

    def __init__(self):
        self.checks = 0
        self.problems = []

    def same(self, a, b, what):
        """Compare two fronts (or any arrays) exactly; return True when they are equal."""
        self.checks += 1
        equal = np.array_equal(np.asarray(a), np.asarray(b))
        if not equal:
            self.problems.append(what)
        return equal

    def equal(self, a, b, what):
        """Compare two plain values (e.g. label counts); return True when they are equal."""
        self.checks += 1
        if a != b:
            self.problems.append(f'{what}: {a!r} != {b!r}')
            return False
        return True


# --------------------------------------------------------------------------- measuring

def machine():
    """Return a one-line description of this machine and the Python stack."""
    cpu = platform.processor() or platform.machine()
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as stream:
            for line in stream:
                if line.startswith('model name'):
                    cpu = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    mem = ''
    try:
        with open('/proc/meminfo', encoding='utf-8') as stream:
            kb = int(stream.readline().split()[1])
            mem = f', {kb / 2 ** 20:.0f} GB RAM'
    except (OSError, ValueError, IndexError):
        pass
    numba = 'numba not available'
    if compiled.AVAILABLE:
        import numba as _numba
        numba = f'numba {_numba.__version__}'
    return (f'{cpu}, {os.cpu_count()} cores{mem}; {platform.system()} {platform.release()}; '
            f'Python {platform.python_version()}, numpy {np.__version__}, {numba}')


def _load_average():
    try:
        with open('/proc/loadavg', encoding='utf-8') as stream:
            return ' '.join(stream.read().split()[:3])
    except OSError:
        return 'unknown'


def _cpu(fn):
    """Run ``fn()``; return (CPU seconds of this process, result)."""
    t0 = time.process_time()
    result = fn()
    return time.process_time() - t0, result


def _cpu_median(fn, repeat):
    """Run ``fn()`` ``repeat`` times; return (median CPU seconds, last result)."""
    times, result = [], None
    for _ in range(max(1, int(repeat))):
        seconds, result = _cpu(fn)
        times.append(seconds)
    return statistics.median(times), result


def fit_power(x, y):
    """
    Fit ``y = c * x ** a`` by least squares on ``log y = log c + a log x``.

    Parameters
    ----------
    x, y : array_like of positive numbers, same length >= 2
        At least two distinct ``x``.

    Returns
    -------
    (a, c) : tuple of float
        The exponent and the prefactor.

    """
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if x.shape != y.shape:
        raise InvalidParameter(f'fit_power: x and y differ in length ({x.size} != {y.size})')
    if x.size < 2 or np.unique(x).size < 2:
        raise InvalidParameter(f'fit_power: need at least two distinct x, got {x.tolist()}')
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and (x > 0).all()
            and (y > 0).all()):
        raise InvalidParameter('fit_power: x and y must be finite and positive, got '
                               f'x={x.tolist()}, y={y.tolist()}')
    a, log_c = np.polyfit(np.log(x), np.log(y), 1)
    return float(a), float(math.exp(log_c))


def break_even(fixed, per_query, per_run):
    """
    Return the smallest k with ``fixed + sum(per_query[:k]) <= sum(per_run[:k])``, or None.

    ``fixed`` is the one-off cost of the database (its build), ``per_query``
    the cost of each of its queries and ``per_run`` that of each separate
    search, start by start; None when the database never catches up within
    the measured starts.
    """
    q = np.cumsum(np.asarray(per_query, dtype=np.float64))
    r = np.cumsum(np.asarray(per_run, dtype=np.float64))
    n = min(len(q), len(r))
    hit = np.flatnonzero(fixed + q[:n] <= r[:n])
    return int(hit[0]) + 1 if len(hit) else None


# --------------------------------------------------------------------------- instances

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


def _pick_pair(rng, free, min_region=0.5, far=0.6):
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
    of that region far from it (:func:`_pick_pair`).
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
    goal, start = _pick_pair(rng, free)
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


def _world(kind, seed):
    """Return ``(description, free, cost, goal)`` of the many-starts / goal-areas map."""
    if kind == 'demo':
        world = load_demo_world()
        return (f'the demo world ({world.name}, 117 x 117, terrain 0..100)', world.free,
                world.cost, tuple(world.goal_cell))
    inst = paper_instance(0, seed, sizes=(30, 30), count=1)
    return (f'`paper_instance(0, seed={seed}, sizes=(30, 30), count=1)` (30 x 30, '
            f'{inst.info["kind"]})', inst.free, inst.cost, inst.goal)


def _movingai_dir():
    """Return the folder of the shipped MovingAI maps (``config/maps``)."""
    return os.path.join(os.path.dirname(demo_world_dir()), 'maps')


# --------------------------------------------------------------------------- formatting

def _sec(x):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return '-'
    if x >= 100:
        return f'{x:.0f}'
    return f'{x:.3g}'


def _ms(x):
    return '-' if x is None else f'{x * 1e3:.3g}' if x < 0.1 else f'{x * 1e3:.0f}'


def _ratio(x):
    return '-' if x is None or not math.isfinite(x) else f'{x:.3g}'


def _count(n):
    """Return an exact count, or its leading digits and exponent when it is very long."""
    s = str(int(n))
    if len(s) <= 12:
        return s
    return f'{s[0]}.{s[1:4]}e{len(s) - 1}'


def _cell(c):
    return f'({int(c[0])}, {int(c[1])})'


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


# --------------------------------------------------------------------------- figures

def _chart(ctx, ncols=1, width=6.4, height=4.8):
    """Return ``(fig, axes)``: a constrained-layout figure with room for the machine stamp."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as MplFigure
    fig = MplFigure(figsize=(width, height), dpi=100, layout='constrained')
    FigureCanvasAgg(fig)
    fig.get_layout_engine().set(rect=(0, 0.05, 1, 0.95))
    axes = [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]
    return fig, axes


def _save(ctx, fig, name):
    """Stamp the figure with the machine and date, write it as PNG; return its path."""
    fig.text(0.5, 0.008, ctx.stamp, ha='center', va='bottom', fontsize=6.5, color='#444444',
             wrap=True)
    path = ctx.figure(name)
    fig.savefig(path, format='png')
    return path


def _stamp_png(ctx, path):
    """Add a footer line with the machine and date under a PNG drawn elsewhere."""
    from PIL import Image, ImageDraw, ImageFont
    with Image.open(path) as img:
        img = img.convert('RGB')
    font = ImageFont.load_default(size=11)
    text = ctx.stamp
    draw = ImageDraw.Draw(img)
    while draw.textlength(text, font=font) > img.width - 10 and len(text) > 20:
        text = text[:-4] + '...' if not text.endswith('...') else text[:-5] + '...'
    out = Image.new('RGB', (img.width, img.height + 18), 'white')
    out.paste(img, (0, 0))
    ImageDraw.Draw(out).text((5, img.height + 3), text, fill=(68, 68, 68), font=font)
    out.save(path, format='PNG')
    return path


def _routes_png(ctx, name, free, cost, q, goals, starts, title):
    from ..io.plotting import plot_routes
    path = plot_routes(ctx.figure(name), free, cost, q.routes, coverage=q.coverage,
                       goals=goals, start=starts, title=title)
    return _stamp_png(ctx, path)


def _front_png(ctx, name, q, labels):
    from ..io.plotting import plot_front
    path = plot_front(ctx.figure(name), q.front, q.counts, labels=labels)
    return _stamp_png(ctx, path)


def _front_size_png(ctx, name, db, title):
    """Draw the front size from every free cell (the database's global answer)."""
    from matplotlib.colors import ListedColormap
    free = np.asarray(db.free)
    sizes = np.zeros(free.shape, dtype=np.int64)
    for r, c in np.argwhere(free):
        sizes[r, c] = len(db.labels((r, c)))
    fig, (ax,) = _chart(ctx, 1, 7.0, 6.2)
    shown = np.ma.masked_array(sizes.astype(float), mask=~free | (sizes == 0))
    image = ax.imshow(shown, origin='lower', cmap='viridis', interpolation='nearest')
    ax.imshow(np.ma.masked_array(np.ones(free.shape), mask=free), origin='lower',
              cmap=ListedColormap(['#262626']), interpolation='nearest', vmin=0, vmax=1)
    goals = np.asarray(db.goals)
    ax.scatter(goals[:, 1], goals[:, 0], marker='*', s=150, c='#ffd400', edgecolors='black',
               linewidths=0.8, label='goal')
    ax.legend(loc='upper left')
    fig.colorbar(image, ax=ax, shrink=0.8, label='Pareto front size from the cell')
    ax.set_xlabel('col')
    ax.set_ylabel('row')
    ax.set_title(title)
    return _save(ctx, fig, name), sizes


# --------------------------------------------------------------------------- sections

def section_paper(cfg, ctx):
    """
    Check the paper's claim on random maps: identical fronts, and the database's cost.

    On every map the database's front from the start (label setting with
    the numba and the numpy kernel, and the iterative update on the maps
    with N <= ``cfg.paper_iterative_max``) must equal NAMOA*'s, and the
    databases must hold the same number of labels.
    """
    check = _Checker()
    recs = []
    for i in range(cfg.paper_maps):
        inst = paper_instance(i, cfg.seed, cfg.paper_sizes, cfg.paper_maps)
        free, cost, goal, start = inst.free, inst.cost, [inst.goal], inst.start
        t_build, db = _cpu(lambda: build_database(free, cost, goal))
        t_numpy, db_np = _cpu(lambda: build_database(free, cost, goal, kernel='numpy'))
        t_query, q = _cpu(lambda: db.query(start))
        t_namoa, (front, _) = _cpu(lambda: namoa_star(free, cost, start, goal,
                                                      heuristic=_NAMOA_HEURISTIC))
        # NAMOA*'s fixed part (validation, graph, heuristic): a run from the goal itself.
        t_setup, _ = _cpu_median(lambda: namoa_star(free, cost, goal[0], goal,
                                                    heuristic=_NAMOA_HEURISTIC), 3)
        where = (f'paper_instance({i}, seed={cfg.seed}, sizes={tuple(cfg.paper_sizes)}, '
                 f'count={cfg.paper_maps}), goal {_cell(inst.goal)}, start {_cell(start)}')
        check.same(q.front, front, f'database != NAMOA* on {where}')
        check.same(db_np.front(start), q.front, f'numpy kernel != numba kernel on {where}')
        check.equal(db_np.num_labels, db.num_labels, f'labels numpy/numba on {where}')
        t_iter = None
        if inst.info['size'] <= cfg.paper_iterative_max:
            t_iter, db_it = _cpu(lambda: build_database(free, cost, goal, method='iterative'))
            check.same(db_it.front(start), q.front, f'iterative != label setting on {where}')
            check.equal(db_it.num_labels, db.num_labels, f'labels iterative/label on {where}')
        recs.append(dict(inst.info, goal=inst.goal, start=start, labels=db.num_labels,
                         free=int(free.sum()), front=len(q.front), paths=sum(q.counts),
                         build=t_build, numpy=t_numpy, query=t_query, namoa=t_namoa,
                         setup=t_setup, iterative=t_iter))
        ctx.log(f'[paper] map {i + 1}/{cfg.paper_maps}: N={inst.info["size"]}, '
                f'{db.num_labels} labels, build {t_build:.3f} s, NAMOA* {t_namoa:.3f} s'
                + ('' if t_iter is None else f', iterative {t_iter:.2f} s'))

    ratio = [r['build'] / r['namoa'] for r in recs]
    ratio_np = [r['numpy'] / r['namoa'] for r in recs]
    ratio_it = [None if r['iterative'] is None else r['iterative'] / r['namoa'] for r in recs]
    lo, hi = cfg.paper_sizes
    edges = np.linspace(lo, hi + 1, 5).round().astype(int)
    bins = []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = [k for k, r in enumerate(recs) if a <= r['size'] < b]
        if not sel:
            continue
        pick = [recs[k] for k in sel]
        its = [r['iterative'] for r in pick if r['iterative'] is not None]
        bins.append((f'{a}..{b - 1}', str(len(sel)),
                     str(int(_median([r['labels'] for r in pick]))),
                     _ms(_median([r['build'] for r in pick])),
                     _ms(_median([r['numpy'] for r in pick])),
                     _ms(_median([r['iterative'] for r in pick])) + (
                         f' ({len(its)} maps)' if 0 < len(its) < len(sel) else ''),
                     _ms(_median([r['namoa'] for r in pick])),
                     _ms(_median([r['setup'] for r in pick])),
                     _ms(_median([r['query'] for r in pick])),
                     _ratio(_median([ratio[k] for k in sel])),
                     _ratio(_median([ratio_np[k] for k in sel])),
                     _ratio(_median([ratio_it[k] for k in sel]))))
    n_iter = sum(r['iterative'] is not None for r in recs)
    bins.append(('all', str(len(recs)), str(int(_median([r['labels'] for r in recs]))),
                 _ms(_median([r['build'] for r in recs])),
                 _ms(_median([r['numpy'] for r in recs])),
                 _ms(_median([r['iterative'] for r in recs])) + f' ({n_iter} maps)',
                 _ms(_median([r['namoa'] for r in recs])),
                 _ms(_median([r['setup'] for r in recs])),
                 _ms(_median([r['query'] for r in recs])),
                 _ratio(_median(ratio)), _ratio(_median(ratio_np)),
                 _ratio(_median(ratio_it))))
    summary_table = Table(
        ('N', 'maps', 'labels (median)', 'build numba [ms]', 'build numpy [ms]',
         'iterative [ms]', 'NAMOA* [ms]', 'of which setup [ms]', 'query [ms]',
         'build/NAMOA* (numba)',
         'build/NAMOA* (numpy)', 'iterative/NAMOA*'),
        tuple(bins), 'Medians per size bin (CPU time of one run each).')
    per_map = Table(
        ('#', 'N', 'cost', 'obstacles', 'goal', 'start', 'labels', 'front', 'paths',
         'build [ms]', 'numpy [ms]', 'iterative [ms]', 'NAMOA* [ms]', 'ratio'),
        tuple((str(r['index']), str(r['size']), r['kind'], f'{r["obstacles"]:.0%}',
               _cell(r['goal']), _cell(r['start']), str(r['labels']), str(r['front']),
               _count(r['paths']), _ms(r['build']), _ms(r['numpy']), _ms(r['iterative']),
               _ms(r['namoa']), _ratio(ratio[k])) for k, r in enumerate(recs)),
        f'Every map (cells are (row, col); rebuild map i with '
        f'`paper_instance(i, seed={cfg.seed}, sizes={tuple(cfg.paper_sizes)}, '
        f'count={cfg.paper_maps})`).', collapsed=True)

    fig, (ax, bx) = _chart(ctx, 2, 11.0, 4.8)
    sizes = np.array([r['size'] for r in recs])
    x = np.array([r['namoa'] for r in recs])
    y = np.array([r['build'] for r in recs])
    sc = ax.scatter(x, y, c=sizes, cmap='viridis', s=22, label='database, numba kernel')
    ax.scatter(x, [r['numpy'] for r in recs], c=sizes, cmap='viridis', s=22, marker='^',
               label='database, numpy kernel')
    its = [(r['namoa'], r['iterative']) for r in recs if r['iterative'] is not None]
    if its:
        ax.scatter(*zip(*its), facecolors='none', edgecolors='#c62828', s=26, marker='s',
                   label='database, iterative (paper)')
    span = [min(x.min(), y.min()) * 0.8, max(x.max(), max(v for _, v in its) if its
                                             else 0, y.max()) * 1.25]
    ax.plot(span, span, color='black', lw=0.8, ls='--', label='equal time')
    ax.set_xscale('log')
    ax.set_yscale('log')
    ax.set_xlabel(f'one NAMOA* query [CPU s] (heuristic {_NAMOA_HEURISTIC!r})')
    ax.set_ylabel('one database build [CPU s]')
    ax.set_title(f'{len(recs)} random maps: build vs one query')
    ax.legend(fontsize=7, loc='upper left')
    fig.colorbar(sc, ax=ax, label='N (map is N x N)')
    bx.scatter(sizes, ratio, s=16, label='numba kernel')
    bx.scatter(sizes, ratio_np, s=16, marker='^', label='numpy kernel')
    if its:
        bx.scatter([r['size'] for r in recs if r['iterative'] is not None],
                   [v for v in ratio_it if v is not None], s=18, marker='s',
                   facecolors='none', edgecolors='#c62828', label='iterative (paper)')
    bx.axhline(1.0, color='black', lw=0.8, ls='--')
    bx.set_yscale('log')
    bx.set_xlabel('N')
    bx.set_ylabel('build time / NAMOA* time')
    bx.set_title('time ratio database / NAMOA*')
    bx.legend(fontsize=7)
    scatter = _save(ctx, fig, 'paper_check.png')

    mism = len(check.problems)
    text = (
        f'{len(recs)} random N x N maps, N spread evenly over {lo}..{hi} '
        f'(`paper_instance(i, seed={cfg.seed})`, i = 0..{len(recs) - 1}): scattered obstacles '
        '(0 to 10 %), 2 to 6 clusters of round boulders and 0 to 3 walls; the cost is smooth '
        "terrain 0..100 on 3 maps in 4 and the paper's binary cost (1 on random rectangles) "
        'on the others.  The goal is a random free cell of a large free region, the start a '
        'cell of that region at least 0.6 of the largest move distance away.\n\n'
        'On every map: the database (label setting, numba kernel, the default) and its numpy '
        "kernel; the paper's iterative update on "
        + ('every map; ' if n_iter == len(recs) else
           f'the {n_iter} maps with N <= {cfg.paper_iterative_max} (to keep the suite short); ')
        + f'NAMOA* (`namoa_star`, heuristic `{_NAMOA_HEURISTIC}`: exact single-objective '
        'distances, one Dijkstra per objective, part of its time; NAMOA*dr dominance test for '
        "two objectives).  Each front from the start is compared exactly with NAMOA*'s, and "
        f"the databases' label counts with each other: **{check.checks} comparisons, {mism} "
        'mismatches**.\n\n'
        'Times are CPU seconds of one run.  The ratio is build / NAMOA*: below 1 the whole '
        "database (every cell's Pareto set) costs less than one NAMOA* query.  NAMOA*'s "
        'setup (validation, its graph as Python lists, the heuristic; measured as a run from '
        'the goal itself, median of 3) is part of every NAMOA* time and is also shown apart: '
        'median '
        f'{_ms(_median([r["setup"] for r in recs]))} ms of '
        f'{_ms(_median([r["namoa"] for r in recs]))} ms.  The two '
        'implementations are not equally optimised: the build runs in compiled (numba) or '
        'vectorised (numpy) kernels, NAMOA* in plain Python, so the ratio measures these '
        'implementations, not the algorithms alone.')
    summary = (('paper check: maps, comparisons, mismatches',
                f'{len(recs)} maps, {check.checks} comparisons, {mism} mismatches'),
               ('median time ratio database build / one NAMOA* query (numba kernel)',
                f'{_ratio(_median(ratio))} (numpy kernel: {_ratio(_median(ratio_np))}; '
                f"the paper's iterative update: {_ratio(_median(ratio_it))}, {n_iter} maps)"))
    return Section('paper', 'Paper check: identical fronts, database vs one NAMOA* query',
                   text, (summary_table, per_map),
                   (Figure(scatter, 'Database build against one NAMOA* query, every map '
                           '(left); their ratio against the map size (right).'),),
                   check.checks, mism, tuple(check.problems), summary)


def section_many_starts(cfg, ctx):
    """Time k starts answered by one database against k NAMOA* runs."""
    check = _Checker()
    desc, free, cost, goal = _world(cfg.many_world, cfg.seed)
    rng = np.random.default_rng([cfg.seed, 101])
    depth = reachable_depth(free, goal)
    pool = np.argwhere(depth > 0)
    k_max = max(cfg.many_ks)
    if len(pool) < k_max:
        raise InvalidParameter(f'many_ks: {k_max} starts asked, the map has {len(pool)}')
    starts = [tuple(int(v) for v in c) for c in pool[rng.choice(len(pool), k_max,
                                                                replace=False)]]
    t_build, db = _cpu(lambda: build_database(free, cost, [goal]))
    q_times, fronts = [], []
    for s in starts:
        t, q = _cpu(lambda: db.query(s))
        q_times.append(t)
        fronts.append(q.front)
    n_runs = min(cfg.many_namoa, k_max)
    r_times = []
    for j, s in enumerate(starts[:n_runs]):
        t, (front, _) = _cpu(lambda: namoa_star(free, cost, s, [goal],
                                                heuristic=_NAMOA_HEURISTIC))
        r_times.append(t)
        check.same(fronts[j], front, f'database != NAMOA* on {desc}, goal {_cell(goal)}, '
                   f'start {_cell(s)}')
        if (j + 1) % 100 == 0:
            ctx.log(f'[many_starts] {j + 1}/{n_runs} NAMOA* runs, '
                    f'{sum(r_times):.1f} s so far')
    t_setup, _ = _cpu_median(lambda: namoa_star(free, cost, goal, [goal],
                                                heuristic=_NAMOA_HEURISTIC), 3)
    mean_run = statistics.fmean(r_times)
    rows = []
    cum_q = np.cumsum(q_times)
    cum_r = np.cumsum(r_times)
    for k in cfg.many_ks:
        db_total = t_build + cum_q[k - 1]
        if k <= n_runs:
            runs, note = float(cum_r[k - 1]), 'measured'
        else:
            runs = float(cum_r[-1] + mean_run * (k - n_runs))
            note = f'{n_runs} measured + {k - n_runs} x the mean run'
        rows.append((str(k), _sec(db_total), _sec(runs), _ratio(runs / db_total), note))
    k_even = break_even(t_build, q_times[:n_runs], r_times)
    mean_q = statistics.fmean(q_times)
    k_model = t_build / (mean_run - mean_q) if mean_run > mean_q else math.inf
    table = Table(('k starts', 'database: build + k queries [CPU s]',
                   'k NAMOA* runs [CPU s]', 'NAMOA* / database', 'NAMOA* time'),
                  tuple(rows), 'Time to answer k distinct starts (the first k of the same '
                  'random starts).')
    fig, (ax,) = _chart(ctx, 1, 6.8, 4.8)
    ks = np.arange(1, k_max + 1)
    ax.plot(ks, t_build + cum_q, label='one database: build + k queries')
    ax.plot(ks[:n_runs], cum_r, label='k NAMOA* runs (measured)')
    if n_runs < k_max:
        ax.plot(ks[n_runs - 1:], cum_r[-1] + mean_run * (ks[n_runs - 1:] - n_runs), ls=':',
                color='C1', label='k NAMOA* runs (extrapolated)')
    ax.set_xscale('log')
    ax.set_yscale('log')
    ax.set_xlabel('number of starts k')
    ax.set_ylabel('CPU time [s]')
    ax.set_title('many starts, one goal')
    ax.legend(fontsize=8)
    path = _save(ctx, fig, 'many_starts.png')
    text = (
        f'Map: {desc}, goal {_cell(goal)}.  {k_max} distinct random start cells that can '
        f'reach the goal: `pool = np.argwhere(reachable_depth(free, goal) > 0)`, starts = '
        f'`pool[np.random.default_rng([{cfg.seed}, 101]).choice(len(pool), {k_max}, '
        f'replace=False)]`, the first ones {", ".join(_cell(c) for c in starts[:5])}, ...; '
        'the first k of them answer "k starts".  The database is built once '
        f'({_sec(t_build)} CPU s, '
        f'{db.num_labels} labels) and queried for each start (full query: front, path '
        f'counts, one route per front vector, coverage; {_ms(mean_q)} ms per start on '
        f'average).  NAMOA* (heuristic `{_NAMOA_HEURISTIC}`) runs once per start: '
        f'{n_runs} runs measured, {_ms(mean_run)} ms per run on average, of which '
        f'{_ms(t_setup)} ms is its fixed setup (validation, graph, heuristic; measured as a '
        'run from the goal itself), recomputed every run.  Every measured NAMOA* front was '
        f"compared with the database's: {check.checks} comparisons, "
        f'{len(check.problems)} mismatches.\n\n'
        f'**Break-even: k = {k_even if k_even is not None else "not reached"}** (the smallest '
        'k for which build + k queries costs no more than k NAMOA* runs, over the measured '
        f'starts); the mean times give build / (run - query) = {_ratio(k_model)} starts.')
    summary = (('many starts: break-even k (database vs k NAMOA* runs)',
                f'{k_even if k_even is not None else "not reached"} '
                f'(k = {k_max}: {rows[-1][3]} times faster; {rows[-1][4]})'),)
    return Section('many_starts', 'Many starts: one database against k NAMOA* runs', text,
                   (table,), (Figure(path, 'Cumulative CPU time against the number of '
                                     'starts.'),),
                   check.checks, len(check.problems), tuple(check.problems), summary)


def _nearest_free(free, cell):
    cells = np.argwhere(free)
    d = ((cells - np.asarray(cell)) ** 2).sum(axis=1)
    return tuple(int(v) for v in cells[int(np.argmin(d))])


def _area(free, centre, side):
    """Return the free cells of the side x side square around ``centre`` (row, col tuples)."""
    h, w = free.shape
    r0 = max(0, centre[0] - (side - 1) // 2)
    c0 = max(0, centre[1] - (side - 1) // 2)
    sub = free[r0:min(h, r0 + side), c0:min(w, c0 + side)]
    return [(int(r) + r0, int(c) + c0) for r, c in np.argwhere(sub)]


def section_goal_areas(cfg, ctx):
    """Show that the build does not get slower with more goal cells in disjoint goal areas."""
    check = _Checker()
    desc, free, cost, _ = _world(cfg.goal_world, cfg.seed)
    h, w = free.shape
    centres = [_nearest_free(free, (round(fr * (h - 1)), round(fc * (w - 1))))
               for fr, fc in ((0.9, 0.9), (0.9, 0.12), (0.12, 0.9))]
    settings = [('1 area', [centres[0]], 1)]
    settings += [('3 areas', centres, side) for side in cfg.goal_sides]
    biggest = set()
    for c in centres:
        biggest.update(_area(free, c, max(cfg.goal_sides)))
    depth = reachable_depth(free, centres[0])
    pool = [tuple(int(v) for v in c) for c in np.argwhere(depth >= 0) if tuple(c) not in
            biggest]
    rng = np.random.default_rng([cfg.seed, 202])
    starts = [pool[j] for j in rng.choice(len(pool), cfg.goal_starts, replace=False)]
    corner = _nearest_free(free, (round(0.12 * (h - 1)), round(0.12 * (w - 1))))
    area = [c for c in _area(free, corner, 3) if depth[c] >= 0 and c not in biggest]
    rows, recs = [], []
    last = None
    for label, cs, side in settings:
        goals = sorted({g for c in cs for g in _area(free, c, side)})
        t_build, db = _cpu_median(lambda: build_database(free, cost, goals), cfg.goal_repeat)
        t_iter = None
        if cfg.goal_iterative:
            t_iter, db_it = _cpu(lambda: build_database(free, cost, goals, method='iterative'))
            check.equal(db_it.num_labels, db.num_labels,
                        f'labels iterative/label setting, {len(goals)} goal cells')
        where = f'{desc}, goals = {label} of side {side} around {cs}'
        run_times = []
        for s in starts + ([area] if area else []):
            t, (front, _) = _cpu(lambda: namoa_star(free, cost, s, goals,
                                                    heuristic=_NAMOA_HEURISTIC))
            run_times.append(t)
            check.same(db.front(s), front, f'database != NAMOA* on {where}, start {s}')
            if cfg.goal_iterative:
                check.same(db_it.front(s), front, f'iterative != NAMOA* on {where}, start {s}')
        recs.append((len(goals), t_build, t_iter, db.num_labels))
        rows.append((label, str(side), str(len(goals)), str(db.num_labels), _ms(t_build),
                     _ms(t_iter), _ms(statistics.fmean(run_times)),
                     str(len(run_times))))
        last = (db, goals, cs, side)
        ctx.log(f'[goal_areas] {len(goals)} goal cells: {db.num_labels} labels, '
                f'build {t_build:.3f} s')
    table = Table(('goal areas', 'side', 'goal cells', 'labels', 'build [ms]',
                   'iterative [ms]', 'NAMOA* per start [ms]', 'starts checked'), tuple(rows),
                  f'Build CPU time (median of {cfg.goal_repeat}) against the number of goal '
                  'cells.')
    g = np.array([r[0] for r in recs], dtype=float)
    tb = np.array([r[1] for r in recs])
    fig, (ax,) = _chart(ctx, 1, 6.8, 4.8)
    ax.plot(g, tb, 'o-', label='label setting (numba)')
    if cfg.goal_iterative:
        ax.plot(g, [r[2] for r in recs], 's-', label='iterative (paper)')
    ax.set_xscale('log')
    ax.set_yscale('log')
    ax.set_xlabel('goal cells (in 1 or 3 disjoint square areas)')
    ax.set_ylabel('database build [CPU s]')
    bx = ax.twinx()
    bx.plot(g, [r[3] for r in recs], 'x:', color='gray', label='labels')
    bx.set_ylabel('labels stored', color='gray')
    bx.set_ylim(0, max(r[3] for r in recs) * 1.15)
    ax.set_title('database time against the number of goal cells')
    ax.legend(fontsize=8, loc='lower left')
    path = _save(ctx, fig, 'goal_areas.png')
    db, goals, cs, side = last
    # The picture: from the start area in the fourth corner (far from every goal area).
    shown = area if area else [starts[0]]
    where = (f'the 3 x 3 start area around {_cell(corner)}' if area else
             f'{_cell(starts[0])}')
    q = db.query(shown)
    routes = _routes_png(ctx, 'goal_areas_routes.png', free, cost, q, cs, shown,
                         f'{len(cs)} goal areas of {side} x {side} cells (stars: centres), '
                         f'{len(q.front)} vectors')
    growth = tb.max() / tb[0]
    three = recs[1:]
    distinct = len({r[0] for r in three}) > 1
    slope = fit_power([r[0] for r in three], [r[1] for r in three])[0] if distinct else math.nan
    # Growth must show in both the fit and the end points to be called growth (ms-level noise).
    grows = growth >= 1.5 or (three[-1][1] / three[0][1] >= 1.5 and slope >= 0.1)
    text = (
        f'Map: {desc}.  Goal areas: squares of side s (their free cells) around the free '
        f'cells nearest to 0.9/0.9, 0.9/0.12 and 0.12/0.9 of the map (rows/cols): {centres}; '
        'the first row is the single cell at the first centre.  Starts: '
        f'{", ".join(_cell(s) for s in starts)} (`np.random.default_rng([{cfg.seed}, 202])`, '
        'reachable cells outside the largest areas)'
        + (f' and the 3 x 3 start area around {_cell(corner)} ({len(area)} free cells)'
           if area else '')
        + '; each is answered by the database and by NAMOA* with the same goal set'
        + (' (and by the iterative build)' if cfg.goal_iterative else '') + ', compared: '
        f'{check.checks} comparisons, {len(check.problems)} mismatches.\n\n'
        f'From 1 to {int(g.max())} goal cells, the slowest build takes {_ratio(growth)} '
        'times as long as the build for the single goal cell; with the three areas, from '
        f'{three[0][0]} to {three[-1][0]} goal cells, the least-squares exponent of build time '
        f'against goal cells is {slope:.2f} '
        + '(0: constant time, 1: time proportional to the goal cells): '
        + ('**the build time grows with the number of goal cells**' if grows else
           'the build time does not grow with the number of goal cells')
        + '.  Paths end at the first goal cell they reach, so larger goal areas mean shorter '
        'paths and, if anything, fewer labels.')
    summary = (('goal areas: slowest build / build for one goal cell; exponent of build '
                'time against goal cells (3 areas)',
                f'{_ratio(growth)} (1 to {int(g.max())} goal cells); {slope:.2f} '
                f'({three[0][0]} to {three[-1][0]} goal cells)'),)
    return Section('goal_areas', 'Disjoint goal areas', text, (table,),
                   (Figure(path, 'Build time and labels against the number of goal cells.'),
                    Figure(routes, 'Every Pareto-optimal path to the three largest goal areas '
                           f'from {where}.')),
                   check.checks, len(check.problems), tuple(check.problems), summary)


def _scene(cfg, ctx, check, key, name, free, cost, goal, start, cost_label):
    t_build, db = _cpu(lambda: build_database(free, cost, [goal]))
    t_query, q = _cpu(lambda: db.query(start))
    t_namoa, (front, _) = _cpu(lambda: namoa_star(free, cost, start, [goal],
                                                  heuristic=_NAMOA_HEURISTIC))
    check.same(q.front, front, f'database != NAMOA* on {name}, start {_cell(start)}')
    t_iter = None
    if cfg.scene_iterative:
        t_iter, db_it = _cpu(lambda: build_database(free, cost, [goal], method='iterative'))
        check.same(db_it.front(start), q.front, f'iterative != label setting on {name}')
        check.equal(db_it.num_labels, db.num_labels, f'labels iterative/label on {name}')
    total = sum(q.counts)
    figs = (
        Figure(_routes_png(ctx, f'{key}_routes.png', free, cost, q, [goal], [start],
                           f'{name}: {len(q.front)} vectors, {_count(total)} paths'),
               f'{name}: coverage (blue) and one route per front vector.'),
        Figure(_front_png(ctx, f'{key}_front.png', q, ['length', cost_label]),
               f'{name}: the Pareto front (point size: number of optimal paths).'),
        Figure(_front_size_png(ctx, f'{key}_front_sizes.png', db,
                               f'{name}: front size from every cell')[0],
               f'{name}: the database answers every start: front size per cell.'),
    )
    row = (name, f'{free.shape[0]} x {free.shape[1]}', str(int(free.sum())), _cell(goal),
           _cell(start), str(db.num_labels), str(len(q.front)), _count(total),
           str(int(q.coverage.sum())), _ms(t_build), _ms(t_iter), _ms(t_query), _ms(t_namoa))
    return row, figs, (len(q.front), total)


def section_scenes(cfg, ctx):
    """Run the paper's two scenes: the 117 x 117 terrain and the binary scene."""
    check = _Checker()
    world = load_demo_world()
    binary = binary_scene()
    rows, figs = [], []
    out = {}
    for key, w, label in (('demo_world', world, 'terrain cost'),
                          ('binary_scene', binary, 'cells of cost 1')):
        row, f, numbers = _scene(cfg, ctx, check, key, w.name, w.free, w.cost,
                                 tuple(w.goal_cell), tuple(w.start_cell), label)
        rows.append(row)
        figs.extend(f)
        out[key] = numbers
        ctx.log(f'[scenes] {w.name}: {numbers[0]} vectors, {numbers[1]} paths')
    table = Table(('scene', 'size', 'free', 'goal', 'start', 'labels', 'front', 'optimal paths',
                   'coverage cells', 'build [ms]', 'iterative [ms]', 'query [ms]',
                   'NAMOA* [ms]'), tuple(rows), 'The two scenes (CPU time of one run each).')
    text = (
        '*Terrain*: the built-in demo world (`demo_world.load_demo_world()`, the files in '
        "`config/demo_world/`): 117 x 117 cells like the paper's, terrain height 0..100 as "
        'the cost, walls and boulder clusters, its default goal and start.  The paper reports '
        '255 front vectors and 15089 optimal paths on its own terrain, which is not '
        'published, so the numbers here are those of our terrain, not a reproduction of '
        "the paper's.  *Binary scene*: `demo_world.binary_scene()` (40 x 40, seed 2): cost 1 "
        "on the marked cells (the paper's magenta cells), 0 elsewhere.\n\n"
        "The front from the start is compared with NAMOA*'s"
        + (" and the iterative build's" if cfg.scene_iterative else '')
        + f': {check.checks} comparisons, {len(check.problems)} mismatches.  The third '
        'picture of each scene shows what the database holds beyond one start: the size of '
        'the front from every free cell.')
    summary = (("paper's terrain scene (demo world): front vectors, optimal paths",
                f'{out["demo_world"][0]} vectors, {_count(out["demo_world"][1])} paths'),
               ("paper's binary scene: front vectors, optimal paths",
                f'{out["binary_scene"][0]} vectors, {_count(out["binary_scene"][1])} paths'))
    return Section('scenes', "The paper's two scenes", text, (table,), tuple(figs),
                   check.checks, len(check.problems), tuple(check.problems), summary)


def _status_kb(key):
    """Return a ``/proc/self/status`` size field [kB], or None where there is none."""
    try:
        with open('/proc/self/status', encoding='ascii') as stream:
            for line in stream:
                if line.startswith(key + ':'):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return None


def _scaling_child(n, seed, repeat, namoa):
    """Measure one scaling size in this (fresh) process; print one JSON line."""
    import gc
    import resource
    warm = compiled.warmup()
    inst = scaling_instance(n, seed)
    free, cost, goal, start = inst.free, inst.cost, [inst.goal], inst.start
    gc.collect()
    # Reset the peak resident size (VmHWM) so that the peak after the build is the build's.
    try:
        with open('/proc/self/clear_refs', 'w', encoding='ascii') as stream:
            stream.write('5')
        reset = True
    except OSError:
        reset = False
    hwm_before = _status_kb('VmHWM')
    before = _status_kb('VmRSS')
    t0 = time.perf_counter()
    t_build, db = _cpu(lambda: build_database(free, cost, goal))
    wall = time.perf_counter() - t0
    after = _status_kb('VmHWM')
    if not reset:
        # Without the reset only the increase of the high-water mark is known.
        before = hwm_before
    if after is None or before is None:
        reset = False
        before = after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    times = [t_build]
    for _ in range(int(repeat) - 1):
        t, again = _cpu(lambda: build_database(free, cost, goal))
        times.append(t)
        del again
    t_query, q = _cpu(lambda: db.query(start))
    second = (start[0], start[1] + 1)
    t_query2, _ = _cpu(lambda: db.query(second))
    out = {'n': n, 'labels': db.num_labels, 'nbytes': db.nbytes, 'build': times,
           'build_wall': wall, 'rss_before_kb': before, 'rss_after_kb': after,
           'hwm_reset': reset,
           'query': t_query, 'query2': t_query2, 'front': len(q.front),
           'paths_digits': len(str(sum(q.counts))), 'warmup': warm, 'namoa': None,
           'same': None}
    if namoa:
        t_namoa, (front, _) = _cpu(lambda: namoa_star(free, cost, start, goal,
                                                      heuristic=_NAMOA_HEURISTIC))
        out['namoa'] = t_namoa
        out['same'] = bool(np.array_equal(front, q.front))
    print(json.dumps(out), flush=True)


def _run_child(n, seed, repeat, namoa):
    package_parent = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([package_parent] + [
        p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    code = ('from cellmap_planner.tools.bench_suite import _scaling_child; '
            f'_scaling_child({int(n)}, {int(seed)}, {int(repeat)}, {bool(namoa)})')
    proc = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                          text=True, check=False)
    lines = [line for line in proc.stdout.splitlines() if line.startswith('{')]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f'scaling measurement of N={n} failed (exit {proc.returncode}): '
                           f'{proc.stderr.strip()[-2000:]}')
    return json.loads(lines[-1])


def section_scaling(cfg, ctx):
    """Measure labels, build time, peak memory and query time on N x N terrain."""
    check = _Checker()
    recs = []
    for n in cfg.scaling_sizes:
        r = _run_child(n, cfg.seed, cfg.scaling_repeat, n <= cfg.scaling_namoa_max)
        r['build_median'] = statistics.median(r['build'])
        r['rss_mb'] = max(0, r['rss_after_kb'] - r['rss_before_kb']) / 1024.0
        if r['same'] is not None:
            check.checks += 1
            if not r['same']:
                inst = scaling_instance(n, cfg.seed)
                check.problems.append(f'database != NAMOA* on scaling_instance({n}, '
                                      f'{cfg.seed}), start {_cell(inst.start)}')
        recs.append(r)
        ctx.log(f'[scaling] N={n}: {r["labels"]} labels, build {r["build_median"]:.3f} s, '
                f'peak +{r["rss_mb"]:.0f} MB')
    fit = [r for r in recs if r['n'] >= cfg.scaling_fit_min]
    a_time, c_time = fit_power([r['labels'] for r in fit], [r['build_median'] for r in fit])
    a_lab, _ = fit_power([r['n'] for r in fit], [r['labels'] for r in fit])
    rows = tuple((str(r['n']), str(r['labels']), _sec(r['build_median']),
                  f'{r["labels"] / r["build_median"] / 1e6:.1f}',
                  f'{r["rss_mb"]:.0f}', f'{r["nbytes"] / 2 ** 20:.0f}',
                  f'{r["rss_mb"] * 2 ** 20 / r["labels"]:.1f}', _ms(r['query']),
                  _ms(r['query2']), str(r['front']), f'{r["paths_digits"]} digits',
                  _sec(r['namoa']), '-' if r['same'] is None else
                  ('yes' if r['same'] else 'NO')) for r in recs)
    table = Table(('N', 'labels', 'build [CPU s]', 'Mlabels/s', 'peak RSS +MB', 'database MB',
                   'peak B/label', 'first query [ms]', 'next query [ms]', 'front',
                   'optimal paths', 'NAMOA* [CPU s]', 'same front'), rows,
                  f'N x N all-free smooth terrain; build: median of {cfg.scaling_repeat}.')
    fig, (ax, bx, cx) = _chart(ctx, 3, 14.0, 4.6)
    labels = np.array([r['labels'] for r in recs], dtype=float)
    ax.loglog(labels, [r['build_median'] for r in recs], 'o', label='measured')
    xs = np.array([min(r['labels'] for r in fit), max(r['labels'] for r in fit)], float)
    ax.loglog(xs, c_time * xs ** a_time, '--', label=f'fit: time ~ labels^{a_time:.2f}')
    for r in recs:
        ax.annotate(str(r['n']), (r['labels'], r['build_median']), fontsize=7,
                    xytext=(3, -8), textcoords='offset points')
    ax.set_xlabel('labels')
    ax.set_ylabel('build [CPU s]')
    ax.set_title('build time against labels (N beside each point)')
    ax.legend(fontsize=8)
    ns = [r['n'] for r in recs]
    bx.plot(ns, [r['rss_mb'] for r in recs], 'o-', label='peak RSS of the build')
    bx.plot(ns, [r['nbytes'] / 2 ** 20 for r in recs], 's-', label='database size (nbytes)')
    bx.set_xlabel('N')
    bx.set_ylabel('MB')
    bx.set_title('memory')
    bx.legend(fontsize=8)
    cx.plot(ns, [r['query'] * 1e3 for r in recs], 'o-', label='first query (+ graph setup)')
    cx.plot(ns, [r['query2'] * 1e3 for r in recs], 's-', label='next query')
    cx.set_xlabel('N')
    cx.set_ylabel('ms')
    cx.set_title('full query (front, counts, routes, coverage)')
    cx.legend(fontsize=8)
    path = _save(ctx, fig, 'scaling.png')
    big = recs[-1]
    wide = [r for r in recs if r['paths_digits'] > 19]
    text = (
        f'N x N grids, N = {", ".join(map(str, cfg.scaling_sizes))}, all free, cost '
        f'`smooth_terrain((N, N), seed={cfg.seed})` (0..100; `scaling_instance(N, '
        f'{cfg.seed})`), goal (N // 2, N - 5), start (N // 2, 4).  Each size runs in a fresh '
        'Python process: it compiles the kernels (`compiled.warmup()`), makes the instance, '
        'then builds the database (label setting, numba kernel); the peak memory is '
        + ('the peak resident set size during the build (`VmHWM`, reset through '
           '`/proc/self/clear_refs` just before it) minus the resident size before it '
           if all(r['hwm_reset'] for r in recs) else
           "the increase of the process's peak resident set size over the build (the peak "
           'could not be reset here, so this can understate it) ')
        + "(numba's allocations are invisible to tracemalloc).  The first query from the "
        'start also sets up the neighbour graph the queries share; the next query is from '
        f'(N // 2, 5).  NAMOA* checks the front for N <= {cfg.scaling_namoa_max}: '
        f'{check.checks} comparisons, {len(check.problems)} mismatches.\n\n'
        + (f'From N = {wide[0]["n"]} the path counts have {wide[0]["paths_digits"]} digits '
           'or more, beyond 64 bits, and the query counts them again exactly with Python '
           'integers: the step in the query times.  ' if wide else '')
        + f'Least-squares fit over N >= {cfg.scaling_fit_min} on log-log axes: **build time ~ '
        f'labels^{a_time:.2f}**; labels grow as N^{a_lab:.2f} on this terrain (the front '
        'size grows with N).  At N = '
        f'{big["n"]}: {big["labels"]} labels in {_sec(big["build_median"])} CPU s, peak memory '
        f'+{big["rss_mb"]:.0f} MB for a database of {big["nbytes"] / 2 ** 20:.0f} MB.')
    summary = (('scaling: fitted exponent of build time against labels',
                f'{a_time:.2f} (N >= {cfg.scaling_fit_min}); labels ~ N^{a_lab:.2f}'),
               (f'scaling: N = {big["n"]}: labels, build, peak memory',
                f'{big["labels"]} labels, {_sec(big["build_median"])} CPU s, '
                f'+{big["rss_mb"]:.0f} MB peak RSS ({big["nbytes"] / 2 ** 20:.0f} MB '
                'database)'))
    return Section('scaling', 'Scaling: all-free terrain up to '
                   f'{max(cfg.scaling_sizes)} x {max(cfg.scaling_sizes)}', text, (table,),
                   (Figure(path, 'Build time against labels with the fitted power law, '
                           'memory and query time against N.'),),
                   check.checks, len(check.problems), tuple(check.problems), summary)


def section_real_maps(cfg, ctx):
    """Compare database and NAMOA* on the shipped MovingAI maps with synthetic terrain."""
    check = _Checker()
    folder = _movingai_dir()
    files = sorted(glob.glob(os.path.join(folder, '*.map')))
    if not files:
        raise InvalidParameter(f'real_maps: no .map files in {folder}')
    rows, figs = [], []
    for j, path in enumerate(files):
        name = os.path.basename(path)
        grid = load_movingai(path)
        free = grid.free()
        terrain_seed = cfg.seed + j
        cost = np.where(free, smooth_terrain(free.shape, seed=terrain_seed), 0)
        rng = np.random.default_rng([cfg.seed, 300 + j])
        for p in range(cfg.real_pairs):
            goal, start = _pick_pair(rng, free)
            t_build, db = _cpu(lambda: build_database(free, cost, [goal]))
            t_iter, db_it = _cpu(lambda: build_database(free, cost, [goal], method='iterative'))
            t_query, q = _cpu(lambda: db.query(start))
            t_namoa, (front, _) = _cpu(lambda: namoa_star(free, cost, start, [goal],
                                                          heuristic=_NAMOA_HEURISTIC))
            where = f'{name} (terrain seed {terrain_seed}), goal {_cell(goal)}, start ' \
                    f'{_cell(start)}'
            check.same(q.front, front, f'database != NAMOA* on {where}')
            check.same(db_it.front(start), front, f'iterative != NAMOA* on {where}')
            check.equal(db_it.num_labels, db.num_labels, f'labels iterative/label on {where}')
            h = free.shape[0]
            rows.append((name, f'{free.shape[1]} x {h}', str(p), _cell(goal),
                         str(cell_to_movingai(*goal, h)), _cell(start),
                         str(cell_to_movingai(*start, h)), str(db.num_labels), str(len(front)),
                         _count(sum(q.counts)), _ms(t_build), _ms(t_iter), _ms(t_query),
                         _ms(t_namoa), _ratio(t_build / t_namoa)))
            if p == 0:
                figs.append(Figure(
                    _routes_png(ctx, f'real_{os.path.splitext(name)[0]}.png', free, cost, q,
                                [goal], [start], f'{name} + smooth terrain (seed '
                                f'{terrain_seed}): {len(q.front)} vectors'),
                    f'{name}: every Pareto-optimal path of pair 0.'))
        ctx.log(f'[real_maps] {name}: {cfg.real_pairs} pairs')
    table = Table(('map', 'W x H', 'pair', 'goal (row, col)', 'goal (x, y)', 'start (row, col)',
                   'start (x, y)', 'labels', 'front', 'paths', 'build [ms]', 'iterative [ms]',
                   'query [ms]', 'NAMOA* [ms]', 'build/NAMOA*'), tuple(rows),
                  'Cells as (row, col) with row 0 at the bottom, and as MovingAI (x, y) with y '
                  'from the top (`maps.cell_to_movingai`).')
    ratios = [float(r[-1]) for r in rows]
    text = (
        f'The MovingAI maps of `config/maps/` ({", ".join(os.path.basename(f) for f in files)}'
        '; see its README), read by `maps.load_movingai`, with synthetic terrain '
        '`smooth_terrain(shape, seed=seed + j)` for the j-th map (sorted by name) as the cost '
        f'on free cells.  {cfg.real_pairs} goal/start pairs per map '
        f'(`np.random.default_rng([{cfg.seed}, 300 + j])`, the same rule as the paper check: '
        'a goal in a large free region, a start far from it).  Label setting, iterative '
        f'update and NAMOA* compared: {check.checks} comparisons, {len(check.problems)} '
        f'mismatches.  Median build/NAMOA* ratio: {_ratio(_median(ratios))}.')
    summary = (('real maps: median time ratio build / NAMOA*',
                f'{_ratio(_median(ratios))} ({len(rows)} pairs on {len(files)} maps)'),)
    return Section('real_maps', 'Real maps (MovingAI) with synthetic terrain', text, (table,),
                   tuple(figs), check.checks, len(check.problems), tuple(check.problems),
                   summary)


_SECTION_FUNCTIONS = {
    'paper': section_paper, 'many_starts': section_many_starts,
    'goal_areas': section_goal_areas, 'scenes': section_scenes, 'scaling': section_scaling,
    'real_maps': section_real_maps,
}


# --------------------------------------------------------------------------- the report

def _md_table(table):
    def line(cells):
        return '| ' + ' | '.join(str(c).replace('|', '\\|') for c in cells) + ' |'
    body = [line(table.headers),
            '|' + '|'.join([':---'] + ['---:'] * (len(table.headers) - 1)) + '|']
    body += [line(r) for r in table.rows]
    if table.collapsed:
        return '\n'.join([f'<details><summary>{table.caption}</summary>', ''] + body
                         + ['', '</details>'])
    return '\n'.join(([f'*{table.caption}*', ''] if table.caption else []) + body)


def _markdown(report_sections, header, out_dir):
    parts = [header]
    for s in report_sections:
        parts.append(f'## {s.title}\n\n{s.text}\n\n*Section wall time: {s.seconds:.0f} s.*')
        for t in s.tables:
            parts.append(_md_table(t))
        for f in s.figures:
            rel = os.path.relpath(f.path, out_dir).replace(os.sep, '/')
            parts.append(f'![{f.caption}]({rel})\n\n*{f.caption}*')
        if s.problems:
            parts.append('**Mismatches (bugs to fix in the core):**\n\n'
                         + '\n'.join(f'- {p}' for p in s.problems))
    return '\n\n'.join(parts) + '\n'


def _linked_figures(md_path):
    """Return the absolute paths of the ``figures/*.png`` a results.md links to."""
    try:
        with open(md_path, encoding='utf-8') as stream:
            text = stream.read()
    except OSError:
        return set()
    folder = os.path.dirname(os.path.abspath(md_path))
    return {os.path.join(folder, 'figures', name)
            for name in re.findall(r'\]\(figures/([\w.-]+\.png)\)', text)}


def _command(sections, out_dir, quick, seed):
    words = ['cellmap', 'bench']
    if tuple(sections) != SECTIONS:
        words += ['--sections'] + list(sections)
    if quick:
        words.append('--quick')
    words += ['--out', out_dir, '--seed', str(seed)]
    return ' '.join(words)


def _git_head():
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    try:
        out = subprocess.run(['git', '-C', root, 'rev-parse', '--short', 'HEAD'],
                             capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else None


def run(sections=SECTIONS, out_dir='docs', quick=False, seed=0, *, config=None, log=None,
        command=None):
    """
    Run benchmark sections; write ``<out_dir>/results.md`` and ``<out_dir>/figures/*.png``.

    Parameters
    ----------
    sections : sequence of str
        Names from :data:`SECTIONS` (run in that order whatever the order given).
    out_dir : str or path-like
        Folder of ``results.md``; figures go to its ``figures/`` subfolder.
    quick : bool
        The short preset (:meth:`Config.quick_preset`) instead of the full one.
    seed : int
        Base seed of every random instance.
    config : Config, optional
        Explicit sizes (overrides ``quick`` and ``seed``).
    log : callable, optional
        Called with one line of progress text now and then.
    command : str, optional
        The command line to quote in the report (default: the equivalent
        ``cellmap bench ...`` call).

    Returns
    -------
    Report
        The sections, the paths of results.md and the figures, and the wall time.

    """
    if isinstance(sections, str):
        sections = [sections]
    unknown = [s for s in sections if s not in SECTIONS]
    if unknown or not sections:
        raise InvalidParameter(f'sections: expected names from {list(SECTIONS)}, got '
                               f'{list(sections)}')
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameter(f'seed: expected a non-negative integer, got {seed!r}')
    if config is None:
        config = Config.quick_preset(int(seed)) if quick else Config.full(int(seed))
    else:
        config = replace(config, seed=int(config.seed))
    chosen = [s for s in SECTIONS if s in sections]
    out_dir = os.fspath(out_dir)
    if command is None:
        command = _command(chosen, out_dir, config.quick, config.seed)
    os.makedirs(os.path.join(out_dir, 'figures'), exist_ok=True)
    load_before = _load_average()
    t_start = time.perf_counter()
    started = datetime.datetime.now(datetime.timezone.utc)
    warm = compiled.warmup()
    desc = machine()
    stamp = f'{desc}; measured {started:%Y-%m-%d} by cellmap bench'
    ctx = _Context(out_dir, stamp, log)
    done = []
    for key in chosen:
        ctx.log(f'[{key}] start')
        t0 = time.perf_counter()
        sec = _SECTION_FUNCTIONS[key](config, ctx)
        done.append(replace(sec, seconds=time.perf_counter() - t0))
        ctx.log(f'[{key}] done in {done[-1].seconds:.1f} s, {sec.checks} checks, '
                f'{sec.mismatches} mismatches')
    seconds = time.perf_counter() - t_start
    load_after = _load_average()
    head = _git_head()
    mism = sum(s.mismatches for s in done)
    checks = sum(s.checks for s in done)
    example = min(17, config.paper_maps - 1)
    kernels = (f'numba, compiled before the first measurement (warm-up {_sec(warm)} s)'
               if compiled.AVAILABLE else 'numpy (numba not available)')
    lines = [
        '# Benchmark results',
        '',
        f'Generated by `{command}` (preset: {"quick" if config.quick else "full"}, seed '
        f'{config.seed}) on {started:%Y-%m-%d %H:%M} UTC.  Every number and figure below is '
        'measured by that command, which rewrites this file and `figures/`; do not edit by '
        'hand.',
        '',
        f'- **Machine:** {desc}.',
        f'- **Load average** (1, 5, 15 min; the machine is shared): {load_before} before the '
        f'run, {load_after} after.',
        f'- **Kernels:** {kernels}; NAMOA* heuristic `{_NAMOA_HEURISTIC}`.',
        '- **Timer:** CPU seconds of the measuring process (`time.process_time`); all code is '
        'single-threaded.',
        f'- **Wall time of the run:** {seconds:.0f} s.'
        + (f'  Source: git HEAD {head} at run time.' if head else ''),
        '',
        'Rebuild any instance from the seeds and cells printed below, e.g. paper map '
        f'{example}:',
        '',
        '```python',
        'from cellmap_planner import build_database, namoa_star',
        'from cellmap_planner.tools.bench_suite import paper_instance',
        f'inst = paper_instance({example}, seed={config.seed}, sizes={tuple(config.paper_sizes)}, '
        f'count={config.paper_maps})',
        'db = build_database(inst.free, inst.cost, [inst.goal])',
        'front, routes = namoa_star(inst.free, inst.cost, inst.start, [inst.goal])',
        'assert (db.front(inst.start) == front).all()',
        '```',
        '',
        '## Summary',
        '',
        _md_table(Table(('quantity', 'value'), (
            ('cross-checked answers, all sections', f'{checks}'),
            ('mismatches, all sections (must be 0)', f'**{mism}**'),
        ) + tuple(item for s in done for item in s.summary))),
    ]
    markdown = _markdown(done, '\n'.join(lines), out_dir)
    md_path = os.path.join(out_dir, 'results.md')
    old = _linked_figures(md_path)
    with open(md_path, 'w', encoding='utf-8') as stream:
        stream.write(markdown)
    figures = tuple(f.path for s in done for f in s.figures)
    # Figures the previous report linked and this one does not would be left stale.
    for path in old - {os.path.abspath(f) for f in figures}:
        try:
            os.remove(path)
        except OSError:
            pass
    return Report(tuple(done), md_path, figures, seconds)
