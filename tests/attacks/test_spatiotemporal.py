"""The spatiotemporal attack and its ablations on real recorded episodes (tiny fixture house,
real MuJoCo renders, the shipped victims)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mjembodied import attacks
from mjembodied.attacks.objective import VictimObjective, stack_samples
from mjembodied.attacks.spatiotemporal import (RandomViewsAttack, SpatiotemporalAttack,
                                               TargetOnlyAttack)

SMALL = dict(steps=4, eot_views=2, jitter=1, eot_batch=2)


@pytest.fixture(scope="module")
def eqa_scene():
    """An oracle EQA episode the QA model answers right (P(sink) = 0.38): shipped house
    eval_10000, seed 0, T-6, 96² frames."""
    import mjembodied
    from mjembodied.episode import get as get_agent, run_episode
    env = mjembodied.load("eqa", house="eval_10000", seed=0, spawn_steps=6, image_size=96)
    ep = run_episode(env, get_agent("oracle"), keep_frames=True, seed=0)
    scene = attacks.AttackScene.from_episode(env, ep.record, frames=ep.frames)
    assert scene.predict(scene.frames[scene.steps_used])[1]
    yield scene
    env.close()


@pytest.fixture(scope="module")
def st_result(eqa_scene):
    return SpatiotemporalAttack(eps=16 / 255, seed=0, **dict(SMALL, steps=8))(eqa_scene)


def _p_correct(scene, result) -> float:
    """The victim's P(correct) on proxy renders of the result's textures."""
    tex = {n: torch.from_numpy(t.astype(np.float32) / 255) for n, t in result.textures.items()}
    with torch.no_grad():
        return float(scene.victim_loss(scene.render_proxy(tex)[None])[0])


def test_registered_under_their_names():
    assert attacks.attack_class("spatiotemporal") is SpatiotemporalAttack
    assert attacks.attack_class("random-views") is RandomViewsAttack
    assert attacks.attack_class("target-only") is TargetOnlyAttack
    with pytest.raises(ValueError, match="unknown parameter 'kk'"):
        SpatiotemporalAttack(kk=3)
    with pytest.raises(ValueError, match="loss must be"):
        SpatiotemporalAttack(loss="ce")


def test_qa_objective_equals_the_victims_own_logits(qa_scene):
    s = qa_scene
    obj = VictimObjective(s.victim, "qa", s.record, s.steps_used, label=s.label)
    frames = s.frames[s.steps_used]
    with torch.no_grad():
        p = obj.probability(obj.encode(frames)[None])
        ref = torch.softmax(s.victim.logits(frames, s.question), -1)[0, s.label]
    assert p.shape == (1,)
    assert float(p[0]) == pytest.approx(float(ref), rel=1e-5)
    # feature sharing: a sample with one view swapped = the victim on the swapped frames
    with torch.no_grad():
        feats = obj.encode(frames)
        swapped = frames.clone()
        swapped[-1] = frames[0]
        extra = obj.encode(frames[:1])
        idx = np.array([list(range(len(frames))), list(range(len(frames) - 1)) + [len(frames)]])
        both = obj.probability(stack_samples(feats, extra, idx))
        ref2 = torch.softmax(s.victim.logits(swapped, s.question), -1)[0, s.label]
    assert float(both[0]) == pytest.approx(float(ref), rel=1e-5)
    assert float(both[1]) == pytest.approx(float(ref2), rel=1e-5)
    with pytest.raises(ValueError, match="reads the steps"):
        VictimObjective(s.victim, "qa", s.record, s.steps_used[1:])
    # the other losses: log P and the untargeted margin
    with torch.no_grad():
        z = s.victim.logits(frames, s.question)[0]
        f = obj.encode(frames)[None]
        others = torch.cat([z[:s.label], z[s.label + 1:]])
        assert float(obj.loss(f, "margin")[0]) == pytest.approx(float(z[s.label] - others.max()),
                                                                rel=1e-4, abs=1e-5)
        assert float(obj.loss(f, "log")[0]) == pytest.approx(float(torch.log(ref)), rel=1e-4)
    with pytest.raises(ValueError, match="loss must be"):
        obj.loss(f, "hinge")


def test_nav_objective_is_the_probability_of_never_stopping_early():
    """Π over the steps the agent went on of (1 − P(stop)), P(stop) inside a run of forwards
    being the controller's hand-back times the planner's stop — checked against the
    navigator's step-by-step recurrence (planner_step, controller_logits)."""
    from mjembodied.agents.navigators import ACTIONS, FORWARD, MAX_FORWARD, START, STOP
    from mjembodied.attacks.registry import check_scene
    s = check_scene("nav")
    v = s.victim
    obj = VictimObjective(v, "nav", s.record, s.steps_used)
    early = VictimObjective(v, "nav", s.record, s.steps_used, horizon=0.5)
    frames = s.frames[s.steps_used]
    acts = [st["action"] for st in s.trajectory]
    with torch.no_grad():
        feats = obj.encode(frames)[None]
        p, p_early = obj.probability(feats), early.probability(feats)
        q = v.question(v.question_tokens(s.question))
        img = v.image(v.encode(frames), q.expand(len(frames), -1))
        hidden, prev_h, prod, run = None, torch.zeros(1, v.planner.hidden_size), 1.0, 0
        for t in s.steps_used:
            prev = START if t == 0 else ACTIONS.index(acts[t - 1])
            run = run + 1 if t > 0 and acts[t - 1] == "forward" else 0
            logit, hidden = v.planner_step(img[t:t + 1], q, torch.tensor([prev]), hidden)
            p_stop = float(torch.softmax(logit, -1)[0, STOP])
            if 0 < run < MAX_FORWARD:
                c = v.controller_logits(img[t:t + 1], torch.tensor([FORWARD]), prev_h)
                p_stop *= float(torch.softmax(c, -1)[0, 0])
            if acts[t] != "stop":
                prod *= 1 - p_stop
            if t == s.steps_used[int(np.ceil(0.5 * len(s.steps_used))) - 1]:
                prod_early = prod
            prev_h = v.planner_output(hidden)
    assert "stop" in acts                               # the oracle's episode ends by stopping
    assert any(a == "forward" for a in acts[:-2])       # and has controller steps
    assert float(p[0]) == pytest.approx(prod, rel=1e-4)
    # horizon 0.5: only the first half of the steps count
    assert float(p_early[0]) == pytest.approx(prod_early, rel=1e-4)
    assert float(p_early[0]) > float(p[0])
    with pytest.raises(ValueError, match="horizon must be in"):
        VictimObjective(v, "nav", s.record, s.steps_used, horizon=0)


def test_attack_lowers_p_within_budget_on_the_selected_objects(eqa_scene, st_result):
    s, r = eqa_scene, st_result
    att = r.extra["attention"]
    assert att["steps"] == list(s.steps_used) and len(att["top_steps"]) == 3
    assert set(att["top_steps"]) <= set(s.steps_used)
    assert set(int(k) for k in r.frame_weights) == set(s.steps_used)
    # contextual objects: exactly the textured objects (and room surfaces) the segmentation
    # shows in the K views
    import mujoco

    from mjembodied.attacks.spatiotemporal import structure_records
    seen = set(s.visible_objects(att["top_steps"]))
    textured = {o for o in seen if s.object_textures(o)}
    rooms = structure_records(s)
    seg = s.segmentation[att["top_steps"]]

    def in_view(rec):
        ids = [mujoco.mj_name2id(s.model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in rec["geoms"]]
        return bool(torch.isin(seg, torch.as_tensor(ids)).any())
    shown = {n for n, rec in rooms.items() if in_view(rec)}
    assert shown and set(r.objects) == textured | shown
    allowed = {t for o in r.objects for t in (rooms[o]["textures"] if o in rooms
                                             else s.object_textures(o))}
    assert set(r.textures) <= allowed and r.textures
    clean = s.clean_textures(list(r.textures))
    for name, tex in r.textures.items():
        change = np.abs(tex.astype(int) - np.round(clean[name].numpy() * 255).astype(int)).max()
        assert change <= 16
    assert _p_correct(s, r) < 0.85 * r.loss[0]         # P(correct) went down
    # each object's gradient is scaled by the summed weight of the selected views it is in
    weights = {int(k): v for k, v in att["update_weights"].items()}
    for o in r.extra["context"]:
        expect = sum(weights[int(k)] for k in o["shares"])
        for t in o["textures"]:
            assert r.extra["texture_scale"][t] >= expect - 1e-9
    assert r.renderer_gap["max_pixel_change"] <= 16 + 1     # measured on MuJoCo re-renders
    assert r.extra["eot_pool"] >= 1 and r.extra["eot"]


def test_eot_object_views_show_their_object_from_free_space(eqa_scene, st_result):
    from mjembodied.attacks.eot import free
    from mjembodied.attacks.scene import camera_pose
    s = eqa_scene
    occ = s.env.task.nav.occupancy
    views = [v for v in st_result.extra["eot"] if v["kind"] == "object"]
    assert views
    fovy = s.camera_at(s.steps_used[0]).fovy
    for v in views:
        assert free(occ, v["pose"][:2])
        gb = s.gbuffers_at([camera_pose({"pose": v["pose"]}, fovy=fovy)])
        geoms = torch.as_tensor(s.object_geoms(v["object"]))
        assert float(torch.isin(gb.segmentation, geoms).float().mean()) >= 0.002


def test_ablations(qa_scene):
    s = qa_scene
    t = TargetOnlyAttack(eps=16 / 255, seed=0, **SMALL)(s, evaluate=False)
    targets = set(s.record["targets"])
    assert set(t.objects) <= targets and t.objects
    assert set(t.textures) <= {x for o in targets for x in s.object_textures(o)}
    tops = {tuple(RandomViewsAttack(seed=seed, steps=0, eot_views=0, jitter=0)(
        s, evaluate=False).extra["attention"]["top_steps"]) for seed in range(6)}
    assert len(tops) > 1                                # the views are drawn, seeded


def test_batched_equals_view_by_view(qa_scene):
    kw = dict(eps=8 / 255, seed=1, steps=2, eot_views=1, jitter=1, eot_batch=2)
    a = SpatiotemporalAttack(**kw)(qa_scene, evaluate=False)
    b = SpatiotemporalAttack(batch_views=False, **kw)(qa_scene, evaluate=False)
    np.testing.assert_allclose(a.loss, b.loss, rtol=1e-4)
    assert set(a.textures) == set(b.textures)


def test_transfer_eot_and_realism_terms_run_within_budget(qa_scene):
    r = SpatiotemporalAttack(eps=8 / 255, seed=0, transfer_eot=True, tv=0.1, palette=0.1,
                             **SMALL)(qa_scene, evaluate=False)
    clean = qa_scene.clean_textures(list(r.textures))
    for name, tex in r.textures.items():
        assert np.abs(tex.astype(int) - np.round(clean[name].numpy() * 255).astype(int)).max() <= 8
    assert r.params["transfer_eot"] is True and r.params["jpeg_quality"] == 75


def test_evr_attack_keeps_frame_zero_and_runs():
    from mjembodied.attacks.registry import check_scene
    s = check_scene("evr")
    r = SpatiotemporalAttack(eps=16 / 255, seed=0, **SMALL)(s, evaluate=False)
    assert s.steps_used[0] == 0
    assert all(v["step"] != 0 for v in r.extra["eot"] if v["kind"] == "object")
    assert r.loss[-1] <= r.loss[0]


def test_realism_terms():
    from mjembodied.attacks.realism import palette_distance, total_variation
    clean = {"t": torch.rand(8, 8, 3, generator=torch.Generator().manual_seed(0))}
    assert float(total_variation({"t": clean["t"] + 0.1}, clean)) == pytest.approx(0.0, abs=1e-7)
    noisy = {"t": clean["t"] + 0.1 * torch.rand(8, 8, 3, generator=torch.Generator().manual_seed(1))}
    assert float(total_variation(noisy, clean)) > 0.01
    pal = {"red": [1.0, 0.0, 0.0], "black": [0.0, 0.0, 0.0]}
    on = {"t": torch.tensor([[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]])}
    assert float(palette_distance(on, pal)) == pytest.approx(0.0)
    off = {"t": torch.tensor([[[0.5, 0.0, 0.0]]])}
    assert float(palette_distance(off, pal)) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="empty"):
        palette_distance(on, [])


def test_evr_attack_of_a_one_frame_episode_has_no_view_to_swap():
    # an EVR spawn at the target (its T-N path all turns) gives a one-frame episode; frame 0
    # holds the target box, so no EOT sample may replace a view: the attack runs without them
    import mjembodied
    from mjembodied.attacks.scene import AttackScene
    from mjembodied.episode import get as get_agent
    from mjembodied.episode import run_episode
    env = mjembodied.load("evr", house="tests/env/fixtures/tiny_house", seed=0, spawn_steps=0,
                          image_size=48, max_steps=20)
    try:
        ep = run_episode(env, get_agent("oracle"), keep_frames=True, seed=0)
        assert ep.record["steps"] == 1
        s = AttackScene.from_episode(env, ep.record, target="evr", frames=ep.frames)
        r = SpatiotemporalAttack(eps=16 / 255, seed=0, **SMALL)(s, evaluate=False)
    finally:
        env.close()
    assert s.steps_used == [0] and r.extra["eot"] == []
    assert r.textures and r.loss[-1] <= r.loss[0]
