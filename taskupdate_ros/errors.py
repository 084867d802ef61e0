"""Error types shared by every layer: one base class, so the CLI can print one line and exit 2."""


class TaskUpdateError(Exception):
    """Base of every user-facing error (bad formula, bad scenario, bad message, ...)."""


class InputError(TaskUpdateError, ValueError):
    """A library call given a value it cannot use (an unknown method or backend, a negative cost, ...), refused
    before any work starts.  Also a ``ValueError``, as it was before the package had its own types."""


class InputTypeError(InputError, TypeError):
    """A library call given an argument of the wrong type (also a ``TypeError``)."""


class LTLSyntaxError(TaskUpdateError):
    """A formula that does not parse; ``column`` is 1-based, ``text`` the input."""

    def __init__(self, message: str, text: str = "", column: int = 0):
        self.message, self.text, self.column = message, text, column
        where = f" at column {column}" if column else ""
        super().__init__(f"LTL syntax error{where}: {message}" + (f" in {_excerpt(text, column)}" if text else ""))


def _excerpt(text: str, column: int, width: int = 60) -> str:
    """``text`` quoted, or for a long formula the part around ``column`` and the length (one short line)."""
    if len(text) <= width:
        return repr(text)
    start = max(0, min(column - 1 - width // 2, len(text) - width))
    part = text[start:start + width]
    return (f"{'...' if start else ''}{part!r}{'...' if start + width < len(text) else ''} "
            f"(a formula of {len(text)} characters)")


class ScenarioError(TaskUpdateError):
    """A scenario file that is invalid; the message names file, key path and problem."""


class MessageError(TaskUpdateError):
    """A middleware message that is malformed, too large or violates its schema."""
