"""
Fixtures shared by the whole suite.

Helpers that are plain modules (``reference``, ``ros_harness``) live in
``test/support`` (on ``sys.path`` through ``pytest.ini``).  ROS tests claim
their own ROS domain id so that two runs, or two modules, never hear each
other (``cellmap_planner.tools.loopback``).
"""

from cellmap_planner.tools.loopback import claim_domain_id
import pytest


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
