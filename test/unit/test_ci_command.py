""".ci/run ends with the README's test command (the whole suite on both cores: pytest-xdist, each worker on DDS
domains of its own), and the README's tier table states that command."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def readme_test_command() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"Whole test suite.*?```sh\n(.*?)\n```", text, re.S)
    assert m, "README.md: no 'Whole test suite' block"
    return m.group(1).strip()


def test_ci_run_calls_the_readmes_test_command():
    cmd = readme_test_command()
    lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()]
    assert lines[-1] == cmd, f".ci/run ends with {lines[-1]!r}, the README's test command is {cmd!r}"


def test_the_test_command_runs_every_tier_on_two_workers_by_group():
    cmd = readme_test_command()
    pytest_args = cmd.rsplit("-m pytest", 1)[1].split()
    assert "-n" in pytest_args and pytest_args[pytest_args.index("-n") + 1] == "2", cmd
    assert "--dist" in pytest_args and pytest_args[pytest_args.index("--dist") + 1] == "loadgroup", cmd  # groups
    assert not [a for a in pytest_args if a.startswith("test") or a in ("-m", "-k")], cmd  # no tier left out
