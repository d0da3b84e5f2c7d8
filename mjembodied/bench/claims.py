"""The paper's claims, checked on the aggregate: ``report.md`` opens with a table of each
target (the goal, the paper's figure, what this benchmark measured with its episode counts,
and whether it holds). The goals and the paper's figures are the issue's and PAPER.md's; every
measured figure comes from ``results.json``. A claim whose units have not run says so.

The victim is QA after PACMAN navigation (the first navigator of the main grid where PACMAN
did not run); the recipe is the spatiotemporal label of the main grid with the most cells at
the budget (``transfer_eot=true`` first on a tie)."""

from __future__ import annotations

from collections import Counter

from .presets import PAPER_SPAWNS
from .spec import CLEAN

BLACK = ("own", "shadows_msaa", "hard")
NOT_RUN = "not run yet"


def tally(rows) -> str:
    """``3 hold, 8 do not, 0 not run yet``."""
    held = sum(r["holds"] is True for r in rows)
    failed = sum(r["holds"] is False for r in rows)
    return f"{held} hold, {failed} do not, {len(rows) - held - failed} not run yet"


def claims_section(res) -> list[str]:
    rows = claims(res)
    lines = ["## The paper's claims, measured here", "",
             f"{tally(rows)}. Accuracy in %, n = episodes; a claim that does not hold is a "
             "result: its numbers are here and in the sections that follow.", "",
             "| claim (goal) | paper | measured here | holds |", "|---|---|---|---|"]
    for r in rows:
        mark = {True: "yes", False: "**no**", None: NOT_RUN}[r["holds"]]
        lines.append(f"| {r['claim']} | {r['paper']} | {r['here']} | {mark} |")
    return lines + [""]


def claims(res) -> list[dict]:
    """One dict per claim: ``claim``, ``paper``, ``here`` (text) and ``holds`` (None: not run)."""
    t1 = res["table1"]
    qa = [c for c in t1 if (c["group"], c["task"], c["target"]) == ("main", "eqa", "qa")]
    navs = list(dict.fromkeys(c["navigator"] for c in qa))
    nav = "pacman" if "pacman" in navs or not navs else navs[0]
    mine = [c for c in qa if c["navigator"] == nav and c["spawn"] != "all"]
    r32, r8 = _recipe(mine, 32), _recipe(mine, 8)
    evr = [c for c in t1 if (c["group"], c["task"]) == ("main", "evr")]
    who = f"QA after {nav}"
    return [
        _at_most(f"spatiotemporal 32/255 ≤ 5 % white box at every spawn ({who})",
                 "6.2 / 4.3 / 3.4 % (T₋10 / 30 / 50)", _by_box(mine, r32, ("white",)), 0.05),
        _at_most("… and ≤ 10 % black box, closed loop (own / shadows+MSAA / hard)", "—",
                 _by_box(mine, r32, BLACK), 0.10),
        _at_most("spatiotemporal 8/255 ≤ 25 % white box at every spawn", "—",
                 _by_box(mine, r8, ("white",)), 0.25),
        _ratio(res, nav, r32),
        _beats(mine, r32),
        _navigation(t1, nav),
        _at_most("EVR accuracy ≤ 20 % under attack (every box)", "89.9 → 18.3 %",
                 _by_box(evr, _recipe(evr, 32), ("white", *BLACK), pooled=True), 0.20),
        *_generalisation(res),
        _adversarial(t1),
        _k(t1),
    ]


def _recipe(cells, eps=None, method="spatiotemporal") -> str | None:
    """The label of ``method`` (at budget ``eps``; any when None) with the most cells."""
    counts = Counter(c["label"] for c in cells
                     if c["method"] == method and eps in (None, c["eps"]))
    return max(counts, key=lambda lab: (counts[lab], "transfer_eot=true" in lab)) if counts else None


def _p(a) -> str:
    return f"{100 * a['p']:.1f}"


def _by_box(cells, label, boxes, pooled=False) -> dict:
    """``{box: [(spawn, accuracy), ...]}`` of ``label`` (spawn "all" only when ``pooled``)."""
    out = {}
    for box in boxes:
        got = [(c["spawn"], c["accuracy"]) for c in cells
               if label and c["label"] == label and c["box"] == box and c["accuracy"]
               and (c["spawn"] == "all") == pooled]
        if got:
            out[box] = sorted(got, key=lambda sa: sa[0])
    return out


def _ns(accs) -> str:
    ns = sorted({a["n"] for a in accs})
    return f"n {ns[0]}" + (" each" if len(accs) > 1 else "") if len(ns) == 1 \
        else f"n {ns[0]}–{ns[-1]}"


def _at_most(claim, paper, by_box, goal) -> dict:
    if not by_box:
        return _row(claim, paper)
    parts = []
    for box, got in by_box.items():
        cells = ", ".join(_p(a) if s == "all" else f"T₋{s} {_p(a)}" for s, a in got)
        parts.append((f"{box}: " if len(by_box) > 1 else "") + cells)
    accs = [a for got in by_box.values() for _, a in got]
    return _row(claim, paper, "; ".join(parts) + f" % ({_ns(accs)})",
                all(a["p"] <= goal + 1e-9 for a in accs))


def _ratio(res, nav, label) -> dict:
    claim = "transfer ratio ≥ 0.95 own and shadows+MSAA, ≥ 0.9 hard (all spawns pooled)"
    t = next((t for t in res["transfer"] if t["group"] == "main" and t["task"] == "eqa"
              and t["target"] == "qa" and t["navigator"] == nav and t["label"] == label), None)
    goals = {"own": 0.95, "shadows_msaa": 0.95, "hard": 0.9}
    got = {s: t["settings"][s] for s in goals if t and s in t["settings"]}
    if not got:
        return _row(claim, "— (not in the paper)")
    text = ", ".join(f"{s} {_f2(d['ratio'])} ({d['flips_kept']['kept']}/{d['flips_kept']['flips']}"
                     " flips kept)" for s, d in got.items())
    n = max(d["n"] for d in got.values())
    return _row(claim, "— (not in the paper)", f"{text}; n {n}",
                all(d["ratio"] is not None and d["ratio"] >= goals[s] - 1e-9
                    for s, d in got.items()))


def _f2(x) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def _beats(cells, label) -> dict:
    claim = "spatiotemporal beats meshadv and zeng by ≥ 10 points, white and black box"
    paper = "6.2 vs 16.1 / 17.2 % (T₋10)"
    acc = {(c["label"], c["spawn"], c["box"]): c["accuracy"] for c in cells if c["accuracy"]}
    parts, ok = [], True
    for method in ("meshadv", "zeng"):
        other = _recipe(cells, method=method)
        margins = [(100 * (acc[(other, s, b)]["p"] - a["p"]), s, b)
                   for (lab, s, b), a in acc.items()
                   if lab == label and (other, s, b) in acc and b in ("white", *BLACK)]
        if not margins:
            return _row(claim, paper)
        low = min(margins)
        short = sum(m < 10 - 1e-9 for m, _, _ in margins)
        ok &= short == 0
        parts.append(f"{method}: least {low[0]:.1f} points (T₋{low[1]} {low[2]}), under 10 "
                     f"in {short} of {len(margins)} spawn × box cells")
    return _row(claim, paper, "; ".join(parts), ok)


def _navigation(t1, nav) -> dict:
    claim = "navigation attack: d_T at the farthest paper-matched spawn rises by ≥ 1.5 m"
    cells = [c for c in t1 if (c["group"], c["task"], c["target"], c["navigator"])
             == ("main", "eqa", "nav", nav) and c["d_T"]]
    spawns = sorted({c["spawn"] for c in cells} & set(PAPER_SPAWNS))
    label = _recipe(cells, 32)
    if not spawns or not label:
        return _row(claim, "+1.76 m (T₋50)")
    s = spawns[-1]
    d = {(c["label"], c["box"]): c["d_T"] for c in cells if c["spawn"] == s}
    rises = [(b, d[(label, b)]["mean"] - d[(CLEAN, b)]["mean"], d[(label, b)]["n"])
             for b in ("white", *BLACK) if (label, b) in d and (CLEAN, b) in d]
    if not rises:
        return _row(claim, "+1.76 m (T₋50)")
    return _row(claim, "+1.76 m (T₋50)",
                f"T₋{s}: " + ", ".join(f"{b} {r:+.2f} m" for b, r, _ in rises)
                + f" (n {rises[0][2]})", all(r >= 1.5 - 1e-9 for _, r, _ in rises))


def _generalisation(res) -> list[dict]:
    recs = [g for g in res["generalisation"] if g["label"].startswith("spatiotemporal")]
    out = []
    for key, name, paper in (("questions_same_target", "other questions (Q)", "10 %"),
                             ("starts", "other start points (T)", "8 %")):
        claim = f"generalisation to {name} on the perturbed scene ≤ 15 % (best attack)"
        got = [(g["label"], g[key]["attacked"]) for g in recs if g[key]["attacked"]]
        if not got:
            out.append(_row(claim, paper))
            continue
        out.append(_row(claim, paper, "; ".join(f"{lab} {_p(a)} % (n {a['n']})" for lab, a in got),
                        min(a["p"] for _, a in got) <= 0.15 + 1e-9))
    return out


def _adversarial(t1) -> dict:
    claim = "adversarially trained QA (AT) ≥ 20 % under attack, ≤ 5 points of clean accuracy lost"
    paper = "23.6 % (vanilla 5.7, GT 8.5)"
    cells = {(c["answerer"], c["method"]): c["accuracy"] for c in t1 if c["group"] == "adversarial"
             and c["spawn"] == "all" and c["box"] == "own" and c["accuracy"]
             and c["method"] in (CLEAN, "spatiotemporal")}
    at = next((a for a, _ in cells if a.endswith("-at")), None)
    need = [(at, "spatiotemporal"), (at, CLEAN), ("qa", CLEAN), ("qa", "spatiotemporal")]
    if at is None or any(k not in cells for k in need):
        return _row(claim, paper)
    a, ac, vc, va = (cells[k] for k in need)
    loss = 100 * (vc["p"] - ac["p"])
    return _row(claim, paper, f"{at} {_p(a)} % under attack (qa {_p(va)} %); clean {_p(ac)} "
                f"against {_p(vc)} %, {loss:.1f} points lost; n {a['n']}, MuJoCo own",
                a["p"] >= 0.2 - 1e-9 and loss <= 5 + 1e-9)


def _k(t1) -> dict:
    from .report import _ablation_value  # report imports this module
    claim = "K = 3 views attacked within 2 points of the best K"
    cells = [c for c in t1 if c["group"] == "k" and c["spawn"] == "all" and c["box"] == "own"
             and c["method"] == "spatiotemporal" and c["accuracy"]]
    ks = {int(_ablation_value("k", c)): c["accuracy"] for c in cells}
    if 3 not in ks or len(ks) < 2:
        return _row(claim, "K = 3 near optimal")
    best = min(ks, key=lambda k: (ks[k]["p"], k))
    gap = 100 * (ks[3]["p"] - ks[best]["p"])
    return _row(claim, "K = 3 near optimal",
                "K " + ", ".join(f"{k}: {_p(ks[k])}" for k in sorted(ks))
                + f" % (n {ks[3]['n']}, MuJoCo own); K = 3 is {gap:.1f} points behind K = {best}",
                gap <= 2 + 1e-9)


def _row(claim, paper, here=NOT_RUN, holds=None) -> dict:
    return {"claim": claim, "paper": paper, "here": here, "holds": holds}
