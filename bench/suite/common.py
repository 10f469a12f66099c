"""
What every section of the benchmark suite shares: presets, results, timing, formatting, figures.

* :class:`Config`, the sizes and counts of every section (two presets);
* the results a section returns (:class:`Section` with its :class:`Table`
  and :class:`Figure` items) and the :class:`Report` of a run;
* :class:`Context` (where figures go, the progress log) and
  :class:`Checker` (cross-checks and the mismatches, each with what
  reproduces it);
* the machine's description (:func:`machine`, :func:`load_average`), CPU
  timing (:func:`cpu_seconds`, :func:`cpu_median`) and the two fits of the
  report (:func:`fit_power`, :func:`break_even`);
* measurements in fresh processes: :func:`run_package_child` runs a
  function of a suite module in a new Python (with the ``cellmap_planner``
  this process imported), where
  :func:`measure` times a build and its peak memory (with :func:`reset_peak`
  and :func:`status_kb`);
* the number formats of the tables and the figure helpers (matplotlib and
  Pillow are imported only when a figure is drawn).
"""

from dataclasses import dataclass
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time

import cellmap_planner
from cellmap_planner.engine import compiled
from cellmap_planner.errors import InvalidParameter
from cellmap_planner.memory import peak_bytes, reset_peak, resident_bytes
import numpy as np

__all__ = [
    'BENCH_DIR', 'Checker', 'Config', 'Context', 'Figure', 'Measured', 'NAMOA_HEURISTIC',
    'Report', 'SECTIONS', 'Section', 'Table', 'break_even', 'chart', 'cpu_median', 'cpu_seconds',
    'fit_power', 'fmt_cell', 'fmt_count', 'fmt_ms', 'fmt_ratio', 'fmt_sec', 'front_png',
    'load_average', 'machine', 'measure', 'median', 'reset_peak', 'routes_png',
    'run_package_child', 'save_chart', 'stamp_png', 'status_kb',
]

#: The ``bench/`` folder of the checkout: the suite is its package ``suite``.
BENCH_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Section names, in the order they run and appear in the report.
SECTIONS = ('paper', 'many_starts', 'goal_areas', 'scenes', 'scaling', 'real_maps',
            'robot_maps', 'approx', 'answers', 'repair')

#: The heuristic of every NAMOA* run of the suite.
NAMOA_HEURISTIC = 'dijkstra'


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
    robot_sizes : tuple of int
        Sides N of the warehouse and office costmaps of the robot-maps section.
    robot_check_max : int
        Robot maps of at most this side are cross-checked (NAMOA*, numpy counts).
    approx_sizes : tuple of int
        Sides N of the warehouse costmaps of the approximate-database section.
    approx_epsilons : tuple of float
        Epsilons measured there (0: the exact database).
    approx_exact_max : int
        The exact warehouse database is built up to this side.
    approx_smooth : int
        Side of the all-free map with two smooth layers (0: no three-objective runs).
    answers_sizes : tuple of int
        Sides N of the warehouse costmaps whose queries the answers section times.
    answers_repeat : int
        Queries timed per method (the median counts).
    answers_corridors : tuple of int
        Corridors [cells] of the alternatives the answers section chooses.
    answers_max_routes : int
        ``max_routes`` of those alternatives.
    repair_sizes : tuple of int
        Sides N of the warehouse costmaps of the repair section.
    repair_events : int
        Box events (appear, move, vanish, again) per size there.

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
    robot_sizes: tuple = (400, 1000, 2000)
    robot_check_max: int = 400
    approx_sizes: tuple = (400, 1000, 2000)
    approx_epsilons: tuple = (0.0, 0.001, 0.01, 0.05, 0.1)
    approx_exact_max: int = 1000
    approx_smooth: int = 60
    answers_sizes: tuple = (200, 400, 1000, 2000)
    answers_repeat: int = 7
    answers_corridors: tuple = (2, 3, 5)
    answers_max_routes: int = 5
    repair_sizes: tuple = (1000, 2000)
    repair_events: int = 9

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
                   scaling_fit_min=0, real_pairs=1, robot_sizes=(48,), robot_check_max=64,
                   approx_sizes=(64,), approx_epsilons=(0.0, 0.01, 0.05), approx_exact_max=64,
                   approx_smooth=0, answers_sizes=(48,), answers_repeat=2,
                   answers_corridors=(3,), repair_sizes=(64,), repair_events=3)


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


class Context:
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
        """Pass one line of progress text to the log callback, if there is one."""
        if self._log is not None:
            self._log(text)


class Checker:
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


def load_average():
    """Return the load average (1, 5, 15 min) as ``'a b c'``, or ``'unknown'``."""
    try:
        with open('/proc/loadavg', encoding='utf-8') as stream:
            return ' '.join(stream.read().split()[:3])
    except OSError:
        return 'unknown'


def status_kb(key):
    """Return ``VmRSS`` or ``VmHWM`` of this process [kB], or None (cellmap_planner.memory)."""
    value = {'VmRSS': resident_bytes, 'VmHWM': peak_bytes}[key]()
    return None if value is None else value // 1024


@dataclass(frozen=True)
class Measured:
    """
    What :func:`measure` saw of one call.

    Attributes
    ----------
    result : object
        What the call returned.
    wall, cpu : float
        Its wall-clock and CPU seconds (this process).
    before_kb, after_kb : int
        Resident size before the call and high-water mark after it [kB]; where
        the high-water mark could not be reset, both are high-water marks (only
        its increase is known), and where ``/proc`` has none, both are
        ``getrusage``'s maximum.
    reset : bool
        Whether the high-water mark was reset before the call.

    """

    result: object
    wall: float
    cpu: float
    before_kb: int
    after_kb: int
    reset: bool

    @property
    def peak_kb(self):
        """Return the growth of the resident size during the call [kB]."""
        return self.after_kb - self.before_kb


def measure(fn):
    """Run ``fn()`` (a build, in a fresh process); return its :class:`Measured` time and peak."""
    reset = reset_peak()
    hwm_before, before = status_kb('VmHWM'), status_kb('VmRSS')
    t0, c0 = time.perf_counter(), time.process_time()
    result = fn()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    after = status_kb('VmHWM')
    if not reset:
        before = hwm_before
    elif after is not None and before is not None:
        # The mark is updated lazily, and a build gives freed memory back at its end:
        # below the size at the reset it only means the build added nothing.
        after = max(after, before)
    if after is None or before is None:
        import resource
        reset = False
        before = after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return Measured(result, wall, cpu, before, after, reset)


def run_package_child(module, function, args, timeout=None):
    """
    Run ``function(*args)`` of suite ``module`` (``'suite.scaling'``) in a fresh Python.

    The child imports the suite from this ``bench/`` folder and the same
    ``cellmap_planner`` as this process (the checkout's or the installed one).

    The child prints its result as a JSON line (the last one starting with
    ``{`` counts).  Returns that dict, or ``{'error': text, 'stderr': tail}``
    when the child fails, prints no result or runs past ``timeout`` seconds.
    ``args`` are literals (their ``repr`` is the child's code).
    """
    # bench/ (the suite) and the folder holding this process's cellmap_planner come first.
    package_parent = os.path.dirname(os.path.dirname(os.path.abspath(cellmap_planner.__file__)))
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([BENCH_DIR, package_parent] + [
        p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    code = f'from {module} import {function}; {function}(*{tuple(args)!r})'
    try:
        proc = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                              text=True, check=False, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {'error': f'stopped after {timeout} s', 'stderr': ''}
    lines = [line for line in proc.stdout.splitlines() if line.startswith('{')]
    if proc.returncode != 0 or not lines:
        last = (proc.stderr.strip().splitlines() or [''])[-1]
        return {'error': f'exit {proc.returncode}: {last[-300:]}',
                'stderr': proc.stderr.strip()[-2000:]}
    return json.loads(lines[-1])


def cpu_seconds(fn):
    """Run ``fn()``; return (CPU seconds of this process, result)."""
    t0 = time.process_time()
    result = fn()
    return time.process_time() - t0, result


def cpu_median(fn, repeat):
    """Run ``fn()`` ``repeat`` times; return (median CPU seconds, last result)."""
    times, result = [], None
    for _ in range(max(1, int(repeat))):
        seconds, result = cpu_seconds(fn)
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


# --------------------------------------------------------------------------- formatting

def fmt_sec(x):
    """Format seconds: 3 significant digits, whole seconds from 100 s; ``-`` for none."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return '-'
    if x >= 100:
        return f'{x:.0f}'
    return f'{x:.3g}'


def fmt_ms(x):
    """Format seconds as milliseconds (3 significant digits below 0.1 s); ``-`` for none."""
    return '-' if x is None else f'{x * 1e3:.3g}' if x < 0.1 else f'{x * 1e3:.0f}'


def fmt_ratio(x):
    """Format a ratio with 3 significant digits; ``-`` for none or not finite."""
    return '-' if x is None or not math.isfinite(x) else f'{x:.3g}'


def fmt_count(n):
    """Return an exact count, or its leading digits and exponent when it is very long."""
    s = str(int(n))
    if len(s) <= 12:
        return s
    return f'{s[0]}.{s[1:4]}e{len(s) - 1}'


def fmt_cell(c):
    """Format a cell as ``(row, col)``."""
    return f'({int(c[0])}, {int(c[1])})'


def median(values):
    """Return the median of the values that are not None (None when there are none)."""
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


# --------------------------------------------------------------------------- figures

def chart(ctx, ncols=1, width=6.4, height=4.8):
    """Return ``(fig, axes)``: a constrained-layout figure with room for the machine stamp."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as MplFigure
    fig = MplFigure(figsize=(width, height), dpi=100, layout='constrained')
    FigureCanvasAgg(fig)
    fig.get_layout_engine().set(rect=(0, 0.05, 1, 0.95))
    axes = [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]
    return fig, axes


def save_chart(ctx, fig, name):
    """Stamp the figure with the machine and date, write it as PNG; return its path."""
    fig.text(0.5, 0.008, ctx.stamp, ha='center', va='bottom', fontsize=6.5, color='#444444',
             wrap=True)
    path = ctx.figure(name)
    fig.savefig(path, format='png')
    return path


def stamp_png(ctx, path):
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


def routes_png(ctx, name, free, cost, q, goals, starts, title):
    """Draw the routes and coverage of query ``q`` (``plotting.plot_routes``), stamped."""
    from cellmap_planner.io.plotting import plot_routes
    path = plot_routes(ctx.figure(name), free, cost, q.routes, coverage=q.coverage,
                       goals=goals, start=starts, title=title)
    return stamp_png(ctx, path)


def front_png(ctx, name, q, labels):
    """Draw the front of query ``q`` (``plotting.plot_front``), stamped."""
    from cellmap_planner.io.plotting import plot_front
    path = plot_front(ctx.figure(name), q.front, q.counts, labels=labels)
    return stamp_png(ctx, path)
