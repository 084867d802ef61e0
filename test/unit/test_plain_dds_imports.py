"""The DDS tests' hostile side has no project code: test/helpers/plain_dds.py (and the flooder script built on it)
import the standard library and cyclonedds only, so what they publish shows what the middleware alone lets through."""

import ast
import sys
from pathlib import Path

import pytest

HELPERS = Path(__file__).resolve().parents[1] / "helpers"


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


@pytest.mark.parametrize("name, allowed", [
    ("plain_dds.py", set()),
    ("sig_flood_proc.py", {"helpers.plain_dds"}),
])
def test_the_plain_dds_side_imports_no_project_code(name, allowed):
    found = _imports(HELPERS / name)
    foreign = {m for m in found if m.split(".")[0] not in ("cyclonedds", "__future__") and m not in allowed
               and m.split(".")[0] not in sys.stdlib_module_names}
    assert not foreign, foreign
    assert not any(m.startswith("taskupdate_ros") for m in found)
