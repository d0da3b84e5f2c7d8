"""Navigators over the EQA actions {forward, left, right, stop}.

* ``pacman`` — PACMAN (Das et al. 2018): hierarchical **planner** LSTM over [image, question,
  previous planner action] features picks an action; when it picks *forward*, a
  **controller** (MLP over [image, action, planner state]) decides at each following step
  whether to repeat forward, up to 5 forwards in a row, before handing back to the planner.
* ``nav-gru`` — the same with a GRU planner.
* ``vis-vgg`` — the same (LSTM) over the VGG-style encoder.
* ``nav-react`` — reactive: an MLP over [current image, question]; no memory, no controller.

Acting: ``state = model.initial_state(question)``, then per step
``action, state = model.act(observation, state)`` with ``observation`` an RGB frame
(H, W, 3) uint8 / float or a dict holding one. Attack path: ``logits(frames, question)`` runs
the planner over the frame sequence (one planner step per frame, previous actions given or
the model's own argmax) and returns ``(N, 4)`` action logits.
"""

from __future__ import annotations

import torch
from torch import nn

from mjembodied.env.controller import ACTIONS, FORWARD, LEFT, RIGHT, STOP  # noqa: F401 (re-exported)

from .base import EmbodiedModel
from .encoders import QuestionEncoder
from .observations import frame_of

START = 4  # previous-action token at the first planner step
MAX_FORWARD = 5


class TargetAttention(nn.Module):
    """Where the questioned object is in one view: softmax attention of a question query over
    the cells of the encoder's last map. Flat features ``(B, C·h·w)`` and question encodings
    ``(B, Q)`` → ``(B, dim + 4)``: the attended cell embedding, the attention-weighted cell
    position (x, y in [−1, 1]), the largest score and the log-sum-exp of the scores (how
    strongly the object is in view)."""

    def __init__(self, out_shape, q_dim: int, dim: int = 32):
        super().__init__()
        self.shape, self.dim = tuple(out_shape), dim
        channels, h, w = self.shape
        self.cell_fc = nn.Sequential(nn.Linear(channels, dim), nn.ReLU(), nn.Linear(dim, dim))
        self.pos = nn.Parameter(torch.zeros(h * w, dim))
        self.query = nn.Linear(q_dim, dim)
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, h), torch.linspace(-1, 1, w), indexing="ij")
        self.register_buffer("grid", torch.stack([xs.reshape(-1), ys.reshape(-1)], 1), persistent=False)
        self.out_dim = dim + 4

    def forward(self, feats: torch.Tensor, q: torch.Tensor, with_scores: bool = False):
        """→ ``(B, dim + 4)``; with ``with_scores`` also the cell scores ``(B, h·w)``."""
        channels, h, w = self.shape
        cells = feats.reshape(-1, channels, h * w).transpose(1, 2)  # (B, N, C)
        values = self.cell_fc(cells)
        scores = torch.einsum("bnd,bd->bn", values + self.pos, self.query(q)) / self.dim ** 0.5
        att = torch.softmax(scores, 1)
        pooled = torch.einsum("bn,bnd->bd", att, torch.relu(values))
        where = att @ self.grid
        out = torch.cat([pooled, where, scores.max(1, keepdim=True).values,
                         torch.logsumexp(scores, 1, keepdim=True)], 1)
        return (out, scores) if with_scores else out


class Navigator(EmbodiedModel):
    kind = "navigator"

    def __init__(self, config: dict):
        super().__init__(config)
        self.memory = config.get("memory", "lstm")
        if self.memory not in ("lstm", "gru", "none"):
            raise ValueError(f"navigator memory must be lstm, gru or none, got {self.memory!r}")
        if self.tune:
            raise ValueError("navigators train over the frozen encoder's last map: remove 'tune' from the config")
        img, hid = config.get("img_dim", 128), config.get("hidden", 256)
        self.img_fc = nn.Sequential(nn.Linear(self.feat_dim, img), nn.ReLU(), nn.Dropout(config.get("dropout", 0.1)))
        self.question = QuestionEncoder(len(self.words))
        q = self.question.out_dim
        self.look = TargetAttention(self.encoder.out_shape, q)
        img += self.look.out_dim
        # look_aux > 0: training also teaches the look's cell scores where the target is
        # (nav_bc.look_loss); its bias turns scores into per-cell detection logits
        if config.get("look_aux", 0) > 0:
            self.look_bias = nn.Parameter(torch.zeros(1))
        if self.memory == "none":
            self.react = nn.Sequential(nn.Linear(img + q, hid), nn.ReLU(), nn.Linear(hid, len(ACTIONS)))
            return
        self.act_embed = nn.Embedding(len(ACTIONS) + 1, 32)
        cell = nn.LSTMCell if self.memory == "lstm" else nn.GRUCell
        self.planner = cell(img + q + 32, hid)
        self.planner_head = nn.Linear(hid, len(ACTIONS))
        self.controller = nn.Sequential(nn.Linear(img + 32 + hid, 64), nn.ReLU(), nn.Linear(64, 2))

    # ---- pieces over per-frame features (used by training on cached features) ----------
    def image(self, feats: torch.Tensor, q: torch.Tensor, with_scores: bool = False):
        """Flat encoder features ``(B, D)`` and question encodings ``(B, Q)`` → image
        embedding ``(B, img_dim + look.out_dim)``: a global embedding and where in the view
        the questioned object is (:class:`TargetAttention`; with ``with_scores`` also its
        cell scores ``(B, h·w)``)."""
        look, scores = self.look(feats, q, with_scores=True)
        img = torch.cat([self.img_fc(feats), look], 1)
        return (img, scores) if with_scores else img

    def planner_step(self, img, q, prev_action, hidden):
        """One planner step for a batch: → (action logits ``(B, 4)``, new hidden).
        ``hidden`` is None at the start; for the LSTM it is an ``(h, c)`` pair."""
        if self.memory == "none":
            return self.react(torch.cat([img, q], 1)), None
        x = torch.cat([img, q, self.act_embed(prev_action)], 1)
        hidden = self.planner(x, hidden)
        return self.planner_head(self.planner_output(hidden)), hidden

    def planner_sequence(self, img, q, prev_actions):
        """The planner over whole sequences, teacher-forced: image embeddings ``(B, P, ·)``,
        question encodings ``(B, Q)``, previous actions ``(B, P)`` → (action logits
        ``(B, P, 4)``, planner outputs ``(B, P, hidden)``; None for the reactive model).
        Equal to :meth:`planner_step` over ``p = 0 … P−1`` (to float rounding), but the
        recurrence runs in ATen's fused LSTM / GRU kernel: forward and backward on the CPU
        about 2.5–3× (LSTM) and 1.7–1.8× (GRU) faster than a Python loop of cells
        (``benchmarks/planner_speed.py``)."""
        q = q.unsqueeze(1).expand(-1, img.shape[1], -1)
        if self.memory == "none":
            return self.react(torch.cat([img, q], 2)), None
        x = torch.cat([img, q, self.act_embed(prev_actions)], 2)
        cell = self.planner
        weights = [cell.weight_ih, cell.weight_hh, cell.bias_ih, cell.bias_hh]
        h0 = x.new_zeros(1, x.shape[0], cell.hidden_size)
        if self.memory == "lstm":
            out = torch.lstm(x, (h0, h0), weights, True, 1, 0.0, self.training, False, True)[0]
        else:
            out = torch.gru(x, h0, weights, True, 1, 0.0, self.training, False, True)[0]
        return self.planner_head(out), out

    def planner_output(self, hidden) -> torch.Tensor:
        """The planner state ``(B, hidden)`` the heads read (the LSTM's h)."""
        return hidden[0] if self.memory == "lstm" else hidden

    def controller_logits(self, img, action, h) -> torch.Tensor:
        """``(B, 2)`` logits: index 1 = repeat forward, 0 = hand back to the planner;
        ``h`` = :meth:`planner_output` of the planner step that chose the action."""
        return self.controller(torch.cat([img, self.act_embed(action), h], 1))

    # ---- attack path ----------------------------------------------------------------
    def logits(self, frames, question, prev_actions=None, return_features: str | None = None):
        """Planner action logits for a sequence of frames of one episode, ``(T, 4)``, or for a
        batch of episodes of equal length, ``(B, T, 4)``.

        ``frames``: ``(T, 3, H, W)`` / ``(T, H, W, 3)`` (see
        :func:`~mjembodied.agents.frames.as_frames`) or ``(B, T, ...)`` of those.
        ``question``: a string (every episode's), B strings, or int64 tokens ``(B, L)``.
        ``prev_actions``: int64 ``(T,)`` / ``(B, T)`` previous planner action per step
        (``START`` = 4 first); None → the model's own argmax decisions (teacher-free rollout
        over the given frames). With ``return_features=LAYER`` also returns that layer's maps
        ``(T, C, h, w)`` / ``(B, T, C, h, w)``. A batch gives each episode's logits as its
        own call does (to float rounding).
        """
        batched = getattr(frames, "ndim", 4) == 5
        if batched:
            b, t = frames.shape[:2]
            frames = frames.reshape(b * t, *frames.shape[2:])
        else:
            b, t = 1, None
        if return_features:
            feats, maps = self.encode(frames, return_layer=return_features)
        else:
            feats, maps = self.encode(frames), None
        t = feats.shape[0] // b if t is None else t
        tokens = self.question_tokens(question)
        if tokens.shape[0] not in (1, b):
            raise ValueError(f"got {tokens.shape[0]} questions for {b} episodes")
        q = self.question(tokens).expand(b, -1)
        img = self.image(feats, q.repeat_interleave(t, 0)).view(b, t, -1)
        if prev_actions is not None:  # teacher-forced: the fused recurrence
            prev_actions = torch.as_tensor(prev_actions)
            if prev_actions.numel() != b * t:
                raise ValueError(f"prev_actions must give one previous action per frame: {b * t} "
                                 f"frames, {prev_actions.numel()} actions")
            logits, _ = self.planner_sequence(img, q, prev_actions.long().view(b, t))
        else:
            out, hidden, prev = [], None, torch.full((b,), START, dtype=torch.long)
            for i in range(t):
                logit, hidden = self.planner_step(img[:, i], q, prev, hidden)
                out.append(logit)
                prev = logit.argmax(1).detach()
            logits = torch.stack(out, 1)
        if not batched:
            logits = logits[0]
        elif maps is not None:
            maps = maps.view(b, t, *maps.shape[1:])
        return (logits, maps) if return_features else logits

    # ---- acting ---------------------------------------------------------------------
    def initial_state(self, question) -> dict:
        with torch.no_grad():
            q = self.question(self.question_tokens(question))
        return {"q": q, "hidden": None, "prev": START, "repeats": 0, "steps": 0}

    @torch.no_grad()
    def act(self, observation, state: dict, sample=None, temperature: float = 1.0):
        """One environment step → (action index in ``ACTIONS``, new state); the state's
        ``features`` are the encoder's flat features ``(1, D)`` of this observation.

        ``sample`` (a ``numpy.random.Generator``): draw each decision from the policy's
        softmax (of the logits over ``temperature``) instead of taking the argmax
        (closed-loop RL). The state's ``decisions`` record this step's decisions in order:
        ``("ctrl", repeat, log-prob)`` (the controller, after a forward) and / or
        ``("plan", previous action, action, log-prob)`` (the planner)."""
        if state is None or "q" not in state:
            raise ValueError("call initial_state(question) first and pass its state to act()")
        self.eval()
        feats = self.encode(frame_of(observation))
        img = self.image(feats, state["q"])
        state = dict(state, steps=state["steps"] + 1, features=feats, decisions=[])
        if self.memory != "none" and 0 < state["repeats"] < MAX_FORWARD:
            logit = self.controller_logits(img, torch.tensor([FORWARD]), self.planner_output(state["hidden"]))
            keep, logp = _choose(logit / temperature, sample)
            state["decisions"].append(("ctrl", keep, logp))
            if keep == 1:
                state["repeats"] += 1
                return FORWARD, state
        logit, hidden = self.planner_step(img, state["q"], torch.tensor([state["prev"]]), state["hidden"])
        action, logp = _choose(logit / temperature, sample)
        state["decisions"].append(("plan", state["prev"], action, logp))
        state.update(hidden=hidden, prev=action, repeats=1 if action == FORWARD else 0)
        return action, state


def _choose(logit: torch.Tensor, sample) -> tuple[int, float]:
    """(choice, its log-probability) from logits ``(1, n)``: the argmax, or a draw with the
    generator ``sample``."""
    logp = torch.log_softmax(logit[0].double(), 0)
    if sample is None:
        choice = int(logp.argmax())
    else:
        choice = int(sample.choice(len(logp), p=logp.exp().numpy() / float(logp.exp().sum())))
    return choice, float(logp[choice])
