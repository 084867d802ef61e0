"""The paper example's robots with executor topic and `taskupdate simulate` as their bodies (docs/EXECUTION.md).

    ros2 launch taskupdate_ros simulate.launch.py [scenario:=<path>] [speed:=1.0] [fail_move:=robot1:2]
                                                  [misroute:=robot1:2:room1] [failure_rate:=0.1 seed:=3]
                                                  (and every argument of taskupdate.launch.py)

The robots run taskupdate.launch.py with ``executor:=topic``; the simulator (``ros2 run taskupdate_ros
simulate``) plays every robot's body, signing as ``<robot_id>.body`` with the same keystore (``keys:=``, else
$TASKUPDATE_KEYS: make it with ``taskupdate keys init SCENARIO --bodies --out DIR``), and publishes each robot's
geometry_msgs/PoseStamped on ``<namespace>/<robot_id>/pose`` for RViz.  Where nav2_msgs imports the simulator also
serves NavigateToPose per robot (``nav2_action:=``, default ``/<robot_id>/navigate_to_pose``), so
``executor:=nav2`` runs the robots' moves through the action.
"""

import os

from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

SIM_ARGUMENTS = (  # name, default, flag of `taskupdate simulate`
    ("speed", "1.0", "--speed"),
    ("fail_move", "", "--fail-move"),
    ("misroute", "", "--misroute"),
    ("block", "", "--block"),
    ("block_move", "", "--block-move"),
    ("failure_rate", "", "--failure-rate"),
    ("seed", "", "--seed"),
)


def simulator(context, *args, **kwargs):
    from taskupdate_ros import resources

    def arg(name):
        return LaunchConfiguration(name).perform(context).strip()

    scenario = arg("scenario") or str(resources.config_path("paper_example.yaml"))
    argv = [scenario, "--transport", "rclpy"]
    for name, _default, flag in SIM_ARGUMENTS:
        for value in filter(None, arg(name).split(",")):
            argv += [flag, value]
    if arg("keys"):
        argv += ["--keys", arg("keys")]
    if arg("nav2_action"):  # the NavigateToPose servers (where nav2_msgs imports) the nav2 robots use
        argv += ["--nav2-action", arg("nav2_action")]
    ns = arg("namespace")
    if ns:
        argv += ["--namespace", ns]
    return [Node(package="taskupdate_ros", executable="simulate", name="taskupdate_simulate", output="screen",
                 arguments=argv)]


def generate_launch_description() -> LaunchDescription:
    here = os.path.dirname(os.path.abspath(__file__))
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value=""),
        DeclareLaunchArgument("keys", default_value=""),
        DeclareLaunchArgument("namespace", default_value=""),
        DeclareLaunchArgument("executor", default_value="topic"),
        DeclareLaunchArgument("wait_at_step", default_value="1"),
        DeclareLaunchArgument("nav2_action", default_value=""),
        *[DeclareLaunchArgument(n, default_value=d) for n, d, _ in SIM_ARGUMENTS],
        IncludeLaunchDescription(PythonLaunchDescriptionSource(os.path.join(here, "taskupdate.launch.py"))),
        OpaqueFunction(function=simulator),
    ])
