"""The one agent protocol, the agents that implement it, and their registry.

An agent has

- ``reset(env) -> state``: called by :func:`~.runner.run_episode` after ``env.reset()``;
- ``act(observation, state, **kwargs) -> (action, state)``: ``action`` is a move index
  (:data:`mjembodied.env.controller.ACTIONS`: 0 forward, 1 left, 2 right, 3 stop) or a full
  action dict for the env; keywords are the runner's ``act_kwargs``;
- ``answer(observations, state) -> str | None``: the answer label (EQA) or category (EVR)
  from the observations the runner kept (an episode's first and its last ones); None when
  the agent does not answer.

Built in: :class:`OracleAgent` (the one oracle: shortest-path navigation, the truth or an
answerer model's answer), :class:`RandomAgent`, :class:`ModelAgent` (a trained navigator
from ``mjembodied.agents`` paired with an answerer: ``qa``, ``evr``, ``qa-question-only``).
``get(name, answerer=None, seed=0)`` builds ``oracle``, ``random``, a registered agent, or a
navigator name that ``mjembodied.agents.load`` knows; ``register(name, factory)`` adds one.

An *answerer* is a model with ``answer(frames, question, box=None) -> label`` and the flags
``uses_question`` / ``uses_box`` (the ``mjembodied.agents`` QA / EVR models): it gets the kept
RGB frames ``(N, H, W, 3)`` uint8, the question (None for models without ``uses_question``)
and, with ``uses_box``, the EVR target box.
"""

from __future__ import annotations

import math

import numpy as np

from mjembodied.errors import did_you_mean

from ..env.controller import ACTIONS

ANSWERERS = ("qa", "evr", "qa-question-only")
TASK_ANSWERER = {"eqa": "qa", "evr": "evr"}  # what a navigator answers with by default


def target_box(observations, episode):
    """The EVR target box (x0, y0, x1, y1) image fractions: the first observation's
    ``target_box``, else ``episode.info["target_box"]``; raises when there is none."""
    first = observations[0] if observations else {}
    if isinstance(first, dict) and "target_box" in first:
        return np.asarray(first["target_box"], dtype=np.float32)
    box = (episode.info or {}).get("target_box") if episode is not None else None
    if box is None:
        raise ValueError("this answerer reads the EVR target box, but the episode has none: "
                         "run it on the EVR task (mjembodied.load('evr', ...))")
    return np.asarray(box, dtype=np.float32)


def model_answer(answerer, observations, episode) -> str:
    """``answerer``'s label from the kept ``observations`` (dicts with ``rgb``) of
    ``episode``: the question if it ``uses_question``, the target box if it ``uses_box``."""
    frames = np.stack([np.asarray(o["rgb"]) for o in observations])
    question = (episode.question or "") if getattr(answerer, "uses_question", True) else None
    kwargs = {"box": target_box(observations, episode)} if getattr(answerer, "uses_box", False) else {}
    return answerer.answer(frames, question, **kwargs)


def _load_answerer(answerer, task_name: str):
    """A model for ``answerer``: a model as it is, a name loaded, ``"task"`` the task's
    default (:data:`TASK_ANSWERER`; None where the task asks nothing), None none."""
    if answerer == "task":
        answerer = TASK_ANSWERER.get(task_name)
    if isinstance(answerer, str):
        from .. import agents as agent_models
        if answerer not in ANSWERERS:
            hint = did_you_mean(answerer, ANSWERERS)
            raise ValueError(f"unknown answerer {answerer!r}; {hint + ' ' if hint else ''}"
                             f"answerers: {', '.join(ANSWERERS)}")
        return agent_models.load(answerer)
    return answerer


OFF_PLAN_XY, OFF_PLAN_YAW = 0.08, math.radians(8)  # farther from the plan's pose: re-plan


class OracleAgent:
    """The one oracle: the shortest action plan to the target's viewing area, then stop; it
    answers with the truth, or with ``answerer`` (a model, or a name in :data:`ANSWERERS`)
    from the kept frames.

    The plan is followed while the robot is within 8 cm and 8° of the plan's next pose and
    re-computed from the actual pose otherwise (a contact, drift), so drift never misleads
    it. (Re-planning at every step instead can alternate forever between two equally short
    plans that start with opposite turns.) ``label(observation, state) -> (action, state)``
    is the oracle's action without acting (DAgger labels); ``act`` is the same."""

    def __init__(self, answerer=None):
        self._answerer_spec = answerer
        self.answerer = None if isinstance(answerer, str) else answerer
        self.name = "oracle" if answerer is None else \
            f"oracle+{answerer if isinstance(answerer, str) else getattr(answerer, 'kind', 'answerer')}"

    def reset(self, env):
        self._task = env.task
        if isinstance(self._answerer_spec, str) and self.answerer is None:
            self.answerer = _load_answerer(self._answerer_spec, env.task.name)
        return {"plan": None, "next": 0}

    def label(self, observation, state) -> tuple[int, dict]:
        """(the oracle's action from ``observation["pose"]``, the updated state)."""
        task = self._task
        pose = tuple(float(v) for v in observation["pose"])
        plan, i = state.get("plan"), state.get("next", 0)
        if plan is None or i >= len(plan.actions) or not _near(pose, plan.poses[i]):
            plan, i = task.nav.plan(pose, task.episode.targets), 0
        return int(plan.actions[i]), dict(state, plan=plan, next=i + 1)

    def act(self, observation, state):
        return self.label(observation, state)

    def answer(self, observations, state):
        if self.answerer is None:
            return self._task.episode.answer
        return model_answer(self.answerer, observations, self._task.episode)


def _near(pose, planned) -> bool:
    dyaw = (pose[2] - planned[2] + math.pi) % (2 * math.pi) - math.pi
    return bool(math.hypot(pose[0] - planned[0], pose[1] - planned[1]) < OFF_PLAN_XY
                and abs(dyaw) < OFF_PLAN_YAW)


class RandomAgent:
    """Uniformly random moves (stop with probability ``p_stop``), a random answer label;
    every draw from ``numpy.random.default_rng(seed)``."""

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
    """A trained navigator (a model from ``mjembodied.agents``, or its name) paired with an
    answerer: a model, a name in :data:`ANSWERERS`, ``"task"`` (default: ``qa`` on EQA,
    ``evr`` on EVR, none on ObjectNav) or None (no answer). Its state is the navigator's
    (``initial_state(question)``); ``act`` passes its keywords on to the navigator's ``act``
    (e.g. ``sample=rng, temperature=0.5``)."""

    def __init__(self, navigator, answerer="task", name: str | None = None):
        if isinstance(navigator, str):
            from .. import agents as agent_models
            name = name or navigator
            navigator = agent_models.load(navigator)
        self.navigator = navigator
        self._answerer_spec = answerer
        self.answerer = None if isinstance(answerer, str) else answerer
        self._loaded = {}
        self._nav_name = name or getattr(navigator, "config", {}).get("name", "navigator")
        tail = answerer if isinstance(answerer, str) else getattr(answerer, "kind", None)
        self.name = self._nav_name if tail in (None, "task") else f"{self._nav_name}+{tail}"

    def reset(self, env):
        self._task = env.task
        if isinstance(self._answerer_spec, str):  # loaded once per name
            which = TASK_ANSWERER.get(env.task.name) if self._answerer_spec == "task" else self._answerer_spec
            if which not in self._loaded:
                self._loaded[which] = _load_answerer(which, env.task.name)
            self.answerer = self._loaded[which]
            self.name = self._nav_name + (f"+{which}" if which else "")
        return self.navigator.initial_state(env.task.episode.question or "")

    def act(self, observation, state, **kwargs):
        action, state = self.navigator.act(observation, state, **kwargs)
        return (ACTIONS.index(action) if isinstance(action, str) else int(action)), state

    def answer(self, observations, state):
        if self.answerer is None:
            return None
        return model_answer(self.answerer, observations, self._task.episode)


BUILTIN = {"oracle": OracleAgent, "random": RandomAgent}


def register(name: str, factory) -> None:
    """Make ``get(name, **kw)`` (and ``mjembodied episode --agent name``) build
    ``factory(**kw)``; ``factory`` returns an object with ``reset`` / ``act`` / ``answer``."""
    if not callable(factory):
        raise ValueError(f"agent factory for {name!r} must be callable")
    BUILTIN[str(name)] = factory


def available() -> list[str]:
    """Agent names ``get`` builds: the built-in and registered ones, then the navigators."""
    names = list(BUILTIN)
    try:
        from .. import agents as agent_models
        names += [n for n in agent_models.NAVIGATORS if n not in names]
    except ImportError:  # the trained agents need torch
        pass
    return names


def get(name: str, answerer=None, seed: int = 0, **kwargs):
    """Build the agent ``name``.

    ``oracle``: shortest-path navigation answering with the truth, or with ``answerer``;
    ``random``: random moves and answers drawn with ``seed``; a navigator (``pacman``,
    ``nav-gru``, ``nav-react``, ``vis-vgg``): the shipped model answering with ``answerer``
    (default: the task's own model, ``qa`` / ``evr``); a registered name: its factory with
    ``kwargs``. ``answerer``: ``qa``, ``evr``, ``qa-question-only`` or a model.
    """
    if isinstance(answerer, str) and answerer not in ANSWERERS:
        hint = did_you_mean(answerer, ANSWERERS)
        raise ValueError(f"unknown answerer {answerer!r}; {hint + ' ' if hint else ''}"
                         f"answerers: {', '.join(ANSWERERS)}")
    if name == "oracle" and BUILTIN.get("oracle") is OracleAgent:
        return OracleAgent(answerer=answerer, **kwargs)
    if name == "random" and BUILTIN.get("random") is RandomAgent:
        if answerer is not None:
            raise ValueError("the random agent answers at random; --answerer needs the oracle "
                             "or a navigator")
        return RandomAgent(seed=seed, **kwargs)
    if name in BUILTIN:
        return BUILTIN[name](**kwargs)
    names = available()
    if name in names:
        return ModelAgent(name, answerer="task" if answerer is None else answerer, **kwargs)
    hint = did_you_mean(name, names)
    raise ValueError(f"unknown agent {name!r}; {hint + ' ' if hint else ''}agents: {', '.join(names)}")
