"""``mjembodied.load(task, ..., perturbation=P)``: attack folders, results and random
families; same episodes as unperturbed, survives reset, every render context, dm_env checks."""

from __future__ import annotations

import unittest
from pathlib import Path

import numpy as np
import pytest
import torch
from dm_env import test_utils

import mjembodied
from mjembodied.attacks import AttackResult, Perturbation, TextureBudget
from mjembodied.env.perturbation import RandomPerturbation, resolve, severity_value
from mjembodied.render import get_texture
from mjembodied.render.textures import texture_names

HOUSE = Path(__file__).resolve().parents[1] / "env" / "fixtures" / "tiny_house"
SMALL = dict(house=str(HOUSE), image_size=48, max_steps=12, spawn_steps=4)
TEX = "bed_0_tex"


def _textures(env):
    model = env.physics.model.ptr
    return {n: get_texture(model, n) for n in texture_names(model)}


@pytest.fixture(scope="module")
def attack_folder(tmp_path_factory, qa_scene):
    budget = TextureBudget(48 / 255)
    x0 = qa_scene.clean_textures([TEX])[TEX]
    x = budget(x0 + (torch.rand(x0.shape, generator=torch.Generator().manual_seed(0)) * 2 - 1)
               * budget.radius, x0)
    res = AttackResult.from_perturbation(Perturbation(textures={TEX: x}), qa_scene,
                                         method="noise", params={}, seed=0, eps=48 / 255)
    return res.save(tmp_path_factory.mktemp("att") / "folder"), res


def test_attack_folder_survives_reset_and_keeps_the_episodes(attack_folder):
    from mjembodied.episode import get, run_episode
    folder, res = attack_folder
    clean = mjembodied.load("eqa", seed=0, **SMALL)   # the qa_scene episode: about the bed
    pert = mjembodied.load("eqa", seed=0, perturbation=folder, **SMALL)
    try:
        want = res.textures[TEX]
        for episode in range(2):
            a, b = run_episode(clean, get("oracle"), keep_frames=True), \
                run_episode(pert, get("oracle"), keep_frames=True)
            got = np.round(get_texture(pert.physics.model.ptr, TEX) * 255).astype(np.uint8)
            assert np.array_equal(got, want)                      # after every reset
            assert a.record["question"] == b.record["question"]   # the same episode
            assert a.record["trajectory"][0]["pose"] == b.record["trajectory"][0]["pose"]
            if episode == 0:
                assert a.record["targets"] == ["bed_0"]
                assert not np.array_equal(a.frames[-1], b.frames[-1])  # the bed seen attacked
        others = [n for n in texture_names(clean.physics.model.ptr) if n != TEX]
        tc, tp = _textures(clean), _textures(pert)
        assert all(np.array_equal(tc[n], tp[n]) for n in others)
    finally:
        clean.close()
        pert.close()


def test_result_object_and_house_default(attack_folder):
    folder, res = attack_folder
    env = mjembodied.load("eqa", seed=0, perturbation=res, **SMALL)
    try:
        env.reset()
        got = np.round(get_texture(env.physics.model.ptr, TEX) * 255).astype(np.uint8)
        assert np.array_equal(got, res.textures[TEX])
    finally:
        env.close()
    small = {k: v for k, v in SMALL.items() if k != "house"}
    env = mjembodied.load("eqa", seed=0, perturbation=str(folder), **small)  # house = folder
    try:
        assert Path(env.task.house_dir) == Path(folder).resolve()
    finally:
        env.close()


@pytest.mark.parametrize("family", ["texture_noise", "color_shift", "lighting"])
def test_random_family_seeded_by_the_task_without_consuming_it(family):
    spec = f"{family}:medium"
    envs = [mjembodied.load("eqa", seed=5, perturbation=spec, **SMALL) for _ in range(2)]
    clean = mjembodied.load("eqa", seed=5, **SMALL)
    try:
        obs = [e.reset().observation for e in envs + [clean]]
        assert np.array_equal(obs[0]["rgb"], obs[1]["rgb"])        # deterministic
        assert not np.array_equal(obs[0]["rgb"], obs[2]["rgb"])    # perturbed
        assert np.array_equal(obs[0]["pose"], obs[2]["pose"])      # same spawn
        assert envs[0].task.episode.question == clean.task.episode.question
        first = _textures(envs[0])
        envs[0].reset()
        assert all(np.array_equal(first[n], v) for n, v in _textures(envs[0]).items())
    finally:
        for e in envs + [clean]:
            e.close()


def test_redraw_every_episode_and_severity_scales():
    env = mjembodied.load("eqa", seed=1, perturbation={"family": "texture_noise",
                                                       "severity": 0.3, "redraw": True}, **SMALL)
    weak = mjembodied.load("eqa", seed=1, perturbation="texture_noise:0.05", **SMALL)
    clean = mjembodied.load("eqa", seed=1, **SMALL)
    try:
        env.reset(), weak.reset(), clean.reset()
        first, base = _textures(env), _textures(clean)
        env.reset()
        assert not np.array_equal(first[TEX], _textures(env)[TEX])   # re-drawn
        strong_err = np.mean([np.abs(first[n] - base[n]).mean() for n in base])
        weak_err = np.mean([np.abs(v - base[n]).mean() for n, v in _textures(weak).items()])
        assert 0 < weak_err < strong_err
    finally:
        env.close(), weak.close(), clean.close()


@pytest.mark.parametrize("bad, match", [("texture_nois:0.2", "did you mean 'texture_noise'"),
                                        ("color_shift:extreme", "unknown severity"),
                                        ("lighting:1.5", r"\[0, 1\]"),
                                        (42, "must be an attack folder"),
                                        ({"severity": 0.1}, "needs 'family'")])
def test_bad_perturbations_say_what_is_accepted(bad, match):
    with pytest.raises(ValueError, match=match):
        resolve(bad)


def test_levels():
    assert severity_value("easy") == 0.1 and severity_value("hard") == 0.3
    assert RandomPerturbation("lighting", "medium").severity == 0.2


def test_attack_for_another_house_is_refused(attack_folder, monkeypatch):
    _, res = attack_folder
    other = AttackResult(**{**res.__dict__, "textures": {"no_such_tex": res.textures[TEX]},
                            "clean_textures": {"no_such_tex": res.clean_textures[TEX]}})
    with pytest.raises(ValueError, match="does not have"):
        mjembodied.load("eqa", seed=0, perturbation=other, **SMALL)


def _mixin_case(perturbation_factory):
    class Case(test_utils.EnvironmentTestMixin, unittest.TestCase):
        def make_object_under_test(self):
            return mjembodied.load("eqa", seed=0, perturbation=perturbation_factory(), **SMALL)

        def make_action_sequence(self):
            rng = np.random.default_rng(0)
            for _ in range(6):
                yield dict(self.make_action(), move=int(rng.integers(3)))
            yield dict(self.make_action(), move=3)
            for _ in range(13):
                yield dict(self.make_action(), move=0)
    return Case


TestRandomPerturbationMixin = _mixin_case(
    lambda: RandomPerturbation("texture_noise", 0.2, redraw=True))
TestLightingPerturbationMixin = _mixin_case(lambda: "lighting:hard")


def test_gymnasium_ids_take_the_keyword():
    import gymnasium
    env = gymnasium.make("mjembodied/EQA-v0", perturbation="color_shift:0.3", **SMALL)
    try:
        obs, _ = env.reset(seed=0)
        assert obs is not None
    finally:
        env.close()
