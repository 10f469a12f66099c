"""Section ``many_starts``: one database and k queries against k NAMOA* runs, k = 1 .. 1000."""

import math
import statistics

from cellmap_planner.database import build_database
from cellmap_planner.errors import InvalidParameter
from cellmap_planner.namoa import namoa_star
import numpy as np

from .common import (break_even, chart, Checker, cpu_median, cpu_seconds, Figure, fmt_cell, fmt_ms,
                     fmt_ratio, fmt_sec, NAMOA_HEURISTIC, save_chart, Section, Table)
from .instances import bench_world, reachable_depth

__all__ = ['section_many_starts']


def section_many_starts(cfg, ctx):
    """Time k starts answered by one database against k NAMOA* runs."""
    check = Checker()
    desc, free, cost, goal = bench_world(cfg.many_world, cfg.seed)
    rng = np.random.default_rng([cfg.seed, 101])
    depth = reachable_depth(free, goal)
    pool = np.argwhere(depth > 0)
    k_max = max(cfg.many_ks)
    if len(pool) < k_max:
        raise InvalidParameter(f'many_ks: {k_max} starts asked, the map has {len(pool)}')
    starts = [tuple(int(v) for v in c) for c in pool[rng.choice(len(pool), k_max,
                                                                replace=False)]]
    t_build, db = cpu_seconds(lambda: build_database(free, cost, [goal]))
    q_times, fronts = [], []
    for s in starts:
        t, q = cpu_seconds(lambda: db.query(s))
        q_times.append(t)
        fronts.append(q.front)
    n_runs = min(cfg.many_namoa, k_max)
    r_times = []
    for j, s in enumerate(starts[:n_runs]):
        t, (front, _) = cpu_seconds(lambda: namoa_star(free, cost, s, [goal],
                                                       heuristic=NAMOA_HEURISTIC))
        r_times.append(t)
        check.same(fronts[j], front, f'database != NAMOA* on {desc}, goal {fmt_cell(goal)}, '
                   f'start {fmt_cell(s)}')
        if (j + 1) % 100 == 0:
            ctx.log(f'[many_starts] {j + 1}/{n_runs} NAMOA* runs, '
                    f'{sum(r_times):.1f} s so far')
    t_setup, _ = cpu_median(lambda: namoa_star(free, cost, goal, [goal],
                                               heuristic=NAMOA_HEURISTIC), 3)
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
        rows.append((str(k), fmt_sec(db_total), fmt_sec(runs), fmt_ratio(runs / db_total), note))
    k_even = break_even(t_build, q_times[:n_runs], r_times)
    mean_q = statistics.fmean(q_times)
    k_model = t_build / (mean_run - mean_q) if mean_run > mean_q else math.inf
    table = Table(('k starts', 'database: build + k queries [CPU s]',
                   'k NAMOA* runs [CPU s]', 'NAMOA* / database', 'NAMOA* time'),
                  tuple(rows), 'Time to answer k distinct starts (the first k of the same '
                  'random starts).')
    fig, (ax,) = chart(ctx, 1, 6.8, 4.8)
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
    path = save_chart(ctx, fig, 'many_starts.png')
    text = (
        f'Map: {desc}, goal {fmt_cell(goal)}.  {k_max} distinct random start cells that can '
        f'reach the goal: `pool = np.argwhere(reachable_depth(free, goal) > 0)`, starts = '
        f'`pool[np.random.default_rng([{cfg.seed}, 101]).choice(len(pool), {k_max}, '
        f'replace=False)]`, the first ones {", ".join(fmt_cell(c) for c in starts[:5])}, ...; '
        'the first k of them answer "k starts".  The database is built once '
        f'({fmt_sec(t_build)} CPU s, '
        f'{db.num_labels} labels) and queried for each start (full query: front, path '
        f'counts, one route per front vector, coverage; {fmt_ms(mean_q)} ms per start on '
        f'average).  NAMOA* (heuristic `{NAMOA_HEURISTIC}`) runs once per start: '
        f'{n_runs} runs measured, {fmt_ms(mean_run)} ms per run on average, of which '
        f'{fmt_ms(t_setup)} ms is its fixed setup (validation, graph, heuristic; measured as a '
        'run from the goal itself), recomputed every run.  Every measured NAMOA* front was '
        f"compared with the database's: {check.checks} comparisons, "
        f'{len(check.problems)} mismatches.\n\n'
        f'**Break-even: k = {k_even if k_even is not None else "not reached"}** (the smallest '
        'k for which build + k queries costs no more than k NAMOA* runs, over the measured '
        f'starts); the mean times give build / (run - query) = {fmt_ratio(k_model)} starts.')
    summary = (('many starts: break-even k (database vs k NAMOA* runs)',
                f'{k_even if k_even is not None else "not reached"} '
                f'(k = {k_max}: {rows[-1][3]} times faster; {rows[-1][4]})'),)
    return Section('many_starts', 'Many starts: one database against k NAMOA* runs', text,
                   (table,), (Figure(path, 'Cumulative CPU time against the number of '
                                     'starts.'),),
                   check.checks, len(check.problems), tuple(check.problems), summary)
