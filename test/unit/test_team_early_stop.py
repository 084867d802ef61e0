"""`taskupdate team`'s early stop (``_EarlyStop``) when SIGTERM and SIGINT are pending together.

A CI run had SIGTERM then SIGINT 50 ms apart reach a team whose main thread was in a long C call: Python then ran
the pending handlers by signal number, SIGINT's (the default one) first, and SIGTERM's, still armed, raised a
second KeyboardInterrupt inside the cleanup, which ended the process with -2.  Here the two are made pending
together deterministically: blocked, sent, then unblocked at once, in a child process with the real handlers."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

CHILD = textwrap.dedent("""
    import os, signal, sys, time
    from taskupdate_ros.cli.team_cmd import _EarlyStop
    first, second = (getattr(signal, n) for n in sys.argv[1:3])
    early = _EarlyStop()
    try:
        try:
            signal.pthread_sigmask(signal.SIG_BLOCK, {first, second})
            os.kill(os.getpid(), first)
            os.kill(os.getpid(), second)
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {first, second})  # both delivered now, handled together
            time.sleep(5)
            print("not stopped", flush=True)
        except KeyboardInterrupt:
            print("stopped", flush=True)
        finally:
            early.disarm()
            time.sleep(0.05)  # the cleanup: a pending handler raising here is the bug
            os.kill(os.getpid(), signal.SIGINT)  # a third stop during the cleanup: ignored
            time.sleep(0.05)
            print("cleaned", flush=True)
    except KeyboardInterrupt:
        print("interrupted the cleanup", flush=True)
        sys.exit(3)
""")


@pytest.mark.parametrize("first,second", [("SIGTERM", "SIGINT"), ("SIGINT", "SIGTERM"), ("SIGTERM", "SIGTERM")])
def test_two_pending_stops_interrupt_the_start_once_and_not_the_cleanup(first, second):
    out = subprocess.run([sys.executable, "-c", CHILD, first, second], cwd=ROOT, capture_output=True, text=True,
                         timeout=30)
    assert out.returncode == 0, (out.returncode, out.stdout, out.stderr)
    assert out.stdout.split() == ["stopped", "cleaned"], out.stdout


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
