"""
DDS on loopback (``cellmap_planner.ros.loopback``): domain claims and child environments.

The claims are real lock files in /tmp (the ones the scripts and the tests
use), held for a moment; no ROS is started.
"""

import fcntl
import subprocess
import sys
import time

from cellmap_planner.ros.loopback import claim_domain_id, lock_path, ros_env
import pytest


def locked_elsewhere(domain_id):
    """Return True when another open file description holds the lock of ``domain_id``."""
    with open(lock_path(domain_id), 'a') as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return True
        fcntl.flock(handle, fcntl.LOCK_UN)
        return False


def test_claims_are_distinct_ids_in_1_to_100_held_until_released():
    claims = [claim_domain_id() for _ in range(3)]
    try:
        ids = [c.domain_id for c in claims]
        assert len(set(ids)) == 3 and all(1 <= i <= 100 for i in ids)
        assert all(locked_elsewhere(i) for i in ids)
    finally:
        for c in claims:
            c.release()
    assert not any(locked_elsewhere(i) for i in ids)
    claims[0].release()                         # twice is harmless
    with pytest.raises(ValueError, match='released'):
        claims[0].fileno()


def test_a_child_given_the_lock_descriptor_holds_the_id_after_the_parent_releases():
    claim = claim_domain_id()
    child = subprocess.Popen([sys.executable, '-c', 'import sys; sys.stdin.read()'],
                             stdin=subprocess.PIPE, pass_fds=(claim.fileno(),))
    try:
        claim.release()
        assert locked_elsewhere(claim.domain_id)
    finally:
        child.communicate(timeout=30)
    deadline = time.monotonic() + 10
    while locked_elsewhere(claim.domain_id):
        assert time.monotonic() < deadline, 'the lock outlived the child'
        time.sleep(0.02)


def test_ros_env_is_loopback_in_its_domain_without_static_peers(tmp_path):
    base = {'ROS_STATIC_PEERS': '192.168.1.2', 'ROS_LOCALHOST_ONLY': '0',
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DOMAIN_ID': '3', 'KEEP': 'me'}
    env = ros_env(42, tmp_path, extra={'NUMBA_CACHE_DIR': '/x'}, base=base)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID'] == '42'
    assert env['ROS_LOG_DIR'] == str(tmp_path)
    assert 'ROS_STATIC_PEERS' not in env and 'ROS_LOCALHOST_ONLY' not in env
    assert env['PYTHONUNBUFFERED'] == '1'
    assert env['NUMBA_CACHE_DIR'] == '/x' and env['KEEP'] == 'me'
    assert base['ROS_DOMAIN_ID'] == '3' and 'ROS_STATIC_PEERS' in base


def test_the_harness_puts_this_process_on_loopback_only_when_asked(tmp_path):
    # Importing the harness (tools/harness.py) changes nothing; use_loopback does, on the
    # environment it is given, before a process's first rclpy.init.
    import harness

    env = {'ROS_STATIC_PEERS': '10.0.0.7', 'ROS_LOCALHOST_ONLY': '1',
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_LOG_DIR': str(tmp_path)}
    harness.use_loopback(env)
    assert env == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_LOG_DIR': str(tmp_path)}
    env = {}
    harness.use_loopback(env)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST' and env['ROS_LOG_DIR']
