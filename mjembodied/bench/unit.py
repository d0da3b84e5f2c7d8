"""Run one work unit: ``run_unit(spec) -> row`` (a JSON-able dict), a pure function of the spec.

For a unit (see :class:`~mjembodied.bench.spec.UnitSpec`) it

1. runs the clean episode (``navigator`` + ``answerer`` from the spawn, MuJoCo, the attack's
   own render settings) and records its frames;
2. ``method == "clean"``: evaluates the clean scene — the agent on proxy renders (white box,
   closed loop), re-run in MuJoCo under every other black-box setting, the cross-model
   navigators; otherwise runs the attack on the episode (:mod:`mjembodied.attacks`) and
   evaluates the perturbed scene the same ways: white box = the agent closed loop on proxy
   renders of the perturbed scene (:class:`~.proxy_eyes.ProxyEyes`); black box = the
   result written back (JPEG where the setting says) and the agent re-run closed loop in
   MuJoCo under each setting; plus the attack's own open-loop evaluation (the recorded
   views, proxy and MuJoCo) and, when asked, other questions / start points on the same
   perturbed scene.

Row keys: ``key``, ``episode_key``, ``label``, ``spec``, ``status`` (``ok`` / ``skipped`` —
the episode cannot be spawned or planned — / ``error``), ``error``, ``episode`` (question,
answer, d_0, ...), ``runs`` {box: {navigator: entry}} with box ``white`` or a setting name,
``open_loop`` {clean|attacked: {proxy|mujoco: {prediction, correct}}}, ``attack`` (objects,
levels, max change, renderer gap, loss, realisable), ``generalisation`` {questions|starts:
[{question, seed, clean, attacked}]}, and ``timing`` (wall seconds; the only field that
differs between two runs of the same spec: wall and CPU seconds, per stage wall seconds). An entry: prediction, correct, d_0, d_T,
d_delta, d_min, steps, stopped, success (closed loop) — the episode's own metrics.

Models are loaded once per process (:func:`models`); nothing else is kept between units.
``run_unit(spec, keep=FOLDER)`` also stores the unit's artifacts there
(:func:`save_artifacts`: the attack folder and the attacked closed-loop episode, setting
own) — what :mod:`.videos` re-renders; the row is the same with or without.
"""

from __future__ import annotations

import copy
import functools
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

from .generalise import also_scenes, generalisation
from .settings import parse_setting
from .spec import CLEAN, UnitSpec, unit_key

ENTRY_KEYS = ("prediction", "correct", "d_0", "d_T", "d_delta", "d_min", "steps", "stopped",
              "success")


ROLLOUT_NOISE = 2.0  # /255: σ of the pixel noise of closed-loop rounds' extra rollouts
ATTACK_DIR = "attack"
ATTACKED_EPISODE = "attacked_episode.json"


def run_unit(spec, keep=None) -> dict:
    """The row of ``spec`` (a :class:`UnitSpec` or its JSON dict); never raises for a
    unit's own failure (status ``skipped`` / ``error`` with the message). ``keep``: a folder
    for the unit's artifacts (:func:`save_artifacts`; attack units with a closed loop in
    setting own only)."""
    spec = spec if isinstance(spec, UnitSpec) else UnitSpec.from_json(spec)
    t0, c0 = time.perf_counter(), time.process_time()
    row = {"key": unit_key(spec), "episode_key": spec.episode_key(), "label": spec.label(),
           "spec": spec.to_json(), "status": "ok", "error": None}
    stages: dict = {}
    try:
        row.update(_run(spec, stages, keep))
    except Exception as e:  # noqa: BLE001 - one unit's failure is a row, not the grid's end
        from mjembodied.nav.planner import PlanningError
        from mjembodied.nav.world import SpawnError
        row["status"] = "skipped" if isinstance(e, (SpawnError, PlanningError)) else "error"
        row["error"] = f"{type(e).__name__}: {e}"
        if row["status"] == "error":
            row["traceback"] = traceback.format_exc(limit=8)
    row["timing"] = {"wall_s": round(time.perf_counter() - t0, 3),
                     "cpu_s": round(time.process_time() - c0, 3),
                     "stages": {k: round(v, 3) for k, v in stages.items()}}
    return row


class _Stages:
    def __init__(self, stages: dict, name: str):
        self.stages, self.name = stages, name

    def __enter__(self):
        self.t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.stages[self.name] = self.stages.get(self.name, 0.0) + time.perf_counter() - self.t0


def _run(spec: UnitSpec, stages: dict, keep=None) -> dict:
    from mjembodied.episode import run_episode
    if spec.target == "nav" and spec.navigator == "oracle":
        raise ValueError("target nav attacks the navigator: give a trained navigator "
                         "(pacman, nav-gru, nav-react, vis-vgg), not oracle")
    with _Stages(stages, "episode"):
        env = load_env(spec)
        try:
            ep = run_episode(env, make_agent(spec.navigator, spec.answerer, spec.task),
                             keep_frames=True, seed=spec.seed, house_name=spec.house)
            with _Stages(stages, "scene"):
                scene = _scene(env, ep, spec)
        finally:
            env.close()
    rec = ep.record
    out = {"episode": _episode_info(rec), "runs": {}, "open_loop": {}}
    runs = out["runs"]
    own = entry(rec)
    if spec.method == CLEAN:
        result, pert = None, None
        with _Stages(stages, "open_loop"):
            out["open_loop"]["clean"] = _open_loop_clean(scene)
    else:
        from mjembodied import attacks
        params = {k: v for k, v in spec.to_json()["params"].items()}
        rounds = int(params.pop("rounds", 0))
        rollouts = int(params.pop("rollouts", 1))
        noise = float(params.pop("rollout_noise", ROLLOUT_NOISE)) / 255.0
        also_q, also_s = int(params.pop("also_questions", 0)), int(params.pop("also_starts", 0))
        attack = attacks.get(spec.method, eps=spec.eps / 255.0, seed=spec.attack_seed, **params)
        also = []
        if also_q or also_s:
            with _Stages(stages, "also_episodes"):
                also = also_scenes(spec, rec, also_q, also_s)
        with _Stages(stages, "attack"):
            if rounds:
                from mjembodied.attacks.rounds import closed_loop_rounds
                rollout = _rollouts(spec, scene, rollouts, noise)
                result = closed_loop_rounds(attack, scene, rollout, rounds, also=also)
            else:
                result = attack(scene, also=also)
        ev = result.evaluation
        out["open_loop"] = {k: ev.get(k, {}) for k in ("clean", "attacked")}
        realisable = getattr(type(attack), "realisable", True) is not False
        out["attack"] = _attack_info(result, realisable)
        if not realisable:  # nothing written back: no closed loop to run (pgd2d)
            return out
        from mjembodied.attacks.evaluate import perturbation_of
        pert = perturbation_of(result)
    kept = None  # the attacked closed-loop record of setting own, when keeping artifacts
    with _Stages(stages, "black_box"):
        for name in spec.settings:
            s = parse_setting(name)
            if result is None and not s.shadows and not s.msaa:
                runs.setdefault(name, {})[spec.navigator] = own  # clean, rendered as recorded
                continue
            p = None if result is None else (result if s.jpeg is None else result.compressed(s.jpeg))
            att = closed_loop_record(spec, spec.navigator, s, p, expect=rec)
            runs.setdefault(name, {})[spec.navigator] = entry(att)
            if keep is not None and result is not None and name == "own":
                kept = att
    if spec.white:
        with _Stages(stages, "white_box"):
            runs.setdefault("white", {})[spec.navigator] = white_box(spec, scene, pert, rec)
    if spec.cross:
        with _Stages(stages, "cross"):
            for nav in spec.cross:
                runs.setdefault("own", {})[nav] = closed_loop(spec, nav, parse_setting("own"),
                                                              result)
    if result is not None and (spec.gen_questions or spec.gen_starts):
        with _Stages(stages, "generalisation"):
            out["generalisation"] = generalisation(spec, result, rec,
                                                   exclude=[sc.question for sc in also])
    if kept is not None:
        with _Stages(stages, "artifacts"):
            save_artifacts(keep, result, kept)
    return out


# -- models and environments -------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def models(name: str):
    """A frozen model by name (``pacman``, ``qa``, ...) or ``KIND@PATH`` (a checkpoint of that
    kind), loaded once per process."""
    from mjembodied import agents
    kind, _, path = name.partition("@")
    return agents.load(kind, path=Path(path) if path else None)


def make_agent(navigator: str, answerer: str | None, task: str):
    """The episode agent: the oracle or a trained navigator, paired with ``answerer``."""
    from mjembodied.episode import ModelAgent, OracleAgent
    ans = models(answerer) if answerer else None
    name = navigator if not answerer else f"{navigator}+{answerer.partition('@')[0]}"
    if navigator == "oracle":
        agent = OracleAgent(answerer=ans)
        if ans is None and task != "objectnav":
            raise ValueError("the oracle answers with the truth without an answerer; give "
                             "answerer= (qa / evr) to benchmark a model")
    else:
        agent = ModelAgent(models(navigator), answerer=ans, name=navigator)
    agent.name = name
    return agent


def load_env(spec: UnitSpec, setting=None, perturbation=None, seed=None, question=None):
    """``mjembodied.load`` of the unit's episode (optionally another seed / question), under
    ``setting`` (shadows / MSAA), with ``perturbation`` written in."""
    import mjembodied
    kwargs = {"image_size": spec.image_size, "max_steps": spec.max_steps}
    if setting is not None:
        kwargs.update(setting.env_kwargs())
    q = spec.question if question is None else question
    if q is not None and spec.task == "eqa":
        kwargs["question"] = q
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mjembodied.load(spec.task, house=spec.house, seed=spec.seed if seed is None else seed,
                               spawn_steps=spec.spawn, perturbation=perturbation, **kwargs)


def _scene(env, ep, spec: UnitSpec):
    from mjembodied.attacks import AttackScene
    victim = models(spec.navigator) if spec.target == "nav" else models(spec.answerer)
    frames = ep.frames if ep.frames is not None and len(ep.frames) else None  # None: render
    return AttackScene.from_episode(env, ep.record, victim=victim, target=spec.target,
                                    frames=frames)


# -- evaluations -------------------------------------------------------------------------
def entry(record: dict) -> dict:
    """The metrics of one episode record (see the module docstring)."""
    m = record.get("metrics") or {}
    e = {k: record.get(k) for k in ENTRY_KEYS if k != "success"}
    e["success"] = m.get("success")
    for k in ("d_0", "d_T", "d_delta", "d_min"):
        if e[k] is not None:
            e[k] = round(float(e[k]), 5)
    if e["success"] is not None:
        e["success"] = bool(e["success"])
    return e


def _episode_info(rec: dict) -> dict:
    keys = ("task", "house", "seed", "spawn_steps", "agent", "question", "question_type",
            "answer", "targets", "target_category", "d_0", "steps")
    info = {k: rec.get(k) for k in keys}
    info["d_0"] = None if info["d_0"] is None else round(float(info["d_0"]), 5)
    return info


def closed_loop(spec: UnitSpec, navigator: str, setting, perturbation=None, *, seed=None,
                question=None, expect: dict | None = None) -> dict:
    """The :func:`entry` of :func:`closed_loop_record`."""
    return entry(closed_loop_record(spec, navigator, setting, perturbation, seed=seed,
                                    question=question, expect=expect))


def closed_loop_record(spec: UnitSpec, navigator: str, setting, perturbation=None, *,
                       seed=None, question=None, expect: dict | None = None) -> dict:
    """The episode record of ``navigator`` + the answerer re-run in MuJoCo (``setting``,
    ``perturbation``) from the unit's spawn (or ``seed`` / ``question``); ``expect``: a
    record the episode must start like (same question and first pose), else ValueError."""
    from mjembodied.episode import run_episode
    env = load_env(spec, setting, perturbation, seed=seed, question=question)
    try:
        out = run_episode(env, make_agent(navigator, spec.answerer, spec.task),
                          seed=spec.seed if seed is None else seed, house_name=spec.house)
    finally:
        env.close()
    if expect is not None:
        _check_same_start(out.record, expect)
    return out.record


def save_artifacts(folder, result, attacked_record: dict) -> Path:
    """Store ``folder/attack/`` (the attack folder of ``result``; its ``attack.json`` holds
    the clean episode record and the frame weights) and ``folder/attacked_episode.json``
    (the attacked closed-loop record), atomically: written into a temporary folder beside
    it, then renamed. A complete ``folder`` already there is kept (a unit is a pure function
    of its spec). Returns ``folder``."""
    import dataclasses
    import os
    import shutil
    import tempfile

    from mjembodied.io import _UMASK, write_json
    folder = Path(folder)
    if (folder / ATTACKED_EPISODE).is_file():
        return folder
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
    try:
        tmp.chmod(0o777 & ~_UMASK)  # mkdtemp makes 0700; give the usual folder mode
        dataclasses.replace(result).save(tmp / ATTACK_DIR)  # a copy: save sets .folder
        write_json(tmp / ATTACKED_EPISODE, attacked_record, indent=None)
        if folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()
        if not folder.exists():
            os.replace(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return folder


def white_box(spec: UnitSpec, scene, perturbation, expect: dict) -> dict:
    """The agent closed loop on proxy renders of the scene with ``perturbation`` (None:
    clean): MuJoCo moves the robot, the proxy draws what it sees."""
    rec = proxy_episode(spec, scene, perturbation)
    _check_same_start(rec, expect)
    return entry(rec)


def proxy_episode(spec: UnitSpec, scene, perturbation, *, as_scene: bool = False,
                  noise: float = 0.0, seed: int = 0):
    """The record of the unit's episode re-run with the agent on proxy renders of
    ``scene`` + ``perturbation`` (a Perturbation, an AttackResult or None) — or, with
    ``as_scene``, that episode as an AttackScene (what closed-loop rounds attack next);
    ``noise`` / ``seed``: pixel noise of the proxy's images (:class:`~.proxy_eyes.ProxyEyes`)."""
    from .proxy_eyes import run_on_proxy
    env = load_env(spec)
    try:
        out = run_on_proxy(env, make_agent(spec.navigator, spec.answerer, spec.task), scene,
                           perturbation, seed=spec.seed, house_name=spec.house, noise=noise,
                           noise_seed=seed)
        return _scene(env, out, spec) if as_scene else out.record
    finally:
        env.close()


def _rollouts(spec: UnitSpec, scene, n: int, noise: float):
    """Closed-loop rounds' rollout: ``n`` white-box re-runs of the unit's episode in the
    perturbed scene, the first on the proxy's images as they are, the others with pixel
    noise σ ``noise`` (seeds 1..n-1)."""
    if n < 1:
        raise ValueError(f"rollouts must be >= 1, got {n}")

    def rollout(result):
        return [proxy_episode(spec, scene, result, as_scene=True, noise=noise if i else 0.0,
                              seed=i) for i in range(n)]
    return rollout


def _check_same_start(rec: dict, expect: dict) -> None:
    same = rec.get("question") == expect.get("question") and np.allclose(
        rec["trajectory"][0]["pose"], expect["trajectory"][0]["pose"], atol=1e-4)
    if not same:
        raise ValueError("a re-run episode did not start like the unit's episode (other "
                         "question or spawn); the environment is not deterministic in its seed")


def _open_loop_clean(scene) -> dict:
    import torch
    with torch.no_grad():
        proxy = scene.render_proxy(None, scene.steps_used)
    out = {}
    for where, frames in (("proxy", proxy), ("mujoco", scene.frames[scene.steps_used])):
        pred, ok = scene.predict(frames)
        out[where] = {"prediction": pred, "correct": bool(ok)}
    return out


def _attack_info(result, realisable: bool) -> dict:
    loss = [float(v) for v in (result.loss or [])]
    return {"objects": list(result.objects), "levels": result.levels,
            "max_change": result.max_change() if result.textures else 0,
            "textures": len(result.changed_textures()) if result.textures else 0,
            "meshes": len(result.mesh_vertices), "materials": len(result.materials),
            "lights": len(result.lights), "realisable": realisable,
            "loss_first": loss[0] if loss else None, "loss_last": loss[-1] if loss else None,
            "iterations": len(loss), "renderer_gap": copy.deepcopy(result.renderer_gap),
            "frame_weights": result.frame_weights, "steps_used": list(result.steps_used or []),
            "rounds": copy.deepcopy(result.extra.get("rounds")),
            "also": [{k: a.get(k) for k in ("question", "seed", "steps")}
                     for a in result.extra.get("also") or []]}
