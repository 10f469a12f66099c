"""
Section ``robot_maps``: Nav2-like warehouse and office costmaps and the MovingAI maps, inflated.

Every instance runs in a fresh Python process (:func:`robot_child`), so that
its peak memory belongs to it: it compiles the kernels, makes the map,
resets the peak resident size, builds the database (label setting, the
default kernel and threads), and times the query parts from the map's start
cell.  On maps up to ``cfg.robot_check_max`` cells a side the front is
checked against NAMOA* and the path counts against the numpy query engine
(the same database read back with ``kernel='numpy'``).
"""

import glob
import json
import os
import tempfile
import time

from cellmap_planner.database import build_database, ParetoDatabase
from cellmap_planner.engine import compiled
from cellmap_planner.io.maps import load_movingai
from cellmap_planner.io.robot_maps import inflation_cost, office_map, warehouse_map
from cellmap_planner.namoa import namoa_star
import numpy as np

from .common import (Checker, fmt_cell, fmt_ms, fmt_sec, measure, NAMOA_HEURISTIC,
                     run_package_child, Section, Table)
from .instances import movingai_dir, pick_pair

__all__ = ['robot_child', 'robot_instance', 'section_robot_maps']


def robot_instance(kind, n, seed):
    """
    Return ``(name, free, cost, goal, start)`` of a robot-map instance.

    ``kind`` is ``'warehouse'`` or ``'office'`` (an n x n map of that
    generator, ``seed``) or the file name of a MovingAI map of
    ``config/maps/`` (its obstacles inflated with Nav2's rule at 0.05 m per
    cell, a goal and a far start picked with ``seed``).
    """
    if kind in ('warehouse', 'office'):
        m = (warehouse_map if kind == 'warehouse' else office_map)((n, n), seed=seed)
        return m.name, m.free, m.cost, m.goal, m.start
    free = load_movingai(os.path.join(movingai_dir(), kind)).free()
    cost = inflation_cost(~free)
    goal, start = pick_pair(np.random.default_rng([seed, 12]), free)
    return f'{kind} inflated', free, cost, goal, start


# Limits of the section's builds: above the library's default max_labels (100 M, which
# refuses the 2000 x 2000 maps), a memory budget instead.
_MAX_LABELS = 2 ** 40
_MAX_BYTES = 6 * 2 ** 30


def robot_child(kind, n, seed, check):
    """Measure one instance (see the module docstring) and print the result as JSON."""
    compiled.warmup()
    name, free, cost, goal, start = robot_instance(kind, n, seed)
    m = measure(lambda: build_database(free, cost, [goal], max_labels=_MAX_LABELS,
                                       max_bytes=_MAX_BYTES))
    db = m.result
    parts = {}
    db.query(start)      # the graph the queries share is set up once
    for part in ('front', 'path_counts', 'routes', 'coverage', 'query'):
        t0 = time.perf_counter()
        result = getattr(db, part)(start)
        parts[part] = time.perf_counter() - t0
        if part == 'query':
            q = result
    out = {'name': name, 'shape': list(free.shape), 'free': int(free.sum()),
           'labels': db.num_labels, 'nbytes': db.nbytes, 'build': m.wall,
           'peak_kb': m.peak_kb, 'reset': m.reset, 'parts': parts, 'front': len(q.front),
           'digits': max([len(str(c)) for c in q.counts] or [0]), 'goal': list(goal),
           'start': list(start), 'namoa_same': None, 'counts_same': None}
    if check:
        front, _ = namoa_star(free, cost, start, [goal], heuristic=NAMOA_HEURISTIC)
        out['namoa_same'] = bool(np.array_equal(front, q.front))
        with tempfile.TemporaryDirectory() as folder:
            path = os.path.join(folder, 'db.npz')
            db.save(path)
            other = ParetoDatabase.load(path, kernel='numpy')
            out['counts_same'] = [int(c) for c in other.path_counts(start)] == list(q.counts)
    print(json.dumps(out), flush=True)


def _run_child(kind, n, seed, check):
    return run_package_child('suite.robot_maps', 'robot_child',
                             (kind, int(n), int(seed), bool(check)))


def section_robot_maps(cfg, ctx):
    """Measure build and query on Nav2-like costmaps (warehouse, office, MovingAI inflated)."""
    check = Checker()
    jobs = [(kind, n) for n in cfg.robot_sizes for kind in ('warehouse', 'office')]
    maps = sorted(glob.glob(os.path.join(movingai_dir(), '*.map')))
    jobs += [(os.path.basename(p), 0) for p in maps]
    rows, failed = [], []
    for kind, n in jobs:
        small = n <= cfg.robot_check_max
        r = _run_child(kind, n, cfg.seed, small)
        label = f'{kind} {n} x {n}' if n else kind
        if 'error' in r:
            failed.append(f'{label}: {r["error"]}')
            rows.append((label,) + ('-',) * 13 + (r['error'][:60],))
            ctx.log(f'[robot_maps] {label}: failed ({r["error"][:80]})')
            continue
        where = f'robot_instance({kind!r}, {n}, {cfg.seed}), start {fmt_cell(r["start"])}'
        if r['namoa_same'] is not None:
            check.equal(r['namoa_same'], True, f'database front != NAMOA* on {where}')
            check.equal(r['counts_same'], True, f'numba counts != numpy counts on {where}')
        p = r['parts']
        rows.append((label, str(r['labels']), f'{r["labels"] / max(r["free"], 1):.1f}',
                     fmt_sec(r['build']), f'{r["peak_kb"] / 1024:.0f}',
                     f'{r["nbytes"] / 2 ** 20:.0f}', fmt_ms(p['front']),
                     fmt_ms(p['path_counts']), fmt_ms(p['routes']), fmt_ms(p['coverage']),
                     fmt_ms(p['query']), str(r['front']), str(r['digits']),
                     '-' if r['namoa_same'] is None else
                     ('yes' if r['namoa_same'] and r['counts_same'] else 'NO'), ''))
        ctx.log(f'[robot_maps] {label}: {r["labels"]} labels, build {r["build"]:.2f} s, '
                f'peak +{r["peak_kb"] / 1024:.0f} MB')
    table = Table(('map', 'labels', 'labels / free cell', 'build [s]', 'peak RSS +MB',
                   'database MB', 'front [ms]', 'counts [ms]', 'routes [ms]', 'coverage [ms]',
                   'full query [ms]', 'front size', 'count digits', 'exact (NAMOA*, numpy)',
                   'note'), tuple(rows),
                  'Wall-clock build (default threads) and query parts from the start cell.')
    text = (
        'Nav2-like costmaps at 0.05 m per cell: `warehouse_map` and `office_map` of '
        f'`cellmap_planner.io.robot_maps` (seed {cfg.seed}) at '
        f'{", ".join(f"{n} x {n}" for n in cfg.robot_sizes)}, and the MovingAI maps of '
        '`config/maps/` with their obstacles inflated by `inflation_cost` (a goal and a far '
        f'start picked with seed {cfg.seed}; `robot_instance(kind, n, seed)` rebuilds any '
        'row).  Each map runs in a fresh process; the peak is the resident size reached '
        'during the build (`VmHWM` reset just before it) minus the size before it.  Times are '
        'wall-clock, the build on every core the process may use.  Maps of at most '
        f'{cfg.robot_check_max} cells a side are cross-checked: the front against NAMOA*, the '
        f'path counts against the numpy query engine: {check.checks} comparisons, '
        f'{len(check.problems)} mismatches.  The builds run with `max_bytes` = '
        f'{_MAX_BYTES / 2 ** 30:.0f} GB instead of the default `max_labels` (100 M labels, '
        'which the 2000 x 2000 maps pass).'
        + (f'\n\nFailed: {"; ".join(failed)}.' if failed else ''))
    summary = tuple((f'robot_maps: {row[0]}: labels, build, peak RSS',
                     f'{row[1]} labels, {row[3]} s, +{row[4]} MB') for row in rows
                    if row[1] != '-' and 'x' in row[0])
    return Section('robot_maps', 'Robot maps: Nav2-like costmaps', text, (table,), (),
                   check.checks, len(check.problems), tuple(check.problems), summary)
