"""The token: one turn at a time, through JSON as the distributed nodes pass it."""

from __future__ import annotations

import json
import random

import pytest

from taskupdate_ros.allocation import Token, TokenError, new_token, token_allocate, token_turn
from taskupdate_ros.allocation.random_tables import random_team
from taskupdate_ros.errors import MessageError
from taskupdate_ros.tables import RobotTables


def team3() -> list[RobotTables]:
    def t(robot, costs):
        parsed = {frozenset(int(x) for x in k.split(",") if x): float(c) for k, c in costs.items()}
        zeta = [1 if frozenset({j}) in parsed else 0 for j in range(3)]
        return RobotTables(robot, 3, zeta, parsed)
    return [t("robot1", {"": 3, "0": 5, "1": 6, "0,1": 7}), t("robot2", {"": 2, "2": 4, "1": 9, "1,2": 12}),
            t("robot3", {"": 1, "0": 9, "1": 9, "0,1": 12})]


def test_turn_by_turn_through_json_equals_token_allocate():
    rng = random.Random(2)
    for _ in range(100):
        team = random_team(rng, rng.randint(1, 5), rng.randint(0, 5), p_able=0.6, p_conflict=0.2)
        tok = new_token("t1", team[0].m, [t.robot for t in team])
        while not tok.done():
            robot = tok.next_robot()
            wire = json.dumps(tok.to_json(), allow_nan=False)  # plain JSON, no NaN / Infinity
            tok = token_turn(Token.loads(wire), next(t for t in team if t.robot == robot))
        assert tok.visited == [t.robot for t in team]
        assert tok.alpha == token_allocate(team).alpha
        alloc = Token.from_json(json.loads(tok.dumps())).allocation()
        assert alloc.total_cost == pytest.approx(token_allocate(team).total_cost)


def test_token_json_round_trip_and_contents():
    team = team3()
    tok = new_token("task-7", 3, ["robot1", "robot2", "robot3"])
    tok = token_turn(tok, team[0])
    assert tok.alpha == ["robot1", "robot1", None] and tok.next_robot() == "robot2"
    tok = token_turn(tok, team[1])
    data = tok.to_json()
    assert set(data) == {"version", "task_id", "m", "order", "alpha", "visited", "tables"}
    assert data["alpha"] == ["robot1", "robot1", "robot2"] and data["visited"] == ["robot1", "robot2"]
    assert set(data["tables"]) == {"robot1", "robot2"}
    back = Token.loads(tok.dumps())
    assert back.to_json() == data
    assert back.next_robot(alive=["robot1", "robot2"]) is None and back.next_robot() == "robot3"
    final = token_turn(back, team[2])
    assert final.done() and final.alpha == ["robot1", "robot1", "robot2"]
    assert final.allocation().total_cost == 7 + 4 + 1


def test_turn_does_not_mutate_its_input():
    team = team3()
    tok = new_token("t", 3, ["robot1", "robot2", "robot3"])
    before = tok.to_json()
    token_turn(tok, team[0])
    assert tok.to_json() == before


def valid() -> dict:
    tok = token_turn(new_token("t", 3, ["robot1", "robot2", "robot3"]), team3()[0])
    return json.loads(tok.dumps())


@pytest.mark.parametrize("mutate, message", [
    # what token.schema.json says (types, ids, sizes, repeats): the reason names the field
    (lambda d: d.pop("alpha"), "schema at \\(top level\\): 'alpha' is a required property"),
    (lambda d: d.update(m="3"), "schema at m:"),
    (lambda d: d.update(m=17), "schema at m:"),
    (lambda d: d.update(order=[]), "schema at order:"),
    (lambda d: d.update(order=["robot1", "robot1"]), "schema at order:"),
    (lambda d: d.update(task_id=5), "schema at task_id:"),
    (lambda d: d.update(task_id=""), "schema at task_id:"),
    (lambda d: d.update(version=99), "schema at version:"),
    (lambda d: d.update(visited=["robot1", "robot1"]), "schema at visited:"),
    (lambda d: d.update(tables=[]), "schema at tables:"),
    (lambda d: d["tables"]["robot1"]["costs"].update({"x": 1}), "schema at tables/robot1/costs:"),
    (lambda d: d["tables"]["robot1"].pop("zeta"), "schema at tables/robot1:"),
    # what it cannot say: α and the tables against m, the order and the turns taken
    (lambda d: d.update(alpha=["robot1"]), "3 entries"),
    (lambda d: d.update(alpha=["robot9", None, None]), "not a robot of the order"),
    (lambda d: d.update(alpha=["robot2", None, None]), "lacks 'robot2'"),
    (lambda d: d.update(visited=["robot7"]), "visited"),
    (lambda d: d["tables"]["robot1"].update(m=2), "malformed"),
    (lambda d: d["tables"]["robot1"]["costs"].update({"0,0": 1}), "malformed"),
    (lambda d: d["tables"]["robot1"]["costs"].update({"0,1": None}), "infeasible set"),
    (lambda d: d["tables"].update(robot2=d["tables"]["robot1"]), "belong to"),
])
def test_malformed_tokens_rejected(mutate, message):
    data = valid()
    mutate(data)
    with pytest.raises(TokenError, match=message) as info:
        Token.from_json(data)
    assert isinstance(info.value, ValueError) and isinstance(info.value, MessageError)


def test_non_json_and_non_object_rejected():
    for text in ("{not json", "[1, 2]", "null", '"token"'):
        with pytest.raises(TokenError):
            Token.loads(text)


def test_invalid_turns_rejected():
    team = team3()
    tok = token_turn(new_token("t", 3, ["robot1", "robot2"]), team[0])
    with pytest.raises(TokenError, match="already had its turn"):
        token_turn(tok, team[0])
    with pytest.raises(TokenError, match="not in the token's order"):
        token_turn(tok, team[2])
    with pytest.raises(TokenError, match="m=2"):
        token_turn(tok, RobotTables("robot2", 2, [0, 0], {frozenset(): 0.0}))
