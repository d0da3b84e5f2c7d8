"""Confidence intervals for the benchmark tables."""

from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054


def wilson(successes: int, n: int) -> tuple[float, float, float]:
    """Proportion and its 95 % Wilson score interval (works at 0 % and 100 %)."""
    if n == 0:
        return float("nan"), float("nan"), float("nan")
    p = successes / n
    den = 1 + Z95 ** 2 / n
    centre = (p + Z95 ** 2 / (2 * n)) / den
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95 ** 2 / (4 * n * n)) / den
    # at 0 % and 100 % the bound equals p; rounding may put it 1e-17 on the wrong side
    return p, min(p, centre - half), max(p, centre + half)


def mean_ci(values) -> tuple[float, float]:
    """Mean and the half-width of its 95 % normal-approximation interval."""
    v = np.asarray(list(values), dtype=float)
    if v.size == 0:
        return float("nan"), float("nan")
    half = Z95 * v.std(ddof=1) / math.sqrt(v.size) if v.size > 1 else float("nan")
    return float(v.mean()), float(half)
