"""
Section ``answers``: queries against map size, answer delivery, distinct alternatives.

* Queries: each Nav2-like warehouse costmap (``warehouse_map((N, N),
  seed)``, 0.05 m cells) runs in a fresh process (:func:`answers_child`):
  it builds the database on one thread (the yardstick of issue 19's
  targets: a full query within 1 %, a routes-only query within 0.5 % of
  that build), then times, from the map's start cell, the full query
  (front, exact counts, routes, coverage), the routes-only query
  (``query(start, counts=False, coverage=False)``, what ``get_plan`` asks)
  and each one-answer method: CPU medians of ``cfg.answers_repeat`` runs.
  It also reports what the successor hints cost (one byte per label).
* Delivery (ROS): the figures ``bench/bench_node.py delivery --json
  docs/figures/delivery.json`` measured (whole answers on an 800 x 800
  costmap without and with an RViz-like ``pareto_set`` subscriber); this
  section only renders them, and says when and where they were measured
  (the suite itself never starts ROS).
* Alternatives: ``ParetoDatabase.alternatives`` on the demo world (with a
  picture), a warehouse and a smooth terrain, at several corridors; every
  answer is checked against the rules (each route's vector on the front,
  the shortest first, pairwise spatial share at most ``max_share``
  recomputed here, maximal below ``max_routes``).
"""

import json
import os
import time

from cellmap_planner.alternatives import route_share
from cellmap_planner.database import build_database
from cellmap_planner.engine import compiled
from cellmap_planner.io.demo_world import load_demo_world, smooth_terrain
from cellmap_planner.io.robot_maps import warehouse_map
import numpy as np

from .common import (Checker, cpu_median, Figure, fmt_ms, fmt_sec, run_package_child, Section,
                     stamp_png, Table)

__all__ = ['DELIVERY_JSON', 'answers_child', 'section_answers']

#: Where ``bench_node.py delivery --json`` saves its figures, relative to the report folder.
DELIVERY_JSON = os.path.join('figures', 'delivery.json')
_MAX_LABELS = 2 ** 40


def answers_child(n, seed, repeat):
    """Build warehouse ``n`` on one thread and time its queries; print the result as JSON."""
    compiled.warmup()
    m = warehouse_map((n, n), seed=seed)
    t0, c0 = time.perf_counter(), time.process_time()
    db = build_database(m.free, m.cost, [m.goal], threads=1, max_labels=_MAX_LABELS)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    q = db.query(m.start)
    parts = {
        'full': cpu_median(lambda: db.query(m.start), repeat)[0],
        'routes_only': cpu_median(lambda: db.query(m.start, counts=False, coverage=False),
                                  repeat)[0],
        'front': cpu_median(lambda: db.front(m.start), repeat)[0],
        'counts': cpu_median(lambda: db.path_counts(m.start), repeat)[0],
        'coverage': cpu_median(lambda: db.coverage(m.start), repeat)[0],
        'routes': cpu_median(lambda: db.routes(m.start), repeat)[0],
    }
    print(json.dumps({'name': m.name, 'labels': db.num_labels, 'nbytes': db.nbytes,
                      'hint_bytes': int(db.successors.nbytes), 'build': wall, 'build_cpu': cpu,
                      'parts': parts, 'front': len(q.front), 'start': list(m.start),
                      'goal': list(m.goal), 'digits': max(len(str(c)) for c in q.counts)}),
          flush=True)


def _queries(cfg, ctx):
    rows, failed = [], []
    for n in cfg.answers_sizes:
        r = run_package_child('suite.answers', 'answers_child',
                              (int(n), int(cfg.seed), int(cfg.answers_repeat)))
        label = f'warehouse {n} x {n}'
        if 'error' in r:
            failed.append(f'{label}: {r["error"]}')
            ctx.log(f'[answers] {label}: failed ({r["error"][:80]})')
            continue
        p, build = r['parts'], r['build_cpu']
        rows.append((label, str(r['labels']), fmt_sec(build), str(r['front']),
                     fmt_ms(p['full']), f'{p["full"] / build:.2%}', fmt_ms(p['routes_only']),
                     f'{p["routes_only"] / build:.2%}', fmt_ms(p['front']), fmt_ms(p['counts']),
                     fmt_ms(p['coverage']), fmt_ms(p['routes']),
                     f'{r["hint_bytes"] / 2 ** 20:.1f} ({r["hint_bytes"] / r["nbytes"]:.0%})'))
        ctx.log(f'[answers] {label}: build {build:.2f} s, full {p["full"] * 1e3:.1f} ms, '
                f'routes only {p["routes_only"] * 1e3:.2f} ms')
    table = Table(('map', 'labels', 'build, one thread [s CPU]', 'front size',
                   'full query [ms]', 'full / build', 'routes only [ms]', 'routes only / build',
                   'front [ms]', 'counts [ms]', 'coverage [ms]', 'routes [ms]',
                   'hints MB (of the database)'), tuple(rows),
                  "CPU time of one query from the map's start cell against the CPU time of a "
                  'one-thread build of the same database (targets: full <= 1 %, routes only '
                  '<= 0.5 %).')
    return table, failed


def _delivery(ctx):
    path = os.path.join(ctx.out_dir, DELIVERY_JSON)
    try:
        with open(path, encoding='utf-8') as stream:
            doc = json.load(stream)
    except (OSError, ValueError):
        return None, ('No delivery figures: run `bench/bench_node.py delivery --json '
                      f'<report folder>/{DELIVERY_JSON}` (ROS) before the suite.')
    rows = tuple(tuple(str(v) for v in row) for row in doc['rows'])
    table = Table(tuple(doc['headers']), rows, doc.get('caption', ''))
    return table, (f'Measured by `{doc["command"]}` on {doc["machine"]}, {doc["date"]} (load '
                   f'average {doc["load"]}): {doc["instance"]}.')


def _rules(check, db, start, alt, max_routes, max_share, corridor, where):
    """Check an answer of ``alternatives`` against its rules; count the checks."""
    q = db.query(start, counts=False, coverage=False)
    rows = alt.rows.tolist()
    check.equal(rows[:1], [0], f'alternatives do not start with the shortest route on {where}')
    check.equal(rows, sorted(set(rows)), f'alternative rows not ascending on {where}')
    check.same(alt.front, q.front[rows], f'alternatives off the front on {where}')
    for i in range(len(rows)):
        for j in range(i + 1, len(rows)):
            value = route_share(alt.routes[i], alt.routes[j], corridor)
            check.equal(value <= max_share, True, f'alternatives {rows[i]} and {rows[j]} share '
                        f'{value:.3f} > {max_share} on {where}')
    if len(rows) < max_routes:
        free = [r for r in range(len(q.front)) if r not in rows
                and max(route_share(q.routes[r], b, corridor) for b in alt.routes) <= max_share]
        check.equal(free, [], f'alternatives not maximal on {where}')


def _alternatives(cfg, ctx, check):
    world = load_demo_world()
    cases = [('demo world', world.free, world.cost, tuple(world.goal_cell),
              tuple(world.start_cell))]
    if not cfg.quick:
        m = warehouse_map((160, 160), seed=cfg.seed)
        cases.append((f'warehouse 160 x 160 (seed {cfg.seed})', m.free, m.cost, m.goal,
                      m.start))
        cases.append(('90 x 90 smooth terrain (seed 1)', np.ones((90, 90), bool),
                      smooth_terrain((90, 90), seed=1), (45, 87), (45, 2)))
    rows, figure = [], None
    for name, free, cost, goal, start in cases:
        db = build_database(free, cost, [goal])
        for corridor in cfg.answers_corridors:
            t0 = time.process_time()
            alt = db.alternatives(start, cfg.answers_max_routes, 0.5, corridor)
            seconds = time.process_time() - t0
            _rules(check, db, start, alt, cfg.answers_max_routes, 0.5, corridor,
                   f'{name}, start {start}, corridor {corridor}')
            off = alt.shares[~np.eye(len(alt.rows), dtype=bool)]
            rows.append((name, str(corridor), str(alt.front_size), str(len(alt.rows)),
                         ', '.join(f'#{r}' for r in alt.rows.tolist()),
                         ', '.join(f'{v[0]} / {v[1]}' for v in alt.front.tolist()),
                         f'{off.max():.2f}' if len(off) else '-', fmt_ms(seconds)))
            if name == 'demo world' and corridor == 3:
                from cellmap_planner.io.plotting import plot_routes
                q = db.query(start)
                path = plot_routes(
                    ctx.figure('alternatives-demo.png'), free, cost, q.routes,
                    coverage=q.coverage, goals=[goal], start=[start], highlight=alt.rows,
                    frame=(0.0, 0.0, world.grid.resolution),
                    title=f'demo world: {len(alt.rows)} alternatives of {alt.front_size} '
                          'Pareto-optimal routes\n(max_share 0.5, corridor 3 cells)')
                figure = Figure(stamp_png(ctx, path), "The demo world's alternatives (thick) "
                                'among its Pareto-optimal routes (thin), corridor 3 cells, '
                                'max_share 0.5.')
    table = Table(('map', 'corridor [cells]', 'front routes', 'alternatives', 'rows',
                   'f1 / cost', 'largest share', 'time [ms]'), tuple(rows),
                  f'`alternatives(start, max_routes={cfg.answers_max_routes}, max_share=0.5, '
                  "corridor)` from each map's start (f1: the path length, 10 a straight "
                  'step).')
    return table, figure


def section_answers(cfg, ctx):
    """Measure queries against map size; render delivery; choose alternatives."""
    check = Checker()
    queries, failed = _queries(cfg, ctx)
    delivery, delivery_text = _delivery(ctx)
    alternatives, figure = _alternatives(cfg, ctx, check)
    tables = (queries,) + ((delivery,) if delivery is not None else ()) + (alternatives,)
    sizes = ', '.join(f'{n} x {n}' for n in cfg.answers_sizes)
    text = (
        f'Queries on the Nav2-like warehouse costmaps of `cellmap_planner.io.robot_maps` '
        f'(seed {cfg.seed}) at {sizes}, each in a fresh process: a one-thread build, then '
        f"CPU medians of {cfg.answers_repeat} queries from the map's start cell.  Exact "
        "databases store a successor hint per label (one byte: the moves to the label's "
        'successors); routes follow its lowest bit, and the walk of every optimal path '
        '(counts, coverage) searches only the moves it names.\n\n'
        f'Delivery: {delivery_text}\n\n'
        'Alternatives: `ParetoDatabase.alternatives` keeps the shortest route, then the '
        'cheapest, then the route most different from those chosen, as long as one shares at '
        "most `max_share` with each (share: the larger fraction of either route's cells "
        'within `corridor` cells of the other).  Every answer was checked against the rules: '
        f'{check.checks} comparisons, {len(check.problems)} mismatches.'
        + (f'\n\nFailed: {"; ".join(failed)}.' if failed else ''))
    summary = tuple((f'answers: {row[0]}: full query, routes only (of a one-thread build)',
                     f'{row[4]} ms ({row[5]}), {row[6]} ms ({row[7]})')
                    for row in queries.rows)
    return Section('answers', 'Answers: queries against map size, delivery, alternatives', text,
                   tables, (figure,) if figure is not None else (), check.checks,
                   len(check.problems), tuple(check.problems), summary)
