"""The error lines of a CLI's stderr (tests that hold a user error to one line)."""

from __future__ import annotations

NOTICE = "security: libsodium unavailable"  # security/ed25519.py: a run without libsodium says so once


def error_lines(stderr: str) -> list[str]:
    """The lines of ``stderr``, less the one notice of a run without libsodium (TASKUPDATE_NO_SODIUM or PyNaCl
    missing), which is not an error of the command."""
    return [ln for ln in stderr.strip().splitlines() if not ln.startswith(NOTICE)]
