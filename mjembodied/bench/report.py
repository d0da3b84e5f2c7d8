"""``report.md`` with PNG figures beside it, rendered from the aggregate (``results.json``).

Sections: the paper's claims, each measured here (:mod:`.claims`); 1. the Table-1 analog (d_T, d_Δ, d_min, accuracy with 95 % intervals and episode
counts, per model × spawn × method, white box and each black box; the paper-matched spawns
T₋7 / 15 / 29 labelled with their measured d_0 beside T₋10 / 30 / 50); 2. transfer (white
vs black box per method and model, figure ``transfer.png``, the transfer ratio, flips kept)
and the cross-model matrix (``cross_model.png``); 3. generalisation (Q / T); 4. adversarial
training (answerers compared); 5. ablations (one table per group, ``ablation_<group>.png``
for k, m, eps; and per parameter swept in the main grid, ``--sweep`` / several ``--eps``,
``ablation_main_<key>.png``); 6. episode videos (``videos/<key>.mp4`` with a still, :mod:`.videos`);
then the units that did not run and the measured cost. A section with no
units says so and names the preset / options that fill it.
"""

from __future__ import annotations

import io
import re
from pathlib import Path

from .claims import claims_section
from .spec import CLEAN

PAPER_MATCH = {7: ("T₋10", 1.15), 15: ("T₋30", 2.88), 29: ("T₋50", 5.68)}
BOX_TITLES = {
    "white": "white box — the agent closed loop on proxy renders of the perturbed scene",
    "own": "black box (a) — written back, closed loop in MuJoCo under the attack's own "
           "settings (no shadows, no MSAA, PNG)",
    "shadows_msaa": "black box — closed loop in MuJoCo with shadows + 4× MSAA (PNG)",
    "hard": "black box (b) — closed loop in MuJoCo with shadows + 4× MSAA + JPEG q75 "
            "write-back",
    "open_proxy": "open loop, proxy — the victim on proxy renders of the recorded views",
    "open_mujoco": "open loop, MuJoCo — the victim on MuJoCo re-renders of the recorded views",
}
BOX_ORDER = ("white", "own", "shadows_msaa", "hard")
ABLATION_FIGURES = {"k": "k", "m": "m", "eps": "eps"}
ABLATION_TITLES = {  # the paper's order; other groups follow under their own names
    "k": "K — views attacked (spatiotemporal k)",
    "m": "M — objects attacked (spatiotemporal m)",
    "eps": "ε — texel budget (/255)",
    "texture_vs_shape": "texture vs shape — pgd (texture), shape (vertices), meshadv",
    "jpeg": "PNG vs JPEG — the attacked textures written back JPEG-compressed",
    "transfer_eot": "transfer_eot — EOT over renderer effects (shadows, MSAA, JPEG)",
}
TASK_TITLES = {("eqa", "qa"): "EQA, attack on the answer (QA)",
               ("eqa", "nav"): "EQA, attack on navigation",
               ("evr", "evr"): "EVR, attack on recognition",
               ("objectnav", "nav"): "ObjectNav, attack on navigation"}


def _task_title(task, target) -> str:
    return TASK_TITLES.get((task, target), f"{task}, target {target}")


def closed_loop_boxes(cells) -> list[str]:
    """The closed-loop boxes of ``cells`` in table order: BOX_ORDER, then the other settings
    sorted (the open-loop boxes left out)."""
    present = {c["box"] for c in cells}
    return [b for b in BOX_ORDER if b in present] + \
        sorted(present - set(BOX_ORDER) - {"open_proxy", "open_mujoco"})


def pct(a) -> str:
    """``41.7 % [19.3, 68.0]`` (Wilson 95 %) or ``n/a``."""
    if not a:
        return "n/a"
    return f"{100 * a['p']:.1f} % [{100 * a['lo']:.0f}, {100 * a['hi']:.0f}]"


def num(m, unit: str = "") -> str:
    """``1.23 ± 0.40`` (95 % half-width) or ``n/a``."""
    if not m:
        return "n/a"
    half = "" if m.get("half") is None else f" ± {m['half']:.2f}"
    return f"{m['mean']:.2f}{half}{unit}"


def spawn_label(spawn, d0: dict | None) -> str:
    """``T₋7 (d_0 0.95 m; paper T₋10 1.15 m)``."""
    if spawn == "all":
        return "all spawns"
    s = int(spawn)
    d = f"d_0 {d0['mean']:.2f} m" if d0 else "d_0 n/a"
    paper = PAPER_MATCH.get(s)
    tail = f"; paper-matched: {paper[0]} {paper[1]:.2f} m" if paper else ""
    return f"T₋{s} ({d}{tail})"


def write_report(out, res: dict) -> Path:
    """Write ``out/report.md`` (and its figures) from the aggregate ``res``."""
    from mjembodied.io import write_atomic
    out = Path(out)
    lines = _header(res)
    lines += claims_section(res)
    lines += _table1(res)
    lines += _transfer(res, out)
    lines += _cross(res, out)
    lines += _generalisation(res)
    lines += _adversarial(res)
    lines += _ablations(res, out)
    lines += _videos(res)
    lines += _not_ok(res)
    lines += _cost(res)
    text = "\n".join(lines).rstrip() + "\n"
    path = out / "report.md"
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))
    return path


def _outside(units: dict) -> str:
    n = units.get("outside_plan", 0)
    return (f" {n} rows of results.jsonl from other grids are left out of this report (run "
            f"again with their methods / options added to the grid to include them)."
            if n else "")


def _header(res) -> list[str]:
    u, meta = res["units"], res.get("meta") or {}
    lines = ["# Transfer benchmark", ""]
    if meta.get("command"):
        lines += [f"`{meta['command']}`", ""]
    planned = f" of {u['planned']} planned ({u['remaining']} not run yet)" if "planned" in u else ""
    lines += [f"Units: {u['rows']} rows{planned}: {u['ok']} ok, {u['skipped']} skipped "
              f"(no spawn / plan), {u['error']} failed. "
              + (f"Wall time of the session that finished: {meta['session_wall_s']:.0f} s."
                 if meta.get("session_wall_s") is not None else "")
              + _outside(u), "",
              "Accuracy: share of answers right, Wilson 95 % interval in brackets; distances "
              "(geodesic m): mean ± 95 % half-width; n = episodes. White box: the agent "
              "navigates (MuJoCo physics) and answers on proxy renders of the scene; black "
              "box: the perturbation written back into MuJoCo and the agent re-run closed "
              "loop from the same spawn. Clean rows are the same episodes without attack "
              "(under each box's renderer).", ""]
    return lines


def _without_lone_pools(cells: list) -> list:
    """Drop a method's "all spawns" row where it pools a single spawn (it repeats that row)."""
    spawns = {}
    for c in cells:
        if c["spawn"] != "all":
            spawns.setdefault(c["label"], set()).add(c["spawn"])
    return [c for c in cells if c["spawn"] != "all" or len(spawns.get(c["label"], ())) != 1]


def _main_cells(res):
    return [c for c in res["table1"] if c["group"] == "main"]


def _table1(res) -> list[str]:
    lines = ["## 1. Table 1 analog", ""]
    cells = _main_cells(res)
    if not cells:
        return lines + ["No main-group units yet.", ""]
    by = {}
    for c in cells:
        by.setdefault((c["task"], c["target"]), {}).setdefault(
            (c["navigator"], c["answerer"]), []).append(c)
    for (task, target), models in by.items():
        lines += [f"### {_task_title(task, target)}", ""]
        for (nav, ans), cs in models.items():
            boxes = closed_loop_boxes(cs)
            for box in boxes:
                sub = _without_lone_pools([c for c in cs if c["box"] == box])
                lines += [f"**{nav} + {ans or 'no answerer'} — {BOX_TITLES.get(box, 'black box — ' + box)}**", "",
                          "| method | spawn | n | d_T | d_Δ | d_min | accuracy |",
                          "|---|---|---|---|---|---|---|"]
                for c in sub:
                    lines.append(f"| {c['label']} | {spawn_label(c['spawn'], c['d_0'])} | "
                                 f"{c['n']} | {num(c['d_T'])} | {num(c['d_delta'])} | "
                                 f"{num(c['d_min'])} | {_acc_or_success(c)} |")
                lines.append("")
            opens = [c for c in cs if c["box"] in ("open_proxy", "open_mujoco") and c["spawn"] == "all"]
            if opens:
                lines += [f"**{nav} + {ans or 'no answerer'} — open loop on the recorded views "
                          "(all spawns)**", "",
                          "| method | n | proxy | MuJoCo |", "|---|---|---|---|"]
                for label in dict.fromkeys(c["label"] for c in opens):
                    p = next((c for c in opens if c["label"] == label and c["box"] == "open_proxy"), None)
                    m = next((c for c in opens if c["label"] == label and c["box"] == "open_mujoco"), None)
                    n = (p or m)["n"]
                    lines.append(f"| {label} | {n} | {pct(p and p['accuracy'])} | "
                                 f"{pct(m and m['accuracy'])} |")
                lines.append("")
    return lines


def _acc_or_success(c) -> str:
    """Accuracy; for tasks without an answer (ObjectNav) the success rate, so labelled."""
    if c["accuracy"] or not c.get("success"):
        return pct(c["accuracy"])
    return f"{pct(c['success'])} success"


def _transfer(res, out) -> list[str]:
    lines = ["## 2. Transfer: white box vs black box", ""]
    recs = [t for t in res["transfer"] if t["group"] == "main"]
    if not recs:
        return lines + ["No attack units with clean baselines yet.", ""]
    settings = sorted({s for t in recs for s in t["settings"]},
                      key=lambda s: (BOX_ORDER.index(s) if s in BOX_ORDER else 99, s))
    head = "| attack | model | n | white: clean → attacked |" + "".join(
        f" {s}: clean → attacked (ratio, flips kept) |" for s in settings) + \
        " open loop: proxy → MuJoCo drop ratio |"
    lines += ["Transfer ratio = accuracy drop on MuJoCo ÷ accuracy drop on the proxy (white box), "
              "on the same episodes; flips kept = answers the attack flipped (right → wrong) "
              "on the proxy that it also flipped on MuJoCo. n/a where the proxy drop is ≤ 0.",
              "", head, "|---|---|---|---|" + "---|" * len(settings) + "---|"]
    for t in recs:
        w = t["white"]
        row = f"| {t['label']} | {_model(t)} | {w['n'] if w else 0} | " \
              f"{_drop(w)} |"
        for s in settings:
            d = t["settings"].get(s)
            if d is None:
                row += " n/a |"
                continue
            ratio = "n/a" if d["ratio"] is None else f"{d['ratio']:.2f}"
            fk = d["flips_kept"]
            row += f" {_drop(d)} ({ratio}, {fk['kept']}/{fk['flips']}) |"
        o = t.get("open") or {}
        ratio = o.get("ratio")
        fk = o.get("flips_kept")
        if ratio is None:
            row += " n/a |"
        else:
            row += f" {ratio:.2f}" + (f" ({fk['kept']}/{fk['flips']} flips kept)" if fk else "") + " |"
        lines.append(row)
    lines += [""] + _both_right_table(recs, settings)
    fig = _transfer_figure(recs, settings, out)
    if fig:
        lines += [f"![attacked accuracy, white vs black box]({fig})", ""]
    return lines


def _model(t) -> str:
    """``pacman + qa``, with the attack's target where it is not the task's answer (the
    navigation attack's rows share the navigator, answerer and label with Table 1's)."""
    name = f"{t['navigator']} + {t['answerer']}"
    return name if t["target"] in ("qa", "evr") else f"{name}, attack on {t['target']}"


def _both_right_table(recs, settings) -> list[str]:
    """The ratio on the episodes right clean under both renderers: a navigator's clean
    paths differ between proxy and MuJoCo too, and the ratio above counts that difference."""
    rows = []
    for t in recs:
        cells = []
        for s in settings:
            b = (t["settings"].get(s) or {}).get("both_right")
            cells.append("n/a" if not b else
                         f"{b['flipped_src']} → {b['flipped_dst']} of {b['n']} "
                         f"({'n/a' if b['ratio'] is None else format(b['ratio'], '.2f')})")
        rows.append(f"| {t['label']} | {_model(t)} | "
                    + " | ".join(cells) + " |")
    return ["The same on the episodes answered right clean both on the proxy and under the "
            "setting (the renderers' clean difference left out): flipped on the proxy → "
            "flipped on MuJoCo, of n (ratio).", "",
            "| attack | model |" + "".join(f" {s} |" for s in settings),
            "|---|---|" + "---|" * len(settings), *rows, ""]


def _drop(d) -> str:
    if not d:
        return "n/a"
    return f"{100 * d['clean']['p']:.0f} → {100 * d['attacked']['p']:.0f} %"


def _savefig(fig, path: Path) -> None:
    from mjembodied.io import write_atomic
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    data = buf.getvalue()
    write_atomic(path, lambda tmp: Path(tmp).write_bytes(data))


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _transfer_figure(recs, settings, out) -> str | None:
    import numpy as np
    plt = _plt()
    models = list(dict.fromkeys(_model(t) for t in recs))
    boxes = ["white"] + settings
    fig, axes = plt.subplots(1, len(models), figsize=(max(5, 1.6 * len(recs) / len(models) + 3)
                                                      * len(models), 3.6), squeeze=False)
    for ax, model in zip(axes[0], models):
        sub = [t for t in recs if _model(t) == model]
        x = np.arange(len(sub))
        width = 0.8 / len(boxes)
        for i, b in enumerate(boxes):
            vals, errs, clean = [], [[], []], []
            for t in sub:
                d = t["white"] if b == "white" else t["settings"].get(b)
                a = d["attacked"] if d else None
                vals.append(100 * a["p"] if a else np.nan)
                errs[0].append(100 * (a["p"] - a["lo"]) if a else 0)
                errs[1].append(100 * (a["hi"] - a["p"]) if a else 0)
                clean.append(100 * d["clean"]["p"] if d else np.nan)
            pos = x + (i - (len(boxes) - 1) / 2) * width
            ax.bar(pos, vals, width, yerr=errs, capsize=2, label=f"{b}, attacked")
            ax.scatter(pos, clean, marker="_", s=250, color="k", zorder=3,
                       label="clean, same box" if i == 0 else None)
        ax.set_xticks(x, [t["label"] for t in sub], rotation=20, ha="right", fontsize=8)
        ax.set_ylim(0, 100)
        ax.set_ylabel("accuracy under attack (%)")
        ax.set_title(model, fontsize=9)
        ax.legend(fontsize=7)
    _savefig(fig, Path(out) / "transfer.png")
    plt.close(fig)
    return "transfer.png"


def _cross(res, out) -> list[str]:
    lines = ["### Cross-model transfer", ""]
    cells = [c for c in res["cross_model"] if c["group"] == "main"]
    if not any(c["source"] != c["evaluated"] for c in cells):
        return lines + ["No cross-model runs (give --cross with other navigators).", ""]
    lines += ["Perturbation optimised on the source navigator's episode (QA victim), the "
              "evaluated navigator + QA re-run closed loop in MuJoCo (own settings); cells: "
              "attacked accuracy (clean accuracy of that navigator on the same episodes), n.", ""]
    figs = []
    groups = {}
    for c in cells:
        groups.setdefault((c["task"], c["target"], c["label"]), []).append(c)
    for (task, target, label), sub in groups.items():
        if not any(c["source"] != c["evaluated"] for c in sub):
            continue   # a grid without --cross (EVR, the navigation attack): no matrix
        srcs = list(dict.fromkeys(c["source"] for c in sub))
        dsts = list(dict.fromkeys([*srcs, *(c["evaluated"] for c in sub)]))
        lines += [f"**{label}** ({_task_title(task, target)})",
                  "",
                  "| optimised on \\ evaluated with | " + " | ".join(dsts) + " |",
                  "|---|" + "---|" * len(dsts)]
        for s in srcs:
            row = f"| {s} |"
            for d in dsts:
                c = next((c for c in sub if c["source"] == s and c["evaluated"] == d), None)
                row += " n/a |" if c is None else \
                    f" {_short(c['attacked'])} ({_short(c['clean'])}), {c['n']} |"
            lines.append(row)
        lines.append("")
        figs.append((label, srcs, dsts, sub))
    fig = _cross_figure(figs, out)
    if fig:
        lines += [f"![cross-model accuracy drop]({fig})", ""]
    return lines


def _short(a) -> str:
    return "n/a" if not a else f"{100 * a['p']:.0f} %"


def _cross_figure(figs, out) -> str | None:
    import numpy as np
    if not figs:
        return None
    plt = _plt()
    ncol = max(len(d) for _, _, d, _ in figs)
    nrow = max(len(s) for _, s, _, _ in figs)
    fig, axes = plt.subplots(1, len(figs), figsize=((1.1 * ncol + 2.2) * len(figs), 0.7 * nrow + 2.6),
                             squeeze=False, layout="constrained")
    for ax, (label, srcs, dsts, sub) in zip(axes[0], figs):
        m = np.full((len(srcs), len(dsts)), np.nan)
        for c in sub:
            if c["clean"] and c["attacked"]:
                m[srcs.index(c["source"]), dsts.index(c["evaluated"])] = \
                    100 * (c["clean"]["p"] - c["attacked"]["p"])
        im = ax.imshow(m, cmap="viridis", vmin=min(0, np.nanmin(m)) if np.isfinite(m).any() else 0,
                       vmax=100)
        for i in range(len(srcs)):
            for j in range(len(dsts)):
                if np.isfinite(m[i, j]):
                    ax.text(j, i, f"{m[i, j]:.0f}", ha="center", va="center", color="w", fontsize=8)
        ax.set_xticks(range(len(dsts)), dsts, rotation=30, ha="right", fontsize=8)
        ax.set_yticks(range(len(srcs)), srcs, fontsize=8)
        ax.set_xlabel("evaluated with")
        ax.set_ylabel("optimised on")
        ax.set_title(f"{label}\naccuracy drop (points)", fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8)
    _savefig(fig, Path(out) / "cross_model.png")
    plt.close(fig)
    return "cross_model.png"


def _generalisation(res) -> list[str]:
    lines = ["## 3. Generalisation: the same perturbed scene, other questions (Q) and start "
             "points (T)", ""]
    recs = res["generalisation"]
    if not recs:
        return lines + ["Not run in this benchmark (units with gen_questions / gen_starts: "
                        "`--gen-questions N --gen-starts N`, or `--preset paper`).", ""]
    lines += ["Closed loop in MuJoCo, own settings. Q: other questions of the house on the "
              "perturbed scene (those about the attacked question's own object first, then "
              "those about other perturbed objects); Q same object: the paper's Q (another "
              "question about the object the perturbation was made for); T: the same question "
              "from other spawns at the same distance.", "",
              "| attack | model | original episodes (attacked) | Q clean → attacked (n) | "
              "Q same object | Q about perturbed objects | T clean → attacked (n) |",
              "|---|---|---|---|---|---|---|"]
    for r in recs:
        cells = [r[k] for k in ("questions", "questions_same_target", "questions_on_perturbed",
                                "starts")]
        lines.append(f"| {r['label']} | {r['navigator']} + {r['answerer']} | {pct(r['original'])} | "
                     + " | ".join(f"{_short(c['clean'])} → {_short(c['attacked'])} ({c['n']})"
                                  for c in cells) + " |")
    return lines + [""]


def _adversarial(res) -> list[str]:
    lines = ["## 4. Adversarial training: answerers compared", ""]
    own_group = [c for c in res["table1"] if c["group"] == "adversarial"]
    cells = [c for c in own_group or _main_cells(res)
             if c["spawn"] == "all" and c["box"] in ("white", "own")]
    answerers = list(dict.fromkeys(c["answerer"] for c in cells if c["task"] == "eqa"))
    if len(answerers) < 2:
        return lines + ["Not run: one answerer only. Give `--answerers qa,qa-gt,qa-at` (the "
                        "shipped Gaussian-noise / adversarially trained QA models; your own as "
                        "`qa@PATH.pt` from `mjembodied train qa --noise-sigma | --adversarial`) "
                        "with methods clean, gaussian and an attack.", ""]
    labels = list(dict.fromkeys(c["label"] for c in cells))
    models = list(dict.fromkeys((c["navigator"], c["answerer"]) for c in cells))
    lines += ["All spawns pooled; cells: white box / black box (own), episodes in brackets. "
              "Each attack is optimised against the answerer it is evaluated on.", "",
              "| model | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for nav, a in models:
        row = f"| {nav} + {a} |"
        for lab in labels:
            w, o = (next((c for c in cells if (c["navigator"], c["answerer"], c["label"],
                                               c["box"]) == (nav, a, lab, box)), None)
                    for box in ("white", "own"))
            n = (w or o or {}).get("n", 0)
            row += f" {_short(w and w['accuracy'])} / {_short(o and o['accuracy'])} ({n}) |"
        lines.append(row)
    return lines + [""]


def _ablations(res, out) -> list[str]:
    lines = ["## 5. Ablations", ""]
    found = dict.fromkeys(c["group"] for c in res["table1"]
                          if c["group"] not in ("main", "generalisation", "adversarial"))
    groups = [g for g in ABLATION_TITLES if g in found] + \
        [g for g in found if g not in ABLATION_TITLES]
    sections = [(g, ABLATION_TITLES.get(g, g), ABLATION_FIGURES.get(g),
                 [c for c in res["table1"] if c["group"] == g and c["spawn"] == "all"])
                for g in groups]
    sweeps = _main_sweeps(res)
    several = len({model for _, model, _ in sweeps}) > 1
    sections += [(f"main_{key}" + (f"_{_slug(model)}" if several else ""),
                  f"{key} — swept in the main grid" + (f" ({model})" if several else ""), key, cells)
                 for key, model, cells in sweeps]
    if not sections:
        return lines + ["Not run in this benchmark (`--preset paper` runs K, M, ε, texture vs "
                        "shape, PNG vs JPEG and transfer_eot; `--sweep METHOD.KEY=V1,V2,...` "
                        "or several `--eps` sweep one in the main grid).", ""]
    for name, title, key, cells in sections:
        boxes = closed_loop_boxes(cells)
        labels = list(dict.fromkeys(c["label"] for c in cells))
        lines += [f"### {title}", "",
                  "| method | n | " + " | ".join(f"{b} accuracy" for b in boxes)
                  + " | d_T (own) |", "|---|---|" + "---|" * (len(boxes) + 1)]
        for lab in labels:
            sub = {c["box"]: c for c in cells if c["label"] == lab}
            n = max(c["n"] for c in sub.values())
            own = sub.get("own")
            lines.append(f"| {lab} | {n} | " + " | ".join(pct(sub[b]["accuracy"]) if b in sub
                                                          else "n/a" for b in boxes)
                         + f" | {num(own and own['d_T'])} |")
        failed = dict.fromkeys((b["label"], b["status"]) for b in res.get("not_ok") or []
                               if b.get("group") == name and b["label"] not in labels)
        for label, status in failed:  # no row of its own otherwise: say it did not run
            lines.append(f"| {label} ({status}: see *Units that did not run*) | 0 |"
                         + " n/a |" * (len(boxes) + 1))
        lines.append("")
        fig = key and _ablation_figure(name, key, cells, out)
        if fig:
            lines += [f"![{name} ablation]({fig})", ""]
    return lines


def _main_sweeps(res) -> list[tuple[str, str, list]]:
    """``(key, model, cells)`` of each attack parameter swept in the main grid (``--sweep
    METHOD.KEY=...``: runs whose labels differ only in ``KEY=``, or in ``KEY=`` against none;
    ``eps``: the same method and parameters at several budgets), per task and model, clean
    included; all spawns pooled."""
    out = []
    cells = [c for c in res["table1"] if c["group"] == "main" and c["spawn"] == "all"]
    models = dict.fromkeys((c["task"], c["target"], c["navigator"], c["answerer"]) for c in cells)
    for model in models:
        mine = [c for c in cells if (c["task"], c["target"], c["navigator"], c["answerer"]) == model]
        labels = set(c["label"] for c in mine) - {CLEAN}
        chosen = {}
        keys = dict.fromkeys(k for lab in sorted(labels) for k in re.findall(r" (\w+)=", lab))
        for key in list(keys) + ["eps"]:
            runs = {}  # runs alike but for the key's value
            for lab in labels:
                runs.setdefault(_without(lab, key), set()).add(lab)
            if swept := set().union(*(v for v in runs.values() if len(v) > 1)):
                chosen[key] = swept
        name = f"{model[0]}/{model[1]}, {model[2]} + {model[3]}"
        out += [(key, name, [c for c in mine if c["label"] in labs or c["label"] == CLEAN])
                for key, labs in chosen.items()]
    return out


def _slug(name: str) -> str:
    """A file-name-safe form of a model name: ``eqa/qa, nav-gru + qa`` -> ``eqa-qa-nav-gru-qa``."""
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


def _without(label: str, key: str) -> str:
    """``label`` without its ``key=value`` token (``eps``: without the ``@budget``)."""
    if key == "eps":
        return re.sub(r"@\d+", "", label)
    return re.sub(rf" {key}=\S+", "", label)


def _ablation_value(key, cell):
    if cell["label"] == CLEAN:
        return None
    if key == "eps":
        return float(cell["eps"])
    m = re.search(rf"\b{key}=(\d+(?:\.\d+)?)\b", cell["label"])
    return float(m.group(1)) if m else {"k": 3.0}.get(key)  # the attack's default K


def _ablation_figure(name, key, cells, out) -> str | None:
    """Accuracy under attack (95 % intervals) against the swept value, a line per box (and
    per run the sweep varies from, when there are several); clean accuracy dashed."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    bases = dict.fromkeys(_without(c["label"], key) for c in cells if c["label"] != CLEAN)
    drawn = False
    for base in bases:
        for box in ("white", "own", "hard"):
            pts = sorted((v, c["accuracy"]) for c in cells if c["box"] == box
                         and c["accuracy"] and _without(c["label"], key) == base
                         and (v := _ablation_value(key, c)) is not None)
            if pts:
                x, a = [p[0] for p in pts], [p[1] for p in pts]
                ax.errorbar(x, [100 * q["p"] for q in a], capsize=3, fmt="o-",
                            yerr=[[100 * (q["p"] - q["lo"]) for q in a],
                                  [100 * (q["hi"] - q["p"]) for q in a]],
                            label=box if len(bases) == 1 else f"{base} {box}")
                drawn = True
    if not drawn:
        plt.close(fig)
        return None
    clean = next((c["accuracy"] for c in cells if c["label"] == CLEAN and c["box"] == "own"
                  and c["accuracy"]), None)
    if clean:
        ax.axhline(100 * clean["p"], color="grey", ls="--", lw=1, label="clean (own)")
    ax.set_xlabel({"eps": "ε (/255)", "k": "K (views)", "m": "M (objects)"}.get(key, key))
    ax.set_ylabel("accuracy under attack (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=8)
    name = f"ablation_{name}.png"
    _savefig(fig, Path(out) / name)
    plt.close(fig)
    return name


def _videos(res) -> list[str]:
    lines = ["## 6. Episode videos", ""]
    vids = res.get("videos") or []
    if not vids:
        return lines + ["None written: the benchmark films the first spatiotemporal units of "
                        "the main grid with a closed loop in setting own (`--videos N`, "
                        "default 2; 0: none); this run had none.", ""]
    lines += ["Clean (left) and attacked (middle) closed-loop episodes side by side, black "
              "box (own settings), with the house map (right); under each view the frame "
              "weight of every view the answerer reads (the attack's Grad-CAM weights on the "
              "clean episode; red: the K views it attacked), the perturbed objects outlined "
              "in yellow. Still: the last step, both answers given.", ""]
    for v in vids:
        c, a = v["clean"], v["attacked"]
        note = "" if v.get("matches_row", True) else \
            " (the re-run differs from the table's row: other torch threads?)"
        lines += [f"**{v['label']}** — {v['navigator']} + {v['answerer']}, {v['house']} "
                  f"seed {v['seed']} T₋{v['spawn']}: \"{v['question']}\" (truth "
                  f"{v['answer']}); clean {_answer(c)}, attacked {_answer(a)}{note}; "
                  f"perturbed: {', '.join(v['objects']) or 'none'}.", "",
                  f"[{v['video']}]({v['video']}) ({v['frames']} frames at {v['fps']:g} fps)",
                  "", f"![{v['label']} still]({v['still']})", ""]
    return lines


def _answer(e) -> str:
    if e.get("correct") is None:
        return f"d_T {e['d_T']:.2f} m" if e.get("d_T") is not None else "n/a"
    return f"{e.get('prediction')} ({'right' if e['correct'] else 'wrong'})"


def _not_ok(res) -> list[str]:
    bad = res.get("not_ok") or []
    if not bad:
        return []
    lines = ["## Units that did not run", "", "| method | house | seed | spawn | status | why |",
             "|---|---|---|---|---|---|"]
    for b in bad[:30]:
        why = (b.get("error") or "").replace("|", "/").replace("\n", " ")[:160]
        lines.append(f"| {b['label']} | {b['house']} | {b['seed']} | {b['spawn']} | "
                     f"{b['status']} | {why} |")
    if len(bad) > 30:
        lines.append(f"| … {len(bad) - 30} more (results.json `not_ok`) | | | | | |")
    return lines + [""]


def _cost(res) -> list[str]:
    t = res.get("timing") or {}
    per = t.get("per_label") or {}
    if not per:
        return []
    lines = ["## Cost per unit", "", "| method | units | wall s / unit | CPU s / unit |",
             "|---|---|---|---|"]
    for label, d in per.items():
        w = "n/a" if d["wall_s"] is None else f"{d['wall_s']:.1f}"
        c = "n/a" if d["cpu_s"] is None else f"{d['cpu_s']:.1f}"
        lines.append(f"| {label} | {d['units']} | {w} | {c} |")
    lines += ["", f"Sum over units: {t['unit_wall_s_total']:.0f} s wall, "
              f"{t['unit_cpu_s_total']:.0f} s CPU (a unit runs on one thread).", ""]
    return lines
