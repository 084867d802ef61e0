"""Launch one robot node per robot of a scenario (and, with rviz:=true, the viz node and RViz).

    ros2 launch taskupdate_ros taskupdate.launch.py [scenario:=<path>] [robots:=scout,lifter]
        [step_period:=0.2] [mode:=token|token+optimal] [wait_at_step:=N] [params_file:=<yaml>]
        [namespace:=/team2] [keys:=<dir>] [executor:=sim|topic|nav2] [nav2_action:=/{robot_id}/navigate_to_pose]
        [rviz:=true]

The robot list is read from the scenario when the launch runs (an OpaqueFunction; the list itself is
``taskupdate_ros.nodes.ros_params.launch_robots``): every robot of the file, or the ``robots:=`` subset
(a team spread over machines: each machine launches its own robots).  Node names are
``taskupdate_<robot_id>``.  Empty arguments leave the node's default (or ``params_file``'s value).  The
nodes live in ``/taskupdate`` unless ``namespace:=`` or an enclosing ``PushRosNamespace`` moves them;
their topics are relative, so a namespace moves a whole team.  ``keys`` is passed to every robot as
its read-only ``keys`` parameter (signed messages); without ``keys:=`` and ``$TASKUPDATE_KEYS`` the launch
makes a throw-away keystore for the scenario in the temporary directory and logs its path.
"""

from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

ARGUMENTS = (  # name, default, description
    ("scenario", "", "scenario YAML (default: the package's config/paper_example.yaml)"),
    ("robots", "", "comma-separated subset of the scenario's robots to start here (default: all)"),
    ("step_period", "", "seconds per execution step (default 0.2)"),
    ("mode", "", "token+optimal or token (default: the robot's, token+optimal)"),
    ("wait_at_step", "", "hold after this many steps until the new task arrives (default -1: never)"),
    ("params_file", "", "a parameters YAML for every robot (config/robot_params.yaml); arguments override it"),
    ("namespace", "", "namespace of the team (default /taskupdate, or the enclosing PushRosNamespace)"),
    ("keys", "", "team keystore for signed messages, passed as each robot's keys parameter (default "
                 "$TASKUPDATE_KEYS, else a throw-away one made for the scenario, its path logged)"),
    ("executor", "", "sim, topic or nav2: who executes the plans' steps (default sim; docs/EXECUTION.md)"),
    ("nav2_action", "", "executor nav2: each robot's NavigateToPose action, {robot_id} filled in (default "
                        "/{robot_id}/navigate_to_pose)"),
    ("rviz", "false", "true: also start the viz node and RViz with config/taskupdate.rviz"),
)


def _arg(context, name):
    return LaunchConfiguration(name).perform(context).strip()


def robot_actions(context, *args, **kwargs):
    """The actions for the scenario's robots (run when the launch runs, so the scenario is read then)."""
    from taskupdate_ros import resources
    from taskupdate_ros.errors import TaskUpdateError
    from taskupdate_ros.nodes.ros_params import launch_keystore, launch_robots, node_name

    scenario = _arg(context, "scenario") or str(resources.config_path("paper_example.yaml"))
    try:
        robots = launch_robots(scenario, _arg(context, "robots"))
        overrides = {"scenario": scenario}
        for name, kind in (("step_period", float), ("mode", str), ("wait_at_step", int), ("keys", str),
                           ("executor", str), ("nav2_action", str)):
            raw = _arg(context, name)
            if raw:
                try:
                    overrides[name] = kind(raw)
                except ValueError:
                    what = "an integer" if kind is int else "a number"
                    raise TaskUpdateError(f"{name}:={raw}: expected {what}") from None
        keys, made = launch_keystore(scenario, overrides.get("keys", ""))  # keys:=, $TASKUPDATE_KEYS or a new one
        overrides["keys"] = keys
    except TaskUpdateError as exc:
        raise RuntimeError(f"taskupdate launch: {exc}") from None  # launch prints this one line
    ns = _arg(context, "namespace")
    where = {"namespace": ns} if ns else {}
    params_file = _arg(context, "params_file")
    actions: list = [LogInfo(msg=f"taskupdate keystore {keys}{' (made now)' if made else ''}: export "
                                 f"TASKUPDATE_KEYS={keys} for inject_task and watch")]
    for rid in robots:
        actions.append(Node(package="taskupdate_ros", executable="robot_node", name=node_name(rid),
                            output="screen", emulate_tty=True,
                            parameters=([params_file] if params_file else []) + [{**overrides, "robot_id": rid}],
                            **where))
    if _arg(context, "rviz").lower() in ("true", "1", "yes"):
        rviz_config = str(resources.config_path("taskupdate.rviz"))
        actions.append(Node(package="taskupdate_ros", executable="viz", name="taskupdate_viz", output="screen",
                            parameters=[{"scenario": scenario}], **where))
        actions.append(Node(package="rviz2", executable="rviz2", name="rviz2", arguments=["-d", rviz_config],
                            output="screen"))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([DeclareLaunchArgument(n, default_value=d, description=h) for n, d, h in ARGUMENTS]
                             + [OpaqueFunction(function=robot_actions)])
