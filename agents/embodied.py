"""A complete embodied agent: a navigator plus the answerer that speaks at the end.

``EmbodiedAgent(navigator, answerer)`` — ``initial_state(question)``, ``act(observation,
state) -> (action, state)`` (action index in ``ACTIONS``; the first and the last
``NUM_FRAMES`` frames are kept in the state, and the EVR task's ``target_box`` from the
first observation that has one), ``answer(state) -> label`` (QA answer, EVR category). ``agent(name)``
builds one from shipped checkpoints: a navigator name → that navigator with the QA model;
``evr`` → PACMAN with the EVR model; ``qa`` → PACMAN + QA.
"""

from __future__ import annotations

from .answerers import NUM_FRAMES
from mjembodied.episode.window import keep_window

from .frames import as_frames
from .navigators import ACTIONS, STOP
from .observations import frame_of
from .registry import NAVIGATORS, check_name, load


class EmbodiedAgent:
    def __init__(self, navigator, answerer, name: str = ""):
        self.navigator, self.answerer, self.name = navigator, answerer, name

    def initial_state(self, question: str = "") -> dict:
        return {"nav": self.navigator.initial_state(question), "question": question, "frames": []}

    def act(self, observation, state: dict):
        frame = frame_of(observation)
        action, nav = self.navigator.act(frame, state["nav"])
        frames = keep_window(state["frames"], as_frames(frame), NUM_FRAMES)
        state = dict(state, nav=nav, frames=frames)
        if isinstance(observation, dict) and "target_box" in observation and "box" not in state:
            state["box"] = observation["target_box"]
        return action, state

    def answer(self, state: dict) -> str:
        if not state["frames"]:
            raise ValueError("answer() needs at least one observed frame; call act() first")
        import torch
        box = {}
        if getattr(self.answerer, "uses_box", False):
            if "box" not in state:
                raise ValueError("the EVR answerer needs the target box: pass the EVR task's observations "
                                 "(with 'target_box') to act()")
            box = {"box": state["box"]}
        return self.answerer.answer(torch.cat(state["frames"]), state["question"] or None, **box)

    @property
    def actions(self) -> tuple[str, ...]:
        return ACTIONS

    STOP = STOP


def agent(name: str, task: str = "eqa") -> EmbodiedAgent:
    """The shipped agent ``name`` for ``task`` (``eqa``: navigator + QA; ``evr``: + EVR)."""
    check_name(name)
    nav = name if name in NAVIGATORS else "pacman"
    answerer = "evr" if (task == "evr" or name == "evr") else ("qa" if name != "qa-question-only" else name)
    return EmbodiedAgent(load(nav), load(answerer), name=f"{nav}+{answerer}")
