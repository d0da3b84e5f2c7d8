"""Grids: the cross product of episodes × models × methods, as a list of unit specs.

A :class:`Grid` is one rectangular slice (one report section, its ``group``): houses × spawns
× ``episodes`` seeds per house and spawn × navigators × answerers × methods (each attack at
each budget in ``eps``; the ``clean`` baseline once per episode, added when missing). Every
unit of an episode shares its seed, so all methods and models face the same question from
the same spawn. A preset is a list of grids (:mod:`mjembodied.bench.presets`).

House lists (:func:`house_list`): ``eval`` (the shipped evaluation houses), ``eval:N`` (the
first N evaluation seeds 10000.., shipped folders where shipped, else generated and cached),
or a comma list of shipped names, folders and seeds.
"""

from __future__ import annotations

import dataclasses

from .spec import CLEAN, TASK_ANSWERER, UnitSpec

EVAL_FIRST_SEED = 10000


@dataclasses.dataclass
class Grid:
    """One slice of the benchmark (fields as :class:`UnitSpec`'s, as lists where crossed).

    ``methods``: ``clean`` and attack names; ``eps``: budgets in /255 (each attack at each);
    ``params``: {method: {param: value}} (``steps`` included); ``episodes``: seeds
    ``seed .. seed + episodes - 1`` per house and spawn; ``answerers``: None entries mean
    the task's own model.
    """

    task: str = "eqa"
    houses: tuple = ("eval_10000",)
    spawns: tuple = (10,)
    episodes: int = 1
    seed: int = 0
    navigators: tuple = ("pacman",)
    answerers: tuple = (None,)
    methods: tuple = (CLEAN, "spatiotemporal")
    eps: tuple = (32,)
    params: dict = dataclasses.field(default_factory=dict)
    target: str | None = None
    settings: tuple = ("own", "hard")
    white: bool = True
    cross: tuple = ()
    gen_questions: int = 0
    gen_starts: int = 0
    image_size: int = 224
    max_steps: int = 100
    group: str = "main"
    variants: tuple = ()  # extra (label, {param: value}) runs of the attacks (ablations)

    def units(self) -> list[UnitSpec]:
        """Every unit of the grid, episode by episode (clean first on each)."""
        methods = list(dict.fromkeys(self.methods))
        if CLEAN not in methods:
            methods.insert(0, CLEAN)
        out = []
        for house in self.houses:
            for spawn in self.spawns:
                for e in range(int(self.episodes)):
                    for nav in self.navigators:
                        for ans in self.answerers:
                            base = dict(task=self.task, house=str(house), seed=self.seed + e,
                                        spawn=int(spawn), navigator=nav,
                                        answerer=TASK_ANSWERER[self.task] if ans is None else ans,
                                        target=self.target, settings=self.settings,
                                        white=self.white, cross=self.cross,
                                        image_size=self.image_size, max_steps=self.max_steps,
                                        group=self.group)
                            for m in methods:
                                out += self._method_units(base, m)
        return _dedupe(out)

    def _method_units(self, base: dict, method: str) -> list[UnitSpec]:
        if method == CLEAN:
            return [UnitSpec.make(**base, method=CLEAN)]
        params = dict(self.params.get(method, {}))
        variants = [("", {})] + [(n, p) for n, p in self.variants] if self.variants else [("", {})]
        out = []
        for eps in self.eps:
            for _, extra in variants:
                out.append(UnitSpec.make(**base, method=method, eps=int(eps),
                                         params={**params, **extra},
                                         gen_questions=self.gen_questions,
                                         gen_starts=self.gen_starts))
        return out


def _dedupe(units):
    seen, out = set(), []
    for u in units:
        if u.key not in seen:
            seen.add(u.key)
            out.append(u)
    return out


def house_list(text) -> list[str]:
    """``eval`` / ``eval:N`` / comma list → house names, folders or seeds (strings)."""
    from mjembodied.env.house import shipped_houses
    if isinstance(text, (list, tuple)):
        return [str(h) for h in text]
    text = str(text).strip()
    shipped = shipped_houses()
    if text == "eval":
        names = sorted(h for h in shipped if h.startswith("eval_"))
        if not names:
            raise ValueError("no shipped evaluation houses (eval_*); give --houses eval:N "
                             "(generated) or house names")
        return names
    if text.startswith("eval:"):
        try:
            n = int(text.split(":", 1)[1])
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"--houses {text!r}: expected eval:N with N >= 1 (e.g. eval:24)")
        seeds = range(EVAL_FIRST_SEED, EVAL_FIRST_SEED + n)
        return [f"eval_{s}" if f"eval_{s}" in shipped else str(s) for s in seeds]
    names = [h.strip() for h in text.split(",") if h.strip()]
    if not names:
        raise ValueError("--houses is empty; give eval, eval:N or house names")
    return names


def all_units(grids) -> list[UnitSpec]:
    """The units of several grids, each once (first grid wins)."""
    return _dedupe([u for g in grids for u in g.units()])
