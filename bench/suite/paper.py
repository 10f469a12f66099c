"""
Section ``paper``: the paper's check on random maps, and the cost of a database against NAMOA*.

Random complex maps of growing size (:func:`.instances.paper_instance`):
the fronts of the database (label setting, both kernels), of the paper's
iterative update and of NAMOA* are compared on every map; CPU time of one
database build against one NAMOA* query.
"""

from cellmap_planner.database import build_database
from cellmap_planner.namoa import namoa_star
import numpy as np

from .common import (chart, Checker, cpu_median, cpu_seconds, Figure, fmt_cell, fmt_count, fmt_ms,
                     fmt_ratio, median, NAMOA_HEURISTIC, save_chart, Section, Table)
from .instances import paper_instance

__all__ = ['section_paper']


def section_paper(cfg, ctx):
    """
    Check the paper's claim on random maps: identical fronts, and the database's cost.

    On every map the database's front from the start (label setting with
    the numba and the numpy kernel, and the iterative update on the maps
    with N <= ``cfg.paper_iterative_max``) must equal NAMOA*'s, and the
    databases must hold the same number of labels.
    """
    check = Checker()
    recs = []
    for i in range(cfg.paper_maps):
        inst = paper_instance(i, cfg.seed, cfg.paper_sizes, cfg.paper_maps)
        free, cost, goal, start = inst.free, inst.cost, [inst.goal], inst.start
        t_build, db = cpu_seconds(lambda: build_database(free, cost, goal))
        t_numpy, db_np = cpu_seconds(lambda: build_database(free, cost, goal, kernel='numpy'))
        t_query, q = cpu_seconds(lambda: db.query(start))
        t_namoa, (front, _) = cpu_seconds(lambda: namoa_star(free, cost, start, goal,
                                                             heuristic=NAMOA_HEURISTIC))
        # NAMOA*'s fixed part (validation, graph, heuristic): a run from the goal itself.
        t_setup, _ = cpu_median(lambda: namoa_star(free, cost, goal[0], goal,
                                                   heuristic=NAMOA_HEURISTIC), 3)
        where = (f'paper_instance({i}, seed={cfg.seed}, sizes={tuple(cfg.paper_sizes)}, '
                 f'count={cfg.paper_maps}), goal {fmt_cell(inst.goal)}, start '
                 f'{fmt_cell(start)}')
        check.same(q.front, front, f'database != NAMOA* on {where}')
        check.same(db_np.front(start), q.front, f'numpy kernel != numba kernel on {where}')
        check.equal(db_np.num_labels, db.num_labels, f'labels numpy/numba on {where}')
        t_iter = None
        if inst.info['size'] <= cfg.paper_iterative_max:
            t_iter, db_it = cpu_seconds(lambda: build_database(free, cost, goal,
                                                               method='iterative'))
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
                     str(int(median([r['labels'] for r in pick]))),
                     fmt_ms(median([r['build'] for r in pick])),
                     fmt_ms(median([r['numpy'] for r in pick])),
                     fmt_ms(median([r['iterative'] for r in pick])) + (
                         f' ({len(its)} maps)' if 0 < len(its) < len(sel) else ''),
                     fmt_ms(median([r['namoa'] for r in pick])),
                     fmt_ms(median([r['setup'] for r in pick])),
                     fmt_ms(median([r['query'] for r in pick])),
                     fmt_ratio(median([ratio[k] for k in sel])),
                     fmt_ratio(median([ratio_np[k] for k in sel])),
                     fmt_ratio(median([ratio_it[k] for k in sel]))))
    n_iter = sum(r['iterative'] is not None for r in recs)
    bins.append(('all', str(len(recs)), str(int(median([r['labels'] for r in recs]))),
                 fmt_ms(median([r['build'] for r in recs])),
                 fmt_ms(median([r['numpy'] for r in recs])),
                 fmt_ms(median([r['iterative'] for r in recs])) + f' ({n_iter} maps)',
                 fmt_ms(median([r['namoa'] for r in recs])),
                 fmt_ms(median([r['setup'] for r in recs])),
                 fmt_ms(median([r['query'] for r in recs])),
                 fmt_ratio(median(ratio)), fmt_ratio(median(ratio_np)),
                 fmt_ratio(median(ratio_it))))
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
               fmt_cell(r['goal']), fmt_cell(r['start']), str(r['labels']), str(r['front']),
               fmt_count(r['paths']), fmt_ms(r['build']), fmt_ms(r['numpy']),
               fmt_ms(r['iterative']), fmt_ms(r['namoa']), fmt_ratio(ratio[k]))
              for k, r in enumerate(recs)),
        f'Every map (cells are (row, col); rebuild map i with '
        f'`paper_instance(i, seed={cfg.seed}, sizes={tuple(cfg.paper_sizes)}, '
        f'count={cfg.paper_maps})`).', collapsed=True)

    fig, (ax, bx) = chart(ctx, 2, 11.0, 4.8)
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
    ax.set_xlabel(f'one NAMOA* query [CPU s] (heuristic {NAMOA_HEURISTIC!r})')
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
    scatter = save_chart(ctx, fig, 'paper_check.png')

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
        + f'NAMOA* (`namoa_star`, heuristic `{NAMOA_HEURISTIC}`: exact single-objective '
        'distances, one Dijkstra per objective, part of its time; NAMOA*dr dominance test for '
        "two objectives).  Each front from the start is compared exactly with NAMOA*'s, and "
        f"the databases' label counts with each other: **{check.checks} comparisons, {mism} "
        'mismatches**.\n\n'
        'Times are CPU seconds of one run.  The ratio is build / NAMOA*: below 1 the whole '
        "database (every cell's Pareto set) costs less than one NAMOA* query.  NAMOA*'s "
        'setup (validation, its graph as Python lists, the heuristic; measured as a run from '
        'the goal itself, median of 3) is part of every NAMOA* time and is also shown apart: '
        'median '
        f'{fmt_ms(median([r["setup"] for r in recs]))} ms of '
        f'{fmt_ms(median([r["namoa"] for r in recs]))} ms.  The two '
        'implementations are not equally optimised: the build runs in compiled (numba) or '
        'vectorised (numpy) kernels, NAMOA* in plain Python, so the ratio measures these '
        'implementations, not the algorithms alone.')
    summary = (('paper check: maps, comparisons, mismatches',
                f'{len(recs)} maps, {check.checks} comparisons, {mism} mismatches'),
               ('median time ratio database build / one NAMOA* query (numba kernel)',
                f'{fmt_ratio(median(ratio))} (numpy kernel: {fmt_ratio(median(ratio_np))}; '
                f"the paper's iterative update: {fmt_ratio(median(ratio_it))}, {n_iter} maps)"))
    return Section('paper', 'Paper check: identical fronts, database vs one NAMOA* query',
                   text, (summary_table, per_map),
                   (Figure(scatter, 'Database build against one NAMOA* query, every map '
                           '(left); their ratio against the map size (right).'),),
                   check.checks, mism, tuple(check.problems), summary)
