"""One owner per piece of per-task state (issue 22, item 3): a TaskRecord, TokenTrack or TaskBook field is changed
only by their own methods in nodes/tasks.py.  An AST scan of every module of taskupdate_ros/nodes and taskupdate_ros/sim
(the packages that hold records: the nodes, the simulator reading them) for writes to those fields (assignment,
augmented assignment, del, item assignment, a mutating method call) outside the owner."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import taskupdate_ros
from taskupdate_ros.nodes.tasks import TaskBook, TaskRecord, TokenTrack

PACKAGE = Path(taskupdate_ros.__file__).parent
SCANNED = ("nodes", "sim")
OWNER = PACKAGE / "nodes" / "tasks.py"
MUTATORS = {"append", "extend", "insert", "pop", "popitem", "remove", "clear", "update", "setdefault", "add",
            "discard", "sort", "reverse", "__setitem__", "__delitem__"}
# the owned names: the records' fields (and the storage behind their read-only properties)
OWNED = ({f.name for f in dataclasses.fields(TaskRecord)} | {f.name for f in dataclasses.fields(TokenTrack)}
         | {"state"} | set(vars(TaskBook())))
# attributes of other classes that share a record field's name, written where they are not records: the
# planner's plan state (ScenarioPlanner), the runner's allocation mode, a price-ahead job's tables
NOT_RECORDS = {("planner", "state"), ("self.runner", "mode"), ("job", "tables")}


def _writes(tree: ast.AST) -> list[tuple[int, str, str]]:
    """(line, base expression, field) of every write to ``<base>.<field>`` (and of ``<base>.<field>[k] = ...``,
    ``<base>.<field>.pop(...)``, ...), ``base`` not the bare ``self`` of a class of its own."""
    out: list[tuple[int, str, str]] = []

    def target(node: ast.expr) -> None:
        if isinstance(node, ast.Tuple | ast.List):
            for elt in node.elts:
                target(elt)
        elif isinstance(node, ast.Subscript):
            inner = node.value
            if isinstance(inner, ast.Attribute):
                out.append((node.lineno, ast.unparse(inner.value), inner.attr))
        elif isinstance(node, ast.Attribute):
            out.append((node.lineno, ast.unparse(node.value), node.attr))
        elif isinstance(node, ast.Starred):
            target(node.value)

    for node in ast.walk(tree):
        if isinstance(node, ast.Assign):
            for t in node.targets:
                target(t)
        elif isinstance(node, ast.AugAssign | ast.AnnAssign):
            target(node.target)
        elif isinstance(node, ast.Delete):
            for t in node.targets:
                target(t)
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in MUTATORS
              and isinstance(node.func.value, ast.Attribute)):
            out.append((node.lineno, ast.unparse(node.func.value.value), node.func.value.attr))
    return sorted(out)


def violations(source: str, module: str) -> list[str]:
    found = []
    for line, base, attr in _writes(ast.parse(source)):
        if attr not in OWNED or base == "self" or (base, attr) in NOT_RECORDS:
            continue
        found.append(f"{module}:{line}: {base}.{attr}")
    return found


def test_no_module_outside_the_owner_writes_a_task_record_or_token_track_field() -> None:
    found = []
    paths = sorted(p for pkg in SCANNED for p in (PACKAGE / pkg).rglob("*.py") if p != OWNER)
    assert len(paths) > 30 and PACKAGE / "nodes" / "robot.py" in paths
    for path in paths:
        found += violations(path.read_text(encoding="utf-8"), str(path.relative_to(PACKAGE)))
    assert not found, "per-task state written outside nodes/tasks.py (use the record's methods):\n" + "\n".join(found)


def test_the_scan_finds_each_kind_of_write() -> None:
    """The scan is not blind: each way of writing a field is reported (and a record's own methods are not)."""
    src = """
def f(rec, book):
    rec.state = 1
    rec.token.held, rec.token.hop = None, 0
    rec.gen += 1
    rec.answered["r"] = 2.0
    rec.reasons.pop(0)
    del rec.token.seen
    book.get("t").allocation = {}
    book.queue.pop(0)
    node.book.current = None
class TaskRecord:
    def finish(self):
        self.state = 2
"""
    got = violations(src, "x.py")
    assert got == ["x.py:3: rec.state", "x.py:4: rec.token.held", "x.py:4: rec.token.hop", "x.py:5: rec.gen",
                   "x.py:6: rec.answered", "x.py:7: rec.reasons", "x.py:8: rec.token.seen",
                   "x.py:9: book.get('t').allocation", "x.py:10: book.queue", "x.py:11: node.book.current"]
