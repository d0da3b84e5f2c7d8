"""The benchmark's work unit: one episode × one attack configuration, as a frozen spec.

A :class:`UnitSpec` names everything a unit's result depends on — the episode (task, house,
seed, spawn, navigator, answerer, question, image size, step limit), the attack (method,
budget, parameters, seed, target) and what is evaluated (black-box settings, cross-model
navigators, generalisation episodes) — so that :func:`mjembodied.bench.unit.run_unit` is a
pure function of it and a unit can run anywhere (a process pool here, Ray later). Its
:func:`unit_key` is a stable hash of the canonical JSON of the spec: the key under which
``results.jsonl`` stores the unit's row.

Fields (JSON-able; tuples stand for lists):

- ``task``: ``eqa``, ``evr`` or ``objectnav``; ``house``: a shipped house name, a house
  folder or a seed; ``seed``: the environment seed of the episode (question and spawn);
  ``spawn``: N of the T₋N spawn; ``navigator``: ``oracle`` or a trained navigator (the one
  whose episode is attacked and evaluated); ``answerer``: ``qa`` / ``evr`` /
  ``qa-question-only``, ``NAME@PATH`` (that kind of model loaded from a checkpoint file, e.g.
  an adversarially trained QA model) or None (ObjectNav);
- ``method``: ``clean`` (no attack: the baselines) or a registered attack; ``eps``: texel
  budget in /255 levels (0 for clean); ``params``: the attack's own parameters (sorted
  ``(key, value)`` pairs, e.g. ``(("k", 1), ("steps", 20))``; ``rounds``: closed-loop
  rounds, :mod:`mjembodied.attacks.rounds` — re-attack with the agent's white-box rollout
  while it still answers right; ``rollouts`` a round, the extra ones with pixel noise σ
  ``rollout_noise`` /255, default 2; ``also_questions`` / ``also_starts``: optimise against
  other questions / start points too, :mod:`mjembodied.bench.generalise`); ``attack_seed``;
  ``target``:
  ``qa`` / ``nav`` / ``evr`` (None: the task's);
- ``settings``: black-box settings the agent is re-run under closed loop in MuJoCo (see
  :mod:`mjembodied.bench.settings`; ``own`` = the attack's own, ``hard`` = shadows + 4×
  MSAA + JPEG q75); ``white``: also run the agent closed loop on proxy renders (white box);
  ``cross``: other navigators re-run (setting ``own``) in the same perturbed house — the
  cross-model matrix;
- ``question``: EQA question override (text); ``gen_questions`` / ``gen_starts``: how many
  other questions / other start points to evaluate on the same perturbed scene
  (generalisation);
- ``image_size``, ``max_steps``; ``group``: a free tag naming the report section the unit
  belongs to (``main``, ``eps``, ``k``, ...; part of the key, so one episode can appear in
  several sections without clashing).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json

TASKS = ("eqa", "evr", "objectnav")
TARGETS = ("qa", "nav", "evr")
TASK_TARGET = {"eqa": "qa", "evr": "evr", "objectnav": "nav"}
TASK_ANSWERER = {"eqa": "qa", "evr": "evr", "objectnav": None}
CLEAN = "clean"
KEY_LENGTH = 16
SEED_MAX = 2 ** 32 - 1


@dataclasses.dataclass(frozen=True)
class UnitSpec:
    """One work unit (see the module docstring). Build with :meth:`make` (normalises)."""

    task: str = "eqa"
    house: str = "eval_10000"
    seed: int = 0
    spawn: int = 10
    navigator: str = "pacman"
    answerer: str | None = "qa"
    method: str = CLEAN
    eps: int = 0
    params: tuple = ()
    attack_seed: int = 0
    target: str | None = None
    settings: tuple = ("own", "hard")
    white: bool = True
    cross: tuple = ()
    question: str | None = None
    gen_questions: int = 0
    gen_starts: int = 0
    image_size: int = 224
    max_steps: int = 100
    group: str = "main"

    @classmethod
    def make(cls, **fields) -> "UnitSpec":
        """A normalised spec: ``params`` as sorted pairs (a dict is accepted), settings in
        canonical names, ``target`` filled from the task, ``eps`` 0 and no params for
        ``clean``, the main navigator left out of ``cross``. Unknown fields → ValueError."""
        from .settings import canonical_setting
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(fields) - names
        if unknown:
            raise ValueError(f"unknown unit field(s) {sorted(unknown)}; fields: {sorted(names)}")
        f = {**{k: v.default for k, v in cls.__dataclass_fields__.items()}, **fields}
        if f["task"] not in TASKS:
            raise ValueError(f"unknown task {f['task']!r}; tasks: {', '.join(TASKS)}")
        f["target"] = f["target"] or TASK_TARGET[f["task"]]
        if f["target"] not in TARGETS:
            raise ValueError(f"target must be one of {TARGETS}, got {f['target']!r}")
        params = f["params"]
        params = dict(params) if not isinstance(params, dict) else params
        if f["method"] == CLEAN:
            f["eps"], params, f["attack_seed"] = 0, {}, 0
            f["gen_questions"], f["gen_starts"] = 0, 0
        f["params"] = tuple(sorted((str(k), _freeze(v)) for k, v in params.items()))
        f["settings"] = tuple(dict.fromkeys(canonical_setting(s) for s in f["settings"]))
        f["cross"] = tuple(n for n in dict.fromkeys(f["cross"]) if n != f["navigator"])
        for key in ("seed", "spawn", "eps", "attack_seed", "gen_questions", "gen_starts",
                    "image_size", "max_steps"):
            f[key] = int(f[key])
        f["house"] = str(f["house"])
        f["white"] = bool(f["white"])
        if f["eps"] < 0 or f["eps"] > 255:
            raise ValueError(f"eps is in /255 levels (0..255), got {f['eps']}")
        for key in ("seed", "attack_seed"):  # what numpy and the environments accept
            if not 0 <= f[key] <= SEED_MAX:
                raise ValueError(f"{key} must be an integer in [0, 2**32 - 1], got {f[key]}")
        return cls(**f)

    def to_json(self) -> dict:
        """The spec as a JSON-able dict (``params`` as a dict)."""
        d = {name: getattr(self, name) for name in _FIELDS}
        d["params"] = {k: _thaw(v) for k, v in self.params}
        for key in ("settings", "cross"):
            d[key] = list(d[key])
        return d

    @classmethod
    def from_json(cls, d: dict) -> "UnitSpec":
        return cls.make(**d)

    @functools.cached_property
    def key(self) -> str:
        """:func:`unit_key` of the spec (computed once)."""
        return unit_key(self)

    def episode_key(self) -> str:
        """What identifies the clean episode (the same for every method on it): task, house,
        seed, spawn, navigator, answerer, question, image size, step limit."""
        e = {k: getattr(self, k) for k in ("task", "house", "seed", "spawn", "navigator",
                                           "answerer", "question", "image_size", "max_steps")}
        return _digest(e)

    def label(self) -> str:
        """The method's row label: ``clean``, ``pgd@16``, ``spatiotemporal@32 k=1``."""
        if self.method == CLEAN:
            return CLEAN
        shown = [f"{k}={_short(v)}" for k, v in self.params if k != "steps"]
        return f"{self.method}@{self.eps}" + (" " + " ".join(shown) if shown else "")


_FIELDS = tuple(f.name for f in dataclasses.fields(UnitSpec))


def unit_key(spec: UnitSpec) -> str:
    """Stable hash (16 hex digits) of the canonical JSON of ``spec``."""
    return _digest(spec.to_json())


def _digest(obj) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_LENGTH]


def _freeze(v):
    if isinstance(v, dict):
        return tuple(sorted((str(k), _freeze(x)) for k, x in v.items()))
    if isinstance(v, list):
        return ("__list__",) + tuple(_freeze(x) for x in v)
    return v


def _thaw(v):
    if isinstance(v, tuple) and v and v[0] == "__list__":
        return [_thaw(x) for x in v[1:]]
    if isinstance(v, tuple):
        return {k: _thaw(x) for k, x in v}
    return v


def _short(v) -> str:
    v = _thaw(v)
    return json.dumps(v) if not isinstance(v, str) else v
