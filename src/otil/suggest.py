"""Reading what a user typed: the closest valid names to a mistyped one, for error messages (``did you mean
...?``), and a flag's text as a bool."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def did_you_mean(name: str, valid: Iterable[str], *, n: int = 3) -> str:
    """`` (did you mean 'a' or 'b'?)`` for the names of ``valid`` close to ``name`` (difflib's ratio >= 0.6,
    case ignored), or an empty string when none is close."""
    valid = list(valid)
    lower = {v.lower(): v for v in valid}
    close = [lower[c] for c in difflib.get_close_matches(str(name).lower(), list(lower), n=n)]
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"


def boolean(value: object) -> bool:
    """A flag's or a variant's text as a bool: true / false, on / off, yes / no, 1 / 0 (a bool as it is)."""
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("true", "on", "yes", "1"):
        return True
    if text in ("false", "off", "no", "0"):
        return False
    raise ValueError(f"not a boolean: {value!r} (use true or false)")
