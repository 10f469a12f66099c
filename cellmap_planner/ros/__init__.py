"""
The ROS 2 adapter: the planner node, message conversions, the demo.

The only sub-package that imports rclpy and message packages:
:mod:`.node` (the node), :mod:`.params` (its parameters), :mod:`.executor`
(its callback executor and allocator tuning), :mod:`.convert` and
:mod:`.fast_cdr` (messages), :mod:`.demo_client` and :mod:`.demo` (the demo
of ``./run_demo.sh``) and :mod:`.loopback` (ROS-free: DDS on loopback for
the demo's processes).
"""
