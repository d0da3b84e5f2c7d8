"""Helpers for error messages that say how to fix the problem."""

from __future__ import annotations

import difflib


def did_you_mean(word, choices, cutoff: float = 0.6) -> str:
    """``"did you mean 'a', 'b'?"`` for the (at most 3) ``choices`` closest to ``word``, or
    ``""`` when none is close enough (``cutoff`` as in :func:`difflib.get_close_matches`)."""
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=3, cutoff=cutoff)
    return f"did you mean {', '.join(map(repr, close))}?" if close else ""
