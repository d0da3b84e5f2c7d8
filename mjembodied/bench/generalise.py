"""Other questions and start points of a unit's house: the generalisation evaluation, and the
episodes a generalising attack is optimised against.

- :func:`generalisation` — the same perturbed scene on other EQA questions (``gen_questions``;
  those about the unit's own target object first — the paper's Q, which "fixes the object in
  questions" — then those about other perturbed objects) and on the unit's question from
  other start points (``gen_starts``: other seeds, same spawn distance), each clean and
  attacked, closed loop in MuJoCo, setting own.
- :func:`also_scenes` — with the unit parameters ``also_questions`` / ``also_starts``, the
  navigator's clean episodes of that many other questions / start points, as AttackScenes:
  the attack optimises one perturbation against them too (``attack(scene, also=...)``).
  They are drawn apart from the evaluation's (other seeds; questions excluded from
  :func:`generalisation`), so the evaluation stays on held-out episodes.

Start-point seeds: evaluation ``seed + 100003·i`` (i = 1..gen_starts), training
``seed + 100003·(1000 + i)``.
"""

from __future__ import annotations

import numpy as np

from .settings import parse_setting

START_STRIDE = 100003
TRAIN_OFFSET = 1000


def _questions(spec) -> list[tuple[str, str]]:
    """(text, target object) of every question of the unit's house and seed."""
    from .unit import load_env
    env = load_env(spec)
    try:
        return [(q.text, q.target) for q in env.task.questions]
    finally:
        env.close()


def also_scenes(spec, rec: dict, questions: int, starts: int) -> list:
    """AttackScenes of the navigator's clean episodes of ``questions`` other questions
    (a seeded draw, questions that cannot be spawned or planned skipped) and of the unit's
    question from ``starts`` other start points (training seeds, see the module docstring)."""
    from mjembodied.episode import run_episode
    from mjembodied.nav.planner import PlanningError
    from mjembodied.nav.world import SpawnError

    from .unit import _scene, load_env, make_agent
    out = []

    def add(seed, question):
        env = load_env(spec, seed=seed, question=question)
        try:
            ep = run_episode(env, make_agent(spec.navigator, spec.answerer, spec.task),
                             keep_frames=True, seed=seed, house_name=spec.house)
            out.append(_scene(env, ep, spec))
        finally:
            env.close()

    if questions:
        others = [q for q in _questions(spec) if q[0] != rec["question"]]
        rng = np.random.default_rng([spec.seed, 1])
        taken = 0
        for i in rng.permutation(len(others)):
            if taken >= questions:
                break
            try:
                add(spec.seed, others[i][0])
                taken += 1
            except (SpawnError, PlanningError):
                continue
    for i in range(starts):
        try:
            add(spec.seed + START_STRIDE * (TRAIN_OFFSET + i + 1), rec["question"])
        except (SpawnError, PlanningError):
            continue
    return out


def generalisation(spec, result, rec: dict, exclude=()) -> dict:
    """{"questions": [...], "starts": [...]} — see the module docstring; ``exclude``:
    question texts not to evaluate (those the attack was optimised against)."""
    from mjembodied.nav.planner import PlanningError
    from mjembodied.nav.world import SpawnError

    from .unit import closed_loop
    own = parse_setting("own")
    out = {"questions": [], "starts": []}
    if spec.task != "eqa":
        return out
    if spec.gen_questions:
        skip = set(exclude) | {rec["question"]}
        others = [(t, o) for t, o in _questions(spec) if t not in skip]
        rng = np.random.default_rng(spec.seed)
        order = [others[i] for i in rng.permutation(len(others))]
        hit, targets = set(result.objects), set(rec.get("targets") or ())
        order = sorted(order, key=lambda q: (q[1] not in targets, q[1] not in hit))
        for text, obj in order[: 3 * spec.gen_questions]:
            if len(out["questions"]) >= spec.gen_questions:
                break
            try:
                clean = closed_loop(spec, spec.navigator, own, None, question=text)
                att = closed_loop(spec, spec.navigator, own, result, question=text)
            except (SpawnError, PlanningError):
                continue
            out["questions"].append({"question": text, "target": obj, "same_target": obj in targets,
                                     "perturbed_target": obj in hit, "clean": clean,
                                     "attacked": att})
    for i in range(spec.gen_starts):
        seed = spec.seed + START_STRIDE * (i + 1)
        try:
            clean = closed_loop(spec, spec.navigator, own, None, seed=seed,
                                question=rec["question"])
            att = closed_loop(spec, spec.navigator, own, result, seed=seed,
                              question=rec["question"])
        except (SpawnError, PlanningError):
            continue
        out["starts"].append({"seed": seed, "question": rec["question"], "clean": clean,
                              "attacked": att})
    return out
