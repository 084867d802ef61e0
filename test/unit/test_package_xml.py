"""package.xml tells rosdep about every run and test dependency of setup.py, by its rosdep key."""

from __future__ import annotations

import ast
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
# PyPI name -> rosdep key
KEYS = {"networkx": "python3-networkx", "PyYAML": "python3-yaml", "jsonschema": "python3-jsonschema",
        "matplotlib": "python3-matplotlib", "cyclonedds": "python3-cyclonedds-pip", "tqdm": "python3-tqdm",
        "cryptography": "python3-cryptography", "PyNaCl": "python3-nacl", "aiohttp": "python3-aiohttp",
        "pytest": "python3-pytest", "pytest-timeout": "python3-pytest-timeout", "pytest-xdist": "python3-pytest-xdist",
        "hypothesis": "python3-hypothesis"}
# optional at run time, with no rosdep key (setup.py): jsonschema-rs is the schema check's fast path only
NO_ROSDEP_KEY = {"jsonschema-rs"}
# selenium: only the dashboard's browser tests, which skip without it (and without chromium), as under colcon
DEV_ONLY = {"ruff", "types-PyYAML", "types-jsonschema", "types-tqdm", "types-networkx", "mypy", "import-linter",
            "selenium"}


def setup_requirements():
    tree = ast.parse((ROOT / "setup.py").read_text())
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup")
    kw = {k.arg: ast.literal_eval(k.value) for k in call.keywords if k.arg in ("install_requires", "extras_require")}

    def name(req):
        return req.split(">")[0].split("=")[0].split("<")[0].strip()

    return [name(r) for r in kw["install_requires"]], [name(r) for r in kw["extras_require"]["test"]]


def test_every_dependency_has_its_rosdep_key():
    root = ET.parse(ROOT / "package.xml").getroot()
    run = {e.text for e in root.findall("exec_depend")}
    test = {e.text for e in root.findall("test_depend")}
    install, tests = setup_requirements()
    for req in install:
        assert req in NO_ROSDEP_KEY or KEYS[req] in run, req
    for req in tests:
        assert req in DEV_ONLY or KEYS[req] in test, req
    assert {"rclpy", "std_msgs", "visualization_msgs", "geometry_msgs", "launch_ros", "rcl_interfaces"} <= run
    assert {"launch_testing", "launch_testing_ros"} <= test


def test_the_pip_key_has_a_rosdep_rule():
    rules = yaml.safe_load((ROOT / "rosdep" / "taskupdate_ros.yaml").read_text())
    assert rules["python3-cyclonedds-pip"]["ubuntu"]["pip"]["packages"] == ["cyclonedds==11.0.1"]
    assert "cyclonedds==11.0.1" in (ROOT / "setup.py").read_text()
