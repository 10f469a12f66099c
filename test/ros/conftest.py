"""
ROS tests: collected only where rclpy and the message packages import.

``-m "not ros"`` must collect and pass without ROS installed; these modules
import message types at the top, so without ROS they are not collected at
all (``test/conftest.py`` gives the reason once in the run's header).  Where they are, the
node harness re-walks every answer's routes with the tests' own reference.
"""

from ros_available import MISSING

if MISSING:
    collect_ignore_glob = ['test_*.py']
else:
    from cellmap_planner.ros import harness
    from reference import walk_route

    harness.use_walker(walk_route)
