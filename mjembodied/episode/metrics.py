"""EQA navigation and answering metrics, geodesic, as in the EmbodiedQA code (Das et al.).

For one episode with poses p_0 (spawn) … p_T (end) and the geodesic distance d(·) to the
target's viewing area:

- ``d_0`` = d(p_0), ``d_T`` = d(p_T), ``d_delta`` = d_0 − d_T, ``d_min`` = min_t d(p_t);
- ``r_T`` = 1 if p_T is inside the target room, ``r_e`` = 1 if any p_t is (NaN when the
  episode has no target room);
- ``stop`` = 1 if the agent chose to stop (0 when the step limit ended the episode);
- ``ep_len`` = number of actions taken;
- ``accuracy`` = 1 if the answer equals the ground truth (NaN when the task has none);
- ``success`` = stopped with d_T ≤ ``success_distance``; ``spl`` = success · ℓ / max(p, ℓ)
  with ℓ = d_0 (shortest geodesic path) and p the length actually driven (Anderson et al.).
"""

from __future__ import annotations

import math

import numpy as np

METRICS = ("accuracy", "d_0", "d_T", "d_delta", "d_min", "r_T", "r_e", "stop", "ep_len",
           "success", "spl", "path_length")


def episode_metrics(poses, distances, in_room, stopped: bool, n_actions: int,
                    correct: bool | None, success_distance: float) -> dict:
    """Metrics of one episode. ``poses`` (T+1, 3), ``distances`` (T+1,) geodesic metres,
    ``in_room`` (T+1,) bool or None (no target room), ``correct`` None when not answered."""
    d = np.asarray(distances, dtype=float)
    xy = np.asarray(poses, dtype=float)[:, :2]
    path = float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))) if len(xy) > 1 else 0.0
    d0, dT = float(d[0]), float(d[-1])
    success = bool(stopped and dT <= success_distance)
    spl = float(success) * (d0 / max(path, d0) if max(path, d0) > 0 else 1.0)
    room = None if in_room is None else np.asarray(in_room, bool)
    return {
        "accuracy": math.nan if correct is None else float(bool(correct)),
        "d_0": d0, "d_T": dT, "d_delta": d0 - dT, "d_min": float(d.min()),
        "r_T": math.nan if room is None else float(room[-1]),
        "r_e": math.nan if room is None else float(room.any()),
        "stop": float(bool(stopped)), "ep_len": int(n_actions),
        "success": float(success), "spl": spl, "path_length": path,
    }


def aggregate(rows) -> dict:
    """Mean of each metric over episodes (NaNs ignored) and the episode count."""
    rows = list(rows)
    out = {"episodes": len(rows)}
    for k in METRICS:
        vals = np.array([r[k] for r in rows if k in r], dtype=float)
        vals = vals[np.isfinite(vals)]
        out[k] = float(vals.mean()) if vals.size else math.nan
    return out
