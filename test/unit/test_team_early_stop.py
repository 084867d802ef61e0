"""`taskupdate team`'s early stop (``_EarlyStop``), in a child run as ``python -m`` as the team is.

1. SIGTERM and SIGINT pending together (they came while the main thread was in a long C call): Python runs the
   pending handlers by signal number, so with the default SIGINT handler its KeyboardInterrupt came first and
   SIGTERM's, still armed, raised again inside the cleanup.  Made deterministic here: both blocked, sent, then
   unblocked at once.
2. The stop landing while a string ``exec`` runs (as a module defining dataclasses is imported): a
   KeyboardInterrupt there, even caught, made CPython end a ``-m`` process with SIGINT after its clean exit
   (exit -2, nothing printed; a CI run of test_team_cli failed so)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

CHILD = textwrap.dedent("""
    import os, signal, sys, time
    from taskupdate_ros.cli.team_cmd import EarlyStop, _EarlyStop
    first, second = (getattr(signal, n) for n in sys.argv[1:3])
    early = _EarlyStop()
    try:
        try:
            signal.pthread_sigmask(signal.SIG_BLOCK, {first, second})
            os.kill(os.getpid(), first)
            os.kill(os.getpid(), second)
            # both delivered at once as they are unblocked, their handlers run together, inside a string exec
            exec("signal.pthread_sigmask(signal.SIG_UNBLOCK, {first, second}); time.sleep(5)")
            print("not stopped", flush=True)
        except (KeyboardInterrupt, EarlyStop):
            print("stopped", flush=True)
        finally:
            early.disarm()
            time.sleep(0.05)  # the cleanup: a pending handler raising here is the bug
            os.kill(os.getpid(), signal.SIGINT)  # a third stop during the cleanup: ignored
            time.sleep(0.05)
            early.close()
            os.kill(os.getpid(), signal.SIGTERM)  # and after it, through the exit
            print("cleaned", flush=True)
    except KeyboardInterrupt:
        print("interrupted the cleanup", flush=True)
        sys.exit(3)
""")


@pytest.mark.parametrize("first,second", [("SIGTERM", "SIGINT"), ("SIGINT", "SIGTERM"), ("SIGTERM", "SIGTERM")])
def test_two_pending_stops_interrupt_the_start_once_and_not_the_cleanup(tmp_path, first, second):
    (tmp_path / "early_child.py").write_text(CHILD)
    out = subprocess.run([sys.executable, "-m", "early_child", first, second], cwd=tmp_path, capture_output=True,
                         text=True, timeout=30, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, (out.returncode, out.stdout, out.stderr)
    assert out.stdout.split() == ["stopped", "cleaned"], out.stdout
    assert out.stderr == "", out.stderr  # no "Signal 15 ignored due to race condition", no traceback


def test_a_ctrl_c_after_disarm_is_a_keyboard_interrupt_as_by_default():
    child = textwrap.dedent("""
        import os, signal, time
        from taskupdate_ros.cli.team_cmd import _EarlyStop
        early = _EarlyStop()
        early.disarm()  # the transport is up
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)
            print("not stopped")
        except KeyboardInterrupt:
            print("interrupted")
    """)
    out = subprocess.run([sys.executable, "-c", child], cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert (out.returncode, out.stdout.strip()) == (0, "interrupted"), (out.returncode, out.stdout, out.stderr)
