"""
Section ``scaling``: N x N all-free smooth terrain up to 500 x 500, each size in a fresh process.

Labels, CPU time, peak memory (max RSS), query time, and the fitted exponent
of build time against labels.  :func:`run_child` starts a fresh Python
that runs :func:`scaling_child` and reads its one JSON line.
"""

import json
import statistics

from cellmap_planner.database import build_database
from cellmap_planner.engine import compiled
from cellmap_planner.namoa import namoa_star
import numpy as np

from .common import (chart, Checker, cpu_seconds, Figure, fit_power, fmt_cell, fmt_ms, fmt_sec,
                     measure, NAMOA_HEURISTIC, run_package_child, save_chart, Section, Table)
from .instances import scaling_instance

__all__ = ['run_child', 'scaling_child', 'section_scaling']


def scaling_child(n, seed, repeat, namoa):
    """Measure one scaling size in this (fresh) process; print one JSON line."""
    import gc
    warm = compiled.warmup()
    inst = scaling_instance(n, seed)
    free, cost, goal, start = inst.free, inst.cost, [inst.goal], inst.start
    gc.collect()
    m = measure(lambda: build_database(free, cost, goal))
    db = m.result
    times = [m.cpu]
    for _ in range(int(repeat) - 1):
        t, again = cpu_seconds(lambda: build_database(free, cost, goal))
        times.append(t)
        del again
    t_query, q = cpu_seconds(lambda: db.query(start))
    second = (start[0], start[1] + 1)
    t_query2, _ = cpu_seconds(lambda: db.query(second))
    out = {'n': n, 'labels': db.num_labels, 'nbytes': db.nbytes, 'build': times,
           'build_wall': m.wall, 'rss_before_kb': m.before_kb, 'rss_after_kb': m.after_kb,
           'hwm_reset': m.reset,
           'query': t_query, 'query2': t_query2, 'front': len(q.front),
           'paths_digits': len(str(sum(q.counts))), 'warmup': warm, 'namoa': None,
           'same': None}
    if namoa:
        t_namoa, (front, _) = cpu_seconds(lambda: namoa_star(free, cost, start, goal,
                                                             heuristic=NAMOA_HEURISTIC))
        out['namoa'] = t_namoa
        out['same'] = bool(np.array_equal(front, q.front))
    print(json.dumps(out), flush=True)


def run_child(n, seed, repeat, namoa):
    """Run :func:`scaling_child` in a fresh Python of this package; return its result dict."""
    r = run_package_child('suite.scaling', 'scaling_child',
                          (int(n), int(seed), int(repeat), bool(namoa)))
    if 'error' in r:
        raise RuntimeError(f'scaling measurement of N={n} failed ({r["error"]}): '
                           f'{r["stderr"]}')
    return r


def section_scaling(cfg, ctx):
    """Measure labels, build time, peak memory and query time on N x N terrain."""
    check = Checker()
    recs = []
    for n in cfg.scaling_sizes:
        r = run_child(n, cfg.seed, cfg.scaling_repeat, n <= cfg.scaling_namoa_max)
        r['build_median'] = statistics.median(r['build'])
        r['rss_mb'] = max(0, r['rss_after_kb'] - r['rss_before_kb']) / 1024.0
        if r['same'] is not None:
            check.checks += 1
            if not r['same']:
                inst = scaling_instance(n, cfg.seed)
                check.problems.append(f'database != NAMOA* on scaling_instance({n}, '
                                      f'{cfg.seed}), start {fmt_cell(inst.start)}')
        recs.append(r)
        ctx.log(f'[scaling] N={n}: {r["labels"]} labels, build {r["build_median"]:.3f} s, '
                f'peak +{r["rss_mb"]:.0f} MB')
    fit = [r for r in recs if r['n'] >= cfg.scaling_fit_min]
    a_time, c_time = fit_power([r['labels'] for r in fit], [r['build_median'] for r in fit])
    a_lab, _ = fit_power([r['n'] for r in fit], [r['labels'] for r in fit])
    rows = tuple((str(r['n']), str(r['labels']), fmt_sec(r['build_median']),
                  f'{r["labels"] / r["build_median"] / 1e6:.1f}',
                  f'{r["rss_mb"]:.0f}', f'{r["nbytes"] / 2 ** 20:.0f}',
                  f'{r["rss_mb"] * 2 ** 20 / r["labels"]:.1f}', fmt_ms(r['query']),
                  fmt_ms(r['query2']), str(r['front']), f'{r["paths_digits"]} digits',
                  fmt_sec(r['namoa']), '-' if r['same'] is None else
                  ('yes' if r['same'] else 'NO')) for r in recs)
    table = Table(('N', 'labels', 'build [CPU s]', 'Mlabels/s', 'peak RSS +MB', 'database MB',
                   'peak B/label', 'first query [ms]', 'next query [ms]', 'front',
                   'optimal paths', 'NAMOA* [CPU s]', 'same front'), rows,
                  f'N x N all-free smooth terrain; build: median of {cfg.scaling_repeat}.')
    fig, (ax, bx, cx) = chart(ctx, 3, 14.0, 4.6)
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
    path = save_chart(ctx, fig, 'scaling.png')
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
        f'{big["n"]}: {big["labels"]} labels in {fmt_sec(big["build_median"])} CPU s, peak memory '
        f'+{big["rss_mb"]:.0f} MB for a database of {big["nbytes"] / 2 ** 20:.0f} MB.')
    summary = (('scaling: fitted exponent of build time against labels',
                f'{a_time:.2f} (N >= {cfg.scaling_fit_min}); labels ~ N^{a_lab:.2f}'),
               (f'scaling: N = {big["n"]}: labels, build, peak memory',
                f'{big["labels"]} labels, {fmt_sec(big["build_median"])} CPU s, '
                f'+{big["rss_mb"]:.0f} MB peak RSS ({big["nbytes"] / 2 ** 20:.0f} MB '
                'database)'))
    return Section('scaling', 'Scaling: all-free terrain up to '
                   f'{max(cfg.scaling_sizes)} x {max(cfg.scaling_sizes)}', text, (table,),
                   (Figure(path, 'Build time against labels with the fitted power law, '
                           'memory and query time against N.'),),
                   check.checks, len(check.problems), tuple(check.problems), summary)
