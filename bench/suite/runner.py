"""Run the sections of :data:`.common.SECTIONS` one after the other and write the report."""

from dataclasses import replace
import datetime
import os
import time

from cellmap_planner.engine import compiled
from cellmap_planner.errors import InvalidParameter
import numpy as np

from . import report
from .answers import section_answers
from .approx import section_approx
from .common import Config, Context, fmt_sec, load_average, machine, Report, SECTIONS
from .goal_areas import section_goal_areas
from .many_starts import section_many_starts
from .paper import section_paper
from .real_maps import section_real_maps
from .repair import section_repair
from .robot_maps import section_robot_maps
from .scaling import section_scaling
from .scenes import section_scenes

__all__ = ['SECTION_FUNCTIONS', 'run']

#: The function of each section name: ``f(config, context) -> Section``.
SECTION_FUNCTIONS = {
    'paper': section_paper, 'many_starts': section_many_starts,
    'goal_areas': section_goal_areas, 'scenes': section_scenes, 'scaling': section_scaling,
    'real_maps': section_real_maps, 'robot_maps': section_robot_maps,
    'approx': section_approx, 'answers': section_answers, 'repair': section_repair,
}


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
        ``python bench/bench_suite.py ...`` call).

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
        command = report.command_line(chosen, out_dir, config.quick, config.seed)
    os.makedirs(os.path.join(out_dir, 'figures'), exist_ok=True)
    load_before = load_average()
    t_start = time.perf_counter()
    started = datetime.datetime.now(datetime.timezone.utc)
    warm = compiled.warmup()
    desc = machine()
    stamp = f'{desc}; measured {started:%Y-%m-%d} by bench/bench_suite.py'
    ctx = Context(out_dir, stamp, log)
    done = []
    for key in chosen:
        ctx.log(f'[{key}] start')
        t0 = time.perf_counter()
        sec = SECTION_FUNCTIONS[key](config, ctx)
        done.append(replace(sec, seconds=time.perf_counter() - t0))
        ctx.log(f'[{key}] done in {done[-1].seconds:.1f} s, {sec.checks} checks, '
                f'{sec.mismatches} mismatches')
    seconds = time.perf_counter() - t_start
    kernels = (f'numba, compiled before the first measurement (warm-up {fmt_sec(warm)} s)'
               if compiled.AVAILABLE else 'numpy (numba not available)')
    head = report.header(command=command, config=config, started=started, machine=desc,
                         load_before=load_before, load_after=load_average(), seconds=seconds,
                         head=report.git_head(), kernels=kernels, sections=done)
    figures = tuple(f.path for s in done for f in s.figures)
    md_path = report.write(out_dir, report.render(done, head, out_dir), figures)
    return Report(tuple(done), md_path, figures, seconds)
