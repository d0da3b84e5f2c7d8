"""Benchmark presets: named lists of grids (:class:`~mjembodied.bench.grid.Grid`).

- ``quick`` — the smoke run that finishes within 10 minutes on a shared 2-core machine (2
  workers): EQA on ``eval_10000``, spawns T₋7 (paper-matched) and T₋10, 3 episodes each,
  PACMAN + QA (NAV-GRU as the cross-model navigator), clean / gaussian / pgd /
  spatiotemporal at 32/255 with shortened optimisations (pgd 20, spatiotemporal 40
  iterations with 4 EOT samples an iteration), white box + black box own and hard, and the
  2 episode videos: 24 units. Estimated (``--estimate --costs``, the CPU seconds of a
  measured slice: one T₋7 and one T₋10 episode of every method, 8 units, run 2026-12 on
  the shared machine at load average 4-9): 6m03s CPU = 3m01s wall with 2 workers on an
  idle 2-core machine, plus about half a minute for worker start, the 2 videos (4.5 CPU s
  each, measured) and the report.
  With 5 episodes (40 units, before) the estimate was 5m02s idle, and a run measured
  14 min 40 s under heavy load (the load left it about a third of the machine); at such a
  load 3 episodes come to about 10 minutes. ``--episodes 5`` gives the 40-unit run back.
- ``ci`` — the slice of ``quick`` that CI runs: one T₋7 episode, clean / gaussian / pgd
  (5 iterations), no cross-model.
- ``paper`` — the full grid of issue 22 on 24 evaluation houses (``eval:24``), 2 episodes
  per house and spawn, spawns T₋7 / 15 / 29 (paper-matched) and T₋10 / 30 / 50: Table 1
  (four navigators × clean, gaussian, meshadv, zeng, spatiotemporal at 32/255, spatiotemporal
  at 8/255, each with the other three navigators as cross-model; spatiotemporal with the
  README headline's closed-loop recipe, ``CLOSED_LOOP``), EVR, the navigation attack,
  generalisation (Q / T), ablations on 12 of the houses at T₋15 (K and M on the oracle's path
  at 8/255; ε; texture vs shape; PNG vs JPEG; transfer_eot; PACMAN at 32/255 otherwise) and
  the answerers compared (qa / qa-gt / qa-at on the oracle's path, ``adversarial``).
  A second generalisation grid runs the generalising attack (``also_starts=4``: the
  perturbation also optimised against the question's episodes from 4 other start points).
  8400 units (8160 before the ``adversarial`` group and the generalising attack). Its run
  time, measured on a uniform random 96 of them (``--sample 96``, then ``--estimate
  --sample 96``; 2026-12-22, before K and M moved to the oracle's path and Table 1 to
  ``CLOSED_LOOP``): 66.7 CPU hours [95 % 60.3, 73.1]; with both, ``--estimate`` prices it
  from the rows run so far (its current figure: docs/scaling.md).

``preset(name, **overrides)`` returns the grids, with overrides (houses, spawns, episodes,
navigators, methods, eps, settings, ...) applied to the main grid(s).
"""

from __future__ import annotations

import dataclasses

from .grid import Grid, house_list

PAPER_SPAWNS = (7, 15, 29)       # d_0 of the paper's T-10 / 30 / 50 on our lattice
LATTICE_SPAWNS = (10, 30, 50)    # the project's own T-N
NAVIGATORS = ("pacman", "nav-gru", "nav-react", "vis-vgg")

# the recipe of the README's headline (closed loop): re-attack while the navigator, re-run on
# proxy renders of the perturbed house, still answers right (2 rounds), with transfer EOT
CLOSED_LOOP = {"spatiotemporal": {"rounds": 2, "transfer_eot": True}}
QUICK_PARAMS = {"pgd": {"steps": 20},
                "spatiotemporal": {"steps": 40, "eot_batch": 4}}


def _quick() -> list[Grid]:
    return [Grid(task="eqa", houses=("eval_10000",), spawns=(7, 10), episodes=3,
                 navigators=("pacman",), methods=("clean", "gaussian", "pgd", "spatiotemporal"),
                 eps=(32,), params=QUICK_PARAMS, settings=("own", "hard"),
                 cross=("nav-gru",), group="main")]


def _ci() -> list[Grid]:
    return [Grid(task="eqa", houses=("eval_10000",), spawns=(7,), episodes=1,
                 navigators=("pacman",), methods=("clean", "gaussian", "pgd"), eps=(32,),
                 params={"pgd": {"steps": 5}}, settings=("own", "hard"), group="main")]


def _paper() -> list[Grid]:
    houses = tuple(house_list("eval:24"))
    spawns = PAPER_SPAWNS + LATTICE_SPAWNS
    main = dict(houses=houses, episodes=2, settings=("own", "shadows_msaa", "hard"))
    table1 = dict(main, task="eqa", spawns=spawns, navigators=NAVIGATORS, cross=NAVIGATORS,
                  params=CLOSED_LOOP, group="main")
    grids = [
        Grid(methods=("clean", "gaussian", "meshadv", "zeng", "spatiotemporal"), eps=(32,),
             **table1),
        Grid(methods=("spatiotemporal",), eps=(8,), **table1),
        Grid(task="evr", spawns=(6,), navigators=("oracle",), answerers=("evr",),
             methods=("clean", "gaussian", "meshadv", "zeng", "spatiotemporal"), eps=(32,),
             group="main", **main),
        Grid(task="eqa", target="nav", spawns=PAPER_SPAWNS, navigators=("pacman",),
             methods=("clean", "spatiotemporal"), eps=(32,), group="main", **main),
    ]
    abl = dict(houses=houses[:12], episodes=2, navigators=("pacman",), settings=("own",))
    gen = dict(task="eqa", spawns=(15,), methods=("spatiotemporal",), eps=(32,),
               gen_questions=3, gen_starts=3, group="generalisation", **abl)
    grids += [
        Grid(**gen),
        # the generalising attack: the same perturbation also optimised against the
        # question's clean episodes from 4 other (training) start points
        Grid(params={"spatiotemporal": {"also_starts": 4}}, **gen),
        Grid(task="eqa", spawns=(15,), methods=("spatiotemporal",), eps=(4, 8, 16, 32),
             group="eps", **abl),
        # K and M on the oracle's path at 8/255: PACMAN answers a third right at T-15 and
        # 32/255 leaves only its unflippable answers, so every K and M would tie there
        Grid(task="eqa", spawns=(15,), methods=("spatiotemporal",), eps=(8,), group="k",
             variants=tuple((f"k={k}", {"k": k}) for k in (1, 2, 4, 5)),
             **dict(abl, navigators=("oracle",))),
        Grid(task="eqa", spawns=(15,), methods=("spatiotemporal",), eps=(8,), group="m",
             variants=tuple((f"m={m}", {"m": m}) for m in (1, 2, 3, 4, 5, 6)),
             **dict(abl, navigators=("oracle",))),
        Grid(task="eqa", spawns=(15,), methods=("pgd", "shape", "meshadv"), eps=(32,),
             params={"meshadv": {"vertices": True}}, group="texture_vs_shape", **abl),
        Grid(task="eqa", spawns=(15,), methods=("spatiotemporal",), eps=(32,),
             variants=(("transfer_eot", {"transfer_eot": True}),), group="transfer_eot",
             **dict(abl, settings=("own", "shadows_msaa", "hard"))),
        Grid(task="eqa", spawns=(15,), methods=("spatiotemporal",), eps=(32,), group="jpeg",
             **dict(abl, settings=("own", "jpeg95", "jpeg75", "jpeg50", "jpeg25"))),
        # the report's item 4: vanilla vs GT vs AT answerers, each attacked white box, on the
        # oracle's path (the paper's AT experiment navigates with the oracle)
        Grid(task="eqa", spawns=(15,), answerers=("qa", "qa-gt", "qa-at"),
             methods=("clean", "gaussian", "spatiotemporal"), eps=(32,), group="adversarial",
             **dict(abl, navigators=("oracle",))),
    ]
    return grids


PRESETS = {"quick": _quick, "ci": _ci, "paper": _paper}
WORKERS = {"quick": 2, "ci": 1, "paper": 2}  # default --workers: the 2-core machines


def preset(name: str, **overrides) -> list[Grid]:
    """The grids of preset ``name`` with ``overrides`` (Grid fields, None = keep) applied to
    its ``main`` grids of the first grid's task and target (the Table-1 grids; EVR and the
    navigation attack keep theirs); unknown names → ValueError."""
    from mjembodied.errors import did_you_mean
    if name not in PRESETS:
        hint = did_you_mean(name, list(PRESETS))
        raise ValueError(f"unknown preset {name!r}{'; ' + hint if hint else ''} "
                         f"(presets: {', '.join(PRESETS)})")
    grids = PRESETS[name]()
    over = {k: v for k, v in overrides.items() if v is not None}
    if not over:
        return grids
    fields = {f.name for f in dataclasses.fields(Grid)}
    bad = set(over) - fields
    if bad:
        raise ValueError(f"unknown grid option(s) {sorted(bad)}")
    first = (grids[0].task, grids[0].target)
    return [dataclasses.replace(g, **over) if g.group == "main" and (g.task, g.target) == first
            else g for g in grids]
