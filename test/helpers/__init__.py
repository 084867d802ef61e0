"""Helpers shared by the test tiers (and by bench/ scripts, which put test/ on sys.path).

Imported as ``from helpers.local_team import LocalTeam``: test/ is on pytest's ``pythonpath`` (pyproject.toml).
reliability_procs.py is also run as a script by file path; it puts test/ on sys.path itself.
"""
