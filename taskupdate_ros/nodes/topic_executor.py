"""``executor: topic``: the plain topic interface any robot stack can speak (docs/EXECUTION.md).

Per robot, under the team's namespace: ``<ns>/<robot_id>/step_command`` (this node -> the body: the next step,
or ``cancel``) and ``<ns>/<robot_id>/step_feedback`` (the body -> this node: progress | reached | done | failed,
with the region and pose the robot is really in).  Signed JSON on std_msgs/String like every other topic
(msg_schemas/step_command.schema.json, step_feedback.schema.json): the node signs its commands with its own key
(role robot); the body answers as the team member ``<robot_id>.body`` (role ``body``, which may send nothing
else), so a robot stack never holds a robot's key.  In an insecure team nothing is signed or checked.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from taskupdate_ros.errors import MessageError
from taskupdate_ros.kinds import KINDS
from taskupdate_ros.nodes import messages
from taskupdate_ros.nodes.executor import Pose, Report, Reporter, Step
from taskupdate_ros.security import clean
from taskupdate_ros.transport.base import Transport


def body_member(robot_id: str) -> str:
    """The team member that answers for ``robot_id``'s body."""
    return f"{robot_id}.body"


def body_topics(namespace: str, robot_id: str) -> tuple[str, str]:
    """(command topic, feedback topic) of a robot."""
    return (KINDS["step_command"].topic_in(namespace, robot_id), KINDS["step_feedback"].topic_in(namespace, robot_id))


class TopicExecutor:
    """Send steps on the command topic, report the feedback of the step in flight (older steps: ignored)."""

    name = "topic"

    def __init__(self, transport: Transport, namespace: str, robot_id: str, codec: messages.Codec,
                 invalid: Callable[[str], None]) -> None:
        self.t = transport
        self.robot_id = robot_id
        self.codec = codec
        self.invalid = invalid  # one line per dropped feedback (the node makes it an invalid_message event)
        self.command_topic, self.feedback_topic = body_topics(namespace, robot_id)
        self.step: Step | None = None
        self.report: Reporter | None = None
        self.sent = 0
        transport.advertise(self.command_topic)
        for _kind, cb in messages.bind("executor", {"step_feedback": self._on_feedback}):
            transport.subscribe(self.feedback_topic, cb)

    def start(self, step: Step, report: Reporter) -> None:
        self.step, self.report = step, report
        self._send(command="step", **step.to_json())

    def resend(self) -> None:
        """The step in flight again, the same command (volatile topic: one sent before the body subscribed, or
        lost, is gone); a body treats a command for the step it already runs as a repeat."""
        if self.step is not None:
            self._send(command="step", **self.step.to_json())

    def cancel(self, reason: str) -> None:
        step, self.step = self.step, None
        if step is not None:
            self._send(command="cancel", robot=self.robot_id, step=step.index, reason=reason[:400])

    def close(self) -> None:
        self.cancel("shutdown")

    def _send(self, **fields: Any) -> None:
        msg = messages.make("step_command", self.robot_id, self.t.now(), **fields)
        self.t.publish(self.command_topic, self.codec.encode("step_command", msg))
        self.sent += 1

    def _on_feedback(self, data: Any) -> None:
        try:
            msg = self.codec.decode("step_feedback", data)
        except MessageError as exc:
            self.invalid(f"dropped step feedback on {self.feedback_topic}: {exc}")
            return
        if not self.codec.insecure and msg["sender"] != body_member(self.robot_id):
            self.invalid(f"dropped step feedback on {self.feedback_topic} from {clean(msg['sender'], 80)}: only "
                         f"{body_member(self.robot_id)} answers for {self.robot_id}")
            return
        if msg["robot"] != self.robot_id:
            self.invalid(f"dropped step feedback for {clean(msg['robot'], 80)} on {self.feedback_topic}")
            return
        step, report = self.step, self.report
        if step is None or report is None or msg["step"] != step.index:
            return  # a late answer to a step cancelled or already done
        if msg["status"] in ("done", "failed"):
            self.step = None
        try:
            pose = Pose.from_json(msg.get("pose"))
        except (KeyError, TypeError, ValueError):
            pose = None
        report(Report(msg["step"], msg["status"], msg.get("region"), tuple(msg.get("actions") or ()), pose,
                      str(msg.get("reason") or ""), msg.get("progress")))
