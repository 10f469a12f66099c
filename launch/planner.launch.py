"""
Launch the cellmap_planner node with its parameters file (a real ROS 2 Jazzy install).

    ros2 launch cellmap_planner planner.launch.py
    ros2 launch cellmap_planner planner.launch.py params_file:=/path/to/my.yaml log_level:=debug
    ros2 launch cellmap_planner planner.launch.py autostart:=false   # for a lifecycle manager
    ros2 launch cellmap_planner planner.launch.py namespace:=robot1  # /robot1/cellmap_planner

The node is a managed (lifecycle) node: with ``autostart`` true (the default)
it configures and activates itself; with ``autostart:=false`` it waits in
*unconfigured* for ``nav2_lifecycle_manager`` (list ``cellmap_planner`` in its
``node_names``) or any ``change_state`` client.

The shipped parameters file is keyed ``/**:``, so it applies in any namespace
(``namespace:=robot1``, or a ``PushRosNamespace`` around this launch file); a
file of your own keyed by the node name (``cellmap_planner:``) applies in the
root namespace only (key it ``/**/cellmap_planner:`` or
``/<namespace>/cellmap_planner:``).  Keys the node does not know are named in
one warning at start-up.  ``launch`` and ``launch_ros`` are not on PyPI, so
this file is installed and linted here but only runs on a real Jazzy install.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    """Return the launch description: the arguments and the planner node."""
    default_params = os.path.join(get_package_share_directory('cellmap_planner'), 'config',
                                  'planner.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='Parameters file of the cellmap_planner node'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='Logging level (debug, info, warn, error)'),
        DeclareLaunchArgument('autostart', default_value='true',
                              description='Configure and activate the lifecycle node at once '
                                          '(false: leave it to a lifecycle manager)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of the node and its topics'),
        Node(
            package='cellmap_planner',
            executable='planner_node',
            name='cellmap_planner',
            namespace=LaunchConfiguration('namespace'),
            parameters=[LaunchConfiguration('params_file'),
                        {'autostart': ParameterValue(LaunchConfiguration('autostart'),
                                                     value_type=bool)}],
            ros_arguments=['--log-level', LaunchConfiguration('log_level')],
            output='screen',
            emulate_tty=True,
        ),
    ])
