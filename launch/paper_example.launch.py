"""Launch the paper example's three robot nodes (Fang and Kress-Gazit, Sec. III-C).

    ros2 launch taskupdate_ros paper_example.launch.py [step_period:=0.2] [mode:=token+optimal|token]
                                                       [namespace:=/taskupdate] [scenario:=<path>]
                                                       [wait_at_step:=1]

Then inject the example's new task and watch the allocation:

    ros2 run taskupdate_ros inject_task --wait \
        --file $(ros2 pkg prefix taskupdate_ros)/share/taskupdate_ros/config/paper_example.yaml
    ros2 topic echo /taskupdate/allocation --qos-durability transient_local --qos-reliability reliable
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from launch import LaunchDescription

ROBOTS = ("robot1", "robot2", "robot3")


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory("taskupdate_ros")
    args = [
        DeclareLaunchArgument("scenario", default_value=os.path.join(share, "config", "paper_example.yaml"),
                              description="scenario YAML"),
        DeclareLaunchArgument("namespace", default_value="/taskupdate", description="topic namespace"),
        DeclareLaunchArgument("step_period", default_value="0.2", description="seconds per execution step"),
        DeclareLaunchArgument("mode", default_value="token+optimal", description="token+optimal (default) or token"),
        DeclareLaunchArgument("wait_at_step", default_value="1",
                              description="hold after this many steps until the new task arrives (-1: never)"),
    ]
    nodes = [
        Node(
            package="taskupdate_ros",
            executable="robot_node",
            name=f"taskupdate_{rid}",
            output="screen",
            emulate_tty=True,
            parameters=[{
                "robot_id": rid,
                "scenario": LaunchConfiguration("scenario"),
                "namespace": LaunchConfiguration("namespace"),
                "step_period": ParameterValue(LaunchConfiguration("step_period"), value_type=float),
                "mode": LaunchConfiguration("mode"),
                "wait_at_step": ParameterValue(LaunchConfiguration("wait_at_step"), value_type=int),
            }],
        )
        for rid in ROBOTS
    ]
    return LaunchDescription(args + nodes)
