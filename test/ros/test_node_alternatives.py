"""
Distinct alternatives through the node on a warehouse and a terrain as the costmap changes.

A node with ``max_alternatives`` serves a small Nav2-like warehouse
(``warehouse_map``) or a terrain with obstacles; a test node publishes map,
cost grid and goal, asks from several starts, then publishes a changed cost
grid (a block of high cost) and asks again.  Every answer must hold issue
19's rules against the library database of the inputs the node holds at that
moment (a reference independent of the node): the rows it names are rows of
the full front, the shortest first, ascending; each received path, turned
back into cells and re-walked by ``reference.walk_route``, re-adds exactly
its row's vector; its exact count is the library's; any two paths share at
most ``max_share`` by the definition (``reference.spatial_share``); below
``max_routes`` no further front route could be added; and the rows are the
library's alternatives.
"""

from cellmap_planner.answer import front_answer
from cellmap_planner.io.robot_maps import warehouse_map
from cellmap_planner.ros.convert import path_to_cells
from harness import GraphClient, PlannerProcess, publish_world, terrain_world, World
import numpy as np
import pytest
from reference import spatial_share, walk_route

pytestmark = [pytest.mark.ros, pytest.mark.slow]

MAX_ROUTES, MAX_SHARE, CORRIDOR_M = 3, 0.5, 0.1


def check_alternatives(world, goal, start, answer, corridor):
    """Assert the rules of the module docstring for one answer; return its rows."""
    db = world.database([goal])
    q = db.query(start)
    said = front_answer(answer.front)
    rows = said.rows
    assert said.front_size == len(q.front)
    assert 1 <= len(rows) <= MAX_ROUTES and rows[0] == 0 and rows == sorted(set(rows))
    assert rows == db.alternatives(start, MAX_ROUTES, MAX_SHARE, corridor).rows.tolist()
    assert len(answer.paths) == len(rows) == said.paths
    cells = [path_to_cells(p, world.geometry) for p in answer.paths]
    for route, r in zip(cells, rows):
        assert list(walk_route(world.free(), world.cost, [goal], route, start=start)) == \
            q.front[r].tolist()
    assert answer.exact_counts == [q.counts[r] for r in rows]
    for i in range(len(cells)):
        for j in range(i + 1, len(cells)):
            assert spatial_share(cells[i], cells[j], corridor) <= MAX_SHARE
    if len(rows) < MAX_ROUTES:
        for r in set(range(len(q.front))) - set(rows):
            assert max(spatial_share(q.routes[r], c, corridor) for c in cells) > MAX_SHARE
    return rows


def warehouse():
    m = warehouse_map((160, 160), seed=0)
    world = World(np.where(m.free, 0, 100).astype(np.int8), m.cost.astype(np.int8),
                  m.resolution, (0.0, 0.0))
    return world, tuple(int(v) for v in m.goal), tuple(int(v) for v in m.start)


def terrain():
    world = terrain_world(50, seed=7, obstacle_p=0.08)
    cells = world.free_cells()
    return world, cells[-1], cells[0]


@pytest.mark.parametrize('make', [warehouse, terrain])
def test_alternatives_hold_their_rules_as_the_costmap_changes(own_domain, tmp_path, make):
    world, goal, start = make()
    corridor = int(round(CORRIDOR_M / world.resolution))
    db = world.database([goal])
    rng = np.random.default_rng(5)
    free = np.argwhere(world.free())
    picks = [tuple(int(v) for v in free[i]) for i in rng.choice(len(free), 60, replace=False)]
    starts = [start] + [c for c in picks if len(db.front(c)) > 4][:2]
    proc = PlannerProcess(own_domain, tmp_path, parameters={
        'map_yaml': '', 'diagnostics_period': 0.5, 'max_alternatives': MAX_ROUTES,
        'alternative_max_share': MAX_SHARE, 'alternative_corridor': CORRIDOR_M}).start()
    most = 0
    try:
        with GraphClient(own_domain) as c:
            c.wait_for_planner(proc)
            publish_world(c, proc, world, goal)
            for start in starts:
                answer = c.request(*world.centre(start), process=proc)
                most = max(most, len(check_alternatives(world, goal, start, answer, corridor)))
                assert answer.tag[0] == db.fingerprint
            # A pallet (a block of high cost) between the first start and the goal: the
            # node's new input.
            cost = world.cost.copy()
            (r0, c0), (r1, c1) = starts[0], goal
            rm, cm = (r0 + r1) // 2, (c0 + c1) // 2
            cost[rm - 4:rm + 5, cm - 4:cm + 5] = 90
            changed = World(world.occupancy, cost, world.resolution, world.origin)
            assert changed.fingerprint([goal]) != db.fingerprint
            mark = c.status_mark()
            c.publish_grid('cost_map', changed.cost_msg())
            c.wait_ready(changed.fingerprint([goal]), mark, process=proc)
            for start in starts:
                answer = c.request(*changed.centre(start), process=proc)
                most = max(most, len(check_alternatives(changed, goal, start, answer,
                                                        corridor)))
                assert answer.tag[0] == changed.fingerprint([goal])
    finally:
        code = proc.stop()
    assert code == 0, proc.log()
    assert most >= 3        # the pairwise rules were put to work
