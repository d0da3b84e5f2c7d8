"""Uniform random samples of a grid's units, and the run time such a sample measures.

``mjembodied benchmark ... --sample N`` runs ``sample(units, N, seed)``: N units drawn
uniformly without replacement from the whole grid (``numpy.random.default_rng(seed)``), in
plan order; the same command draws the same N, so a stopped sample resumes. A uniform sample
measures the grid's run time without a cost model: ``sampled_estimate`` = the grid's unit
count × the sample's mean CPU seconds a unit, with a 95 % confidence interval (normal
approximation, finite-population correction). Unlike ``--limit N`` (the first N units: one
house, the nearest spawn), it sees every method, spawn, navigator and ablation in
proportion.
"""

from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054


def sample(units, n: int, seed: int = 0) -> list:
    """``n`` of ``units`` (all of them when fewer), drawn uniformly without replacement with
    ``numpy.random.default_rng(seed)``, in their plan order."""
    units = list(units)
    if n < 1:
        raise ValueError(f"--sample must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    picked = rng.choice(len(units), size=min(int(n), len(units)), replace=False)
    return [units[i] for i in sorted(picked.tolist())]


def sampled_estimate(units, n: int, seed: int, rows, workers: int = 1) -> dict:
    """The run time of ``units`` from the measured rows of their ``sample(units, n, seed)``:
    {"sampled", "measured", "mean_cpu_s", "cpu_s", "cpu_ci" (low, high), "wall_s" (at
    ``workers`` ideal processes)}; ValueError when fewer than 2 sampled units are measured."""
    units = list(units)
    keys = {u.key for u in sample(units, n, seed)}
    cpu = [float(r["timing"]["cpu_s"]) for r in rows
           if r.get("key") in keys and (r.get("timing") or {}).get("cpu_s") is not None]
    if len(cpu) < 2:
        raise ValueError(f"only {len(cpu)} of the {len(keys)} sampled units are measured; run "
                         f"the same command without --estimate first (it runs the sample)")
    m, big = len(cpu), len(units)
    mean = sum(cpu) / m
    sd = math.sqrt(sum((c - mean) ** 2 for c in cpu) / (m - 1))
    half = Z95 * sd / math.sqrt(m) * math.sqrt(max(0.0, 1 - m / big)) * big
    total = mean * big
    return {"sampled": len(keys), "measured": m, "mean_cpu_s": mean, "cpu_s": total,
            "cpu_ci": (max(0.0, total - half), total + half),
            "wall_s": total / max(1, workers), "workers": max(1, workers)}
