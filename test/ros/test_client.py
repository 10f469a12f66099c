"""
The planner client (``cellmap_planner.ros.client``) against a planner node, and what holds it.

A node process serves the demo world; clients in this process ask it:

* whole answers, equal to the library's (front, exact counts, coverage, every
  route re-walked by the tests' reference), with the number of Paths the
  front announces;
* two clients asking at once never get each other's answers;
* an empty answer raises ``EmptyAnswer`` with the node's Nav2 code; no node
  is a clear ``AnswerTimeout``;
* ``max_alternatives``: the node answers with the library's alternatives;
* the ``pareto_set`` grid is published once per coverage, and the front
  names the grid of its coverage.
"""

import threading

from cellmap_planner.errors import NAV2_START_OCCUPIED
from cellmap_planner.io.demo_world import load_demo_world
from cellmap_planner.ros.client import AnswerTimeout, EmptyAnswer, PlannerClient
import harness
from harness import PlannerProcess
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from reference import walk_route

pytestmark = [pytest.mark.ros, pytest.mark.slow]

BASE = {'map_yaml': 'demo', 'diagnostics_period': 0.5}
WORLD = load_demo_world()
GOAL = tuple(int(v) for v in WORLD.goal_cell)


def centre(cell):
    return WORLD.grid.cell_to_world(*cell)


class Nodes:
    """rclpy nodes in a context of their own, on ``domain``."""

    def __init__(self, domain):
        harness.use_loopback()
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.nodes = []

    def node(self, name):
        node = rclpy.create_node(name, context=self.context)
        self.nodes.append(node)
        return node

    def close(self):
        for node in self.nodes:
            node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture(scope='module')
def planner(domain, tmp_path_factory):
    proc = PlannerProcess(domain, tmp_path_factory.mktemp('planner'), parameters=BASE).start()
    yield proc
    assert proc.stop() == 0, proc.log()


@pytest.fixture
def nodes(domain, planner):
    n = Nodes(domain)
    yield n
    n.close()
    assert planner.alive(), planner.log()


def ready_client(nodes, name='client', **kwargs):
    client = PlannerClient(nodes.node(name), **kwargs)
    client.wait_for_planner(timeout=120.0)
    return client


def starts(k, seed=0):
    db = database()
    cells = np.argwhere(WORLD.free)
    rng = np.random.default_rng(seed)
    picks = [tuple(int(v) for v in cells[i]) for i in rng.choice(len(cells), 60, replace=False)]
    return [c for c in picks if len(db.front(c)) > 1][:k]


_DB = []


def database():
    if not _DB:
        from cellmap_planner import build_database
        _DB.append(build_database(WORLD.free, WORLD.cost, [GOAL]))
    return _DB[0]


def check(answer, start, rows=None):
    """Assert that ``answer`` is the library's answer from ``start`` (or its ``rows``)."""
    db = database()
    q = db.query(start)
    rows = list(range(len(q.front))) if rows is None else rows
    assert len(answer.paths) == len(answer.table) == len(rows)
    assert answer.counts == [q.counts[r] for r in rows]
    geometry = WORLD.grid.geometry
    for path, r in zip(answer.paths, rows):
        cells = np.stack(geometry.cells_of(path[:, 0], path[:, 1]), axis=1)
        assert list(walk_route(WORLD.free, WORLD.cost, [GOAL], cells, start=start)) == \
            q.front[r].tolist()
    assert answer.front_size == len(q.front)
    assert {'map', 'goal'} <= set(answer.inputs)


def test_whole_answers_equal_the_library(nodes, planner):
    client = ready_client(nodes, coverage=True)
    for start in starts(3):
        answer = client.plan(*centre(start), timeout=60.0)
        check(answer, start)
        assert answer.frame_id == WORLD.grid.frame_id
        assert np.array_equal(answer.coverage.data == 100, database().coverage(start))


def test_two_clients_at_once_never_get_each_others_answers(nodes, planner):
    a, b = ready_client(nodes, 'client_a'), ready_client(nodes, 'client_b')
    executor = SingleThreadedExecutor(context=nodes.context)
    for node in nodes.nodes:
        executor.add_node(node)
    spinning = threading.Event()
    spinner = threading.Thread(target=lambda: [executor.spin_once(timeout_sec=0.02)
                                               for _ in iter(spinning.is_set, True)],
                               daemon=True)
    spinner.start()
    try:
        mine = {'a': starts(4, seed=1), 'b': starts(4, seed=2)}
        sent = []
        for k in range(4):
            for name, client in (('a', a), ('b', b)):
                start = mine[name][k]
                sent.append((client, start, client.send(*centre(start))))
        for client, start, stamp in sent:
            check(client.wait(stamp, timeout=60.0, executor=False), start)
    finally:
        spinning.set()
        spinner.join(5.0)
        executor.shutdown(timeout_sec=0.0)


def test_an_empty_answer_raises_the_nodes_error(nodes, planner):
    client = ready_client(nodes)
    blocked = tuple(int(v) for v in np.argwhere(~WORLD.free)[0])
    with pytest.raises(EmptyAnswer, match='obstacle') as info:
        client.plan(*centre(blocked), timeout=60.0)
    assert info.value.error_code == NAV2_START_OCCUPIED
    # The client still answers afterwards.
    check(client.plan(*centre(starts(1)[0]), timeout=60.0), starts(1)[0])


def test_no_planner_is_a_clear_timeout_and_the_request_went_out_again(own_domain):
    from geometry_msgs.msg import PoseStamped
    n = Nodes(own_domain)
    try:
        node = n.node('lonely')
        heard = []
        node.create_subscription(PoseStamped, 'path_request', heard.append, 10)
        client = PlannerClient(node, resend_period=0.1)
        with pytest.raises(AnswerTimeout, match='no planner node'):
            client.wait_for_planner(timeout=0.5)
        with pytest.raises(AnswerTimeout, match=r'no pareto_front for it \(sent \d+ times') \
                as info:
            client.plan(1.0, 1.0, timeout=1.0)
        # Nothing came back: the same request went out again, every resend_period.
        sends = int(str(info.value).split('(sent ')[1].split()[0])
        assert sends >= 3
        stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in heard}
        assert len(heard) >= 2 and len(stamps) == 1
        client.destroy()
    finally:
        n.close()


def test_the_pareto_set_is_published_once_per_coverage(nodes, planner):
    client = ready_client(nodes, coverage=True)
    grids = []
    node = nodes.nodes[0]
    from nav_msgs.msg import OccupancyGrid
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    node.create_subscription(OccupancyGrid, 'pareto_set', grids.append, QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    start, other = starts(2, seed=3)
    first = client.plan(*centre(start), timeout=60.0)
    again = client.plan(*centre(start), timeout=60.0)
    assert again.coverage is not None
    assert (again.coverage.data == first.coverage.data).all()
    third = client.plan(*centre(other), timeout=60.0)
    client.plan(*centre(other), timeout=60.0)
    stamps = {(g.header.stamp.sec, g.header.stamp.nanosec) for g in grids}
    # The latched grid of an earlier test may come first; then one grid per coverage.
    assert {tuple(first.stamp), tuple(third.stamp)} <= stamps
    assert tuple(again.stamp) not in stamps


def test_the_node_answers_with_alternatives(own_domain, tmp_path):
    proc = PlannerProcess(own_domain, tmp_path, parameters=dict(
        BASE, max_alternatives=3, alternative_max_share=0.5, alternative_corridor=0.3)).start()
    n = Nodes(own_domain)
    try:
        client = ready_client(n)
        cell = 0.3 / WORLD.grid.resolution
        for start in [tuple(int(v) for v in WORLD.start_cell)] + starts(2, seed=4):
            want = database().alternatives(start, 3, 0.5, int(round(cell)))
            answer = client.plan(*centre(start), timeout=120.0)
            assert answer.rows == want.rows.tolist()
            check(answer, start, rows=want.rows.tolist())
    finally:
        n.close()
        assert proc.stop() == 0, proc.log()


def test_latest_only_works_on_the_newest_item_and_never_blocks_the_giver():
    from cellmap_planner.ros.executor import LatestOnly
    import time
    gate, seen = threading.Event(), []

    def job(item):
        gate.wait(5.0)          # a slow subscriber
        seen.append(item)
    worker = LatestOnly(job, 'test_latest').start()
    worker.put(1)
    time.sleep(0.1)             # the job holds item 1
    t0 = time.monotonic()
    for item in (2, 3, 4):
        worker.put(item)
    assert time.monotonic() - t0 < 0.05
    gate.set()
    deadline = time.monotonic() + 5.0
    while len(seen) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert seen == [1, 4] and worker.dropped == 2 and worker.done == 2
    assert worker.stop(1.0)
    worker.put(5)               # after a stop: ignored
    assert seen == [1, 4]
