"""Helpers for error messages that say how to fix the problem.

:func:`did_you_mean` is the one nearest-name hint of every "unknown X" error in the project
(tasks, houses, agents, cameras, textures, meshes, categories, colours, options, ...): one
format, one closeness cutoff (:data:`CUTOFF`). Standard library only.
"""

from __future__ import annotations

import difflib

CUTOFF = 0.6
"""Least :class:`difflib.SequenceMatcher` ratio (case-insensitive) for a choice to be named."""
MAX_SUGGESTIONS = 3


def close_matches(word, choices) -> list[str]:
    """The (at most :data:`MAX_SUGGESTIONS`) ``choices`` closest to ``word``, closest first.

    A choice is close when its case-insensitive similarity ratio to ``word`` is at least
    :data:`CUTOFF`, or when it contains ``word`` (3 characters or more, e.g. ``"ego"`` for
    ``"robot/ego"``); ties keep the order of ``choices``. Non-strings compare as text.
    """
    word = str(word)
    low = word.lower()
    scored = []
    for i, choice in enumerate(dict.fromkeys(str(c) for c in choices)):
        c = choice.lower()
        score = difflib.SequenceMatcher(None, low, c).ratio()
        if len(low) >= 3 and low in c:
            score = max(score, CUTOFF + 1e-9)
        if score >= CUTOFF and choice != word:
            scored.append((-score, i, choice))
    return [c for _, _, c in sorted(scored)[:MAX_SUGGESTIONS]]


def did_you_mean(word, choices) -> str:
    """``"did you mean 'a', 'b'?"`` naming the :func:`close_matches` of ``word``, or ``""``
    when none is close. Callers append it to their message after ``"; "``."""
    close = close_matches(word, choices)
    return f"did you mean {', '.join(map(repr, close))}?" if close else ""
