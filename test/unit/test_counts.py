"""
Exact path counts at kernel speed: fixed-width multi-limb counts against Python integers.

Both engines count in fixed-width unsigned limbs sized by a bound on each
count; these tests check them against counts written here with Python
integers (a shortest-path DP over the grid, closed-form Delannoy numbers,
and a DP over the DAG), across every limb boundary and far beyond 2**256,
and numpy against numba on inflation costmaps.
"""

from math import comb
from types import SimpleNamespace

from cellmap_planner import build_database
from cellmap_planner.engine import compiled, get_engine
from cellmap_planner.engine.common import BITS_STEP, Dag, limbs_to_int
from cellmap_planner.graph import GridGraph
from cellmap_planner.grid import validate_problem
from cellmap_planner.io.robot_maps import warehouse_map
import numpy as np
import pytest
import reference

needs_numba = pytest.mark.skipif(not compiled.AVAILABLE,
                                 reason=f'numba unavailable: {compiled.IMPORT_ERROR}')
KERNELS = [pytest.param('numba', marks=needs_numba), 'numpy']


def shortest_path_counts(free, goal, straight, diagonal):
    """
    Return ``(dist, count)`` per cell of an all-zero-cost grid, with Python integers.

    Written from the definition: Dijkstra from the goal over the 8 king
    moves, then every cell counts the cell sequences through each neighbour
    that lies on a shortest path.  A path ends at the goal.
    """
    import heapq
    h, w = free.shape
    moves = [(dr, dc, diagonal if dr and dc else straight)
             for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]
    dist = {goal: 0}
    heap = [(0, goal)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[(r, c)]:
            continue
        for dr, dc, s in moves:
            n = (r + dr, c + dc)
            if 0 <= n[0] < h and 0 <= n[1] < w and free[n] and d + s < dist.get(n, 1 << 62):
                dist[n] = d + s
                heapq.heappush(heap, (d + s, n))
    count = {}
    for cell in sorted(dist, key=dist.get):
        if cell == goal:
            count[cell] = 1
            continue
        r, c = cell
        count[cell] = sum(count[(r + dr, c + dc)] for dr, dc, s in moves
                          if (r + dr, c + dc) in dist and dist[(r + dr, c + dc)] + s == dist[cell])
    return dist, count


def delannoy(m, n):
    """Return the Delannoy number D(m, n): lattice paths with steps E, N and NE."""
    return sum(comb(m, k) * comb(n, k) * 2 ** k for k in range(min(m, n) + 1))


@pytest.mark.parametrize('kernel', KERNELS)
def test_counts_far_beyond_256_bits_on_an_open_grid(kernel):
    # Straight 1, diagonal 2: a diagonal is worth two straight moves, so the shortest
    # paths from (0, 0) to the far corner are the Delannoy paths (about 2**297 here).
    n = 120
    free = np.ones((n, n), bool)
    goal = (n - 1, n - 1)
    db = build_database(free, np.zeros((n, n), int), [goal], straight=1, diagonal=2,
                        kernel=kernel)
    dist, count = shortest_path_counts(free, goal, 1, 2)
    starts = [(0, 0), (0, n // 2), (n // 3, 7), (n - 1, 0), (n - 2, n - 1)]
    for r, c in starts:
        q = db.query((r, c))
        assert q.front.tolist() == [[dist[(r, c)], 0]]
        assert list(q.counts) == [count[(r, c)]] == [delannoy(n - 1 - r, n - 1 - c)]
        assert db.path_counts((r, c)) == list(q.counts)
        assert all(type(x) is int for x in q.counts)
    assert count[(0, 0)] > 2 ** 256
    # A start area adds the paths of its cells that reach the same vector.
    assert dist[(0, 1)] == dist[(1, 0)]
    assert db.path_counts([(0, 1), (1, 0)]) == [count[(0, 1)] + count[(1, 0)]]


@pytest.mark.parametrize('kernel', KERNELS)
def test_counts_on_an_open_grid_with_the_default_steps(kernel):
    # Straight 10, diagonal 14, all free, all zero cost: every cell against the DP.
    n = 61
    free = np.ones((n, n), bool)
    free[20:40, 30] = False
    goal = (30, 60)
    db = build_database(free, np.zeros((n, n), int), [goal], kernel=kernel)
    dist, count = shortest_path_counts(free, goal, 10, 14)
    for r in range(0, n, 3):
        for c in range(0, n, 4):
            if free[r, c]:
                assert db.front((r, c)).tolist() == [[dist[(r, c)], 0]]
                assert db.path_counts((r, c)) == [count[(r, c)]]


def _ladders(levels, step=1):
    """
    Return ``(dag, graph, expected)``: a DAG whose node counts are 2**k and 2**k - 1.

    Nodes R_k and S_k have edges to R_{k-1} and S_{k-1} (count 2**k, R_0 and
    S_0 are goals); P_k and Q_k have edges to P_{k-1}, Q_{k-1} and a goal G
    (count 2**k - 1, P_1 and Q_1 lead to G only).  Level k has f1 = k * step.
    """
    names = []
    for k in range(levels, -1, -1):
        names += [('R', k), ('S', k)] + ([('P', k), ('Q', k)] if k >= 1 else [('G', 0)])
    index = {name: i for i, name in enumerate(names)}
    edges = []
    expected = []
    for kind, k in names:
        if kind in 'RS':
            edges.append([] if k == 0 else [index[('R', k - 1)], index[('S', k - 1)]])
            expected.append(2 ** k)
        elif kind in 'PQ':
            edges.append([index[('G', 0)]] if k == 1 else
                         [index[('P', k - 1)], index[('Q', k - 1)], index[('G', 0)]])
            expected.append(2 ** k - 1)
        else:
            edges.append([])
            expected.append(1)
    is_goal = np.array([kind == 'G' or (kind in 'RS' and k == 0) for kind, k in names])
    dag = _dag([k * step for _, k in names], edges)
    return dag, SimpleNamespace(is_goal=is_goal, straight=step, diagonal=step), expected


def _dag(f1, edges):
    n = len(f1)
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum([len(e) for e in edges], out=start[1:])
    dst = np.array([j for e in edges for j in e], dtype=np.int64)
    return Dag(np.arange(n, dtype=np.int64), np.asarray(f1, dtype=np.int64),
               np.arange(n, dtype=np.int64), start, dst, np.zeros(0, dtype=np.int64))


def _python_counts(dag, is_goal):
    counts = [0] * dag.num_nodes
    for i in range(dag.num_nodes - 1, -1, -1):
        a, b = dag.edge_start[i], dag.edge_start[i + 1]
        counts[i] = 1 if is_goal[dag.node_cells[i]] else sum(counts[j] for j in dag.edge_dst[a:b])
    return counts


@pytest.mark.parametrize('kernel', KERNELS)
def test_counts_at_every_limb_boundary(kernel):
    # 2**k and 2**k - 1 for every k up to 300: all-ones limbs, carries across every limb.
    dag, graph, expected = _ladders(300)
    engine = get_engine(kernel)
    got = engine.count(dag, graph, np.arange(dag.num_nodes))
    assert got == expected
    assert 2 ** 64 - 1 in got and 2 ** 64 in got and 2 ** 256 in got and 2 ** 300 - 1 in got
    # Only the nodes asked for, in the order asked.
    picked = [5, 0, 17, 5]
    assert engine.count(dag, graph, np.array(picked)) == [expected[i] for i in picked]


@pytest.mark.parametrize('kernel', KERNELS)
def test_counts_of_random_dags_equal_python_integers(kernel):
    rng = np.random.default_rng(2024)
    engine = get_engine(kernel)
    for trial in range(30):
        levels = int(rng.integers(2, 400))
        per_level = int(rng.integers(1, 6))
        f1 = np.repeat(np.arange(levels, -1, -1), per_level) * 2
        n = len(f1)
        goal_cells = rng.random(n) < 0.3
        goal_cells[f1 == 0] = True
        edges = []
        for i in range(n):
            later = np.flatnonzero(f1 <= f1[i] - 2)
            if goal_cells[i] or len(later) == 0:
                edges.append([])
                continue
            near = later[:3 * per_level]  # mostly the next levels, as in a grid's DAG
            pick = rng.choice(near, size=min(len(near), int(rng.integers(1, 9))), replace=False)
            edges.append(sorted(int(j) for j in pick))
        dag = _dag(f1, edges)
        graph = SimpleNamespace(is_goal=goal_cells, straight=2, diagonal=3)
        assert engine.count(dag, graph, np.arange(n)) == _python_counts(dag, goal_cells)


def test_bits_step_is_ceil_log2():
    # d successors below 2**b sum to less than 2**(b + ceil(log2 d)); at most 8 moves.
    assert BITS_STEP.tolist() == [0] + [(d - 1).bit_length() for d in range(1, 9)]


def test_limbs_to_int_reads_little_endian_limbs():
    assert limbs_to_int(np.array([5], dtype=np.uint64)) == 5
    assert limbs_to_int(np.array([0, 1], dtype=np.uint64)) == 2 ** 64
    assert limbs_to_int(np.array([2 ** 64 - 1] * 3, dtype=np.uint64)) == 2 ** 192 - 1
    assert limbs_to_int(np.array([1, 2], dtype='>u8')) == 1 + 2 * 2 ** 64


# -- inflation costmaps: numpy == numba, against the DAG's own Python count --------------


@needs_numba
def test_inflation_costmap_counts_numpy_equals_numba():
    m = warehouse_map((90, 120), resolution=0.1, seed=3)
    a = build_database(m.free, m.cost, [m.goal], kernel='numba')
    b = build_database(m.free, m.cost, [m.goal], kernel='numpy')
    assert a.same_labels(b)
    graph = GridGraph(validate_problem(m.free, m.cost, [m.goal]))
    rng = np.random.default_rng(1)
    cells = np.argwhere(m.free)
    starts = [m.start] + [tuple(c) for c in cells[rng.choice(len(cells), 6, replace=False)]]
    big = 0
    for start in starts:
        qa, qb = a.query(start), b.query(start)
        assert qa.front.tolist() == qb.front.tolist()
        assert qa.counts == qb.counts
        assert [r.tolist() for r in qa.routes] == [r.tolist() for r in qb.routes]
        assert np.array_equal(qa.coverage, qb.coverage)
        big = max(big, max(qa.counts, default=0))
        # One start cell: its labels are the front rows.  Their counts against Python
        # integers on the same DAG.
        flat = start[0] * m.free.shape[1] + start[1]
        ids = np.arange(a.offsets[flat], a.offsets[flat + 1])
        dag = get_engine('numpy').explore(a.offsets, a.columns, a.successors, graph, ids,
                                          graph.to_padded(np.full(len(ids), flat)))
        exact = _python_counts(dag, graph.is_goal)
        assert list(qa.counts) == [exact[node] for node in dag.root_nodes.tolist()]
    assert big > 2 ** 64  # the zero-cost aisles make the counts huge


@pytest.mark.parametrize('kernel', KERNELS)
def test_inflation_costmap_fronts_against_namoa(kernel):
    from cellmap_planner import namoa_star
    m = warehouse_map((48, 56), resolution=0.25, seed=5)
    db = build_database(m.free, m.cost, [m.goal], kernel=kernel)
    cells = np.argwhere(m.free)
    rng = np.random.default_rng(4)
    for start in [m.start] + [tuple(c) for c in cells[rng.choice(len(cells), 3, replace=False)]]:
        front, _ = namoa_star(m.free, m.cost, start, [m.goal])
        q = db.query(start)
        assert q.front.tolist() == front.tolist()
        goals = [tuple(g) for g in db.goals]
        for route, row in zip(q.routes, q.front):
            assert reference.walk_route(db.free, db.costs, goals, route, start=start) == \
                tuple(row)
