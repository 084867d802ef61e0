"""Token-based allocation: the paper's Alg. 3, one robot's turn at a time.

The token is the state passed from robot to robot.  It holds α (``alpha[j]`` = robot id holding
sub-task j, ``None`` while unassigned), the robot order, the robots that have already had their
turn (``visited``) and the tables (ζ_k, Γ_k) of every visited robot, so that a later robot i can
run update_assignment against any holder k (PAPER_NOTES 7) and the last robot can price the final
assignment (or compute the exact optimum, which needs every table).  It serializes to plain JSON
(``to_json`` / ``from_json``), which is what the distributed nodes send.

One turn of robot i (:func:`token_turn`):

1. **Self-assignment** (Alg. 3 lines 3-5).  The paper assigns i to every unassigned sub-task it can
   do.  Two sub-tasks feasible alone can be infeasible together (Γ_i = ∞, PAPER_NOTES 6), and a
   robot must never hold an infeasible set.  Decision: i takes the *largest* subset of the
   unassigned sub-tasks it can do whose union with what it already holds is feasible; among the
   largest, the cheapest; among equally cheap, the first in index order.  When the paper's choice
   (all of them) is feasible it is the unique largest subset, so this is exactly Alg. 3.
2. **Conflict resolution** (lines 6-16).  For each sub-task j that i can do (ζ_i[j] = 1) held by
   another robot k not compared yet, in index order and reading α as it changes:
   conflicts = satis_i ∩ assigned_k and update_assignment tries every split of the conflicts
   between i and k: i holds assigned_i ∪ C, k holds assigned_k \\ C for every C ⊆ conflicts.  k is
   only ever asked for a subset of what it holds (PAPER_NOTES 7), i keeps what it holds; a split
   is admissible only if both sets are feasible; the cheapest Γ_i + Γ_k wins, a tie keeps the
   current split (C = ∅, always admissible).

Known gap (tested in test_allocation_token.py): the paper claims the token finds an assignment
for every sub-task whenever one exists.  With feasibility enforced that does not hold: a robot
that had to leave a sub-task unassigned during self-assignment never gets it back, and later
robots can only take sub-tasks from holders, never hand theirs on.
"""

from __future__ import annotations

import functools
import json
import math
import re
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import combinations
from typing import Any

from taskupdate_ros import resources
from taskupdate_ros.allocation.result import Allocation, allocation_from_alpha, check_tables
from taskupdate_ros.allocation.wire import digest_of
from taskupdate_ros.errors import MessageError
from taskupdate_ros.tables import RobotTables

TOKEN_VERSION = 1  # the full form (to_json): every visited robot's tables inline (offline use, tests)
WIRE_VERSION = 2  # the wire form (to_wire): digests of the tables, which travel on their own topic
TOKEN_SCHEMA = "token.schema.json#/$defs/token"  # the full token object
WIRE_SCHEMA = "token.schema.json#/$defs/wire_token"  # the token object inside the token message


class TokenError(MessageError, ValueError):
    """A malformed token (bad JSON, wrong types, inconsistent α / tables) or an invalid turn."""


class TablesMissing(TokenError):
    """A wire token names tables (by digest) that the receiver has not received yet: ``missing`` robots."""

    def __init__(self, task_id: str, missing: list[str]) -> None:
        self.missing = missing
        super().__init__(f"token of {task_id} relies on tables not received yet from {', '.join(missing)}")


@dataclass
class Token:
    """α plus everything later robots need; see the module docstring."""

    task_id: str
    m: int
    order: list[str]
    alpha: list[str | None] = field(default_factory=list)
    visited: list[str] = field(default_factory=list)
    tables: dict[str, RobotTables] = field(default_factory=dict)
    digests: dict[str, str] = field(default_factory=dict)  # robot -> digest of its encoded tables (cache)

    def __post_init__(self) -> None:
        if not self.alpha:
            self.alpha = [None] * self.m

    # --- queries --------------------------------------------------------------------------------
    def assigned(self, robot: str) -> list[int]:
        return [j for j, r in enumerate(self.alpha) if r == robot]

    def holders(self) -> list[str]:
        return [r for r in self.order if r in set(self.alpha)]

    def done(self, alive: Iterable[str] | None = None) -> bool:
        """Every robot of the order (or of ``alive``) has had its turn."""
        return self.next_robot(alive) is None

    def next_robot(self, alive: Iterable[str] | None = None) -> str | None:
        """The first robot of ``order`` not visited yet (restricted to ``alive`` if given), else None."""
        live = None if alive is None else set(alive)
        seen = set(self.visited)
        for r in self.order:
            if r not in seen and (live is None or r in live):
                return r
        return None

    def allocation(self, timings: Mapping[str, float] | None = None) -> Allocation:
        """The allocation α describes, priced with the carried tables (the visited robots, in order)."""
        tables = [self.tables[r] for r in self.order if r in self.tables]
        return allocation_from_alpha("token", self.alpha, tables, timings)

    def copy(self) -> Token:
        return Token(self.task_id, self.m, list(self.order), list(self.alpha), list(self.visited), dict(self.tables),
                     dict(self.digests))

    def digest(self, robot: str) -> str:
        """The digest of ``robot``'s carried tables (computed once)."""
        d = self.digests.get(robot)
        if d is None:
            d = self.digests[robot] = digest_of(self.tables[robot])
        return d

    # --- wire -------------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {
            "version": TOKEN_VERSION,
            "task_id": self.task_id,
            "m": self.m,
            "order": list(self.order),
            "alpha": list(self.alpha),
            "visited": list(self.visited),
            "tables": {r: self.tables[r].to_json() for r in self.order if r in self.tables},
        }

    def to_wire(self) -> dict[str, Any]:
        """The token message's ``token``: α, order, visited and the digests of the tables it relied on."""
        return {
            "version": WIRE_VERSION,
            "task_id": self.task_id,
            "m": self.m,
            "order": list(self.order),
            "alpha": list(self.alpha),
            "visited": list(self.visited),
            "digests": {r: self.digest(r) for r in self.order if r in self.tables},
        }

    @staticmethod
    def from_wire(data: Any, tables: Callable[[str], tuple[str, RobotTables] | None], *,
                  schema_checked: bool = False) -> Token:
        """Parse a wire token; ``tables(robot)`` gives (digest, tables) of what that robot published for this
        task, or None.  Raises :class:`TablesMissing` when some named tables have not arrived, and
        :class:`TokenError` when one does not match its digest or the token is inconsistent."""
        violation = None if schema_checked else resources.first_violation(WIRE_SCHEMA, data)
        if violation is not None:
            raise TokenError(f"token violates its schema {violation}")
        Token.id_check(data)
        known = set(data["order"])
        carried: dict[str, RobotTables] = {}
        missing = []
        for r, want in data["digests"].items():
            if r not in known:
                raise TokenError(f"token names tables of {r!r}, not a robot of its order")
            got = tables(r)
            if got is None:
                missing.append(r)
            elif got[0] != want:
                raise TokenError(f"token names tables of {r!r} with digest {want[:12]}..., but {r!r} signed "
                                 f"{got[0][:12]}...")
            else:
                carried[r] = got[1]
        if missing:
            raise TablesMissing(str(data["task_id"]), sorted(missing))
        return Token._build(data, carried, dict(data["digests"]))

    @staticmethod
    def id_check(data: Any) -> None:
        """Every id of a wire token matches the id pattern (the wire schema leaves this to here: a $ref per
        item makes its validation 5x slower at n = 100)."""
        id_ok = _id_pattern().fullmatch
        for key in ("order", "visited", "digests"):
            bad = next((r for r in data[key] if not id_ok(r)), None)
            if bad is not None:
                raise TokenError(f"token {key} names {str(bad)[:80]!r}, not a valid id")

    def dumps(self) -> str:
        return json.dumps(self.to_json(), separators=(",", ":"), allow_nan=False)

    @staticmethod
    def loads(text: str | bytes) -> Token:
        try:
            data = json.loads(text)
        except (ValueError, TypeError) as exc:
            raise TokenError(f"token is not valid JSON: {exc}") from None
        return Token.from_json(data)

    @staticmethod
    def from_json(data: Any, *, schema_checked: bool = False) -> Token:
        """Parse and validate a token object; raises :class:`TokenError` with the reason.

        First the JSON Schema ``token.schema.json#/$defs/token`` (types, ids, m, order and visited
        without repeats): tokens also come from :meth:`loads` and from callers that decoded no message.
        ``schema_checked=True`` skips it for data that already passed it (the ``token`` of a decoded
        token message; for 10 robots x 2^10 subsets the schema takes about 0.1 s).  Then by hand what a
        schema cannot say: α and the tables against m and the order, every holder has had its turn and
        holds a feasible set."""
        violation = None if schema_checked else resources.first_violation(TOKEN_SCHEMA, data)
        if violation is not None:
            raise TokenError(f"token violates its schema {violation}")
        tables: dict[str, RobotTables] = {}
        known = set(data["order"])
        for r, raw in data["tables"].items():
            if r not in known:
                raise TokenError(f"token carries tables of unknown robot {r!r}")
            try:
                tables[r] = RobotTables.from_json(raw)
            except ValueError as exc:  # zeta or a subset key against m, a repeated index
                raise TokenError(f"token tables of {r!r} are malformed: {exc}") from None
        return Token._build(data, tables, {})

    @staticmethod
    def _build(data: Any, tables: dict[str, RobotTables], digests: dict[str, str]) -> Token:
        """What a schema cannot say: α and the tables against m and the order, every holder has had its
        turn and holds a feasible set."""
        m = int(data["m"])  # the schema admits 3.0 as an integer
        task_id, order, alpha, visited = (data[k] for k in ("task_id", "order", "alpha", "visited"))
        if len(alpha) != m:
            raise TokenError(f"token alpha must be a list of {m} entries, got {len(alpha)}")
        known = set(order)
        for j, r in enumerate(alpha):
            if r is not None and r not in known:
                raise TokenError(f"token alpha[{j}] = {r!r} is not a robot of the order")
        for j, r in enumerate(visited):
            if r not in known:
                raise TokenError(f"token visited[{j}] = {r!r} is not a robot of the order")
        for r, t in tables.items():
            if t.robot != r:
                raise TokenError(f"token tables under {r!r} belong to {t.robot!r}")
            if t.m != m:
                raise TokenError(f"token tables of {r!r} have m={t.m}, token has m={m}")
            if r not in visited:
                raise TokenError(f"token carries tables of {r!r}, a robot that has not had its turn")
        for j, r in enumerate(alpha):
            if r is not None and r not in tables:
                raise TokenError(f"token alpha[{j}] = {r!r} but the token lacks {r!r}'s tables")
            if r is not None and r not in visited:
                raise TokenError(f"token alpha[{j}] = {r!r}, a robot that has not had its turn")
        token = Token(task_id, m, list(order), list(alpha), list(visited), tables, digests)
        for r in token.holders():
            if not math.isfinite(tables[r].cost(token.assigned(r))):
                raise TokenError(f"token makes {r!r} hold an infeasible set {token.assigned(r)}")
        return token


@functools.cache
def _id_pattern() -> re.Pattern[str]:
    return re.compile(resources.load_schema("common.schema.json")["$defs"]["id"]["pattern"])


def new_token(task_id: str, m: int, order: Sequence[str]) -> Token:
    """A fresh token: nothing assigned, nobody visited."""
    return Token.from_json({"task_id": task_id, "m": m, "order": list(order), "alpha": [None] * m,
                            "visited": [], "tables": {}})


# --- one turn ---------------------------------------------------------------------------------------

def _subsets(items: Sequence[int]) -> Iterable[tuple[int, ...]]:
    for size in range(len(items) + 1):
        yield from combinations(items, size)


def self_assign(held: Sequence[int], candidates: Sequence[int], tables: RobotTables) -> list[int]:
    """The largest subset of ``candidates`` that keeps ``held ∪ subset`` feasible; cheapest, then first."""
    base = frozenset(held)
    cand = frozenset(candidates)
    best: tuple[int, float, list[int]] | None = None
    for s, c in tables.costs.items():  # only feasible table entries can be chosen: scan the table
        if not math.isfinite(c) or not base <= s or not (s - base) <= cand:
            continue
        extra = sorted(s - base)
        key = (-len(extra), c, extra)
        if best is None or key < best:
            best = key
    return [] if best is None else best[2]


def update_assignment(alpha: list[str | None], i: str, k: str, conflicts: Sequence[int],
                      tables_i: RobotTables, tables_k: RobotTables) -> list[str | None]:
    """The paper's update_assignment: the cheapest admissible split of ``conflicts`` between i and k.

    i keeps what it holds and may take any C ⊆ conflicts from k; both resulting sets must be
    feasible; minimal Γ_i + Γ_k wins, ties keep the current split.  Returns the new α.
    """
    held_i = frozenset(j for j, r in enumerate(alpha) if r == i)
    held_k = frozenset(j for j, r in enumerate(alpha) if r == k)
    best_c: tuple[int, ...] = ()
    best_cost = tables_i.cost(held_i) + tables_k.cost(held_k)
    for c in _subsets(sorted(conflicts)):
        if not c:
            continue
        cost = tables_i.cost(held_i | set(c)) + tables_k.cost(held_k - set(c))
        if cost < best_cost:  # strict: ties keep the earlier (smaller) split
            best_c, best_cost = c, cost
    new = list(alpha)
    for j in best_c:
        new[j] = i
    return new


def token_turn(token: Token, tables_i: RobotTables) -> Token:
    """Robot ``tables_i.robot``'s turn of Alg. 3 on ``token``; returns a new token (the input is unchanged)."""
    i = tables_i.robot
    if tables_i.m != token.m:
        raise TokenError(f"robot {i!r} has tables for m={tables_i.m}, the token's task has m={token.m}")
    if i not in token.order:
        raise TokenError(f"robot {i!r} is not in the token's order {token.order}")
    if i in token.visited:
        raise TokenError(f"robot {i!r} has already had its turn on token {token.task_id!r}")
    tok = token.copy()
    tok.tables[i] = tables_i
    tok.visited.append(i)
    zeta = tables_i.zeta
    alpha = tok.alpha
    # lines 3-5: self-assignment, never to an infeasible set (decision 6)
    free = [j for j in range(tok.m) if zeta[j] and alpha[j] is None]
    for j in self_assign(tok.assigned(i), free, tables_i):
        alpha[j] = i
    # lines 6-16: conflict resolution against each other holder, once each
    compared: set[str] = set()
    satis_i = {j for j in range(tok.m) if zeta[j]}
    for j in range(tok.m):
        k = alpha[j]
        if not zeta[j] or k is None or k == i or k in compared:
            continue
        conflicts = sorted(satis_i & set(tok.assigned(k)))
        alpha = update_assignment(alpha, i, k, conflicts, tables_i, tok.tables[k])
        compared.add(k)
    tok.alpha = alpha
    return tok


def token_allocate(tables_list: Sequence[RobotTables], task_id: str = "offline") -> Allocation:
    """Run the token through every robot in the given order; the result's timing is ``allocation``."""
    m = check_tables(tables_list)
    t0 = time.perf_counter()
    tok = new_token(task_id, m, [t.robot for t in tables_list])
    for t in tables_list:
        tok = token_turn(tok, t)
    elapsed = time.perf_counter() - t0
    return allocation_from_alpha("token", tok.alpha, tables_list, {"allocation": elapsed})
