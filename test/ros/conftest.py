"""
ROS tests: collected only where rclpy and the message packages import.

``-m "not ros"`` must collect and pass without ROS installed; these modules
import message types at the top, so without ROS they are not collected at
all (the reason is given once in the run's header).  Where they are, the
node harness re-walks every answer's routes with the tests' own reference.
"""

try:
    import rclpy  # noqa: F401
    from nav_msgs.msg import OccupancyGrid  # noqa: F401
except ImportError as exc:  # no ROS 2 here: the ROS tests cannot run
    collect_ignore_glob = ['test_*.py']
    _REASON = f'ROS tests not collected: {exc}'
else:
    from cellmap_planner.ros import harness
    from reference import walk_route

    harness.use_walker(walk_route)
    _REASON = None


def pytest_report_header(config):
    return _REASON
