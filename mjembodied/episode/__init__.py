"""Episodes: the one episode loop, the one agent protocol, the EQA metrics, replay, video.

``run_episode(env, agent, ...)`` → :class:`EpisodeResult` (``record``: the JSON-able episode
record, replayable with :mod:`mjembodied.episode.replay`; frames / segmentation on request).
``get(name, answerer=None, seed=0)`` builds an agent (``oracle``, ``random``, a navigator).
"""

from .agents import (ANSWERERS, ModelAgent, OracleAgent, RandomAgent, available, get,
                     model_answer, register)
from .metrics import METRICS, aggregate, episode_metrics
from .runner import EpisodeResult, build_record, run_episode

__all__ = ["run_episode", "build_record", "EpisodeResult", "episode_metrics", "aggregate",
           "METRICS", "OracleAgent", "RandomAgent", "ModelAgent", "model_answer", "ANSWERERS",
           "get", "available", "register"]
