"""House seed splits: training, validation (model selection) and evaluation (every figure the
benchmarks report) never share a house, whatever size a run asks for."""

from __future__ import annotations

import itertools

import pytest

from mjembodied import houses
from mjembodied.agents.training import simdata
from mjembodied.agents.training.fixed_set import HOUSES as FIXED_SET_HOUSES
from mjembodied.agents.training.pipeline import SPLIT_ID, Pipeline


def _range(split: str) -> range:
    first, count = simdata.SEED_RANGES[split]
    return range(first, first + count)


def _overlap(a: range, b: range) -> range:
    return range(max(a.start, b.start), min(a.stop, b.stop))


def test_the_three_splits_exist_and_are_pairwise_disjoint():
    assert {"train", "val", "test"} <= set(simdata.SEED_RANGES)
    for a, b in itertools.combinations(sorted(simdata.SEED_RANGES), 2):
        both = _overlap(_range(a), _range(b))
        assert len(both) == 0, f"splits {a} and {b} share the house seeds {both}"


def test_training_and_validation_seeds_are_training_houses_and_test_seeds_evaluation_houses():
    train_seeds, eval_seeds = houses.TRAIN_SEEDS, houses.EVAL_SEEDS
    assert len(_overlap(train_seeds, eval_seeds)) == 0
    for split in ("train", "val"):
        r = _range(split)
        assert r.start in train_seeds and r[-1] in train_seeds, split
    r = _range("test")
    assert r.start in eval_seeds and r[-1] in eval_seeds
    # the shipped houses and the fixed evaluation set are evaluation houses
    for name, (seed, _) in houses.SHIPPED.items():
        assert seed in r, name
    assert all(houses.SHIPPED[h][0] in r for h in FIXED_SET_HOUSES)


@pytest.mark.parametrize("split", ["train", "val", "test"])
def test_asking_for_more_houses_never_spills_into_another_split(split):
    first, count = simdata.SEED_RANGES[split]
    seeds = simdata.split_seeds(split, count)
    assert seeds == list(range(first, first + count))
    with pytest.raises(ValueError, match=f"split '{split}' has only {count} seeds"):
        simdata.split_seeds(split, count + 1)
    with pytest.raises(ValueError, match="unknown split"):
        simdata.split_seeds("tset", 1)


def test_the_training_pipeline_draws_from_train_and_val_only(tmp_path):
    """The pipeline's data stages know the train and val splits only (their stream ids
    differ), and at the largest sizes its seeds stay inside them."""
    assert set(SPLIT_ID) == {"train", "val"} and len(set(SPLIT_ID.values())) == 2
    (_, n_train), (_, n_val) = simdata.SEED_RANGES["train"], simdata.SEED_RANGES["val"]
    pipe = Pipeline(tmp_path, train_houses=n_train, val_houses=n_val, log=lambda *a: None)
    train, val = set(pipe.seeds("train")), set(pipe.seeds("val"))
    assert len(train) == n_train and len(val) == n_val and not train & val
    assert not (train | val) & set(_range("test"))
    with pytest.raises(ValueError, match="has only"):
        Pipeline(tmp_path, train_houses=n_train + 1, log=lambda *a: None).seeds("train")
