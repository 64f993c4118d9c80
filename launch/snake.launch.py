"""The snake_atomic graph for users with a full ROS 2 Jazzy install (`ros2 launch snake_atomic snake.launch.py`):
sim_node, executor_node, planner_node and the recorder, with one parameter file. The same graph as
`snake launch` (launch and launch_ros are not on PyPI, so this file is not exercised by the test suite).

    ros2 launch snake_atomic snake.launch.py [params_file:=FILE] [bag:=DIR] [record:=false]
"""
import os
from datetime import datetime, timezone

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory("snake_atomic")
    params = LaunchConfiguration("params_file")
    default_bag = os.path.join("runs", datetime.now(timezone.utc).strftime("launch_%Y%m%d_%H%M%S"))
    nodes = [Node(package="snake_atomic", executable=name, name=name, namespace="snake", parameters=[params],
                  output="screen", emulate_tty=True)
             for name in ("sim_node", "executor_node", "planner_node")]
    recorder = Node(package="snake_atomic", executable="recorder_node", name="recorder_node", output="screen",
                    parameters=[params, {"bag": LaunchConfiguration("bag")}], condition=IfCondition(LaunchConfiguration("record")))
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "snake_params.yaml"),
                              description="ROS 2 parameter file of all nodes"),
        DeclareLaunchArgument("bag", default_value=default_bag, description="bag folder of the recorder"),
        DeclareLaunchArgument("record", default_value="true", description="start the recorder"),
        recorder, *nodes,
    ])
