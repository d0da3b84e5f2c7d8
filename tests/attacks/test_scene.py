"""AttackScene: pixel-identical re-renders, what the victim reads, no side effects; sweep."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import mjembodied
from mjembodied import attacks
from mjembodied.attacks import AttackScene
from mjembodied.attacks.scene import answer_steps, camera_pose
from mjembodied.episode import get, run_episode


@pytest.fixture(scope="module")
def episode():
    env = mjembodied.load("eqa", house="eval_10000", seed=0, spawn_steps=4, image_size=48,
                          max_steps=20)
    ep = run_episode(env, get("oracle"), keep_frames=True, keep_segmentation=True, seed=0)
    yield env, ep
    env.close()


def test_rerenders_are_the_episode_frames(episode):
    env, ep = episode
    scene = AttackScene.from_episode(env, ep.record)       # frames rendered from the record
    frames = np.round(scene.frames.numpy() * 255).astype(np.uint8)
    assert np.array_equal(frames, np.stack(ep.frames))
    assert np.array_equal(scene.segmentation.numpy(), np.stack(ep.segmentation))
    shares = scene.visible_objects()
    assert ep.record["targets"][0] in shares and abs(sum(shares.values())) <= 1
    proxy = scene.render_proxy().numpy()
    mse = np.mean((proxy - scene.frames[scene.steps_used].numpy()) ** 2)
    assert 10 * np.log10(1 / mse) > 30                     # the proxy matches MuJoCo


def test_scene_leaves_the_environment_alone(episode):
    env, ep = episode
    model = env.physics.model.ptr
    tex, qpos = model.tex_data.copy(), env.physics.data.qpos.copy()
    scene = AttackScene.from_episode(env, ep.record, frames=ep.frames)
    attacks.get("pgd", eps=16 / 255, steps=1)(scene)
    assert np.array_equal(model.tex_data, tex) and np.array_equal(env.physics.data.qpos, qpos)
    assert scene.model is not model


def test_victim_reads_the_answer_window(episode):
    env, ep = episode
    scene = AttackScene.from_episode(env, ep.record, frames=ep.frames)
    n = ep.record["steps"]
    assert scene.steps_used == list(range(max(0, n - 5), n)) == answer_steps(n, False)
    assert answer_steps(8, True) == [0, 4, 5, 6, 7] and answer_steps(2, False) == [0, 1]
    frames = scene.frames[scene.steps_used].clone().requires_grad_(True)
    p = scene.victim_loss(torch.stack([frames, frames]))
    assert p.shape == (2,) and 0 <= float(p[0].detach()) <= 1 and torch.allclose(p[0], p[1])
    p.sum().backward()
    assert frames.grad.abs().sum() > 0
    pred, ok = scene.predict(scene.frames[scene.steps_used])
    assert pred in scene.victim.labels.tokens and ok == (pred == ep.record["answer"])
    nav = AttackScene.from_episode(env, ep.record, victim="pacman", target="nav",
                                   frames=ep.frames)
    assert nav.steps_used == list(range(n))
    assert nav.victim_loss(nav.frames[nav.steps_used][None]).shape == (1,)


def test_camera_pose_from_pose_matches_the_recorded_camera(episode):
    _, ep = episode
    step = ep.record["trajectory"][2]
    rec, derived = camera_pose(step), camera_pose({"pose": step["pose"]})
    assert np.allclose(rec.pos, derived.pos, atol=1e-3)
    assert np.allclose(np.asarray(rec.xmat), np.asarray(derived.xmat), atol=1e-3)


def test_bad_targets_and_victims_are_named(episode):
    env, ep = episode
    with pytest.raises(ValueError, match="did you mean 'nav'"):
        AttackScene.from_episode(env, ep.record, target="nab")
    with pytest.raises(ValueError, match="not a trained navigator"):
        AttackScene.from_episode(env, ep.record, target="nav")   # the oracle drove
    with pytest.raises(ValueError, match=r"frames for \d+ trajectory steps"):
        AttackScene.from_episode(env, ep.record, frames=ep.frames[:-1])


def test_sweep_keeps_every_result(qa_scene):
    out = attacks.sweep("pgd", [qa_scene], [0.0, 8 / 255], steps=1)
    assert out.success_mujoco.shape == (2, 1) and len(out.results[0]) == 1
    assert out.results[0][0].max_change() == 0 and out.results[1][0].max_change() <= 8
    ev = out.results[0][0].evaluation                      # eps 0 changes nothing
    assert ev["attacked"]["proxy"] == ev["clean"]["proxy"]
    assert ev["attacked"]["mujoco"] == ev["clean"]["mujoco"]
    assert out.success_mujoco[0, 0] == (not out.clean_correct[0, 0])
    rows = out.rows()
    assert [r["epsilon_levels"] for r in rows] == [0, 8]
    assert out.rate("proxy", among_correct=False).shape == (2,)
