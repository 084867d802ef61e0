"""Which operator `taskupdate demo` injects as (cli/demo_cmd.demo_member): its own ``demo`` key where the keystore
has one, else the ``operator`` of a `taskupdate keys init` keystore, unless the dashboard (which signs as
``operator``) runs too; a keystore with neither is one line saying how to make one."""

from __future__ import annotations

import pytest

from taskupdate_ros.cli.demo_cmd import demo_member
from taskupdate_ros.errors import TaskUpdateError
from taskupdate_ros.security.keys import write_keystore

ROBOTS = ["robot1", "robot2"]


def test_the_default_keys_init_keystore_gives_the_operator(tmp_path):
    write_keystore(tmp_path, ROBOTS)  # what `taskupdate keys init` writes: the robots and "operator"
    assert demo_member(str(tmp_path), dashboard=False) == "operator"
    with pytest.raises(TaskUpdateError, match="--operator demo --operator operator"):
        demo_member(str(tmp_path), dashboard=True)


def test_a_demo_key_is_used_when_there(tmp_path):
    write_keystore(tmp_path, ROBOTS, ["demo", "operator"])  # the demo's throw-away keystore
    assert demo_member(str(tmp_path), dashboard=False) == demo_member(str(tmp_path), dashboard=True) == "demo"


def test_no_operator_key_is_one_line(tmp_path):
    write_keystore(tmp_path, ROBOTS, ["alice"])
    with pytest.raises(TaskUpdateError, match="has no operator key: .*taskupdate keys init"):
        demo_member(str(tmp_path), dashboard=False)
    (tmp_path / "operator.key").write_bytes(b"")  # a key file but no such member in the team: not an operator
    with pytest.raises(TaskUpdateError, match="no operator key"):
        demo_member(str(tmp_path), dashboard=False)
