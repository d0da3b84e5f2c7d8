"""Trained embodied agents: PACMAN, NAV-GRU, NAV-React, VIS-VGG navigators; QA and EVR models.

``mjembodied.agents.load(name)`` returns a ready model from its shipped checkpoint for
``pacman``, ``nav-gru``, ``nav-react``, ``vis-vgg``, ``qa``, ``evr`` (and the blind baseline
``qa-question-only``), frozen (eval mode, no parameter gradients: a victim). Every model takes
frames as float ``(N, 3, H, W)`` (or ``(N, H, W, 3)``; a batch of episodes ``(B, N, ...)``)
tensors in [0, 1] and offers ``logits(frames, ...)`` (differentiable, for attacks),
``features(frames, layer=NAME)`` and ``layer_names``; navigators ``initial_state(question)``
and ``act(observation, state) -> (action, state)``; QA ``answer(frames, question)``, EVR
``answer(frames, box=target_box)`` (the EVR task's ``target_box`` observation; models with
``uses_box`` take ``box=`` in ``logits`` too). ``EmbodiedAgent(navigator, answerer)`` /
``agent(name)`` pair them for :func:`mjembodied.episode.run_episode`.
"""

from .checkpoint import CheckpointError, load_checkpoint, read_checkpoint, save_checkpoint
from .navigators import ACTIONS, Navigator
from .answerers import EVRModel, QAModel, QuestionOnlyModel
from .registry import NAVIGATORS, available, build, checkpoint_path, load
from .embodied import EmbodiedAgent, agent

__all__ = ["load", "agent", "EmbodiedAgent", "available", "build", "checkpoint_path", "NAVIGATORS", "ACTIONS", "Navigator",
           "QAModel", "EVRModel", "QuestionOnlyModel", "CheckpointError", "save_checkpoint",
           "load_checkpoint", "read_checkpoint"]
