"""
The ROS 2 adapter: the planner node, message conversions, the demo client.

The only sub-package that imports rclpy and message packages.
"""
