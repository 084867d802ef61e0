"""`ros2 run taskupdate_ros viz`: the team in RViz (ROS 2 only; the robots stay transport-agnostic).

Listens to ``robot_state``, ``new_task`` and ``allocation`` of its namespace (default ``/taskupdate``, or
``-r __ns:=/team2``) and publishes ``visualization_msgs/MarkerArray`` on ``markers`` every ``period``
seconds: the markers of :func:`taskupdate_ros.nodes.markers.team_markers` (regions, moves, robots, planned
prefix and cycle, assigned sub-tasks) in the ``map`` frame.  Parameters: ``scenario`` (required),
``namespace``, ``period`` (``ros_params.VIZ_PARAMS``).  ``rviz2 -d config/taskupdate.rviz`` shows them;
``ros2 launch taskupdate_ros taskupdate.launch.py rviz:=true`` starts both.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.nodes.markers import Marker


def to_marker_array(markers: Sequence[Marker], stamp: Any, msgs: Any) -> Any:
    """visualization_msgs/MarkerArray from the plain marker dicts; ``msgs`` gives ``Marker``, ``MarkerArray``
    and ``Point`` (visualization_msgs.msg / geometry_msgs.msg), so this runs against stand-ins too."""
    arr = msgs.MarkerArray()
    for d in markers:
        m = msgs.Marker()
        m.header.frame_id = d["frame_id"]
        m.header.stamp = stamp
        m.ns, m.id = d["ns"], int(d["id"])
        m.type = getattr(msgs.Marker, d["type"])
        m.action = getattr(msgs.Marker, d["action"])
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in d["position"])
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = (float(v) for v in d["scale"])
        c = d["color"]
        m.color.r, m.color.g, m.color.b, m.color.a = float(c["r"]), float(c["g"]), float(c["b"]), float(c["a"])
        pts = []
        for x, y, z in d["points"]:
            p = msgs.Point()
            p.x, p.y, p.z = float(x), float(y), float(z)
            pts.append(p)
        m.points = pts
        m.text = d["text"]
        arr.markers.append(m)
    return arr


def scenario_drawing(scenario: Any) -> dict[str, Any]:
    """The static part of the picture: regions, positions, moves and robots (id -> start region)."""
    ws = scenario.workspace
    return {"regions": list(ws.regions), "positions": dict(ws.positions),
            "moves": [(mv.a, mv.b) for mv in ws.moves],
            "robots": {rid: spec.start_region for rid, spec in scenario.robots.items()}}


def main(argv: list[str] | None = None) -> int:
    import types

    try:
        from geometry_msgs.msg import Point  # type: ignore[import-not-found]
        from visualization_msgs.msg import Marker as RosMarker  # type: ignore[import-not-found]
        from visualization_msgs.msg import MarkerArray  # type: ignore[import-not-found]

        from taskupdate_ros.transport.rclpy_transport import RclpyTransport
    except ImportError as exc:
        print(f"taskupdate viz: error: the viz node needs ROS 2 ({exc.name} is missing): source a ROS 2 Jazzy "
              "install", file=sys.stderr)
        return 2
    from taskupdate_ros.model import load_scenario
    from taskupdate_ros.nodes import ros_params
    from taskupdate_ros.nodes.markers import team_markers
    from taskupdate_ros.nodes.monitor import Monitor
    from taskupdate_ros.transport.base import choose_namespace

    argv = list(sys.argv if argv is None else argv)
    transport = RclpyTransport("taskupdate_viz", ros_args=argv)
    try:
        values = transport.declare_parameters(ros_params.VIZ_PARAMS, lambda c: "viz parameters are read-only",
                                              lambda c: None)
        for spec in ros_params.VIZ_PARAMS:  # a -p override out of range: the parameter's own words
            reason = spec.problem(values[spec.name])
            if reason is not None:
                raise TaskUpdateError(f"viz: {reason}")
        if not values["scenario"]:
            raise TaskUpdateError("viz: the scenario parameter is required (-p scenario:=<path>)")
        drawing = scenario_drawing(load_scenario(values["scenario"]))
        ns = choose_namespace(values["namespace"], transport)
        mon = Monitor(transport, ns)
        pub = transport.node.create_publisher(MarkerArray, transport.ros_topic(ns.rstrip("/") + "/markers"), 10)
        msgs = types.SimpleNamespace(Marker=RosMarker, MarkerArray=MarkerArray, Point=Point)

        def draw() -> None:
            subs = {tid: list(m.get("subtasks", [])) for tid, m in mon.tasks.items()}
            markers = team_markers(drawing["regions"], drawing["positions"], drawing["moves"], drawing["robots"],
                                   mon.robots, subs)
            if not transport.is_shutdown:
                pub.publish(to_marker_array(markers, transport.node.get_clock().now().to_msg(), msgs))

        transport.create_timer(float(values["period"]), draw)
        transport.logger.info("viz: markers of %s on %s/markers", values["scenario"], ns.rstrip("/"))
        transport.spin()
    except TaskUpdateError as exc:
        print(f"taskupdate viz: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        pass
    finally:
        transport.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
