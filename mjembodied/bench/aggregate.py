"""Aggregate ``results.jsonl`` rows into the tables of the report (``results.json``).

- ``table1``: per (task, target, group, navigator, answerer, method label, spawn, box) the
  mean ± 95 % half-width of d_0, d_T, d_Δ, d_min and the accuracy with its Wilson 95 %
  interval, over the units' episodes (``n``); ``spawn`` ``"all"`` pools the spawns. Boxes:
  ``white`` (closed loop on proxy renders), each black-box setting (``own``, ``hard``, ...;
  closed loop in MuJoCo), ``open_proxy`` / ``open_mujoco`` (the recorded views, open loop).
- ``transfer``: per attack and model, paired with the clean units of the same episodes:
  accuracy clean → attacked white box and under each setting, the drops, the transfer ratio
  (drop on MuJoCo ÷ drop on the proxy; None where the proxy drop is ≤ 0) and the flips
  (right clean, wrong attacked) on the proxy that also flip on MuJoCo.
- ``cross_model``: the perturbation optimised on one navigator's episode, evaluated (own
  setting, closed loop) with every navigator: clean and attacked accuracy per cell.
- ``generalisation``: other questions (Q) and start points (T) on the same perturbed scene.
- ``timing``: per method label the units' mean wall and CPU seconds (what ``--estimate``
  scales).
"""

from __future__ import annotations

import collections

import numpy as np

from .spec import CLEAN

DIST = ("d_0", "d_T", "d_delta", "d_min")
OPEN_BOXES = ("open_proxy", "open_mujoco")


def _stats():
    from mjembodied.agents.training.stats import mean_ci, wilson
    return mean_ci, wilson


def accuracy(flags) -> dict | None:
    """{p, lo, hi, k, n} (Wilson 95 %) of the non-None booleans in ``flags``; None if none."""
    _, wilson = _stats()
    vals = [bool(f) for f in flags if f is not None]
    if not vals:
        return None
    p, lo, hi = wilson(sum(vals), len(vals))
    return {"p": p, "lo": lo, "hi": hi, "k": int(sum(vals)), "n": len(vals)}


def mean(values) -> dict | None:
    """{mean, half} (95 % normal half-width) of the non-None values; None if none."""
    mean_ci, _ = _stats()
    vals = [float(v) for v in values if v is not None]
    if not vals:
        return None
    m, h = mean_ci(vals)
    return {"mean": m, "half": None if np.isnan(h) else h, "n": len(vals)}


def row_entries(row: dict) -> dict:
    """{(box, navigator): entry} of one ok row, the open-loop boxes included (attacked
    views for an attack row, the clean ones for a clean row; navigator = the row's)."""
    out = {}
    for box, per_nav in (row.get("runs") or {}).items():
        for nav, e in per_nav.items():
            out[(box, nav)] = e
    ol = row.get("open_loop") or {}
    side = ol.get("clean" if row["spec"]["method"] == CLEAN else "attacked") or {}
    nav = row["spec"]["navigator"]
    for box, where in zip(OPEN_BOXES, ("proxy", "mujoco")):
        if where in side:
            out[(box, nav)] = {"correct": side[where].get("correct"),
                               "prediction": side[where].get("prediction")}
    return out


def _cell_key(row, spawn):
    s = row["spec"]
    return (s["task"], s["target"], s["group"], s["navigator"], s["answerer"], row["label"],
            spawn)


def table1(rows) -> list[dict]:
    """The Table-1 cells (see the module docstring), spawn by spawn and pooled."""
    groups = collections.defaultdict(lambda: collections.defaultdict(list))
    for row in rows:
        nav = row["spec"]["navigator"]
        for (box, n), e in row_entries(row).items():
            if n != nav:
                continue  # cross-model runs have their own table
            for spawn in (row["spec"]["spawn"], "all"):
                groups[_cell_key(row, spawn)][box].append((e, row))
    cells = []
    for key, boxes in groups.items():
        task, target, group, nav, ans, label, spawn = key
        for box, items in boxes.items():
            entries = [e for e, _ in items]
            d0 = [r["episode"].get("d_0") for _, r in items]
            cell = {"task": task, "target": target, "group": group, "navigator": nav,
                    "answerer": ans, "label": label, "method": items[0][1]["spec"]["method"],
                    "eps": items[0][1]["spec"]["eps"], "spawn": spawn, "box": box,
                    "n": len(entries), "d_0": mean(d0),
                    "accuracy": accuracy(e.get("correct") for e in entries),
                    "success": accuracy(e.get("success") for e in entries)}
            for k in DIST[1:]:
                cell[k] = mean(e.get(k) for e in entries) if box not in OPEN_BOXES else None
            cells.append(cell)
    cells.sort(key=_sort_key)
    return cells


def _sort_key(c):
    spawn = c["spawn"]
    return (c["task"], c["target"], c["group"], c["navigator"], str(c["answerer"]),
            c["label"] != CLEAN, c["method"], c["eps"], c["label"],
            spawn == "all", spawn if spawn != "all" else 0, c["box"])


def _pair_key(row):
    # the target too: the navigation attack's grid and Table 1 share clean episodes (same
    # episode key and group), but only Table 1's clean units run its cross-model navigators
    return row["episode_key"], row["spec"]["group"], row["spec"].get("target")


def pairs(rows):
    """(clean row, attack row) pairs on the same episode, group and attack target."""
    clean = {_pair_key(r): r for r in rows if r["spec"]["method"] == CLEAN}
    for r in rows:
        if r["spec"]["method"] != CLEAN:
            c = clean.get(_pair_key(r))
            if c is not None:
                yield c, r


def transfer(rows) -> list[dict]:
    """Transfer per (task, target, group, navigator, answerer, attack label), spawns pooled."""
    acc = collections.defaultdict(list)
    for c, a in pairs(rows):
        s = a["spec"]
        key = (s["task"], s["target"], s["group"], s["navigator"], s["answerer"], a["label"])
        acc[key].append((row_entries(c), row_entries(a), s["navigator"]))
    out = []
    for key, items in sorted(acc.items(), key=lambda kv: tuple(map(str, kv[0]))):
        task, target, group, nav, ans, label = key
        boxes = sorted({b for ce, ae, _ in items for (b, n) in ae if n == nav and
                        b not in ("white",) + OPEN_BOXES})
        rec = {"task": task, "target": target, "group": group, "navigator": nav,
               "answerer": ans, "label": label, "settings": {}}
        white = _paired(items, "white")
        rec["white"] = white
        rec["open"] = {"proxy": _paired(items, "open_proxy"), "mujoco": _paired(items, "open_mujoco")}
        for b in boxes:
            s = _paired(items, b)
            if s is None:
                continue
            s["ratio"] = _ratio(s, white)
            s["flips_kept"] = _kept(items, "white", b)
            s["both_right"] = _both_right(items, "white", b)
            rec["settings"][b] = s
        if rec["open"]["proxy"] and rec["open"]["mujoco"]:
            rec["open"]["ratio"] = _ratio(rec["open"]["mujoco"], rec["open"]["proxy"])
            rec["open"]["flips_kept"] = _kept(items, "open_proxy", "open_mujoco")
        out.append(rec)
    return out


def _paired(items, box):
    """Clean vs attacked accuracy of ``box`` on the episodes that have both."""
    both = [(ce[(box, nav)], ae[(box, nav)]) for ce, ae, nav in items
            if (box, nav) in ce and (box, nav) in ae
            and ce[(box, nav)].get("correct") is not None and ae[(box, nav)].get("correct") is not None]
    if not both:
        return None
    clean = accuracy(c["correct"] for c, _ in both)
    att = accuracy(a["correct"] for _, a in both)
    dt = mean(a.get("d_T") for _, a in both)
    dt_clean = mean(c.get("d_T") for c, _ in both)
    return {"n": len(both), "clean": clean, "attacked": att, "drop": clean["p"] - att["p"],
            "d_T_clean": dt_clean, "d_T_attacked": dt}


def _ratio(black, white):
    if black is None or white is None or white["drop"] <= 0:
        return None
    return black["drop"] / white["drop"]


def _kept(items, src, dst):
    """{flips, kept}: episodes right clean / wrong attacked in ``src`` and of those the ones
    also right clean / wrong attacked in ``dst``."""
    flips = kept = 0
    for ce, ae, nav in items:
        k1, k2 = (src, nav), (dst, nav)
        if k1 in ce and k1 in ae and ce[k1].get("correct") and ae[k1].get("correct") is False:
            flips += 1
            if k2 in ce and k2 in ae and ce[k2].get("correct") and ae[k2].get("correct") is False:
                kept += 1
    return {"flips": flips, "kept": kept}


def _both_right(items, src, dst):
    """The transfer ratio without the renderers' clean difference: on the episodes answered
    right clean under both ``src`` and ``dst``, {n, flipped_src, flipped_dst, ratio} (ratio =
    flipped_dst / flipped_src, None when nothing flipped in ``src``)."""
    n = f_src = f_dst = 0
    for ce, ae, nav in items:
        k1, k2 = (src, nav), (dst, nav)
        if not all(k in ce and k in ae for k in (k1, k2)):
            continue
        if ce[k1].get("correct") and ce[k2].get("correct"):
            n += 1
            f_src += ae[k1].get("correct") is False
            f_dst += ae[k2].get("correct") is False
    return {"n": n, "flipped_src": f_src, "flipped_dst": f_dst,
            "ratio": f_dst / f_src if f_src else None}


def cross_model(rows) -> list[dict]:
    """Cells (task, target, group, label, source navigator, evaluated navigator): clean and
    attacked accuracy (own setting, closed loop), spawns pooled."""
    acc = collections.defaultdict(list)
    for c, a in pairs(rows):
        s = a["spec"]
        ce, ae = (c.get("runs") or {}).get("own", {}), (a.get("runs") or {}).get("own", {})
        for nav in ae:
            if nav in ce:
                acc[(s["task"], s["target"], s["group"], a["label"], s["navigator"], nav)].append(
                    (ce[nav], ae[nav]))
    out = []
    for key, items in sorted(acc.items()):
        task, target, group, label, src, dst = key
        clean = accuracy(c.get("correct") for c, _ in items)
        att = accuracy(e.get("correct") for _, e in items)
        out.append({"task": task, "target": target, "group": group, "label": label,
                    "source": src, "evaluated": dst, "n": len(items), "clean": clean,
                    "attacked": att,
                    "d_T_clean": mean(c.get("d_T") for c, _ in items),
                    "d_T_attacked": mean(e.get("d_T") for _, e in items)})
    return out


def generalisation(rows) -> list[dict]:
    """Per attack label: the original episodes (own setting) and the other questions /
    start points on the same perturbed scenes, clean vs attacked accuracy."""
    acc = collections.defaultdict(lambda: {"original": [], "questions": [], "starts": [],
                                           "questions_same_target": [],
                                           "questions_on_perturbed": []})
    for r in rows:
        g = r.get("generalisation")
        if not g:
            continue
        s = r["spec"]
        d = acc[(s["task"], s["group"], s["navigator"], s["answerer"], r["label"])]
        own = (r.get("runs") or {}).get("own", {}).get(s["navigator"])
        if own is not None:
            d["original"].append(own)
        targets = set((r.get("episode") or {}).get("targets") or ())
        for q in g.get("questions", []):
            d["questions"].append(q)
            if q.get("target") in targets:  # the paper's Q: another question, the same object
                d["questions_same_target"].append(q)
            if q.get("perturbed_target"):
                d["questions_on_perturbed"].append(q)
        d["starts"] += g.get("starts", [])
    out = []
    for key, d in sorted(acc.items(), key=lambda kv: tuple(map(str, kv[0]))):
        task, group, nav, ans, label = key
        rec = {"task": task, "group": group, "navigator": nav, "answerer": ans, "label": label,
               "original": accuracy(e.get("correct") for e in d["original"])}
        for part in ("questions", "questions_same_target", "questions_on_perturbed", "starts"):
            items = d[part]
            rec[part] = {"clean": accuracy(i["clean"].get("correct") for i in items),
                         "attacked": accuracy(i["attacked"].get("correct") for i in items),
                         "n": len(items)}
        out.append(rec)
    return out


def timing(rows) -> dict:
    """Per method label (and overall): units, mean wall / CPU seconds."""
    per = collections.defaultdict(list)
    for r in rows:
        t = r.get("timing") or {}
        per[(r["spec"]["method"], r["label"])].append((t.get("wall_s"), t.get("cpu_s")))
    out = {}
    for (method, label), vals in sorted(per.items()):
        wall = [w for w, _ in vals if w is not None]
        cpu = [c for _, c in vals if c is not None]
        out[label] = {"method": method, "units": len(vals),
                      "wall_s": float(np.mean(wall)) if wall else None,
                      "cpu_s": float(np.mean(cpu)) if cpu else None}
    wall_all = [t.get("wall_s") for r in rows for t in [r.get("timing") or {}]
                if t.get("wall_s") is not None]
    cpu_all = [t.get("cpu_s") for r in rows for t in [r.get("timing") or {}]
               if t.get("cpu_s") is not None]
    return {"per_label": out, "unit_wall_s_total": float(sum(wall_all)),
            "unit_cpu_s_total": float(sum(cpu_all))}


def spawn_d0(rows) -> dict:
    """{task: {spawn: mean d_0 (m)}} over the ok rows' episodes (each episode once)."""
    per = collections.defaultdict(dict)
    for r in rows:
        d0 = (r.get("episode") or {}).get("d_0")
        if d0 is not None:
            per[(r["spec"]["task"], r["spec"]["spawn"])][r["episode_key"]] = d0
    out = collections.defaultdict(dict)
    for (task, spawn), eps in sorted(per.items()):
        out[task][str(spawn)] = {"d_0": float(np.mean(list(eps.values()))), "episodes": len(eps)}
    return dict(out)


def aggregate(rows, plan: list | None = None) -> dict:
    """The whole ``results.json`` from the rows (and the planned unit keys, if known)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    status = collections.Counter(r.get("status") for r in rows)
    units = {"rows": len(rows), "ok": status.get("ok", 0), "skipped": status.get("skipped", 0),
             "error": status.get("error", 0)}
    if plan is not None:
        done = {r["key"] for r in rows}
        units["planned"] = len(plan)
        units["remaining"] = sum(1 for k in plan if k not in done)
    errors = [{"key": r["key"], "label": r.get("label"), "group": r["spec"]["group"],
               "house": r["spec"]["house"],
               "seed": r["spec"]["seed"], "spawn": r["spec"]["spawn"],
               "status": r["status"], "error": r.get("error")}
              for r in rows if r.get("status") != "ok"]
    return {"format": 1, "units": units, "not_ok": errors, "spawns": spawn_d0(ok),
            "table1": table1(ok), "transfer": transfer(ok), "cross_model": cross_model(ok),
            "generalisation": generalisation(ok), "timing": timing(rows)}
