"""A complete embodied agent: a navigator plus the answerer that speaks at the end.

``EmbodiedAgent`` is the episode protocol's navigator + answerer pair,
:class:`mjembodied.episode.agents.ModelAgent` (``reset(env) -> state``,
``act(observation, state) -> (action, state)``, ``answer(observations, state) -> label``):
run it with :func:`mjembodied.episode.run_episode`. ``agent(name, task)`` builds one from
shipped checkpoints: a navigator name → that navigator with the task's answerer (QA on EQA,
EVR on EVR); ``qa`` / ``evr`` / ``qa-question-only`` → PACMAN with that answerer.
"""

from __future__ import annotations

from mjembodied.episode.agents import ModelAgent as EmbodiedAgent

from .registry import NAVIGATORS, check_name, load

__all__ = ["EmbodiedAgent", "agent"]


def agent(name: str, task: str = "eqa") -> EmbodiedAgent:
    """The shipped agent ``name`` for ``task`` (``eqa``: navigator + QA; ``evr``: + EVR)."""
    check_name(name)
    nav = name if name in NAVIGATORS else "pacman"
    answerer = "evr" if (task == "evr" or name == "evr") else ("qa" if name != "qa-question-only" else name)
    return EmbodiedAgent(load(nav), load(answerer), name=f"{nav}+{answerer}")
