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

from .base import EmbodiedModel
from .encoders import QuestionEncoder
from .observations import frame_of

ACTIONS = ("forward", "left", "right", "stop")
FORWARD, LEFT, RIGHT, STOP = range(4)
START = 4  # previous-action token at the first planner step
MAX_FORWARD = 5


class Navigator(EmbodiedModel):
    kind = "navigator"

    def __init__(self, config: dict):
        super().__init__(config)
        self.memory = config.get("memory", "lstm")
        if self.memory not in ("lstm", "gru", "none"):
            raise ValueError(f"navigator memory must be lstm, gru or none, got {self.memory!r}")
        img, hid = config.get("img_dim", 128), config.get("hidden", 256)
        self.img_fc = nn.Sequential(nn.Linear(self.feat_dim, img), nn.ReLU(), nn.Dropout(config.get("dropout", 0.1)))
        self.question = QuestionEncoder(len(self.words))
        q = self.question.out_dim
        if self.memory == "none":
            self.react = nn.Sequential(nn.Linear(img + q, hid), nn.ReLU(), nn.Linear(hid, len(ACTIONS)))
            return
        self.act_embed = nn.Embedding(len(ACTIONS) + 1, 32)
        cell = nn.LSTMCell if self.memory == "lstm" else nn.GRUCell
        self.planner = cell(img + q + 32, hid)
        self.planner_head = nn.Linear(hid, len(ACTIONS))
        self.controller = nn.Sequential(nn.Linear(img + 32 + hid, 64), nn.ReLU(), nn.Linear(64, 2))

    # ---- pieces over per-frame features (used by training on cached features) ----------
    def image(self, feats: torch.Tensor) -> torch.Tensor:
        """Flat encoder features ``(B, D)`` → image embedding ``(B, img_dim)``."""
        return self.img_fc(feats)

    def planner_step(self, img, q, prev_action, hidden):
        """One planner step for a batch: → (action logits ``(B, 4)``, new hidden).
        ``hidden`` is None at the start; for the LSTM it is an ``(h, c)`` pair."""
        if self.memory == "none":
            return self.react(torch.cat([img, q], 1)), None
        x = torch.cat([img, q, self.act_embed(prev_action)], 1)
        hidden = self.planner(x, hidden)
        return self.planner_head(self.planner_output(hidden)), hidden

    def planner_output(self, hidden) -> torch.Tensor:
        """The planner state ``(B, hidden)`` the heads read (the LSTM's h)."""
        return hidden[0] if self.memory == "lstm" else hidden

    def controller_logits(self, img, action, h) -> torch.Tensor:
        """``(B, 2)`` logits: index 1 = repeat forward, 0 = hand back to the planner;
        ``h`` = :meth:`planner_output` of the planner step that chose the action."""
        return self.controller(torch.cat([img, self.act_embed(action), h], 1))

    # ---- attack path ----------------------------------------------------------------
    def logits(self, frames, question, prev_actions=None, return_features: str | None = None):
        """Planner action logits ``(N, 4)`` for a sequence of N frames of one episode.

        ``prev_actions``: int64 ``(N,)`` previous planner action per step (``START`` = 4 first);
        None → the model's own argmax decisions (teacher-free rollout over the given frames).
        With ``return_features=LAYER`` also returns that layer's maps ``(N, C, h, w)``.
        """
        if return_features:
            feats, maps = self.encode(frames, return_layer=return_features)
        else:
            feats, maps = self.encode(frames), None
        img = self.image(feats)
        q = self.question(self.question_tokens(question))
        out, hidden, prev = [], None, torch.tensor([START])
        for t in range(img.shape[0]):
            if prev_actions is not None:
                prev = prev_actions[t:t + 1].long()
            logit, hidden = self.planner_step(img[t:t + 1], q, prev, hidden)
            out.append(logit)
            if prev_actions is None:
                prev = logit.argmax(1).detach()
        logits = torch.cat(out)
        return (logits, maps) if return_features else logits

    # ---- acting ---------------------------------------------------------------------
    def initial_state(self, question) -> dict:
        with torch.no_grad():
            q = self.question(self.question_tokens(question))
        return {"q": q, "hidden": None, "prev": START, "repeats": 0, "steps": 0}

    @torch.no_grad()
    def act(self, observation, state: dict):
        """One environment step → (action index in ``ACTIONS``, new state)."""
        if state is None or "q" not in state:
            raise ValueError("call initial_state(question) first and pass its state to act()")
        self.eval()
        img = self.image(self.encode(frame_of(observation)))
        state = dict(state, steps=state["steps"] + 1)
        if self.memory != "none" and 0 < state["repeats"] < MAX_FORWARD:
            keep = self.controller_logits(img, torch.tensor([FORWARD]),
                                          self.planner_output(state["hidden"])).argmax(1).item()
            if keep == 1:
                state["repeats"] += 1
                return FORWARD, state
        logit, hidden = self.planner_step(img, state["q"], torch.tensor([state["prev"]]), state["hidden"])
        action = int(logit.argmax(1).item())
        state.update(hidden=hidden, prev=action, repeats=1 if action == FORWARD else 0)
        return action, state
