"""A robot stack's side of the topic interface in 40 lines (docs/EXECUTION.md): answer every step at once.

    python3 docs/examples/body_client.py robot1 [KEYS_DIR]     # beside `taskupdate robot ... --executor topic`

Replace `execute` with your robot's own motion and actions.  Over DDS (the package's transport); with KEYS_DIR
(`taskupdate keys init SCENARIO --bodies --out KEYS_DIR`) it signs as robot1.body, else it runs insecure.
"""
import sys

from taskupdate_ros.nodes.messages import Codec, make
from taskupdate_ros.security import load_security
from taskupdate_ros.transport.base import make_transport, topic_name

robot = sys.argv[1]
keys = sys.argv[2] if len(sys.argv) > 2 else None
t = make_transport("dds", f"{robot}_body")
codec = Codec(load_security(member=f"{robot}.body", keys_dir=keys, insecure=keys is None), t.now)
commands, feedback = (topic_name("/taskupdate", f"{robot}/{k}") for k in ("step_command", "step_feedback"))
here = {"region": None}


def execute(cmd):  # your robot: drive to cmd["pose"] / cmd["region"], perform cmd["actions"]; True when done
    here["region"] = cmd["region"]
    return True


def reply(cmd, status, **extra):
    msg = make("step_feedback", f"{robot}.body", t.now(), robot=robot, step=cmd["step"], status=status,
               region=here["region"], **extra)
    t.publish(feedback, codec.encode("step_feedback", msg))


def on_command(data):
    cmd = codec.decode("step_command", data)  # checks the schema and the robot's signature
    if cmd["command"] == "step":
        here["region"] = here["region"] or cmd["origin"]
        ok = execute(cmd)
        reply(cmd, "done" if ok else "failed", **({} if ok else {"reason": "could not get there"}))


t.subscribe(commands, on_command)
t.spin()
