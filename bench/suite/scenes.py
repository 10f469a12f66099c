"""Section ``scenes``: the paper's two scenes, the 117 x 117 terrain and the binary scene."""

from cellmap_planner.database import build_database
from cellmap_planner.io.demo_world import binary_scene, load_demo_world
from cellmap_planner.namoa import namoa_star
import numpy as np

from .common import (chart, Checker, cpu_seconds, Figure, fmt_cell, fmt_count, fmt_ms, front_png,
                     NAMOA_HEURISTIC, routes_png, save_chart, Section, Table)

__all__ = ['section_scenes']


def _front_size_png(ctx, name, db, title):
    """Draw the front size from every free cell (the database's global answer)."""
    from matplotlib.colors import ListedColormap
    free = np.asarray(db.free)
    sizes = np.zeros(free.shape, dtype=np.int64)
    for r, c in np.argwhere(free):
        sizes[r, c] = len(db.labels((r, c)))
    fig, (ax,) = chart(ctx, 1, 7.0, 6.2)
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
    return save_chart(ctx, fig, name), sizes


def _scene(cfg, ctx, check, key, name, free, cost, goal, start, cost_label):
    t_build, db = cpu_seconds(lambda: build_database(free, cost, [goal]))
    t_query, q = cpu_seconds(lambda: db.query(start))
    t_namoa, (front, _) = cpu_seconds(lambda: namoa_star(free, cost, start, [goal],
                                                         heuristic=NAMOA_HEURISTIC))
    check.same(q.front, front, f'database != NAMOA* on {name}, start {fmt_cell(start)}')
    t_iter = None
    if cfg.scene_iterative:
        t_iter, db_it = cpu_seconds(lambda: build_database(free, cost, [goal],
                                                           method='iterative'))
        check.same(db_it.front(start), q.front, f'iterative != label setting on {name}')
        check.equal(db_it.num_labels, db.num_labels, f'labels iterative/label on {name}')
    total = sum(q.counts)
    figs = (
        Figure(routes_png(ctx, f'{key}_routes.png', free, cost, q, [goal], [start],
                          f'{name}: {len(q.front)} vectors, {fmt_count(total)} paths'),
               f'{name}: coverage (blue) and one route per front vector.'),
        Figure(front_png(ctx, f'{key}_front.png', q, ['length', cost_label]),
               f'{name}: the Pareto front (point size: number of optimal paths).'),
        Figure(_front_size_png(ctx, f'{key}_front_sizes.png', db,
                               f'{name}: front size from every cell')[0],
               f'{name}: the database answers every start: front size per cell.'),
    )
    row = (name, f'{free.shape[0]} x {free.shape[1]}', str(int(free.sum())), fmt_cell(goal),
           fmt_cell(start), str(db.num_labels), str(len(q.front)), fmt_count(total),
           str(int(q.coverage.sum())), fmt_ms(t_build), fmt_ms(t_iter), fmt_ms(t_query),
           fmt_ms(t_namoa))
    return row, figs, (len(q.front), total)


def section_scenes(cfg, ctx):
    """Run the paper's two scenes: the 117 x 117 terrain and the binary scene."""
    check = Checker()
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
                f'{out["demo_world"][0]} vectors, {fmt_count(out["demo_world"][1])} paths'),
               ("paper's binary scene: front vectors, optimal paths",
                f'{out["binary_scene"][0]} vectors, {fmt_count(out["binary_scene"][1])} paths'))
    return Section('scenes', "The paper's two scenes", text, (table,), tuple(figs),
                   check.checks, len(check.problems), tuple(check.problems), summary)
