"""Embodied Question Answering (EQA-v1 style) in a house.

Episode: a question from the house's entropy-balanced set (see
:mod:`mjembodied.env.questions`) is drawn; the robot starts T₋``spawn_steps`` actions from
the question's target object along the oracle path, navigates, stops, and answers.

- Observations: ``rgb``, ``pose`` (+ ``depth`` / ``segmentation``), ``question`` int32
  (``question_length``,) token ids of ``task.vocabulary.words`` padded with 0.
- Actions: ``move`` (+ ``stop`` in continuous mode) and ``answer`` — an index into
  ``task.answers`` (= ``task.vocabulary.answers``), read on the step that stops; when the
  step limit ends the episode first, the last step's ``answer`` counts.
- Reward: 1.0 on the last step if the answer is right, else 0.0. Discount: 0 when the agent
  stops, 1 at the step limit.

The shipped answer prior (``mjembodied/env/data/answer_prior.json``) counts the answers of
every template question over the generated training houses, seeds 0..299 (never the
evaluation seeds); rebuild it after generator changes with
``python -m mjembodied.env.questions --seeds 0:300 --out mjembodied/env/data/answer_prior.json``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
from dm_control.composer.observation import observable

from mjembodied.errors import did_you_mean

from ..questions import (QUESTION_TYPES, AnswerPrior, Question, Vocabulary,
                         balanced_questions)
from .base import Episode, HouseTask

PRIOR_FILE = Path(__file__).resolve().parent.parent / "data" / "answer_prior.json"


def load_prior(prior):
    """``"default"`` → the shipped prior (None if absent), a path → that JSON, None → no
    balancing, an :class:`AnswerPrior` as is."""
    if prior is None or isinstance(prior, AnswerPrior):
        return prior
    path = PRIOR_FILE if prior == "default" else Path(prior)
    if not path.is_file():
        if prior == "default":
            return None
        raise ValueError(f"answer prior file {path} does not exist")
    return AnswerPrior.from_json(json.loads(path.read_text()))


class EQATask(HouseTask):
    """Navigate to the question's target and answer (see the module docstring)."""

    name = "eqa"

    def __init__(self, house=None, *, question=None, question_types=QUESTION_TYPES,
                 answer_prior="default", min_entropy: float = 0.5, question_length: int = 16,
                 spawn_steps: int = 10, **kwargs):
        super().__init__(house, spawn_steps=spawn_steps, **kwargs)
        self.vocabulary = Vocabulary([self.house])
        self.answers = list(self.vocabulary.answers)
        self.question_length = int(question_length)
        prior = load_prior(answer_prior)
        if prior is None and answer_prior == "default":
            warnings.warn("no shipped answer prior (mjembodied/env/data/answer_prior.json): "
                          "EQA questions are not entropy-balanced", stacklevel=2)
        self.questions = balanced_questions(self.house, prior, self.vocabulary, min_entropy,
                                            question_types)
        if question is not None:
            self.questions = [self._find_question(question)]
        if not self.questions:
            raise ValueError(f"house {self.house.name!r} has no EQA question of types "
                             f"{list(question_types)} after entropy balancing (min_entropy="
                             f"{min_entropy}); lower min_entropy or pass answer_prior=None")
        self._task_obs["question"] = observable.Generic(
            lambda p: np.asarray(self.vocabulary.encode(self.episode.question if self.episode
                                                        else "", self.question_length), np.int32))
        self._task_obs["question"].enabled = True

    def _find_question(self, question) -> Question:
        if isinstance(question, (int, np.integer)):
            if not 0 <= question < len(self.questions):
                raise ValueError(f"question index {question} out of range [0, {len(self.questions)})")
            return self.questions[int(question)]
        texts = [q.text for q in self.questions]
        if question in texts:
            return self.questions[texts.index(question)]
        hint = did_you_mean(question, texts)
        raise ValueError(f"question {question!r} is not in this house's set; "
                         + (hint or f"it has {texts[:5]}..."))

    def sample_episode(self, rng, physics):
        def make(q: Question, rng):
            obj = self.house.object(q.target)
            pose, oracle = self.spawn_for([obj], rng)
            return Episode(targets=[obj], target_rooms=[obj.room], answer=q.answer, question=q.text,
                           question_type=q.type, spawn_pose=pose, oracle_actions=oracle,
                           info={"target": obj.id})
        return self.pick_with_spawn(self.questions, rng, make, "question target")

    def final_reward(self) -> float:
        return float(self.history.prediction == self.episode.answer)
