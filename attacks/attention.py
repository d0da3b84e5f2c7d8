"""Trajectory attention (paper Sec. 4.1): which of the views an agent read drove its decision.

Grad-CAM over time. For each view ``t`` of the trajectory ``H`` the victim read, with
``Z_t`` the feature maps ``(r, u, v)`` of a chosen encoder layer for that view,

    w_t = ReLU( Σ_n (1 / uv) Σ_ij ∂P(y | H) / ∂Z^n_ij,t ),        w̄_t = (w_t − μ) / (σ² + ε)

(μ, σ² the mean and variance of ``w`` over the N views), and the K views with the highest w̄
are the ones the attack perturbs (K = 3). ``P(y | H)`` is the probability of the correct
outcome (see :mod:`mjembodied.attacks.objective`).

The paper then weights each object's update by the w̄ of the selected views it appears in.
w̄ divides by σ² (not σ), so its scale is arbitrary, and a selected view can have w̄ ≤ 0
(the third of five views is often below the mean): as a factor on the gradient it would
*raise* P(y) through that view. :meth:`TrajectoryAttention.update_weights` therefore uses
the affine image ``ω_k ∝ ½ + (w̄_k − min_t w̄_t) / (max_t w̄_t − min_t w̄_t)``:
the same ranking and the same ratios of differences as w̄, but positive — the least
important view of the trajectory would weigh ½, the most important 1½ — scaled to mean 1
over the K selected views (all 1 when every view weighs the same). A weight of 0 for the
least important view would silence the objects seen only there, and ReLU'd Grad-CAM ties
many views at 0.

Example::

    att = trajectory_attention(objective.attention_pass, frames, layer="conv4", k=3)
    att.top_steps          # record steps of the K views, most important first
    att.update_weights()   # {step: ω}
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

EPS = 1e-8


def grad_cam_weights(probability: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
    """``w_t`` (N,) float64 for maps ``(N, r, u, v)`` in the graph of the scalar
    ``probability``: the ReLU of the spatially averaged gradient summed over channels."""
    if probability.numel() != 1:
        raise ValueError(f"probability must be one scalar P(y | H), got shape "
                         f"{tuple(probability.shape)}")
    if maps.ndim != 4:
        raise ValueError(f"maps must be (N, channels, u, v), got shape {tuple(maps.shape)}")
    grad, = torch.autograd.grad(probability.reshape(()), maps, allow_unused=True)
    if grad is None:  # the layer does not reach P (e.g. a frame-blind model)
        return torch.zeros(maps.shape[0], dtype=torch.float64)
    return torch.relu(grad.double().mean(dim=(2, 3)).sum(dim=1))


def normalise(w, eps: float = EPS) -> np.ndarray:
    """The paper's ``w̄ = (w − μ) / (σ² + ε)`` over the N views, float64 (N,)."""
    w = np.asarray(w, dtype=np.float64)
    return (w - w.mean()) / (w.var() + eps)


def top_k(weights, k: int) -> list[int]:
    """Indices of the ``k`` largest weights, largest first; ties go to the later view (the
    one nearer the decision)."""
    w = np.asarray(weights, dtype=np.float64)
    if k < 1:
        raise ValueError(f"K must be >= 1, got {k}")
    order = sorted(range(len(w)), key=lambda i: (-w[i], -i))
    return order[:min(k, len(w))]


@dataclasses.dataclass(frozen=True)
class TrajectoryAttention:
    """Attention over the N views a victim read.

    steps (N,) the views' record steps, in episode order; raw (N,) ``w_t`` float64;
    weights (N,) ``w̄_t``; top (K,) indices into ``steps`` of the selected views, most
    important first; probability: clean ``P(y | H)``; layer: the feature layer used.
    """

    steps: tuple
    raw: np.ndarray
    weights: np.ndarray
    top: tuple
    probability: float
    layer: str

    @property
    def top_steps(self) -> tuple:
        """Record steps of the selected views, most important first."""
        return tuple(self.steps[i] for i in self.top)

    def update_weights(self) -> dict:
        """``{step: ω_k}`` for the selected views (see the module docstring): w̄ mapped
        affinely onto [½, 1½] over the trajectory, then scaled to mean 1."""
        w = np.asarray(self.weights, dtype=np.float64)
        span = float(w.max() - w.min()) if w.size else 0.0
        if not np.all(np.isfinite(w)) or span <= 0:
            return {self.steps[i]: 1.0 for i in self.top}
        omega = np.asarray([0.5 + (w[i] - w.min()) / span for i in self.top])
        omega = omega / omega.mean()
        return {self.steps[i]: float(v) for i, v in zip(self.top, omega)}

    def frame_weights(self) -> dict:
        """``{step: w̄_t}`` for every view (what ``attack.json`` stores)."""
        return {int(s): float(w) for s, w in zip(self.steps, self.weights)}

    def to_json(self) -> dict:
        return {"layer": self.layer, "steps": [int(s) for s in self.steps],
                "raw": [float(v) for v in self.raw], "normalised": [float(v) for v in self.weights],
                "top_steps": [int(s) for s in self.top_steps], "probability": self.probability,
                "update_weights": {str(k): v for k, v in self.update_weights().items()}}


def trajectory_attention(attention_pass, frames, steps, layer: str, k: int = 3,
                         eps: float = EPS) -> TrajectoryAttention:
    """Grad-CAM attention over a trajectory.

    ``attention_pass(frames, layer) -> (P, maps)``: the victim's probability of the correct
    outcome (scalar tensor) and the layer's maps ``(N, r, u, v)`` of the N views it read, in
    one graph (:meth:`VictimObjective.attention_pass`); ``frames`` what it takes; ``steps``
    the N record steps of those views.
    """
    with torch.enable_grad():
        prob, maps = attention_pass(frames, layer)
        if maps.shape[0] != len(steps):
            raise ValueError(f"attention_pass returned maps of {maps.shape[0]} views for "
                             f"{len(steps)} steps")
        raw = grad_cam_weights(prob, maps).numpy()
    wbar = normalise(raw, eps)
    return TrajectoryAttention(tuple(int(s) for s in steps), raw, wbar, tuple(top_k(wbar, k)),
                               float(prob.detach()), layer)


def random_views(steps, k: int, gen: torch.Generator) -> TrajectoryAttention:
    """K views drawn uniformly without replacement (the ``random-views`` ablation); every
    view weighs the same."""
    n = len(steps)
    pick = torch.randperm(n, generator=gen)[:min(k, n)].tolist()
    zeros = np.zeros(n)
    return TrajectoryAttention(tuple(int(s) for s in steps), zeros, zeros, tuple(pick),
                               float("nan"), "")


__all__ = ["TrajectoryAttention", "trajectory_attention", "grad_cam_weights", "normalise",
           "top_k", "random_views"]
