"""The ``supervisor`` role (issue 25): an operator that may also cancel any operator's task.  Declared like every
role (kinds.ROLES, the team file's ``role``; kinds.CANCEL_ANY: the roles with the cancel right), made by `taskupdate
keys init --supervisor ID`, read back from the team file (security.keys.Team.cancellers), and what the committed
log's ledger is given (consensus.LedgerLimits.cancel_any: test_consensus_ledger.py)."""

from __future__ import annotations

import pytest

from taskupdate_ros.cli.main import main
from taskupdate_ros.kinds import CANCEL_ANY, KINDS, ROLES
from taskupdate_ros.security.keys import KeyError_, Team, load_security

SCENARIO = "config/paper_example.yaml"


def test_keys_init_writes_a_supervisor_the_team_file_reads_back(tmp_path, capsys):
    out = tmp_path / "keys"
    assert main(["keys", "init", SCENARIO, "--out", str(out), "--operator", "alice", "--supervisor", "boss"]) == 0
    assert "1 supervisor(s)" in capsys.readouterr().out
    team = Team.load(out / "team.yaml")
    assert team.role("boss") == "supervisor" and team.role("alice") == "operator"
    assert team.cancellers() == frozenset({"boss"})
    sec = load_security(keys_dir=str(out), member="boss", env={})  # its key signs as boss
    assert sec.member == "boss" and sec.role == "supervisor"
    assert KINDS.may_send("supervisor", "cancel") and KINDS.may_send("supervisor", "new_task")
    assert not KINDS.may_send("supervisor", "allocation") and not KINDS.may_send("robot", "cancel")
    assert CANCEL_ANY <= set(ROLES) and "operator" not in CANCEL_ANY


def test_a_keystore_without_supervisors_has_no_canceller_and_a_name_used_twice_is_one_line(tmp_path, capsys):
    out = tmp_path / "keys"
    assert main(["keys", "init", SCENARIO, "--out", str(out)]) == 0
    assert Team.load(out / "team.yaml").cancellers() == frozenset()
    assert main(["keys", "init", SCENARIO, "--out", str(tmp_path / "k2"), "--operator", "boss",
                 "--supervisor", "boss"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "['boss'] named twice" in err[0]


def test_an_unknown_role_in_a_team_file_names_the_roles(tmp_path):
    from taskupdate_ros.security.keys import write_keystore

    data = write_keystore(tmp_path / "k", ["robot1"], ["operator"], supervisors=["boss"]).to_dict()
    data["members"][0]["role"] = "admin"
    with pytest.raises(KeyError_, match="role must be one of robot, operator, supervisor, body"):
        Team.from_dict(data, "t.yaml")

