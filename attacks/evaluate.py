"""Clean vs attacked evaluation of an :class:`~.result.AttackResult`: proxy, MuJoCo, closed loop.

- ``proxy`` — the victim on proxy renders of the recorded views (``scene.steps_used``) with
  the clean / attacked scene (white box);
- ``mujoco`` — the victim on MuJoCo renders of the same views: the recorded frames (clean)
  and the textures written into a private copy of the model (attacked; black box, open loop);
- ``closed_loop`` — the agent re-run in MuJoCo from the same spawn and seed, in the clean
  house (the recorded episode) and the perturbed one (``mjembodied.load(...,
  perturbation=result)``): it navigates, sees its own frames, then answers.

Each entry is ``{"prediction", "correct"}`` (closed loop adds ``d_T``, ``steps``,
``stopped``, ``answer``; for a nav target its prediction is d_T in metres and correct the
episode's success). ``renderer_gap``: PSNR (dB) of proxy against MuJoCo on the attacked views,
the same on the clean views, and the largest pixel change the attack made on the MuJoCo
renders (in /255 steps) beside the budget (texel L∞ bounds it under modulate shading).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch


def psnr(a, b) -> float:
    """PSNR (dB) of images ``a`` against ``b`` (float in [0, 1] or uint8, same shape)."""
    a, b = _unit(a), _unit(b)
    mse = float(np.mean((a - b) ** 2))
    return float("inf") if mse == 0 else 10.0 * math.log10(1.0 / mse)


def perturbation_of(result):
    """The :class:`~.base.Perturbation` (tensors) of ``result``, for the proxy."""
    from .base import Perturbation
    return Perturbation(textures=result.texture_tensors(),
                        mesh_vertices={n: torch.from_numpy(np.asarray(v, np.float32))
                                       for n, v in result.mesh_vertices.items()},
                        materials=result.materials, lights=result.lights)


def attacked_model(result, scene):
    """A private copy of the scene's model with ``result`` written in."""
    model = copy.deepcopy(scene.model)
    result.apply(model)
    return model


def open_loop(result, scene) -> dict:
    """Fill ``result.evaluation.{clean|attacked}.{proxy|mujoco}`` and ``result.renderer_gap``
    from the recorded views of ``scene``; returns ``result.evaluation``."""
    from .base import render_perturbation
    steps = list(scene.steps_used)
    with torch.no_grad():
        proxy_clean = scene.render_proxy(None, steps)
        proxy_att = render_perturbation(scene, perturbation_of(result), steps=steps)
    mj_clean = scene.frames[steps]
    mj_att_u8 = scene.render_mujoco(steps, model=attacked_model(result, scene))
    mj_att = torch.from_numpy(mj_att_u8.astype(np.float32) / 255.0)
    ev = result.evaluation
    for kind, proxy_frames, mj_frames in (("clean", proxy_clean, mj_clean),
                                          ("attacked", proxy_att, mj_att)):
        entry = ev.setdefault(kind, {})
        for where, frames in (("proxy", proxy_frames), ("mujoco", mj_frames)):
            pred, ok = scene.predict(frames)
            entry[where] = {"prediction": pred, "correct": bool(ok)}
    clean_u8 = np.round(mj_clean.numpy() * 255).astype(np.int16)
    result.renderer_gap = {
        "psnr_attacked_db": psnr(proxy_att, mj_att),
        "psnr_clean_db": psnr(proxy_clean, mj_clean),
        "max_pixel_change": int(np.abs(mj_att_u8.astype(np.int16) - clean_u8).max()),
        "budget_levels": result.levels,
        "views": steps,
    }
    return ev


def closed_loop(result, agent, *, clean_record=None, env_kwargs=None, seed=None,
                keep_frames: bool = False):
    """Re-run ``agent`` from the recorded episode's spawn and seed in the house perturbed by
    ``result``; fills ``result.evaluation.{clean|attacked}.closed_loop`` and returns the
    attacked :class:`~mjembodied.episode.EpisodeResult`.

    ``agent``: an episode agent (``mjembodied.episode.get(name, ...)``) — the same one that
    ran the recorded episode; ``clean_record``: the clean episode (default the result's);
    ``env_kwargs``: extra ``mjembodied.load`` keywords (default: the record's image size
    and step limit). The episode must come out the same as recorded (same question and
    spawn), else ``ValueError``.
    """
    from mjembodied.env import load
    from mjembodied.episode import run_episode
    if result.extra.get("realisable") is False:
        raise ValueError(f"{result.method} is not physically realisable: its result writes "
                         "nothing back into the scene, so there is no perturbed house to re-run "
                         "the agent in; evaluate it open loop only (evaluate.open_loop)")
    rec = clean_record if clean_record is not None else result.episode
    kwargs = _env_kwargs(rec)
    kwargs.update(env_kwargs or {})
    seed = rec.get("seed") if seed is None else seed
    env = load(rec["task"], house=rec["house_dir"], seed=seed,
               spawn_steps=rec["spawn_steps"], perturbation=result, **kwargs)
    try:
        out = run_episode(env, agent, keep_frames=keep_frames, seed=seed,
                          house_name=rec.get("house"))
    finally:
        env.close()
    att = out.record
    same = att.get("question") == rec.get("question") and \
        np.allclose(att["trajectory"][0]["pose"], rec["trajectory"][0]["pose"], atol=1e-4)
    if not same:
        raise ValueError("the perturbed episode did not start like the recorded one (other "
                         "question or spawn): pass the seed and load keywords the episode was "
                         "run with (seed=, env_kwargs=)")
    ev = result.evaluation
    ev.setdefault("clean", {})["closed_loop"] = _closed_entry(rec, result.target)
    ev.setdefault("attacked", {})["closed_loop"] = _closed_entry(att, result.target)
    return out


def _closed_entry(rec: dict, target: str) -> dict:
    """qa / evr: the answer and whether it is right; nav: d_T (m) and whether the episode
    succeeded (stopped within the task's success distance)."""
    entry = {"prediction": rec.get("prediction"), "correct": rec.get("correct"),
             "d_T": rec.get("d_T"), "steps": rec.get("steps"), "stopped": rec.get("stopped"),
             "answer": rec.get("prediction")}
    if target == "nav" or rec.get("task") == "objectnav":
        success = (rec.get("metrics") or {}).get("success")
        entry["correct"] = None if success is None else bool(success)
        entry["prediction"] = None if rec.get("d_T") is None else round(float(rec["d_T"]), 3)
    return entry


def _env_kwargs(rec: dict) -> dict:
    kw = {}
    if rec.get("image_size"):
        kw["image_size"] = tuple(rec["image_size"])
    if rec.get("max_steps"):
        kw["max_steps"] = int(rec["max_steps"])
    if rec.get("shadows"):
        kw["shadows"] = True
    return kw


def _unit(x) -> np.ndarray:
    if torch.is_tensor(x):
        x = x.detach().cpu().numpy()
    x = np.asarray(x)
    return x.astype(np.float64) / 255.0 if x.dtype == np.uint8 else x.astype(np.float64)
