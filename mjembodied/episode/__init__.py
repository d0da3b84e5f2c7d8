"""Episodes: run an agent in a task, compute the EQA metrics, export headless video."""

from .agents import OracleAgent, RandomAgent, available, get, register
from .metrics import METRICS, aggregate, episode_metrics
from .runner import EpisodeResult, build_record, run_episode

__all__ = ["run_episode", "build_record", "EpisodeResult", "episode_metrics", "aggregate",
           "METRICS", "OracleAgent", "RandomAgent", "get", "available", "register"]
