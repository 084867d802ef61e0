"""allocation/ is a pure library over tables: no synthesis, model, LTL, plotting or worker processes."""

import ast
from pathlib import Path

ALLOCATION = Path(__file__).resolve().parents[2] / "taskupdate_ros" / "allocation"
FORBIDDEN = ("taskupdate_ros.synthesis", "taskupdate_ros.model", "taskupdate_ros.ltl",
             "taskupdate_ros.experiments", "taskupdate_ros.nodes", "taskupdate_ros.transport",
             "matplotlib", "tqdm", "multiprocessing", "concurrent")


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_allocation_imports_tables_only():
    files = sorted(ALLOCATION.glob("*.py"))
    assert files
    bad = {f.name: sorted(n for n in _imports(f) if any(n == x or n.startswith(x + ".") for x in FORBIDDEN))
           for f in files}
    assert not {k: v for k, v in bad.items() if v}
