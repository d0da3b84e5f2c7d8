"""Agents that drive an episode, behind one small interface, and their registry.

An agent has

- ``reset(env) -> state``: called after ``env.reset()``, returns the agent's state;
- ``act(observation, state) -> (action, state)``: ``action`` is a discrete move index
  (0 forward, 1 left, 2 right, 3 stop) — or a full action dict for the env;
- ``answer(observations, state) -> str | None``: the answer label (EQA) or category (EVR)
  given the observations seen so far (the runner passes the last ones); None when the
  task asks nothing.

``register(name, factory)`` adds an agent; ``get(name, **kw)`` builds ``oracle``, ``random``,
a registered agent, or any model name that
``mjembodied.agents.load`` knows (a navigator such as ``pacman``, answering with the
``qa`` / ``evr`` model).
"""

from __future__ import annotations

import difflib

import numpy as np

from ..env.controller import ACTIONS


class OracleAgent:
    """The episode's shortest path, then the true answer.

    Follows the task's oracle actions (the T₋N tail) while the robot is where the lattice
    says it should be; after any deviation (a contact, drift beyond ``tol`` metres / radians)
    it replans from the actual pose and follows the new plan.
    """

    name = "oracle"

    def __init__(self, tol: float = 0.02):
        self.tol = float(tol)

    def reset(self, env):
        self._task = env.task
        ep = env.task.episode
        plan = [ACTIONS.index(a) for a in (ep.oracle_actions or [])]
        return {"plan": plan, "expect": tuple(ep.spawn_pose)}

    def act(self, observation, state):
        task = self._task
        pose = tuple(float(v) for v in observation["pose"])
        exp = state["expect"]
        off = max(abs(pose[0] - exp[0]), abs(pose[1] - exp[1]),
                  abs((pose[2] - exp[2] + np.pi) % (2 * np.pi) - np.pi))
        if not state["plan"] or off > self.tol:
            state["plan"] = list(task.nav.plan(pose, task.episode.targets).actions)
            exp = pose
        action = int(state["plan"].pop(0))
        state["expect"] = task.lattice.apply(exp, action)
        return action, state

    def answer(self, observations, state):
        return self._task.episode.answer


class RandomAgent:
    """Uniformly random moves (stop with probability ``p_stop``), random answer label."""

    name = "random"

    def __init__(self, seed: int = 0, p_stop: float = 0.05):
        self.rng = np.random.default_rng(seed)
        self.p_stop = float(p_stop)

    def reset(self, env):
        self._answers = env.task.answers
        return {}

    def act(self, observation, state):
        if self.rng.random() < self.p_stop:
            return 3, state
        return int(self.rng.integers(3)), state

    def answer(self, observations, state):
        if self._answers is None:
            return None
        return self._answers[int(self.rng.integers(len(self._answers)))]


class ModelAgent:
    """A trained navigator from ``mjembodied.agents`` plus its QA / EVR answerer."""

    def __init__(self, name: str, answerer: str | None = None,
                 navigator_model=None, answerer_model=None):
        from .. import agents as agent_models
        self.name = name
        self.navigator = navigator_model if navigator_model is not None else agent_models.load(name)
        self._answerer_name = answerer
        self._answerer_model = answerer_model
        self._models = agent_models
        self.answerer = None

    def reset(self, env):
        task = env.task
        self._task = task
        if self._answerer_model is not None:
            self.answerer = self._answerer_model
        elif self.answerer is None:
            which = self._answerer_name or {"eqa": "qa", "evr": "evr"}.get(task.name)
            self.answerer = self._models.load(which) if which else None
        question = getattr(task.episode, "question", None)
        return {"nav": self.navigator.initial_state(question)}

    def act(self, observation, state):
        action, state["nav"] = self.navigator.act(observation, state["nav"])
        action = ACTIONS.index(action) if isinstance(action, str) else int(action)
        return action, state

    def answer(self, observations, state):
        if self.answerer is None:
            return None
        frames = np.stack([o["rgb"] for o in observations])  # the answerer picks its frames
        from ..agents.evaluate import box_of
        return self.answerer.answer(frames, getattr(self._task.episode, "question", None),
                                    **box_of(self.answerer, self._task.episode))


BUILTIN = {"oracle": OracleAgent, "random": RandomAgent}


def register(name: str, factory) -> None:
    """Make ``get(name, **kw)`` (and ``mjembodied episode --agent name``) build
    ``factory(**kw)``; ``factory`` returns an object with ``reset`` / ``act`` / ``answer``."""
    if not callable(factory):
        raise ValueError(f"agent factory for {name!r} must be callable")
    BUILTIN[str(name)] = factory


def available() -> list[str]:
    names = list(BUILTIN)
    try:
        from .. import agents as agent_models
        names += [n for n in agent_models.NAVIGATORS if n not in names]
    except Exception:  # noqa: BLE001 - the trained agents are optional here
        pass
    return names


def get(name: str, seed: int = 0, **kwargs):
    """Build the agent ``name`` (``oracle``, ``random``, or a trained navigator)."""
    if name == "random" and BUILTIN.get("random") is RandomAgent:
        return RandomAgent(seed=seed, **kwargs)
    if name in BUILTIN:
        return BUILTIN[name](**kwargs)
    names = available()
    if name in names:
        return ModelAgent(name, **kwargs)
    close = difflib.get_close_matches(str(name), names, n=3, cutoff=0.3)
    raise ValueError(f"unknown agent {name!r}" + (f"; did you mean {close}?" if close else "")
                     + f" (agents: {names})")
