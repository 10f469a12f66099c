"""
The memory model of a build: ``max_bytes`` bounds its peak, working memory included.

Every build counts what it allocates (:class:`~cellmap_planner.engine.common.Watch`):
the counted peak of a build (``ParetoDatabase.build_bytes``) builds it again and
one byte less is refused, for every build (both kernels, two and three
objectives, exact and approximate, the iterative method).  A fresh process
checks the real resident size against the budget on a large map: a refused
build stays within ``1.25 * max_bytes`` and some MB of slack, refuses early
and gives its memory back; a build that fits stays within it too.  Nothing
here is timed.
"""

from functools import partial
import json
import os
import re
import subprocess
import sys
import textwrap
from types import SimpleNamespace

from cellmap_planner import build_database, memory
from cellmap_planner.engine import approx, common, compiled
from cellmap_planner.engine.common import (EARLY_FACTOR, LabelEstimate, ProbeStopped, reachable,
                                           Watch)
from cellmap_planner.errors import DatabaseTooLarge
from cellmap_planner.graph import GridGraph
from cellmap_planner.grid import validate_problem
from cellmap_planner.io.demo_world import smooth_terrain
from cellmap_planner.io.robot_maps import office_map, warehouse_map
import numpy as np
import pytest
import reference

needs_numba = pytest.mark.skipif(not compiled.AVAILABLE, reason='numba not available')
NUMBA = pytest.param('numba', marks=needs_numba)

#: (kernel, method, epsilon, cost layers) of every build.
BUILDS = [pytest.param(kernel, 'label_setting', epsilon, layers,
                       marks=[needs_numba] if kernel == 'numba' else [])
          for kernel in ('numba', 'numpy') for epsilon in (0.0, 0.05) for layers in (1, 2)]
BUILDS.append(('numpy', 'iterative', 0.0, 1))


def problem(layers, n=36, seed=4):
    rng = np.random.default_rng(seed)
    free = rng.random((n, n)) > 0.15
    free[n // 2, :] = True
    cost = np.stack([reference.smooth_terrain(rng, n, n) for _ in range(layers)])
    return free, cost, [(n // 2, n - 3)]


@pytest.mark.parametrize('kernel, method, epsilon, layers', BUILDS)
def test_the_counted_peak_builds_and_a_smaller_budget_holds(kernel, method, epsilon, layers):
    free, cost, goals = problem(layers)
    kw = {'kernel': kernel, 'method': method, 'epsilon': epsilon}
    db = build_database(free, cost, goals, **kw)
    assert db.build_bytes > db.nbytes
    same = build_database(free, cost, goals, max_bytes=db.build_bytes, **kw)
    assert same.same_labels(db) and same.build_bytes <= db.build_bytes
    # One byte less: refused, or built within it (a buffer grown less than it would be
    # without a budget, which moves the peak).
    for budget in (db.build_bytes - 1, db.build_bytes * 9 // 10):
        try:
            tight = build_database(free, cost, goals, max_bytes=budget, **kw)
        except DatabaseTooLarge as exc:
            assert exc.max_bytes == budget and exc.estimated_bytes > budget
            assert 'at its peak' in str(exc)
        else:
            assert tight.same_labels(db) and tight.build_bytes <= budget
    with pytest.raises(DatabaseTooLarge, match='at its peak'):
        build_database(free, cost, goals, max_bytes=db.build_bytes // 2, **kw)


def against_the_estimate(n=120):
    """
    Return ``(free, cost, goal)`` of a map made against the early estimate.

    A rough room around the goal, its only door on a clean corridor to the
    goal, and a clean hall behind the door: the room's cells, reached first,
    hold large fronts, the many cells of the hall one label each.
    """
    yy, xx = np.mgrid[0:n, 0:n]
    free = np.ones((n, n), dtype=bool)
    free[:, n // 3] = False
    free[n // 2, n // 3] = True
    cost = np.where(xx < n // 3, smooth_terrain((n, n), seed=3), 0)
    cost[n // 2, :] = 0
    return free, cost, (n // 2, 2)


@pytest.mark.parametrize('make', [
    lambda: warehouse_map((150, 150), seed=1), lambda: office_map((150, 150), seed=3),
    against_the_estimate])
@pytest.mark.parametrize('kernel', [NUMBA, 'numpy'])
def test_the_early_estimate_never_refuses_a_build_that_fits(make, kernel, monkeypatch):
    m = make()
    if isinstance(m, tuple):
        m = SimpleNamespace(free=m[0], cost=m[1], goal=m[2])
    db = build_database(m.free, m.cost, [m.goal], kernel=kernel)
    estimate = LabelEstimate(GridGraph(db._problem), reachable)
    # The estimate after every slice of a build: below the final count times EARLY_FACTOR.
    seen = []
    real_check = Watch.check

    def check(watch, labels):
        if watch.reached is not None and labels:
            guess = estimate.labels(labels, watch.reached, lambda n: False)
            if guess is not None:
                seen.append(guess)
        real_check(watch, labels)

    monkeypatch.setattr(Watch, 'check', check)
    same = build_database(m.free, m.cost, [m.goal], kernel=kernel, max_bytes=db.build_bytes)
    assert same.same_labels(db)
    assert seen and max(seen) < EARLY_FACTOR * db.num_labels, max(seen) / db.num_labels


def test_a_refusal_names_an_epsilon_whose_build_fits_the_same_budget():
    # Many labels per cell: the exact build needs twice what an approximate one does.
    free = np.ones((150, 150), dtype=bool)
    cost = smooth_terrain((150, 150), seed=2)
    goals = [(75, 147)]
    approx_db = build_database(free, cost, goals, epsilon=0.05)
    exact = build_database(free, cost, goals)
    budget = approx_db.build_bytes
    assert budget < exact.build_bytes
    with pytest.raises(DatabaseTooLarge, match=r'fits: epsilon=0\.0[15] \(checked') as info:
        build_database(free, cost, goals, max_bytes=budget)
    assert 'build peak of' in str(info.value)
    # Nothing fits: the message says what the cheapest one would take.
    with pytest.raises(DatabaseTooLarge, match=r'epsilon=0\.2 would take about'):
        build_database(free, cost, goals, max_bytes=budget // 3)


def _hint(m, budget, kernel):
    """Return ``(epsilon, 'fits' or 'may fit')`` of a refused exact build's hint, or None."""
    with pytest.raises(DatabaseTooLarge) as info:
        build_database(m.free, m.cost, [m.goal], kernel=kernel, max_bytes=budget)
    found = re.search(r'(fits|may fit): epsilon=([0-9.]+) \((checked|not built)', str(info.value))
    if found is None:
        return None
    assert (found[1] == 'fits') == (found[3] == 'checked')
    return float(found[2]), found[1]


def open_terrain(n, seed):
    return SimpleNamespace(free=np.ones((n, n), dtype=bool),
                           cost=smooth_terrain((n, n), seed=seed), goal=(n // 2, n - 3))


#: Maps whose exact build needs 1.4 to 6 times what the approximate ones need.
HINT_MAPS = {
    'office300': lambda: office_map((300, 300), seed=3),
    'terrain150': lambda: open_terrain(150, 2), 'terrain120': lambda: open_terrain(120, 5)}


# The numpy builds of the larger maps take long: the smallest covers that kernel.
@pytest.mark.parametrize('name, kernel', [
    pytest.param(name, 'numba', marks=needs_numba) for name in HINT_MAPS] + [
    ('terrain120', 'numpy')])
@pytest.mark.parametrize('work', [None, 2000])
def test_a_hint_names_an_epsilon_that_fits_or_says_that_it_may(name, kernel, work,
                                                               monkeypatch):
    # With little work for the probes, and estimates as often as on a large map, the
    # probes stop before their end: the hint then says that an epsilon may fit, never
    # that it fits.  (Their sweeps stay exact: with merged labels the probes of a small
    # map may end within the work.)
    if work is not None:
        monkeypatch.setattr(approx, 'PROBE_WORK', work)
        monkeypatch.setattr(approx, 'MERGE_EPSILON', float('inf'))
    monkeypatch.setattr(approx, '_PAUSE_LABELS', 256)
    monkeypatch.setattr(approx, '_PAUSE', 128)
    monkeypatch.setattr(common, 'ESTIMATE_LABELS', 32)
    m = HINT_MAPS[name]()
    build = partial(build_database, m.free, m.cost, [m.goal], kernel=kernel)
    exact = build().build_bytes
    peaks = [build(epsilon=eps).build_bytes for eps in approx.PROBE_EPSILONS]
    hints = []
    for peak in peaks:
        for budget in (int(peak * 0.98), int(peak * 1.3)):
            if budget >= exact:
                continue
            hint = _hint(m, budget, kernel)
            if hint is None:
                continue
            hints.append(hint)
            if hint[1] == 'fits':
                assert build(epsilon=hint[0], max_bytes=budget).build_bytes <= budget
    hows = {how for _, how in hints}
    # The probes of the terrains sweep fewer labels than PROBE_WORK: built to their end.
    if work is not None or name.startswith('terrain'):
        assert ('fits' if work is None else 'may fit') in hows, hints


def test_a_probe_stops_unrefused_when_its_work_is_used_up():
    watch = Watch(10 ** 9, max_bytes=10 ** 6, max_work=1000)
    watch.work = 1000
    watch.check(10)
    watch.work = 1001
    with pytest.raises(ProbeStopped) as info:
        watch.check(10)
    assert info.value.labels is None        # no estimate yet
    free, cost, goals = problem(1, n=60)
    graph = GridGraph(validate_problem(free, cost, goals))
    watch = Watch(10 ** 9, max_bytes=10 ** 8, estimator=LabelEstimate(graph, reachable),
                  max_work=0)
    watch.reached = lambda cells: np.ones(len(cells), dtype=bool)
    watch.work = 1
    with pytest.raises(ProbeStopped) as info:
        watch.check(1000)
    assert info.value.labels == 1000 and info.value.share == 1.0
    assert info.value.peak == watch.peak_bytes(1000)


def test_reachable_cells_are_those_a_path_leads_from():
    free = np.ones((6, 7), dtype=bool)
    free[:, 3] = False          # a wall: the right side cannot reach the goal
    free[0, 5] = False
    graph = GridGraph(validate_problem(free, np.zeros((6, 7), int), [(2, 1)]))
    expect = np.zeros((8, 9), dtype=bool)
    expect[1:-1, 1:4] = free[:, :3]
    for engine_reach in [reachable] + ([compiled.CompiledEngine().reachable]
                                       if compiled.AVAILABLE else []):
        assert (engine_reach(graph).reshape(8, 9) == expect).all()


def test_grow_caps_a_capacity_at_the_budget_and_refuses_what_cannot_fit():
    watch = Watch(10 ** 9, max_bytes=10_000)
    watch.hold('inputs', 2_000)
    assert watch.grow('pool', 100, 1000, 8, copied=800) == 900      # (10000-2000-800)/8
    assert watch.held['pool'] == 7_200
    with pytest.raises(DatabaseTooLarge):
        watch.grow('pool', 2000, 4000, 8, copied=7_200)
    unbounded = Watch(10 ** 9)
    assert unbounded.grow('pool', 10, 10 ** 6, 8) == 10 ** 6


def test_the_last_step_counts_towards_the_peak_from_the_start():
    watch = Watch(10 ** 9, max_bytes=100_000)
    watch.hold('inputs', 1_000)
    watch.hold('working arrays', 50_000)
    watch.label_bytes = 8
    watch.plan_end(24, 500)
    # Now: 51000 + 8 n; then: 1000 + 500 + 24 n (larger from n = 3094 on).
    assert watch.peak_bytes(1000) == 59_000
    assert watch.peak_bytes(4000) == 97_500
    with pytest.raises(DatabaseTooLarge):
        watch.check(4200)
    watch.check(3000)
    watch.end()
    assert watch.held == {'inputs': 1_000, 'assembly': 500} and watch.label_bytes == 24


# ------------------------------------------------------------------- a fresh process

CHILD = textwrap.dedent("""
    import gc, json, sys, time
    from cellmap_planner import build_database, memory
    from cellmap_planner.errors import DatabaseTooLarge
    from cellmap_planner.io.robot_maps import warehouse_map
    n, budget, kernel = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    epsilon = float(sys.argv[4])
    # Every kernel the measured build may load (numba's code stays in memory), by a
    # build refused in the same way on a small map.
    warm = warehouse_map((120, 120), seed=0)
    try:
        build_database(warm.free, warm.cost, [warm.goal], kernel=kernel, max_bytes=2 ** 20,
                       epsilon=epsilon)
    except DatabaseTooLarge:
        pass
    m = warehouse_map((n, n), seed=0)
    gc.collect()
    memory.give_back()
    rest = memory.resident_bytes()
    memory.reset_peak()
    out = {'rest': rest}
    try:
        db = build_database(m.free, m.cost, [m.goal], max_bytes=budget, kernel=kernel,
                            epsilon=epsilon)
        out.update(built=True, labels=db.num_labels, build_bytes=db.build_bytes)
        del db
    except DatabaseTooLarge as exc:
        out.update(built=False, labels=exc.labels, estimated=exc.estimated_labels,
                   message=str(exc))
    out['peak'] = memory.peak_bytes() - rest
    # No collection first: the refused build must not wait for the garbage collector.
    out['after'] = memory.resident_bytes() - rest
    print(json.dumps(out))
""")


def run_child(n, budget, kernel, epsilon=0.0):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    done = subprocess.run([sys.executable, '-c', CHILD, str(n), str(budget), kernel,
                           str(epsilon)],
                          capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


MB = 2 ** 20
#: Allocator and interpreter slack beyond 1.25 times the budget [bytes].
SLACK = 48 * MB


@pytest.mark.slow
@pytest.mark.skipif(memory.peak_bytes() is None or not memory.reset_peak(),
                    reason='needs /proc/self (VmHWM, clear_refs)')
@pytest.mark.parametrize('kernel', [NUMBA, 'numpy'])
def test_a_budget_bounds_the_resident_size_of_a_refused_build(kernel):
    # A 1000 x 1000 warehouse costmap needs about 360 MB to build exactly.
    budget = 64 * MB
    out = run_child(1000, budget, kernel)
    assert not out['built']
    assert out['peak'] <= 1.25 * budget + SLACK, out
    # Refused early, on an estimate, long before the labels themselves would pass it.
    assert out['estimated'] is not None and out['labels'] < budget // 8, out
    # Its memory is given back.
    assert out['after'] <= 16 * MB, out


@pytest.mark.slow
@pytest.mark.skipif(memory.peak_bytes() is None or not memory.reset_peak(),
                    reason='needs /proc/self (VmHWM, clear_refs)')
@needs_numba
@pytest.mark.parametrize('epsilon', [0.0, 0.05])
def test_a_budget_bounds_the_resident_size_of_a_build_that_fits(epsilon):
    # (The stream build's element pool, as large as the budget allows, costs only the
    # pages it writes.)
    first = run_child(500, 2 ** 40, 'numba', epsilon)
    budget = first['build_bytes']
    out = run_child(500, budget, 'numba', epsilon)
    assert out['built'] and out['labels'] == first['labels']
    assert out['peak'] <= 1.25 * budget + SLACK, out
    if epsilon == 0:
        # (An approximate database's arrays, once deleted, stay in the heap until a trim.)
        assert out['after'] <= 16 * MB, out
