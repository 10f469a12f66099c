"""
Section ``approx``: epsilon-approximate databases against the exact one.

Instances: Nav2-like warehouse costmaps (``warehouse_map``, two objectives)
at ``cfg.approx_sizes``, and three objectives: N x N all free with two
smooth layers (``smooth_terrain((N, N), seed=1)`` and ``seed=2``) and the
117 x 117 demo world with a second layer ``smooth_terrain((117, 117),
seed=1)``.  Every (instance, epsilon) runs in a fresh Python process
(:func:`approx_child`): it compiles the kernels, makes the map, resets the
peak resident size, builds the database (numba, ``epsilon``), times one
full query from the instance's start and writes the start's front.  Where
the exact database was built too, every approximate front from the start
is checked against it: each exact vector within ``(1 + epsilon)`` of a
stored one (exact rationals).
"""

from fractions import Fraction
import json
import os
import time

from cellmap_planner.database import build_database
from cellmap_planner.engine import approx, compiled
from cellmap_planner.io.demo_world import load_demo_world, smooth_terrain
from cellmap_planner.io.robot_maps import warehouse_map
import numpy as np

from .common import (chart, Checker, fmt_ratio, fmt_sec, measure, run_package_child,
                     save_chart, Section, Table)

__all__ = ['approx_child', 'approx_instance', 'least_labels', 'section_approx']

# Limits of the builds: a memory budget rather than the default max_labels.
_MAX_LABELS = 2 ** 40
_MAX_BYTES = 6 * 2 ** 30
# Seconds one (instance, epsilon) may take.
_TIMEOUT = 300


def approx_instance(kind, n, seed):
    """Return ``(name, free, costs, goal, start)`` of one instance (see the module docstring)."""
    if kind == 'warehouse':
        m = warehouse_map((n, n), seed=seed)
        return m.name, m.free, m.cost, m.goal, m.start
    if kind == 'smooth2':
        costs = np.stack([smooth_terrain((n, n), seed=k) for k in (1, 2)])
        return (f'{n} x {n} free, two smooth layers', np.ones((n, n), bool), costs,
                (n // 2, n - 3), (n // 2, 2))
    world = load_demo_world()
    costs = np.stack([world.cost, smooth_terrain(world.free.shape, seed=1) * world.free])
    return ('demo world 117 x 117, two layers', world.free, costs, tuple(world.goal_cell),
            tuple(world.start_cell))


def least_labels(offsets, columns, epsilon):
    """
    Return the fewest vectors any two-objective database meeting (G) for ``epsilon`` holds.

    (G) asks each cell for a set of real-path vectors covering its exact front
    ``v_1 .. v_m`` (f1 ascending, f2 descending): some ``u <= (1 + epsilon)
    v_k``.  Replacing ``u`` by an exact vector that weakly dominates it keeps
    the cover, so a least cover can be taken from the front itself, and the
    vectors one front vector covers are consecutive: the least cover is that
    of intervals, found greedily (from the first uncovered ``v_i``, take the
    last ``v_j`` with ``f1_j <= (1 + e) f1_i``; it covers up to the last
    ``v_q`` with ``(1 + e) f2_q >= f2_j``).  The sum over the cells of the exact
    database ``(offsets, columns)`` is a lower bound for every approximate
    build; ``e`` is ``epsilon`` rounded up to a multiple of 2**-30 (so the
    bound stays valid), the arithmetic exact in int64.
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    f1 = np.asarray(columns[0], dtype=np.int64)
    f2 = np.asarray(columns[1], dtype=np.int64)
    if len(f1) == 0:
        return 0
    den = 1 << 30
    num = int(np.ceil(float(epsilon) * den))
    sizes = np.diff(offsets)
    cell = np.repeat(np.arange(len(sizes), dtype=np.int64), sizes)
    k1 = int(f1.max()) * (den + num) // den + 2
    k2 = int(f2.max()) + 1
    key1 = cell * k1 + f1
    j = np.searchsorted(key1, cell * k1 + f1 * (den + num) // den, side='right') - 1
    need = -(-(f2[j] * den) // (den + num))     # f2_q >= ceil(f2_j / (1 + e))
    key2 = cell * k2 - f2
    nxt = np.searchsorted(key2, cell * k2 - need, side='right')
    cur = offsets[:-1][sizes > 0]
    end = offsets[1:][sizes > 0]
    total = 0
    while len(cur):
        total += len(cur)
        cur = nxt[cur]
        keep = cur < end
        cur, end = cur[keep], end[keep]
    return int(total)


def approx_child(kind, n, seed, epsilon, front_path=None, cover_epsilons=()):
    """
    Measure one (instance, epsilon) (see the module docstring); print the result as JSON.

    An exact two-objective build also gives :func:`least_labels` for each of
    ``cover_epsilons``.
    """
    compiled.warmup()
    approx.warmup()
    name, free, costs, goal, start = approx_instance(kind, n, seed)
    m = measure(lambda: build_database(free, costs, [goal], max_labels=_MAX_LABELS,
                                       max_bytes=_MAX_BYTES, epsilon=epsilon, threads=1))
    db = m.result
    db.query(start)
    t0 = time.perf_counter()
    q = db.query(start)
    query = time.perf_counter() - t0
    if front_path is not None:
        np.save(front_path, q.front)
    kind = 'exact' if db.exact else (
        'exact labels' if db.moves is None else 'stream' if db.num_objectives == 2 else 'apex')
    out = {'name': name, 'kind': kind, 'free': int(free.sum()), 'labels': db.num_labels,
           'support': db.num_support, 'nbytes': db.nbytes, 'build': m.wall, 'cpu': m.cpu,
           'peak_kb': m.peak_kb, 'query': query, 'front': len(q.front), 'start': list(start)}
    if epsilon == 0 and db.num_objectives == 2:
        out['least'] = {repr(float(e)): least_labels(db.offsets, db.columns, e)
                        for e in cover_epsilons}
    print(json.dumps(out), flush=True)


def _run_child(kind, n, seed, epsilon, front_path, cover_epsilons=()):
    return run_package_child('suite.approx', 'approx_child',
                             (kind, int(n), int(seed), float(epsilon), front_path,
                              tuple(float(e) for e in cover_epsilons)), timeout=_TIMEOUT)


def _covers(exact, front, epsilon):
    """Return True when every exact vector is within (1 + epsilon) of a vector of ``front``."""
    if len(exact) == 0:
        return len(front) == 0
    # A sufficient test in int64 (num / den <= epsilon), the exact one where it fails.
    den = 1 << 30
    num = int(Fraction(epsilon) * den)
    exact, front = exact.astype(np.int64), front.astype(np.int64)
    covered = np.zeros(len(exact), dtype=bool)
    for lo in range(0, len(exact), 256):
        part = exact[lo:lo + 256]
        covered[lo:lo + 256] = (front[None, :, :] * den <= part[:, None, :] * (den + num)).all(
            axis=2).any(axis=1)
    bound = 1 + Fraction(epsilon)
    rows = front.tolist()
    return all(any(all(int(u) <= bound * int(x) for u, x in zip(row, v)) for row in rows)
               for v in exact[~covered].tolist())


def section_approx(cfg, ctx):
    """Measure approximate databases against the exact one (labels, time, memory, fronts)."""
    check = Checker()
    jobs = [('warehouse', n) for n in cfg.approx_sizes]
    jobs += [('smooth2', cfg.approx_smooth), ('demo2', 117)] if cfg.approx_smooth else []
    rows, failed, summary = [], [], []
    fronts = {}
    for kind, n in jobs:
        exact = None
        for eps in (float(e) for e in cfg.approx_epsilons):
            # Beyond the exact build's size the smallest epsilons are about as large.
            if kind == 'warehouse' and n > cfg.approx_exact_max and eps < 0.01:
                continue
            path = ctx.figure(f'approx-front-{kind}-{n}-{eps:g}.npy')
            r = _run_child(kind, n, cfg.seed, eps, path,
                           [float(e) for e in cfg.approx_epsilons if e > 0])
            label = f'{kind} {n} x {n}' if kind == 'warehouse' else kind
            if 'error' in r:
                failed.append(f'{label} epsilon {eps:g}: {r["error"]}')
                rows.append((label, f'{eps:g}') + ('-',) * 12)
                ctx.log(f'[approx] {label} epsilon {eps:g}: failed ({r["error"][:80]})')
                continue
            front = np.load(path)
            os.unlink(path)
            fronts[(kind, n, eps)] = front
            if eps == 0:
                exact = r
            elif (kind, n, 0.0) in fronts:
                check.equal(_covers(fronts[(kind, n, 0.0)], front, eps), True,
                            f'approximate front not within (1 + {eps:g}) of the exact one on '
                            f'approx_instance({kind!r}, {n}, {cfg.seed}) from {r["start"]}')
            ratio_l = r['labels'] / exact['labels'] if exact and eps else None
            least = (exact or {}).get('least', {}).get(repr(eps)) if eps else None
            ratio_least = least / exact['labels'] if least is not None else None
            # CPU seconds: one thread, so they match the wall time on a quiet machine and
            # vary less than it on a loaded one.
            ratio_t = r['cpu'] / exact['cpu'] if exact and eps else None
            rows.append((r['name'], f'{eps:g}', r['kind'], str(r['labels']), str(r['support']),
                         fmt_ratio(ratio_l), fmt_ratio(ratio_least), fmt_sec(r['build']),
                         fmt_sec(r['cpu']),
                         fmt_ratio(ratio_t), f'{r["peak_kb"] / 1024:.0f}',
                         f'{r["nbytes"] / 2 ** 20:.0f}', f'{r["query"] * 1e3:.3g}',
                         str(r['front'])))
            ctx.log(f'[approx] {label} epsilon {eps:g}: {r["labels"]} labels, build '
                    f'{r["build"]:.2f} s, peak +{r["peak_kb"] / 1024:.0f} MB')
            summary.append((f'approx: {label}, epsilon {eps:g}: labels, build, peak RSS, query',
                            f'{r["labels"]} labels, {r["build"]:.2f} s, '
                            f'+{r["peak_kb"] / 1024:.0f} MB, {r["query"] * 1e3:.3g} ms'))
    table = Table(('instance', 'epsilon', 'build', 'labels', 'support', 'labels / exact',
                   'least possible / exact', 'build [s]',
                   'build CPU [s]', 'build CPU / exact', 'peak RSS +MB', 'database MB',
                   'query [ms]', 'front size'), tuple(rows),
                  'One thread, numba; the query: front, routes and coverage from the start.')
    figures = []
    pick = [k for k in fronts if k[2] == 0 and k[0] == 'warehouse']
    if pick:
        kind, n, _ = max(pick, key=lambda k: k[1])
        figures.append(_front_figure(ctx, fronts, kind, n, cfg.approx_epsilons))
    text = (
        'Approximate databases (`build_database(..., epsilon=e)`) against the exact one: for '
        'every free cell and every exact Pareto vector v the database holds a real route with '
        'a vector u <= (1 + e) v.  Instances (seed '
        f'{cfg.seed}, `approx_instance(kind, n, seed)` rebuilds any row): Nav2-like warehouse '
        f'costmaps {", ".join(f"{n} x {n}" for n in cfg.approx_sizes)} (two objectives; the '
        f'exact build, and epsilon below 0.01, up to {cfg.approx_exact_max} a side)'
        + (f', {cfg.approx_smooth} x {cfg.approx_smooth} all free with two smooth layers and '
           'the demo world with a second smooth layer (three objectives)'
           if cfg.approx_smooth else '')
        + '.  Each row is a fresh process (the ratio of build times is that of CPU seconds, '
        'one thread each: on a loaded machine they vary less than the wall time); the peak '
        'is the resident size reached during the '
        'build (`VmHWM` reset just before) minus the size before it.  "labels" are the '
        'visible vectors (what `labels(cell)` and the fronts answer), "support" the extra '
        'stored vectors on their routes.  "build": the stream build (two objectives), the '
        'apex build (three), or the exact labels where epsilon is below '
        f'`approx.MIN_EPSILON` ({_min_epsilons()}), where an approximate build would cost more '
        'than the exact one.  "least possible / exact" (two objectives) is '
        'the fewest labels any database meeting the guarantee can hold, over the exact '
        'labels: per cell the least cover of the exact front (`least_labels`, a lower bound '
        'for every algorithm).  Every approximate front from the start was checked '
        f'against the exact one: {check.checks} comparisons, {len(check.problems)} mismatches '
        '(the per-cell guarantee is checked by the unit tests).'
        + (f'\n\nFailed: {"; ".join(failed)}.' if failed else ''))
    return Section('approx', 'Approximate databases (epsilon)', text, (table,),
                   tuple(figures), check.checks, len(check.problems), tuple(check.problems),
                   tuple(summary))


def _min_epsilons():
    return ', '.join(f'{e:g} with {"two" if k == 2 else "three or more"} objectives'
                     for k, e in sorted(approx.MIN_EPSILON.items()))


def _front_figure(ctx, fronts, kind, n, epsilons):
    """Draw the exact front from the start with the approximate ones over it."""
    from .common import Figure
    fig, (ax,) = chart(ctx)
    exact = fronts[(kind, n, 0.0)]
    metres = 0.05 / 10     # f1 of a straight step is 10, a cell 0.05 m
    ax.step(exact[:, 0] * metres, exact[:, 1], where='post', color='#999999', lw=2.5,
            label=f'exact ({len(exact)} vectors)')
    ax.plot(exact[:, 0] * metres, exact[:, 1], '.', color='#999999')
    colours = ('#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd')
    for colour, eps in zip(colours, [float(e) for e in epsilons if e > 0]):
        front = fronts.get((kind, n, eps))
        if front is None:
            continue
        ax.plot(front[:, 0] * metres, front[:, 1], 'o', ms=4, mfc='none', color=colour,
                label=f'epsilon {eps:g} ({len(front)} vectors)')
    ax.set_xlabel('length [m] (0.05 m cells)')
    ax.set_ylabel('inflation cost (sum)')
    ax.set_title(f'Front from the start, warehouse {n} x {n}')
    ax.legend(fontsize=8)
    path = save_chart(ctx, fig, f'approx-front-{kind}-{n}.png')
    return Figure(path, f'Exact front (grey) and approximate fronts from the start of the '
                        f'{n} x {n} warehouse.')
