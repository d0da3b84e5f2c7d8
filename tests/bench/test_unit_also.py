"""A generalising, closed-loop-refined attack unit (``also_questions`` / ``also_starts`` /
``rounds``) run for real on the fixture house: oracle navigation + the shipped QA model, 32²
views, a 2-iteration spatiotemporal attack."""

from __future__ import annotations

from pathlib import Path

from mjembodied.bench.spec import UnitSpec
from mjembodied.bench.unit import run_unit

HOUSE = str(Path(__file__).resolve().parents[2] / "tests" / "env" / "fixtures" / "tiny_house")


def test_also_episodes_are_optimised_against_and_held_out_of_the_evaluation():
    # seed 1: "what color is the bed?", answered right (blue) clean
    spec = UnitSpec.make(task="eqa", house=HOUSE, seed=1, spawn=4, navigator="oracle",
                         answerer="qa", method="spatiotemporal", eps=2, image_size=32,
                         params={"steps": 2, "eot_views": 1, "jitter": 0, "eot_batch": 1,
                                 "also_questions": 1, "also_starts": 1, "rounds": 1,
                                 "rollouts": 2},
                         settings=("own",), gen_questions=2, gen_starts=1)
    row = run_unit(spec)
    assert row["status"] == "ok", row.get("traceback")
    also = row["attack"]["also"]
    rounds = row["attack"]["rounds"]
    assert len(rounds) == 1 and rounds[0]["round"] == 0 and rounds[0]["rollouts"] == 2
    # 2/255 in 2 iterations flips nothing: the rollouts joined the two training episodes
    assert rounds[0]["correct"] and rounds[0]["right"] >= 1
    assert len(also) == 2 + rounds[0]["right"]
    trained = {a["question"] for a in also}
    assert row["episode"]["question"] in trained             # the other start, the rollout
    held_out = {g["question"] for g in row["generalisation"]["questions"]}
    assert held_out and not held_out & trained               # evaluated on other questions
    # the paper's Q first: the one other question about the episode's own object (the bed)
    qs = row["generalisation"]["questions"]
    assert qs[0]["question"] == "what is next to the bed in the bedroom?" and qs[0]["same_target"]
    assert [q["same_target"] for q in qs] == [q["target"] in row["episode"]["targets"] for q in qs]
    start_seeds = {g["seed"] for g in row["generalisation"]["starts"]}
    assert not start_seeds & {a["seed"] for a in also}
    assert "also_episodes" in row["timing"]["stages"]
