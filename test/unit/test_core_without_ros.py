"""
The algorithm core works without ROS.

A fresh Python process refuses every ROS import (rclpy, message and
interface packages, rosidl) with an import blocker, imports the package and
each of its modules except the ROS-side ones, and solves a 4x4 problem whose
answer is worked out by hand below.

The 4x4 problem, all cells free, start (0, 0), goal (3, 3), one cost layer::

    1 1 1 1
    1 9 9 1
    1 9 9 1
    1 1 1 1

Objectives: length (straight 10, diagonal 14) and the sum of the costs of
every cell of the path, start and goal included.

* 3 moves: only the main diagonal, length 42, cost 1 + 9 + 9 + 1 = 20.
* 4 moves: two diagonals, one horizontal and one vertical move, length 48.
  The second cell after the start is always an inner (cost 9) cell, and at
  best it is the only one: (0,0) (0,1) (1,2) (2,3) (3,3) and its mirror image,
  cost 4 + 9 = 13.
* 5 moves: at least 54 long (two straight moves each way and one diagonal);
  all six cells can be border cells, (0,0) (0,1) (0,2) (1,3) (2,3) (3,3) and
  its mirror image, cost 6, the least any path can have (every cell costs at
  least 1 and no shorter path avoids the inner cells).
* No path is between 48 and 54 long, so the front is (42, 20), (48, 13),
  (54, 6) with 1, 2 and 2 optimal paths.  Those paths cover every cell but
  the corners (0, 3) and (3, 0).
"""

import json
from pathlib import Path
import re
import subprocess
import sys
import textwrap

ROOT = Path(__file__).resolve().parents[2]

# The modules that are allowed to need ROS.
ROS_SIDE_MODULES = {'ros.client', 'ros.convert', 'ros.demo', 'ros.demo_client', 'ros.executor',
                    'ros.fast_cdr', 'ros.node', 'ros.params'}

EXPECTED_FRONT = [[42, 20], [48, 13], [54, 6]]
EXPECTED_COUNTS = [1, 2, 2]
EXPECTED_ROUTES = [
    [[[0, 0], [1, 1], [2, 2], [3, 3]]],
    [[[0, 0], [0, 1], [1, 2], [2, 3], [3, 3]], [[0, 0], [1, 0], [2, 1], [3, 2], [3, 3]]],
    [[[0, 0], [0, 1], [0, 2], [1, 3], [2, 3], [3, 3]],
     [[0, 0], [1, 0], [2, 0], [3, 1], [3, 2], [3, 3]]],
]
EXPECTED_COVERAGE = [
    [True, True, True, False],
    [True, True, True, True],
    [True, True, True, True],
    [False, True, True, True],
]

BLOCKER = textwrap.dedent("""
    import importlib
    import importlib.abc
    import json
    import pkgutil
    import sys


    def is_ros(name):
        top = name.split('.')[0]
        return (top == 'rclpy' or top.startswith('rosidl') or top.endswith('_msgs')
                or top.endswith('_interfaces'))


    class RosBlocker(importlib.abc.MetaPathFinder):
        refused = []

        def find_spec(self, name, path=None, target=None):
            if is_ros(name):
                self.refused.append(name)
                raise ModuleNotFoundError(f'import of {name!r} blocked: no ROS here',
                                          name=name)
            return None


    sys.meta_path.insert(0, RosBlocker())
""")

CHILD = BLOCKER + textwrap.dedent("""
    ros_side = set(sys.argv[1].split(','))

    import numpy as np

    import cellmap_planner
    from cellmap_planner import build_database, namoa_star

    modules = sorted(m.name.split('.', 1)[1] for m in pkgutil.walk_packages(
        cellmap_planner.__path__, 'cellmap_planner.'))
    imported = []
    for name in modules:
        if name not in ros_side:
            importlib.import_module('cellmap_planner.' + name)
            imported.append(name)

    free = np.ones((4, 4), dtype=bool)
    costs = np.array([[1, 1, 1, 1], [1, 9, 9, 1], [1, 9, 9, 1], [1, 1, 1, 1]])
    db = build_database(free, costs, [(3, 3)])
    query = db.query((0, 0))
    nfront, nroutes = namoa_star(free, costs, (0, 0), [(3, 3)])
    print(json.dumps({
        'modules': modules,
        'imported': imported,
        'refused': RosBlocker.refused,
        'ros_loaded': sorted(m for m in sys.modules if is_ros(m)),
        'package_file': cellmap_planner.__file__,
        'front': query.front.tolist(),
        'counts': [int(c) for c in query.counts],
        'routes': [r.tolist() for r in query.routes],
        'coverage': query.coverage.tolist(),
        'db_front': db.front((0, 0)).tolist(),
        'db_counts': [int(c) for c in db.path_counts((0, 0))],
        'namoa_front': nfront.tolist(),
        'namoa_routes': [r.tolist() for r in nroutes],
    }))
""")


def run_child():
    """Run the blocked child process in the source tree and return its JSON report."""
    proc = subprocess.run(
        [sys.executable, '-c', CHILD, ','.join(sorted(ROS_SIDE_MODULES))],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, (
        f'the core failed without ROS (exit {proc.returncode}):\n{proc.stderr}')
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_core_imports_and_solves_without_ros():
    report = run_child()

    # The package under test is this source tree, and nothing ROS was loaded.
    assert Path(report['package_file']).resolve().parent == ROOT / 'cellmap_planner'
    assert report['ros_loaded'] == []
    assert report['refused'] == [], (
        f'core modules tried to import ROS modules: {report["refused"]}')
    expected_core = {'conventions', 'errors', 'geometry', 'grid', 'database', 'namoa'}
    assert expected_core <= set(report['imported']), report['imported']
    assert set(report['imported']) == set(report['modules']) - ROS_SIDE_MODULES

    # The hand-computed answer (module docstring).
    assert report['front'] == EXPECTED_FRONT
    assert report['db_front'] == EXPECTED_FRONT
    assert report['counts'] == EXPECTED_COUNTS
    assert report['db_counts'] == EXPECTED_COUNTS
    assert report['coverage'] == EXPECTED_COVERAGE
    for route, allowed in zip(report['routes'], EXPECTED_ROUTES):
        assert route in allowed
    assert len(report['routes']) == len(EXPECTED_ROUTES)

    assert report['namoa_front'] == EXPECTED_FRONT
    assert len(report['namoa_routes']) == len(EXPECTED_ROUTES)
    for route, allowed in zip(report['namoa_routes'], EXPECTED_ROUTES):
        assert route in allowed


COLLECT = BLOCKER + textwrap.dedent("""
    import pytest

    sys.exit(pytest.main(['--collect-only', '-m', 'not ros', '-p', 'no:xdist',
                          '-p', 'no:cacheprovider', 'test']))
""")


def test_the_suite_collects_without_ros():
    # `-m "not ros"` where no ROS module imports: the ROS tests are left out, the rest is
    # collected without an error (running it that way was checked in a venv without ROS).
    proc = subprocess.run([sys.executable, '-c', COLLECT], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    out = proc.stdout
    assert proc.returncode == 0, f'collection failed without ROS:\n{out[-3000:]}{proc.stderr}'
    assert 'ROS tests not collected: import of' in out
    assert 'test/ros/' not in out and 'error' not in out.lower().split('collected')[-1]
    match = re.search(r'(\d+)(?:/\d+)? tests? collected', out)
    assert match, out[-2000:]
    assert int(match.group(1)) > 500
