"""
Fixtures shared by the whole suite.

The independent reference (``reference``, a plain module) lives in
``test/support``; the node harness of the ROS tests, shared with
``bench/bench_node.py``, is ``tools/harness.py`` (both folders are on
``sys.path`` through ``pytest.ini``; neither is installed).  ROS tests claim
their own ROS domain id so that two runs, or two modules, never hear each
other (``cellmap_planner.ros.loopback``).
"""

from cellmap_planner.ros.loopback import claim_domain_id
import pytest
from ros_available import MISSING


def pytest_report_header(config):
    """Say in the header when the ROS tests are left out (no ROS 2 here)."""
    return MISSING


@pytest.fixture(scope='module')
def domain():
    """Return a ROS domain id held for this test module (released afterwards)."""
    claim = claim_domain_id()
    yield claim.domain_id
    claim.release()


@pytest.fixture(scope='module')
def own_domain():
    """Return a second ROS domain id of this module, for nodes that must not meet others."""
    claim = claim_domain_id()
    yield claim.domain_id
    claim.release()
