"""Section ``real_maps``: the MovingAI maps of ``config/maps/`` with synthetic terrain."""

import glob
import os

from cellmap_planner.database import build_database
from cellmap_planner.errors import InvalidParameter
from cellmap_planner.io.demo_world import smooth_terrain
from cellmap_planner.io.maps import cell_to_movingai, load_movingai
from cellmap_planner.namoa import namoa_star
import numpy as np

from .common import (Checker, cpu_seconds, Figure, fmt_cell, fmt_count, fmt_ms, fmt_ratio, median,
                     NAMOA_HEURISTIC, routes_png, Section, Table)
from .instances import movingai_dir, pick_pair

__all__ = ['section_real_maps']


def section_real_maps(cfg, ctx):
    """Compare database and NAMOA* on the shipped MovingAI maps with synthetic terrain."""
    check = Checker()
    folder = movingai_dir()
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
            goal, start = pick_pair(rng, free)
            t_build, db = cpu_seconds(lambda: build_database(free, cost, [goal]))
            t_iter, db_it = cpu_seconds(lambda: build_database(free, cost, [goal],
                                                               method='iterative'))
            t_query, q = cpu_seconds(lambda: db.query(start))
            t_namoa, (front, _) = cpu_seconds(lambda: namoa_star(free, cost, start, [goal],
                                                                 heuristic=NAMOA_HEURISTIC))
            where = f'{name} (terrain seed {terrain_seed}), goal {fmt_cell(goal)}, start ' \
                    f'{fmt_cell(start)}'
            check.same(q.front, front, f'database != NAMOA* on {where}')
            check.same(db_it.front(start), front, f'iterative != NAMOA* on {where}')
            check.equal(db_it.num_labels, db.num_labels, f'labels iterative/label on {where}')
            h = free.shape[0]
            rows.append((name, f'{free.shape[1]} x {h}', str(p), fmt_cell(goal),
                         str(cell_to_movingai(*goal, h)), fmt_cell(start),
                         str(cell_to_movingai(*start, h)), str(db.num_labels), str(len(front)),
                         fmt_count(sum(q.counts)), fmt_ms(t_build), fmt_ms(t_iter),
                         fmt_ms(t_query), fmt_ms(t_namoa), fmt_ratio(t_build / t_namoa)))
            if p == 0:
                figs.append(Figure(
                    routes_png(ctx, f'real_{os.path.splitext(name)[0]}.png', free, cost, q,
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
        f'mismatches.  Median build/NAMOA* ratio: {fmt_ratio(median(ratios))}.')
    summary = (('real maps: median time ratio build / NAMOA*',
                f'{fmt_ratio(median(ratios))} ({len(rows)} pairs on {len(files)} maps)'),)
    return Section('real_maps', 'Real maps (MovingAI) with synthetic terrain', text, (table,),
                   tuple(figs), check.checks, len(check.problems), tuple(check.problems),
                   summary)
