"""EQA-v1 question templates, unique targets, entropy balancing, tokenisation; EVR occlusion."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from mjembodied.env import load
from mjembodied.env.house import HouseInfo
from mjembodied.env.questions import (AnswerPrior, Vocabulary, balanced_questions,
                                      generate_questions, tokenize)
from mjembodied.env.tasks.eqa import load_prior

HOUSE = Path(__file__).parent / "fixtures" / "tiny_house"


def test_templates_answers_and_unique_targets():
    house = HouseInfo.load(HOUSE)
    qs = {q.text: q for q in generate_questions(house)}
    assert qs["what color is the sofa?"].answer == "red"
    assert qs["what room is the fridge located in?"].answer == "kitchen"
    assert qs["what is on the coffee table in the living room?"].answer == "cup"
    assert qs["what is next to the bed in the bedroom?"].answer == "nightstand"
    cats = Counter(o.category for o in house.objects)
    for q in qs.values():
        target = house.object(q.target)
        if q.type in ("color", "location"):
            assert cats[target.category] == 1        # unique in the house
        assert target.category in q.text


def test_entropy_balancing_drops_predictable_questions():
    a, b = HouseInfo.load(HOUSE), HouseInfo.load(HOUSE)
    for o in b.objects:                       # a second house: same layout, other colours
        if o.category == "sofa":
            o.color = "blue"
    prior = AnswerPrior.from_houses([a, b])
    vocab = Vocabulary([a])
    kept = {q.text for q in balanced_questions(a, prior, vocab, min_entropy=0.5)}
    assert "what color is the sofa?" in kept                  # red / blue: 1 bit
    assert "what room is the fridge located in?" not in kept  # always kitchen
    assert prior.normalized_entropy("what color is the sofa?") == pytest.approx(1.0)
    assert AnswerPrior.from_json(prior.to_json()).counts == prior.counts


def test_shipped_prior_keeps_colour_drops_fixed_rooms():
    prior = load_prior("default")
    assert prior is not None and prior.n_houses >= 100
    assert prior.normalized_entropy("what color is the sofa?") > 0.9
    assert prior.normalized_entropy("what room is the toilet located in?") == 0.0


def test_tokenizer_and_vocabulary():
    v = Vocabulary([HouseInfo.load(HOUSE)])
    ids = v.encode("what color is the coffee table?", 10)
    assert len(ids) == 10 and ids[-1] == 0 and 1 not in ids   # padded, no unknown words
    assert tokenize("What is ON the bed?") == ["what", "is", "on", "the", "bed", "?"]
    assert v.answers == sorted(v.answers) and "red" in v.answers and "kitchen" in v.answers
    with pytest.raises(ValueError, match="did you mean"):
        v.answer_id("kitchn")


def test_eqa_unknown_question_suggests():
    with pytest.raises(ValueError, match="did you mean"):
        load("eqa", house=str(HOUSE), question="what color is the sofaa?", image_size=16)


def test_evr_target_is_partly_visible_from_the_start():
    env = load("evr", house="eval_10001", seed=4, spawn_steps=4, image_size=64,
               segmentation=True)
    try:
        ts = env.reset()
        ep = env.task.episode
        frac = ep.info["visible_fraction"]
        assert 0.0 < frac < 1.0
        seg = ts.observation["segmentation"]
        names = {env.physics.model.id2name(int(g), "geom") for g in np.unique(seg) if g >= 0}
        assert any(n.startswith(ep.targets[0].id + ".") for n in names)   # target in view
        assert ep.answer == ep.targets[0].category
    finally:
        env.close()
