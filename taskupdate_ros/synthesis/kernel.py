"""The optional compiled kernel of the joint search (:mod:`taskupdate_ros.synthesis._jointc`).

The C extension is built by ``pip install`` where a C compiler is present (``setup.py``, an optional
extension: an install without a compiler still succeeds, without it).  :func:`load` returns the module,
or None where it does not import or ``TASKUPDATE_PURE_PYTHON=1`` asks for the reference path; then
:mod:`.joint` runs its pure-Python loop, which gives the same tables and plans, and the fallback is
logged once per process (one line saying why).
"""

from __future__ import annotations

import importlib
import logging
import os
from types import ModuleType

log = logging.getLogger("taskupdate_ros.synthesis")
ENV = "TASKUPDATE_PURE_PYTHON"
MODULE = "taskupdate_ros.synthesis._jointc"
ABI = 2  # the _jointc interface this code calls

_state: dict[str, ModuleType | None] = {}


def load() -> ModuleType | None:
    """The compiled kernel, or None (the pure-Python search; logged once)."""
    if "kernel" in _state:
        return _state["kernel"]
    mod: ModuleType | None = None
    if os.environ.get(ENV, "") not in ("", "0"):
        reason = f"{ENV} is set"
    else:
        try:
            mod = importlib.import_module(MODULE)
            reason = ""
            if getattr(mod, "ABI", None) != ABI:
                reason = f"{MODULE} has interface {getattr(mod, 'ABI', None)}, this code needs {ABI} (rebuild it)"
                mod = None
        except ImportError as exc:
            reason = f"{MODULE} does not import ({exc})"
    if mod is None:
        log.warning("synthesis: compiled joint search unavailable: %s; using the pure-Python search", reason)
    _state["kernel"] = mod
    return mod


def reset() -> None:
    """Forget the loaded kernel (tests: load again under another environment)."""
    _state.clear()
