"""The README's "Without ROS 2" commands run as written and give the allocation the README promises.

The block is read from README.md itself (so the test follows the text): the three robots in the background,
then the inject and watch lines in order, on an isolated DDS domain with the loopback profile.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

from helpers.dds_domain import pick_domain

ROOT = Path(__file__).resolve().parents[2]


def readme_block() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Without ROS 2", 1)[1]
    block = section.split("```sh", 1)[1].split("```", 1)[0]
    return [ln for ln in block.splitlines() if ln.startswith("taskupdate ") or ln.startswith("kill ")]


def taskupdate() -> list[str]:
    script = Path(sys.executable).parent / "taskupdate"
    return [str(script)] if script.exists() else [sys.executable, "-m", "taskupdate_ros.cli.main"]


def test_without_ros_block_runs_as_written_and_gives_the_promised_alpha(tmp_path):
    lines = readme_block()
    keys = [ln for ln in lines if ln.startswith("taskupdate keys")]
    robots = [ln for ln in lines if ln.startswith("taskupdate robot")]
    rest = [ln for ln in lines if not ln.startswith(("taskupdate robot", "taskupdate keys", "kill "))]
    assert len(robots) == 3 and all(ln.rstrip().endswith("&") for ln in robots)
    promised = re.search(r"alpha (\[[^\]]+\])", rest[0])
    assert promised, rest[0]
    env = {**os.environ, "ROS_DOMAIN_ID": str(pick_domain()),
           "CYCLONEDDS_URI": (ROOT / "config" / "cyclonedds_localhost.xml").as_uri()}
    env.pop("TASKUPDATE_TRANSPORT", None)
    assert len(keys) == 1 and "--out keys" in keys[0], keys  # then `export TASKUPDATE_KEYS=$PWD/keys`
    args = shlex.split(keys[0], comments=True)[1:]
    args[args.index("--out") + 1] = str(tmp_path / "keys")  # not into the checkout
    made = subprocess.run(taskupdate() + args, cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    env["TASKUPDATE_KEYS"] = str(tmp_path / "keys")
    procs = [subprocess.Popen(taskupdate() + shlex.split(ln.rstrip().rstrip("&"), comments=True)[1:], cwd=ROOT,
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for ln in robots]
    try:
        outputs = []
        for ln in rest:
            out = subprocess.run(taskupdate() + shlex.split(ln, comments=True)[1:], cwd=ROOT, env=env,
                                 capture_output=True, text=True, timeout=90)
            assert out.returncode == 0, (ln, out.stderr[-2000:])
            outputs.append(out.stdout)
        alpha = promised.group(1)
        assert f"alpha: {alpha}" in outputs[0], outputs[0]
        assert "alpha: [robot" in outputs[1], outputs[1]  # the robots move on by then: whoever is cheapest
        assert all(r in outputs[2] for r in ("robot1", "robot2", "robot3")), outputs[2]
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
