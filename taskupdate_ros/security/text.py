"""Remote text made safe to print: no terminal control sequences (ESC, CSI, BEL, backspace, C1 ...)."""

from __future__ import annotations

import re
import unicodedata

# C0 controls except tab, DEL, C1 controls; plus Unicode bidi overrides/isolates (they reorder a line)
_CONTROL = re.compile("[\x00-\x08\x0a-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069]")


def clean(text: object, limit: int | None = None) -> str:
    """``text`` as a printable one-line string: every control character becomes ``?``, lone surrogates too."""
    s = text if isinstance(text, str) else str(text)
    if limit is not None:
        s = s[:limit]
    s = s.encode("utf-8", "replace").decode("utf-8")
    s = _CONTROL.sub("?", s)
    if any(unicodedata.category(c) in ("Cs", "Co") for c in s):
        s = "".join("?" if unicodedata.category(c) in ("Cs", "Co") else c for c in s)
    return s
