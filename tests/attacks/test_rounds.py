"""One perturbation against several episodes (``attack(scene, also=...)``) and closed-loop
rounds, on real recorded episodes of the shipped house eval_10000 (96² MuJoCo frames, the
shipped QA model)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import mjembodied
from mjembodied import attacks
from mjembodied.attacks.rounds import closed_loop_rounds
from mjembodied.episode import get as get_agent, run_episode

SMALL = dict(eot_views=1, jitter=1, eot_batch=2)


def _scene(seed: int, question=None):
    kw = {"question": question} if question else {}
    env = mjembodied.load("eqa", house="eval_10000", seed=seed, spawn_steps=6, image_size=96,
                          **kw)
    try:
        ep = run_episode(env, get_agent("oracle"), keep_frames=True, seed=seed)
        return attacks.AttackScene.from_episode(env, ep.record, frames=ep.frames)
    finally:
        env.close()


@pytest.fixture(scope="module")
def two():
    """Two episodes of one house: seed 0 and another question of seed 3."""
    a = _scene(0)
    b = _scene(3)
    assert b.question != a.question
    return a, b


def _p(scene, result) -> float:
    tex = {n: torch.from_numpy(t.astype(np.float32) / 255) for n, t in result.textures.items()}
    with torch.no_grad():
        return float(scene.victim_loss(scene.render_proxy(tex)[None])[0])


def test_one_perturbation_lowers_both_episodes(two):
    a, b = two
    kw = dict(eps=32 / 255, steps=12, seed=0, **SMALL)
    alone = attacks.get("spatiotemporal", **kw)(a, evaluate=False)
    both = attacks.get("spatiotemporal", **kw)(a, evaluate=False, also=[b])
    assert set(alone.objects) <= set(both.objects)          # b's contextual objects join
    assert set(both.extra["also"][0]["objects"]) <= set(both.objects)
    assert both.extra["also"][0]["question"] == b.question
    assert len(both.extra["episode_probs"]) == 2
    clean_b = float(b.victim_loss(b.frames[b.steps_used][None])[0])
    assert _p(b, both) < min(clean_b, _p(b, alone)) - 0.05   # b is attacked only with also=
    assert _p(a, both) < float(a.victim_loss(a.frames[a.steps_used][None])[0])
    assert both.steps_used == alone.steps_used              # the result is a's


def test_also_is_refused_where_it_cannot_work(two):
    a, _b = two
    with pytest.raises(ValueError, match="one episode"):
        attacks.get("pgd", steps=1)(a, evaluate=False, also=[a])
    other = attacks.registry.check_scene("qa")               # the tiny fixture house
    with pytest.raises(ValueError, match="same house"):
        attacks.get("spatiotemporal", steps=1, **SMALL)(a, evaluate=False, also=[other])


def test_rounds_re_attack_while_the_rollout_answers_right(two):
    a, _b = two
    seen = []

    def rollout(result):
        """The oracle re-run in MuJoCo in the perturbed house (it walks the same path)."""
        seen.append(result)
        env = mjembodied.load("eqa", house="eval_10000", seed=0, spawn_steps=6,
                              image_size=96, perturbation=result)
        try:
            ep = run_episode(env, get_agent("oracle", answerer=a.victim), seed=0)
            return attacks.AttackScene.from_episode(env, ep.record)
        finally:
            env.close()

    weak = attacks.get("spatiotemporal", eps=1 / 255, steps=1, seed=0, **SMALL)
    r = closed_loop_rounds(weak, a, rollout, rounds=2)
    assert [h["round"] for h in r.extra["rounds"]] == [0, 1]
    assert all(h["correct"] for h in r.extra["rounds"])      # 1/255, 1 step: nothing flips
    assert len(r.extra["also"]) == 2 and len(seen) == 2      # both rollouts optimised against
    assert r.evaluation["clean"]["proxy"]["correct"]
    strong = attacks.get("spatiotemporal", eps=32 / 255, steps=20, seed=0, **SMALL)
    r = closed_loop_rounds(strong, a, rollout, rounds=3)
    assert r.extra["rounds"] == r.extra["rounds"][:1] and not r.extra["rounds"][0]["correct"]
    assert "also" not in r.extra                            # flipped at once: no re-attack
    with pytest.raises(ValueError, match="rounds must be"):
        closed_loop_rounds(strong, a, rollout, rounds=-1)
    with pytest.raises(ValueError, match="multi-scene"):
        closed_loop_rounds(attacks.get("pgd", steps=1), a, rollout, rounds=1)


def test_kappa_floors_the_margin(two):
    """With the margin floored at 0 the optimisation stops pushing an episode once it is
    flipped (only the perceptual term is left), so it ends nearer the boundary."""
    a, _b = two
    kw = dict(eps=32 / 255, steps=12, seed=0, **SMALL)
    free = attacks.get("spatiotemporal", **kw)(a, evaluate=False)
    floored = attacks.get("spatiotemporal", kappa=0.0, **kw)(a, evaluate=False)
    assert _p(a, free) < _p(a, floored)
    assert free.loss[:2] == floored.loss[:2]                 # the same until the floor is hit


def _feature_similarity(scene, result) -> float:
    """Mean cosine similarity of the victim encoder's features of the read views, rendered
    with the result's textures, to those of the clean proxy renders."""
    tex = {n: torch.from_numpy(t.astype(np.float32) / 255) for n, t in result.textures.items()}
    with torch.no_grad():
        clean = scene.victim.encode(scene.render_proxy()).flatten(1)
        adv = scene.victim.encode(scene.render_proxy(tex)).flatten(1)
    return float(torch.nn.functional.cosine_similarity(adv, clean, dim=1).mean())


def test_the_feature_term_moves_what_the_views_show(two):
    """``feature`` > 0 pushes the encoder's features of the views away from the clean ones
    (question-agnostic), beyond what attacking the one answer does, and still lowers that
    answer's probability."""
    a, _b = two
    kw = dict(eps=32 / 255, steps=12, seed=0, **SMALL)
    plain = attacks.get("spatiotemporal", **kw)(a, evaluate=False)
    moved = attacks.get("spatiotemporal", feature=10.0, **kw)(a, evaluate=False)
    assert _feature_similarity(a, moved) < _feature_similarity(a, plain) - 0.02
    assert _p(a, moved) < float(a.victim_loss(a.frames[a.steps_used][None])[0])
    with pytest.raises(ValueError, match="feature"):
        attacks.get("spatiotemporal", feature=-1.0)


def test_nav_rounds_re_attack_while_the_agent_still_gets_nearer():
    """Target nav: a rollout that ends nearer the target than it started (the oracle walks
    its path again) is re-attacked; one that stops where it started (d_T = d_0) ends the
    rounds."""
    from pathlib import Path

    from mjembodied.attacks.registry import FIXTURE_HOUSE, check_scene
    from mjembodied.episode.agents import RandomAgent
    scene = check_scene("nav")
    house = str(Path(attacks.__file__).resolve().parent.parent / FIXTURE_HOUSE)

    def rollout_of(agent):
        def rollout(result):
            env = mjembodied.load("eqa", house=house, seed=0, spawn_steps=4, image_size=48,
                                  max_steps=20, perturbation=result)
            try:
                ep = run_episode(env, agent(), keep_frames=True, seed=0)
                return attacks.AttackScene.from_episode(env, ep.record, victim="pacman",
                                                        target="nav", frames=ep.frames)
            finally:
                env.close()
        return rollout

    weak = attacks.get("spatiotemporal", eps=1 / 255, steps=1, seed=0, **SMALL)
    r = closed_loop_rounds(weak, scene, rollout_of(lambda: get_agent("oracle")), rounds=1)
    (h,) = r.extra["rounds"]
    assert h["correct"] and h["d_T"] < scene.record["d_0"]
    assert len(r.extra["also"]) == 1                         # re-attacked with the rollout
    from mjembodied.commands.attack import _rounds_line
    assert "nearer than its start, re-attack" in _rounds_line(r.extra["rounds"], "nav")
    r = closed_loop_rounds(weak, scene, rollout_of(lambda: RandomAgent(p_stop=1.0)), rounds=2)
    (h,) = r.extra["rounds"]
    assert not h["correct"] and h["d_T"] == pytest.approx(scene.record["d_0"], abs=1e-4)
    assert "also" not in r.extra
    assert "no nearer than its start" in _rounds_line(r.extra["rounds"], "nav")
