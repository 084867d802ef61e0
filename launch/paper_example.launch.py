"""Launch the paper example's three robot nodes (Fang and Kress-Gazit, Sec. III-C): taskupdate.launch.py
with config/paper_example.yaml and the paper's timing (wait_at_step:=1, step_period:=0.2).

    ros2 launch taskupdate_ros paper_example.launch.py [step_period:=0.2] [mode:=token|token+optimal]
                                                       [wait_at_step:=1] [rviz:=true] (and every argument
                                                       of taskupdate.launch.py)

Then inject the example's new task and watch the allocation:

    ros2 run taskupdate_ros inject_task --wait --robots 3 \
        --file $(ros2 pkg prefix taskupdate_ros)/share/taskupdate_ros/config/paper_example.yaml
    ros2 topic echo --full-length /taskupdate/allocation --qos-durability transient_local --qos-reliability reliable
"""

import os

from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource

from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    from taskupdate_ros import resources

    here = os.path.dirname(os.path.abspath(__file__))
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value=str(resources.config_path("paper_example.yaml"))),
        DeclareLaunchArgument("step_period", default_value="0.2"),
        DeclareLaunchArgument("wait_at_step", default_value="1"),
        IncludeLaunchDescription(PythonLaunchDescriptionSource(os.path.join(here, "taskupdate.launch.py"))),
    ])
