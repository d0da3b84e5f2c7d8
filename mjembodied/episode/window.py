"""The frames of an episode kept for its answer (torch-free, shared by every runner)."""

from __future__ import annotations


def keep_window(kept: list, new, n: int = 5) -> list:
    """``kept`` + ``new``, trimmed to what any answerer reads: an episode's first frame (EVR's
    target definition) and its last ``n`` frames (all of them while there are ≤ ``n + 1``)."""
    kept = list(kept) + [new]
    return kept if len(kept) <= n + 1 else [kept[0]] + kept[-n:]
