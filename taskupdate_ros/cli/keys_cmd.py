"""`taskupdate keys init SCENARIO --out DIR`: one Ed25519 key pair per robot and operator, and the team file."""

from __future__ import annotations

import argparse
from pathlib import Path

from taskupdate_ros.errors import TaskUpdateError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="keys_command", metavar="ACTION", help="init: make a keystore; show: list a team")
    init = sub.add_parser("init", help="write DIR/team.yaml (public) and DIR/<id>.key (private, mode 0600)")
    init.add_argument("scenario", help="scenario YAML: every robot of it gets a key")
    init.add_argument("--out", required=True, metavar="DIR",
                      help="keystore directory (created; existing keys are not overwritten)")
    init.add_argument("--operator", action="append", default=None, metavar="ID",
                      help="an operator who may inject tasks and cancel its own (repeatable; default: operator)")
    init.add_argument("--supervisor", action="append", default=[], metavar="ID",
                      help="an operator who may also cancel any operator's task (role supervisor; repeatable)")
    init.add_argument("--bodies", action="store_true",
                      help="also a key per robot's body, <robot_id>.body (role body: answers that robot's steps on "
                           "the topic interface; docs/EXECUTION.md)")
    show = sub.add_parser("show", help="list the members of a team file")
    show.add_argument("team", help="team file (DIR/team.yaml)")


def run(args: argparse.Namespace) -> int:
    from taskupdate_ros.security.keys import KEY_SUFFIX, TEAM_FILE, Team, write_keystore

    if args.keys_command == "show":
        team = Team.load(args.team)
        for m in sorted(team.members.values(), key=lambda m: (m.role, m.id)):
            print(f"{m.id:<20} {m.role:<9} {m.public_b64()}")
        return 0
    if args.keys_command != "init":
        raise TaskUpdateError("keys: choose an action: init SCENARIO --out DIR, or show TEAM_FILE")
    from taskupdate_ros.model import load_scenario

    scenario = load_scenario(args.scenario)
    operators = args.operator or ["operator"]
    out = Path(args.out)
    supervisors = list(args.supervisor)
    clash = sorted(set(scenario.robot_ids) & set(operators + supervisors) | set(operators) & set(supervisors))
    if clash:
        raise TaskUpdateError(f"keys init: {clash} named twice (robot, operator, supervisor)")
    bodies = [f"{r}.body" for r in scenario.robot_ids] if args.bodies else []
    members = [*scenario.robot_ids, *operators, *supervisors, *bodies]
    existing = [p.name for p in [out / TEAM_FILE, *(out / f"{i}{KEY_SUFFIX}" for i in members)] if p.exists()]
    if existing:
        raise TaskUpdateError(f"keys init: {out} already holds {', '.join(existing)}; choose another --out")
    team = write_keystore(out, scenario.robot_ids, operators, bodies, supervisors)
    print(f"keys: {len(team.members)} members ({len(scenario.robot_ids)} robots, {len(operators)} operator(s)"
          f"{f', {len(supervisors)} supervisor(s)' if supervisors else ''}"
          f"{f', {len(bodies)} bodies' if bodies else ''}); "
          f"team file {out / TEAM_FILE}, private keys {out}/<id>{KEY_SUFFIX} (mode 0600: copy each to its robot only)")
    return 0
