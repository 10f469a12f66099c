"""
ROS tests: collected only where rclpy and the message packages import.

``-m "not ros"`` must collect and pass without ROS installed; these modules
import message types at the top, so without ROS they are not collected at
all (``test/conftest.py`` gives the reason once in the run's header).  Where they are, the
tests pass the node harness (``tools/harness.py``) their own reference's route walker.
"""

from ros_available import MISSING

if MISSING:
    collect_ignore_glob = ['test_*.py']
