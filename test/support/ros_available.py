"""
Whether the ROS 2 Python packages import here: the ROS tests (``test/ros``) need them.

``MISSING`` is None where they do, else the reason the ROS tests are not
collected (``test/ros/conftest.py`` leaves them out, ``test/conftest.py``
says so in the run's header).
"""

try:
    import rclpy  # noqa: F401
    from nav_msgs.msg import OccupancyGrid  # noqa: F401
except ImportError as exc:  # no ROS 2 here: the ROS tests cannot run
    MISSING = f'ROS tests not collected: {exc}'
else:
    MISSING = None
