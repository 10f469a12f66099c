"""
Section ``goal_areas``: disjoint goal areas of growing size; the build does not slow down.

Two or three disjoint goal areas of growing size: the build does not get
slower with more goal cells.
"""

import math
import statistics

from cellmap_planner.database import build_database
from cellmap_planner.namoa import namoa_star
import numpy as np

from .common import (chart, Checker, cpu_median, cpu_seconds, Figure, fit_power, fmt_cell, fmt_ms,
                     fmt_ratio, NAMOA_HEURISTIC, routes_png, save_chart, Section, Table)
from .instances import bench_world, reachable_depth

__all__ = ['section_goal_areas']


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
    check = Checker()
    desc, free, cost, _ = bench_world(cfg.goal_world, cfg.seed)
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
        t_build, db = cpu_median(lambda: build_database(free, cost, goals), cfg.goal_repeat)
        t_iter = None
        if cfg.goal_iterative:
            t_iter, db_it = cpu_seconds(lambda: build_database(free, cost, goals,
                                                               method='iterative'))
            check.equal(db_it.num_labels, db.num_labels,
                        f'labels iterative/label setting, {len(goals)} goal cells')
        where = f'{desc}, goals = {label} of side {side} around {cs}'
        run_times = []
        for s in starts + ([area] if area else []):
            t, (front, _) = cpu_seconds(lambda: namoa_star(free, cost, s, goals,
                                                           heuristic=NAMOA_HEURISTIC))
            run_times.append(t)
            check.same(db.front(s), front, f'database != NAMOA* on {where}, start {s}')
            if cfg.goal_iterative:
                check.same(db_it.front(s), front, f'iterative != NAMOA* on {where}, start {s}')
        recs.append((len(goals), t_build, t_iter, db.num_labels))
        rows.append((label, str(side), str(len(goals)), str(db.num_labels), fmt_ms(t_build),
                     fmt_ms(t_iter), fmt_ms(statistics.fmean(run_times)),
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
    fig, (ax,) = chart(ctx, 1, 6.8, 4.8)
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
    path = save_chart(ctx, fig, 'goal_areas.png')
    db, goals, cs, side = last
    # The picture: from the start area in the fourth corner (far from every goal area).
    shown = area if area else [starts[0]]
    where = (f'the 3 x 3 start area around {fmt_cell(corner)}' if area else
             f'{fmt_cell(starts[0])}')
    q = db.query(shown)
    routes = routes_png(ctx, 'goal_areas_routes.png', free, cost, q, cs, shown,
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
        f'{", ".join(fmt_cell(s) for s in starts)} (`np.random.default_rng([{cfg.seed}, 202])`, '
        'reachable cells outside the largest areas)'
        + (f' and the 3 x 3 start area around {fmt_cell(corner)} ({len(area)} free cells)'
           if area else '')
        + '; each is answered by the database and by NAMOA* with the same goal set'
        + (' (and by the iterative build)' if cfg.goal_iterative else '') + ', compared: '
        f'{check.checks} comparisons, {len(check.problems)} mismatches.\n\n'
        f'From 1 to {int(g.max())} goal cells, the slowest build takes {fmt_ratio(growth)} '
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
                f'{fmt_ratio(growth)} (1 to {int(g.max())} goal cells); {slope:.2f} '
                f'({three[0][0]} to {three[-1][0]} goal cells)'),)
    return Section('goal_areas', 'Disjoint goal areas', text, (table,),
                   (Figure(path, 'Build time and labels against the number of goal cells.'),
                    Figure(routes, 'Every Pareto-optimal path to the three largest goal areas '
                           f'from {where}.')),
                   check.checks, len(check.problems), tuple(check.problems), summary)
