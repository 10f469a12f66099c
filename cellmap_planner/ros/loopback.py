"""
DDS on loopback: the one place for how this project's ROS processes find each other.

Every process that starts rclpy runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
and a ``ROS_DOMAIN_ID`` of its own, so that DDS traffic never leaves the machine
and two runs never hear each other.  A domain id in 1..100 is *claimed* by
holding an exclusive lock on ``/tmp/cellmap_planner-ros-domain-<id>.lock``: the
same lock files for the demo (:mod:`cellmap_planner.ros.demo`), the scripts'
runner (``tools/run.py`` in the checkout, behind ``run_tests.sh`` and
``run_demo.sh``) and the tests, so they never share a domain; a child process
given the lock's descriptor (:meth:`DomainClaim.fileno`) holds it too.
ROS-free (it imports no ROS package) and without side effects: it only
returns environments for child processes, it never changes this one's.
"""

import fcntl
import os
import random

__all__ = ['claim_domain_id', 'DomainClaim', 'lock_path', 'ros_env']

_LOCK = '/tmp/cellmap_planner-ros-domain-{}.lock'


class DomainClaim:
    """A ROS domain id held through a lock file until :meth:`release`."""

    def __init__(self, domain_id, handle):
        self.domain_id = domain_id
        self._handle = handle

    def fileno(self):
        """Return the descriptor of the lock file: a child given it holds the id too."""
        if self._handle is None:
            raise ValueError(f'domain {self.domain_id} was released')
        return self._handle.fileno()

    def release(self):
        """Give the domain id back."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None


def lock_path(domain_id):
    """Return the lock file that holds ROS domain id ``domain_id``."""
    return _LOCK.format(int(domain_id))


def claim_domain_id():
    """Return a :class:`DomainClaim` of a free ROS domain id in 1..100 (RuntimeError if none)."""
    start = random.SystemRandom().randrange(100)
    for i in range(100):
        domain_id = (start + i) % 100 + 1
        handle = open(lock_path(domain_id), 'a')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return DomainClaim(domain_id, handle)
    raise RuntimeError('no free ROS domain id in 1..100')


def ros_env(domain_id, log_dir, extra=None, base=None):
    """
    Return the environment of a child ROS process: loopback DDS, its domain, its log dir.

    ``base`` defaults to ``os.environ``; peers configured by hand and the
    deprecated ``ROS_LOCALHOST_ONLY`` are removed so they cannot widen discovery.
    """
    env = dict(os.environ if base is None else base)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_LOG_DIR'] = str(log_dir)
    env.pop('ROS_STATIC_PEERS', None)
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['PYTHONUNBUFFERED'] = '1'
    env.update(extra or {})
    return env
