"""What the spatiotemporal attack lowers: the victim's probability of the correct outcome,
computed from per-view features so that views shared by many EOT samples are encoded once.

A *sample* is one input sequence for the victim: the N views of the trajectory it reads
(``steps``), some of them possibly swapped for an EOT view. The attack renders every
distinct view once, encodes them in one batch (:meth:`VictimObjective.encode`), gathers
the rows of each sample ``(B, N, D)`` and calls :meth:`VictimObjective.probability` once.

Targets:

* ``qa`` — ``P(correct answer | question, last frames)`` of the QA model (it reads the
  last 5 frames of the episode, :func:`mjembodied.agents.answerers.frame_rows`).
* ``evr`` — ``P(correct category | frames, target box)`` of the EVR model (frame 0 and the
  last 4; the box is the one of frame 0).
* ``nav`` — the navigator's planner run teacher-forced over the trajectory's frames with
  the recorded previous actions; the outcome the attack lowers is *going on*: the
  probability that the planner does not stop at any of the steps where the agent went on
  (every recorded action but a final ``stop``), ``Π_t (1 − P(stop | frames up to t))``;
  inside a run of forwards (PACMAN's controller repeats up to 5) ``P(stop)`` is the
  controller's hand-back probability times the planner's stop probability.
  Lowering it makes the navigator stop early somewhere, which raises d_T (the paper's
  navigation attack). A product rather than a mean: its gradient goes to the steps where
  stopping is already likeliest (∂ log / ∂p_t = −1 / (1 − p_t)), and one early stop is all
  the closed loop needs. ``horizon`` (a fraction of the trajectory's steps, default 1: all)
  keeps only the steps in its first part in the product, so that the stop the attack pushes
  for comes early, where it leaves the agent far from the target.
"""

from __future__ import annotations

import numpy as np
import torch

TARGETS = ("qa", "nav", "evr")


class VictimObjective:
    """P(correct outcome) of a frozen ``victim`` over views of one recorded episode.

    ``record``: the episode record (``trajectory`` with per-step ``action``; ``question``,
    ``answer``, ``target_category``, ``info.target_box``). ``steps``: the record steps the
    victim reads, ascending (``AttackScene.steps_used``: the answerer's distinct
    :func:`frame_rows`, or every step with an action for a navigator). ``label``: index of
    the correct answer / category in ``victim.labels`` (default: from the record).
    ``horizon`` (nav only): the share of the trajectory, from its start, whose steps count
    (see the module docstring).
    """

    def __init__(self, victim, target: str, record: dict, steps, label: int | None = None,
                 horizon: float = 1.0):
        if not 0 < float(horizon) <= 1:
            raise ValueError(f"horizon must be in (0, 1] (a share of the trajectory), "
                             f"got {horizon}")
        if target not in TARGETS:
            raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
        self.victim, self.target, self.record = victim, target, record
        traj = record["trajectory"]
        self.question = record.get("question") or ""
        self.steps = tuple(int(s) for s in steps)
        if not self.steps:
            raise ValueError("the victim reads no steps")
        if target == "nav":
            from mjembodied.agents.navigators import ACTIONS, FORWARD, MAX_FORWARD, START, STOP
            names = [traj[i].get("action") for i in range(len(traj))]
            prev = [START if s == 0 else ACTIONS.index(names[s - 1]) for s in self.steps]
            self._prev = torch.tensor(prev, dtype=torch.long)
            # steps inside a run of forwards: PACMAN's controller decides first whether to
            # hand back to the planner (only then can the planner stop)
            run = [0] * len(traj)
            for i in range(1, len(traj)):
                run[i] = run[i - 1] + 1 if names[i - 1] == "forward" else 0
            self._ctrl = torch.tensor([0 < run[s] < MAX_FORWARD for s in self.steps])
            self._forward = FORWARD
            # steps at which the agent did not stop: where "not stopping" is the right outcome
            went_on = [names[s] != "stop" for s in self.steps]
            last = max(1, int(np.ceil(float(horizon) * len(self.steps))))
            early = [w and i < last for i, w in enumerate(went_on)]
            went_on = early if any(early) else went_on
            if not any(went_on):
                went_on = [True] * len(self.steps)
            self._mask = torch.tensor(went_on, dtype=torch.float32)
            self._stop = STOP
            self.label = None
        else:
            from mjembodied.agents.answerers import frame_rows
            rows = frame_rows(max(self.steps) + 1, bool(getattr(victim, "reads_first", False)))
            used = sorted(set(rows))
            if list(self.steps) != used:
                raise ValueError(f"the {target} model reads the steps {used} of an episode "
                                 f"that long; got {list(self.steps)}")
            self._slots = [used.index(r) for r in rows]
            want = record.get("answer") if target == "qa" else record.get("target_category")
            tokens = list(victim.labels.tokens)
            if label is None:
                if want not in tokens:
                    raise ValueError(f"the correct {'answer' if target == 'qa' else 'category'} "
                                     f"{want!r} is not among the {target} model's labels")
                label = tokens.index(want)
            self.label = int(label)
            self._box = None
            if getattr(victim, "uses_box", False):
                box = (record.get("info") or {}).get("target_box")
                if box is None:
                    raise ValueError("the EVR model reads the target box, but the record has no "
                                     "info.target_box: record an EVR episode")
                self._box = torch.as_tensor(box, dtype=torch.float32).reshape(1, 4)
        self._tokens = victim.question_tokens(self.question) \
            if getattr(victim, "uses_question", True) or target == "nav" else None

    @property
    def replaceable(self) -> tuple:
        """Indices into :attr:`steps` whose view an EOT sample may swap (EVR keeps frame 0:
        its target box belongs to that view)."""
        if self.target == "evr" and self._box is not None:
            return tuple(range(1, len(self.steps)))
        return tuple(range(len(self.steps)))

    def encode(self, frames, layer: str | None = None):
        """Frames ``(F, H, W, 3)`` (or ``(F, 3, H, W)``) float in [0, 1] → flat features
        ``(F, D)`` (and ``layer``'s maps ``(F, r, u, v)`` when given), differentiable."""
        if layer is None:
            if _channels_last_input(frames):
                # the proxy's (F, H, W, 3) images, permuted without a copy, are NCHW in
                # channels-last memory: the encoder's convolutions run ~20 % faster on it
                # than on the contiguous copy ``as_frames`` makes (same values)
                return self.victim.encoder(frames.permute(0, 3, 1, 2)).flatten(1)
            return self.victim.encode(frames)
        return self.victim.encode(frames, return_layer=layer)

    def probability(self, feats: torch.Tensor) -> torch.Tensor:
        """``feats`` ``(B, N, D)`` — the features of each sample's N views, in the order of
        :attr:`steps` — → ``(B,)`` probability of the correct outcome."""
        if feats.ndim != 3 or feats.shape[1] != len(self.steps):
            raise ValueError(f"feats must be (B, {len(self.steps)}, D), got {tuple(feats.shape)}")
        b = feats.shape[0]
        v = self.victim
        if self.target == "nav":
            q = v.question(self._tokens).expand(b, -1)
            n, d = feats.shape[1], feats.shape[2]
            img = v.image(feats.reshape(b * n, d), q.repeat_interleave(n, 0)).reshape(b, n, -1)
            logits, hid = v.planner_sequence(img, q, self._prev.expand(b, -1))
            p_stop = torch.softmax(logits, -1)[..., self._stop]                # (B, N)
            if hid is not None and bool(self._ctrl.any()):
                h_prev = torch.cat([torch.zeros_like(hid[:, :1]), hid[:, :-1]], 1)
                act = torch.full((b * n,), self._forward, dtype=torch.long)
                ctrl = v.controller_logits(img.reshape(b * n, -1), act,
                                           h_prev.reshape(b * n, -1)).reshape(b, n, 2)
                hand_back = torch.softmax(ctrl, -1)[..., 0]
                p_stop = torch.where(self._ctrl, hand_back * p_stop, p_stop)
            return torch.exp((torch.log1p(-p_stop.clamp(max=1 - 1e-7)) * self._mask).sum(1))
        return torch.softmax(self.logits(feats), -1)[:, self.label]

    def logits(self, feats: torch.Tensor) -> torch.Tensor:
        """qa / evr: the answerer's logits ``(B, A)`` of each sample ``(B, N, D)``."""
        if self.target == "nav":
            raise ValueError("logits are the answerers' (qa / evr); a navigator's outcome is "
                             "probability()")
        b = feats.shape[0]
        seq = feats[:, self._slots]
        tokens = None if self._tokens is None else self._tokens.expand(b, -1)
        box = None if self._box is None else self._box.expand(b, -1)
        return self.victim.forward_features(seq, tokens, box=box)

    def loss(self, feats: torch.Tensor, kind: str = "prob") -> torch.Tensor:
        """``(B,)`` what the attack minimises: "prob" P(correct) (the paper's), "log" its
        log, "margin" (qa / evr; nav falls back to "log") the correct logit minus the
        largest other one (Carlini & Wagner's untargeted margin, unbounded below)."""
        if kind == "margin" and self.target != "nav":
            z = self.logits(feats)
            other = z.clone()
            other[:, self.label] = float("-inf")
            return z[:, self.label] - other.max(1).values
        p = self.probability(feats)
        if kind == "prob":
            return p
        if kind in ("log", "margin"):
            return torch.log(p.clamp_min(1e-12))
        raise ValueError(f"loss must be 'prob', 'log' or 'margin', got {kind!r}")

    def attention_pass(self, frames, layer: str):
        """``(P(y | H), maps)`` for the N views ``frames`` (in :attr:`steps` order), in one
        graph: what :func:`~mjembodied.attacks.attention.trajectory_attention` needs (a
        frozen victim's maps carry a graph only through the input, so the frames become a
        leaf that requires grad)."""
        frames = torch.as_tensor(frames).detach().float().requires_grad_(True)
        feats, maps = self.encode(frames, layer)
        return self.probability(feats[None])[0], maps

    def default_layer(self) -> str:
        """The encoder's last layer (Grad-CAM's usual choice)."""
        return self.victim.layer_names[-1]

    def prediction(self, feats: torch.Tensor):
        """What the victim decides on one sample ``(N, D)``: the predicted label index
        (qa / evr) or, for nav, the probability that it stops early somewhere."""
        with torch.no_grad():
            if self.target == "nav":
                return float(1.0 - self.probability(feats[None])[0])
            return int(self.logits(feats[None]).argmax(1))


def _channels_last_input(frames) -> bool:
    """Float (F, 224, 224, 3) tensors (the encoders' input size) take the fast path."""
    from mjembodied.agents.frames import INPUT_SIZE
    return torch.is_tensor(frames) and frames.ndim == 4 and frames.shape[-1] == 3 and \
        tuple(frames.shape[1:3]) == (INPUT_SIZE, INPUT_SIZE) and frames.is_floating_point()


def stack_samples(base: torch.Tensor, extra: torch.Tensor | None, index: np.ndarray) -> torch.Tensor:
    """Rows of each sample: ``base`` ``(N, D)`` features of the trajectory's views, ``extra``
    ``(E, D)`` of EOT views, ``index`` ``(B, N)`` int into ``cat([base, extra])`` →
    ``(B, N, D)``."""
    pool = base if extra is None or extra.shape[0] == 0 else torch.cat([base, extra])
    return pool[torch.as_tensor(index, dtype=torch.long)]


__all__ = ["VictimObjective", "stack_samples", "TARGETS"]
