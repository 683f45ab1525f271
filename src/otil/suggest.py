"""The closest valid names to a mistyped one, for error messages (``did you mean ...?``)."""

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
