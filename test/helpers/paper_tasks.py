"""The paper example and the extra sub-tasks the wire tests add to its new task (3 + 9 + 4 = 16 sub-tasks: a
robot's synthesis then takes seconds), shared by test/system/test_wire_dds.py and test/protocol/test_wire_local.py."""

from __future__ import annotations

from pathlib import Path

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper_example.yaml"
EXTRA = ["F(room4 & drop_off)", "F(room5 & pick_up)", "F(room2 & scan)", "F(room3 & use_camera)",
         "F(room5 & pull_lever)", "F(room1 & pick_up)", "F(room4 & use_camera)", "F(room2 & drop_off)",
         "F(room3 & scan)"]
MORE = ["F(room1 & scan)", "F(room5 & use_camera)", "F(room4 & pick_up)", "F(room2 & pull_lever)"]  # to 16
