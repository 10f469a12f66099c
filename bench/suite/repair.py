"""
Section ``repair``: databases repaired after a costmap change against fresh builds.

Instances: the N x N Nav2-like warehouses of ``warehouse_map`` (seed
``cfg.seed``, 0.05 m cells, at ``cfg.repair_sizes``) as the node sees their
Nav2 costmap (``cost_format: nav2_costmap``: lethal and inscribed cells are
obstacles, the inflation values 0..98 the cost; the goal in the loading area
near a corner).  A 0.5 m box appears in an aisle (a random place whose
footprint is open floor at cost 0, not next to the goal), moves to another,
vanishes, and again:
``cfg.repair_events`` events, each costmap the one Nav2 would publish (the box
inflated like every obstacle).  Each size runs in a fresh Python process
(:func:`repair_child`); each event there is measured side by side: the
database repaired from the previous one (``build_database(...,
previous=db)``) and a fresh build of the same inputs, both on one thread, and
the two are compared label by label (``same_labels``).
"""

import json
import statistics
import time

import numpy as np

from .common import Checker, fmt_ratio, fmt_sec, run_package_child, Section, Table

__all__ = ['box_places', 'costmap_events', 'events', 'measure_events', 'open_footprints',
           'planner_view', 'repair_child', 'section_repair']

# Seconds one size may take, all its events together.
_TIMEOUT = 3600


def planner_view(values):
    """Return ``(free, cost)`` the node plans on from Nav2 costmap values (99, 100 blocked)."""
    values = np.asarray(values)
    blocked = values >= 99
    return ~blocked, np.where(blocked, 0, values).astype(np.int64)


def open_footprints(m, side):
    """Return bool (H - side + 1, W - side + 1): where a ``side`` box covers open floor only."""
    open_floor = m.free & (m.cost == 0)
    s = np.zeros((open_floor.shape[0] + 1, open_floor.shape[1] + 1), dtype=np.int64)
    s[1:, 1:] = open_floor.cumsum(0).cumsum(1)
    inside = s[side:, side:] - s[:-side, side:] - s[side:, :-side] + s[:-side, :-side]
    return inside == side * side


def box_places(m, side, count, rng, away=None):
    """
    Return ``count`` random (row, col) whose ``side`` x ``side`` footprint is open floor.

    ``away``: a cell no footprint comes within ``side`` cells of (the goal).
    """
    cells = np.argwhere(open_footprints(m, side))
    if away is not None:
        far = ((cells[:, 0] > away[0] + side) | (cells[:, 0] + 2 * side <= away[0])
               | (cells[:, 1] > away[1] + side) | (cells[:, 1] + 2 * side <= away[1]))
        cells = cells[far]
    return [tuple(int(v) for v in cells[i]) for i in rng.choice(len(cells), count, False)]


def events(count):
    """Return the kinds of ``count`` events: appear, move, vanish, and again."""
    return [('appear', 'move', 'vanish')[i % 3] for i in range(count)]


def costmap_events(m, box, count, rng):
    """
    Yield ``(kind, place, free, cost)``: the planner's view of each event's costmap.

    The first item is the costmap without the box (kind ``None``); then
    ``count`` events (:func:`events`); ``place`` is the box's corner or None.
    """
    from cellmap_planner.io.robot_maps import nav2_costmap_grid
    side = max(1, int(round(box / m.resolution)))
    kinds = events(count)
    places = box_places(m, side, sum(k != 'vanish' for k in kinds), rng, away=m.goal)
    obstacles = ~m.free

    def view(place):
        o = obstacles.copy()
        if place is not None:
            o[place[0]:place[0] + side, place[1]:place[1] + side] = True
        values = nav2_costmap_grid(o, m.resolution).astype(np.int64)
        values[m.goal] = min(int(values[m.goal]), 98)      # the goal stays reachable
        return planner_view(values)

    yield (None, None) + view(None)
    for kind in kinds:
        place = None if kind == 'vanish' else places.pop()
        yield (kind, place) + view(place)


def measure_events(n, seed, count, box=0.5, threads=1, report=None):
    """
    Return ``(head, events)`` of one size measured in this process (see the module).

    ``head`` describes the map and its first build, each event is a dict
    (kind, place, changed cells, the rule's path, labels settled/added/removed,
    cells changed, repair and fresh seconds, ``same``); ``report(item)`` is
    called with the head and each event as they come.
    """
    from cellmap_planner.database import build_database
    from cellmap_planner.io.robot_maps import warehouse_map
    m = warehouse_map((n, n), seed=seed)
    report = report or (lambda item: None)
    served, head, out = None, None, []
    limits = {'max_labels': 2 ** 40, 'threads': threads}
    for kind, place, free, cost in costmap_events(m, box, count,
                                                  np.random.default_rng([seed, 20])):
        if kind is None:
            t0 = time.perf_counter()
            served = build_database(free, cost, [m.goal], **limits)
            head = {'name': m.name, 'goal': list(m.goal), 'first': time.perf_counter() - t0,
                    'labels': served.num_labels, 'nbytes': served.nbytes,
                    'side': max(1, int(round(box / m.resolution)))}
            report(head)
            continue
        t0 = time.perf_counter()
        repaired = build_database(free, cost, [m.goal], previous=served, **limits)
        t_repair = time.perf_counter() - t0
        served = None       # the node keeps the served database and the new one, no more
        t0 = time.perf_counter()
        fresh = build_database(free, cost, [m.goal], **limits)
        t_fresh = time.perf_counter() - t0
        r = repaired.repair
        out.append({
            'kind': kind, 'place': list(place) if place else None, 'changed': r.changed_cells,
            'repaired': r.repaired, 'reason': r.reason, 'settled': r.labels_settled,
            'added': r.labels_added, 'removed': r.labels_removed, 'cells': r.cells_changed,
            'repair': t_repair, 'fresh': t_fresh, 'same': repaired.same_labels(fresh)})
        report(out[-1])
        fresh = None
        served = repaired
    return head, out


def repair_child(n, seed, count, box=0.5, threads=1):
    """Measure one size in this fresh process; print ``{head, events}`` as one JSON line."""
    from cellmap_planner.engine import compiled, repair
    compiled.warmup()
    repair.warmup(layers=(1,))
    head, out = measure_events(n, seed, count, box, threads)
    print(json.dumps({'head': head, 'events': out}), flush=True)


def run_child(n, seed, count, box=0.5, threads=1):
    """Return :func:`repair_child`'s result from a fresh process (or ``{'error': ...}``)."""
    return run_package_child('suite.repair', 'repair_child',
                             (int(n), int(seed), int(count), float(box), int(threads)),
                             timeout=_TIMEOUT)


def section_repair(cfg, ctx):
    """Measure repaired databases against fresh builds on warehouse costmaps."""
    check = Checker()
    rows, summary, failed, text_sizes = [], [], [], []
    for n in cfg.repair_sizes:
        out = run_child(n, cfg.seed, cfg.repair_events)
        if 'error' in out:
            failed.append(f'{n} x {n}: {out["error"]}')
            ctx.log(f'[repair] {n} x {n}: failed ({out["error"][:80]})')
            continue
        head, evs = out['head'], out['events']
        text_sizes.append(f'{n} x {n} ({head["labels"]} labels, first build '
                          f'{head["first"]:.2f} s)')
        for e in evs:
            check.equal(e['same'], True, f'repaired database differs from the fresh build: '
                        f'{n} x {n} seed {cfg.seed}, {e["kind"]} at {e["place"]}')
            path = 'repaired' if e['repaired'] else 'full build: ' + e['reason']
            rows.append((f'{n} x {n}', e['kind'], str(tuple(e['place'])) if e['place'] else '-',
                         str(e['changed']), path, str(e['settled']), str(e['added']),
                         str(e['removed']), str(e['cells']), fmt_sec(e['repair']),
                         fmt_sec(e['fresh']), fmt_ratio(e['repair'] / e['fresh'])))
        for kind in ('appear', 'move', 'vanish', None):
            sel = [e for e in evs if kind is None or e['kind'] == kind]
            if not sel:
                continue
            ratio = statistics.median(e['repair'] / e['fresh'] for e in sel)
            t = statistics.median(e['repair'] for e in sel)
            summary.append((f'repair: {n} x {n} warehouse, {kind or "all"} events '
                            f'({len(sel)}): median repair / fresh one-thread build, median '
                            'repair', f'{ratio:.3f}, {t:.3f} s'))
            ctx.log(f'[repair] {n} x {n} {kind or "all"}: median ratio {ratio:.3f}, '
                    f'median repair {t:.3f} s')
    table = Table(('warehouse', 'event', 'box at', 'changed cells', 'path', 'labels settled',
                   'added', 'removed', 'cells changed', 'repair [s]', 'fresh [s]',
                   'repair / fresh'), tuple(rows),
                  "One thread each; the repair from the previous event's database.")
    text = (
        'The database after a costmap change, repaired from the previous one '
        '(`build_database(..., previous=db)`, `engine/repair.py`) against a fresh build of '
        'the same inputs, side by side in one process per size, both on one thread.  '
        'Instances: Nav2-like warehouses '
        + ', '.join(text_sizes or [f'{n} x {n}' for n in cfg.repair_sizes])
        + f' (seed {cfg.seed}) as the node sees their Nav2 costmap (lethal and inscribed '
        'cells obstacles); a 0.5 m box appears in an aisle, moves, vanishes, and again '
        f'({cfg.repair_events} events a size; `costmap_events` rebuilds them).  "changed '
        'cells": whose obstacle state or cost changed; "labels settled": those the repair '
        'computed again; "cells changed": whose label set changed.  Every repaired '
        f'database was compared with the fresh one: {check.checks} comparisons, '
        f'{len(check.problems)} mismatches.'
        + (f'\n\nFailed: {"; ".join(failed)}.' if failed else ''))
    return Section('repair', 'Repairing a database after a costmap change', text, (table,),
                   (), check.checks, len(check.problems), tuple(check.problems),
                   tuple(summary))
