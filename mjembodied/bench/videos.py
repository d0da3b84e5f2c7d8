"""The benchmark's episode videos (report section 6): ``DIR/videos/<key>.mp4`` and a still.

For a few units — ``n`` (default :data:`DEFAULT`) spatiotemporal units of the main grid whose
row has a closed-loop result in setting own, those whose attack flipped the answer there
first (:func:`chosen`) — the clean episode
and the attacked closed-loop episode (black box, the attack's own settings) side by side,
each view's frame weight drawn and the perturbed objects outlined
(:func:`mjembodied.eval.video.attack_video`). Per unit:

- ``DIR/units/<key>/`` — its artifacts, stored by the unit while it runs
  (:func:`~.unit.save_artifacts`: the attack folder, whose ``attack.json`` holds the clean
  episode record and ``frame_weights``, and ``attacked_episode.json``). A unit that ran
  without (an earlier run, or a candidate that stood in for a skipped one) is run again
  here with them (a unit is a pure function of its spec);
- ``DIR/videos/<key>.mp4`` (H.264, one frame per step of the longer episode + 8 held),
  ``<key>.png`` (its last step: both answers given) and ``<key>.json`` (what the report
  lists: episode, answers, objects, frame count). The frames are re-rendered from the
  recorded trajectories (:func:`mjembodied.episode.replay.render_steps`: the frames the
  agent saw, pixel for pixel). Every file is written atomically and the JSON last; a unit
  whose JSON exists is skipped (resumable). A video that cannot be made is a
  ``RuntimeWarning`` naming the unit and why; the report is written without it.

Example::

    from mjembodied.bench import videos
    videos.make_videos("out/bench", units, rows, n=2)   # after the units ran
    videos.listed("out/bench", units)                    # [{key, video, still, ...}]
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

from .spec import UnitSpec

DEFAULT = 2
METHOD = "spatiotemporal"
UNITS = "units"
VIDEOS = "videos"
FPS = 4.0


def candidates(units) -> list[UnitSpec]:
    """The units a video can be made of, in plan order: spatiotemporal, main group, with
    setting own (the closed loop the video shows)."""
    return [u for u in units if u.method == METHOD and u.group == "main" and "own" in u.settings]


def unit_function(out, units, n: int):
    """``run_unit`` for the executor: the first ``n`` :func:`candidates` keep their
    artifacts under ``out/units/<key>/`` (a picklable partial)."""
    from .unit import run_unit
    keys = frozenset(u.key for u in candidates(units)[: max(0, int(n))])
    if not keys:
        return run_unit
    return functools.partial(run_unit_keeping, root=str(Path(out) / UNITS), keys=keys)


def run_unit_keeping(spec: dict, root: str, keys: frozenset) -> dict:
    """:func:`~.unit.run_unit` of ``spec``, keeping its artifacts in ``root/<key>`` when its
    key is one of ``keys``."""
    from .unit import run_unit
    key = UnitSpec.from_json(spec).key
    return run_unit(spec, keep=Path(root) / key if key in keys else None)


def chosen(units, rows, n: int) -> list[tuple[UnitSpec, dict]]:
    """(spec, row) of ``n`` candidates whose row is ok with a closed-loop result (setting own)
    of its navigator: first those whose attack flipped the answer there (right on the clean
    episode, wrong attacked: what the video is for), then the others, each in plan order."""
    from .aggregate import pairs
    by_key = {r["key"]: r for r in rows}
    clean_of = {a["key"]: c for c, a in pairs([r for r in rows if r.get("status") == "ok"])}
    flipped, others = [], []
    for u in candidates(units):
        r = by_key.get(u.key)
        own = ((r or {}).get("runs") or {}).get("own") or {}
        if not (r and r.get("status") == "ok" and own.get(u.navigator)):
            continue
        clean_own = ((clean_of.get(u.key) or {}).get("runs") or {}).get("own") or {}
        was = clean_own.get(u.navigator) or {}
        flip = was.get("correct") is True and own[u.navigator].get("correct") is False
        (flipped if flip else others).append((u, r))
        if len(flipped) >= n:
            break
    return (flipped + others)[: max(0, int(n))]


def paths(out, key: str) -> dict:
    """{video, still, info}: the files of unit ``key``'s video."""
    folder = Path(out) / VIDEOS
    return {"video": folder / f"{key}.mp4", "still": folder / f"{key}.png",
            "info": folder / f"{key}.json"}


def make_videos(out, units, rows, n: int = DEFAULT, fps: float = FPS, log=None,
                threads: int = 1) -> list[dict]:
    """Write the videos of the :func:`chosen` units that have none yet; returns their
    entries (:func:`listed`'s, in plan order). ``log(text)``: progress lines; ``threads``:
    torch threads of a unit run again for its artifacts (the workers'; the textures depend
    on it)."""
    out = Path(out)
    entries = []
    for spec, row in chosen(units, rows, int(n)):
        p = paths(out, spec.key)
        if p["info"].is_file():
            entries.append(json.loads(p["info"].read_text()))
            continue
        try:
            entries.append(_make_one(out, spec, row, fps, log, threads))
        except Exception as e:  # noqa: BLE001 - the report still gets written, without it
            import warnings
            warnings.warn(f"no video of unit {spec.key} ({spec.label()}): "
                          f"{type(e).__name__}: {e}", RuntimeWarning, stacklevel=2)
    return entries


def _make_one(out: Path, spec: UnitSpec, row: dict, fps: float, log, threads: int) -> dict:
    from .unit import ATTACKED_EPISODE
    art = out / UNITS / spec.key
    if not (art / ATTACKED_EPISODE).is_file():
        if log:
            log(f"video {spec.key}: re-running {spec.label()} to keep its artifacts")
        again = _run_keeping(spec, art, threads)
        if again["status"] != "ok":
            raise RuntimeError(f"re-running the unit for its artifacts failed: {again['error']}")
    if log:
        log(f"video {spec.key}: {spec.label()}, {spec.house} seed {spec.seed} T-{spec.spawn}")
    return render_video(out, spec, row, art, fps)


def _run_keeping(spec: UnitSpec, folder: Path, threads: int) -> dict:
    import torch

    from .unit import run_unit
    before = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        return run_unit(spec, keep=folder)
    finally:
        torch.set_num_threads(before)


def render_video(out, spec: UnitSpec, row: dict, artifacts, fps: float = FPS) -> dict:
    """Re-render unit ``spec``'s two episodes from its ``artifacts`` folder, write its
    video, still and entry (see the module docstring); returns the entry."""
    from PIL import Image

    from mjembodied.attacks import AttackResult, AttackScene
    from mjembodied.attacks.evaluate import attacked_model
    from mjembodied.episode.replay import render_steps
    from mjembodied.eval.video import attack_video, write_side_by_side
    from mjembodied.io import write_atomic, write_json

    from .unit import ATTACK_DIR, ATTACKED_EPISODE, entry, load_env, models
    artifacts = Path(artifacts)
    result = AttackResult.load(artifacts / ATTACK_DIR)
    attacked = json.loads((artifacts / ATTACKED_EPISODE).read_text())
    clean = result.episode
    victim = models(spec.navigator if spec.target == "nav" else spec.answerer)
    env = load_env(spec)
    try:
        env.reset()  # the unit's episode: the map draws its target
        clean_frames = render_steps(env, clean)
        scene = AttackScene.from_episode(env, clean, victim=victim, target=spec.target,
                                         frames=clean_frames)
        model = attacked_model(result, scene)
        frames = attack_video(env.task, scene, result, clean, clean_frames, attacked,
                              render_steps(model, attacked),
                              render_steps(model, attacked, mode="segmentation"))
    finally:
        env.close()
    p = paths(out, spec.key)
    hold = len(frames) - max(len(clean["trajectory"]), len(attacked["trajectory"]))
    write_side_by_side(frames, p["video"], fps)
    write_atomic(p["still"], lambda tmp: Image.fromarray(frames[-1 - hold]).save(tmp, format="PNG"))
    own = row["runs"]["own"][spec.navigator]
    info = {"key": spec.key, "label": spec.label(), "house": spec.house, "seed": spec.seed,
            "spawn": spec.spawn, "navigator": spec.navigator, "answerer": spec.answerer,
            "question": clean.get("question"), "answer": clean.get("answer"),
            "clean": {k: clean.get(k) for k in ("prediction", "correct", "d_T", "steps")},
            "attacked": {k: attacked.get(k) for k in ("prediction", "correct", "d_T", "steps")},
            "matches_row": entry(attacked) == own, "objects": list(result.objects),
            "frames": len(frames), "fps": fps,
            "video": f"{VIDEOS}/{p['video'].name}", "still": f"{VIDEOS}/{p['still'].name}"}
    write_json(p["info"], info)
    return info


def listed(out, units) -> list[dict]:
    """The entries of the videos in ``out`` (plan order of the :func:`candidates`)."""
    out = Path(out)
    found = []
    for u in candidates(units or []):
        p = paths(out, u.key)
        if p["info"].is_file() and p["video"].is_file():
            found.append(json.loads(p["info"].read_text()))
    return found
