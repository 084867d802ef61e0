"""launch/simulate.launch.py without ROS (the stand-in of test_launch_files.py): the robots with executor topic
and the simulator node with the failure flags; executor:= reaches every robot's parameters."""

import types

from test_launch_files import fake_launch, load, run_launch


def test_simulate_launch_starts_the_robots_with_executor_topic_and_the_simulator(monkeypatch):
    fake_launch(monkeypatch)
    mod = load("simulate.launch.py")
    (entities,) = mod.generate_launch_description().args
    declared = {a.args[0]: a.kwargs["default_value"] for a in entities if type(a).__name__ == "DeclareLaunchArgument"}
    assert declared["executor"] == "topic" and declared["wait_at_step"] == "1" and declared["speed"] == "1.0"
    assert any(type(a).__name__ == "IncludeLaunchDescription" for a in entities)
    (opaque,) = [a for a in entities if type(a).__name__ == "OpaqueFunction"]
    ctx = types.SimpleNamespace(values={"scenario": "/s.yaml", "fail_move": "robot1:2,robot2:1", "seed": "3",
                                        "keys": "/k"}, defaults=declared)
    (node,) = opaque.kwargs["function"](ctx)
    assert node.kwargs["executable"] == "simulate"
    assert node.kwargs["arguments"] == ["/s.yaml", "--transport", "rclpy", "--speed", "1.0", "--fail-move",
                                        "robot1:2", "--fail-move", "robot2:1", "--seed", "3", "--keys", "/k"]


def test_executor_argument_reaches_every_robot(monkeypatch):
    _, nodes = run_launch(monkeypatch, executor="topic")
    assert nodes and all(n.kwargs["parameters"][-1]["executor"] == "topic" for n in nodes)
