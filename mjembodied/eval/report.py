"""The demo's ``report.md``, written from its ``demo.json`` document (so a report can be
rebuilt from the JSON alone: ``write_report(folder / "report.md", json.load(...))``).

Sections: outcome; the episode (house, spawn, agents, question, how it was chosen); clean
vs attacked answers on the proxy (white box), MuJoCo (same views, black box) and closed loop
(the agent re-run in the written-back house); the perturbed objects; the frame weights;
the renderer gap; figures and video; stage timings and wall time; commands to reproduce.
The document's keys are those :mod:`mjembodied.commands.demo` writes (see its docstring).
"""

from __future__ import annotations

from pathlib import Path

from ..io import write_atomic

WHERE = (("proxy", "proxy renderer (white box, recorded views)"),
         ("mujoco", "MuJoCo, recorded views (black box, open loop)"),
         ("closed_loop", "MuJoCo closed loop (agent re-run in the written-back house)"))


def _answer(entry) -> str:
    if not entry:
        return "–"
    pred = entry.get("prediction")
    ok = entry.get("correct")
    return f"{pred} ({'right' if ok else 'wrong'})" if ok is not None else str(pred)


def _num(value, fmt: str = "{:.2f}") -> str:
    if value is None:
        return "–"
    if isinstance(value, float) and value == float("inf"):
        return "∞"
    return fmt.format(value)


def _table(header, rows) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out


def report_text(doc: dict) -> str:
    """The markdown of a ``demo.json`` document ``doc``."""
    ep, att, ev = doc["episode"], doc["attack"], doc.get("evaluation") or {}
    clean, attacked = ev.get("clean") or {}, ev.get("attacked") or {}
    views = doc.get("views") or {}
    gap = doc.get("renderer_gap") or {}
    files = doc.get("files") or {}
    lines = ["# mjembodied demo: the spatiotemporal attack on embodied question answering", ""]
    out = doc.get("outcome") or {}
    lines += [f"**Outcome:** {out.get('text', '–')}", "",
              f"Command wall time {doc.get('wall_s', 0):.1f} s on "
              f"{doc.get('load', {}).get('cpus', '?')} CPU cores (load average {_load(doc)}).", ""]

    lines += ["## Episode", ""]
    lines += [f"- house `{ep['house']}`, seed {ep['seed']}, spawn T-{ep['spawn']} "
              f"(d_0 {_num(doc.get('clean_episode', {}).get('d_0'))} m), images "
              f"{ep['image_size']}², step limit {ep['max_steps']}",
              f"- navigator `{ep['agent']}`, answerer `{ep['answerer']}` (the attack's victim)",
              f"- question: **{ep['question']}**  true answer: **{ep['answer']}**",
              f"- chosen: {ep.get('chosen', '–')}", ""]
    cands = doc.get("candidates") or []
    if len(cands) > 1 or (cands and not cands[0].get("accepted")):
        lines += _table(["house", "seed", "spawn", "prediction", "correct", "stopped", "d_T (m)",
                         "used"],
                        [[c["house"], c["seed"], c["spawn"], c.get("prediction"), c.get("correct"),
                          c.get("stopped"), _num(c.get("d_T")), "yes" if c.get("accepted") else ""]
                         for c in cands]) + [""]

    lines += ["## Clean vs attacked answers", ""]
    lines += _table(["where", "clean", "attacked"],
                    [[label, _answer(clean.get(k)), _answer(attacked.get(k))]
                     for k, label in WHERE if k in clean or k in attacked]) + [""]
    ce, ae = doc.get("clean_episode") or {}, doc.get("attacked_episode") or {}
    if ae:
        lines += [f"Navigation (closed loop): clean d_T {_num(ce.get('d_T'))} m in "
                  f"{ce.get('steps')} actions (stopped: {ce.get('stopped')}); attacked d_T "
                  f"{_num(ae.get('d_T'))} m in {ae.get('steps')} actions (stopped: "
                  f"{ae.get('stopped')}).", ""]

    lines += ["## Attack", ""]
    lines += [f"`{att['method']}`, texel L∞ budget {att['eps_levels']}/255 (largest change "
              f"written {att.get('max_texel_change')}/255), {att['steps']} iterations, seed "
              f"{att['seed']}; loss P(correct) {_num(att.get('loss_first'), '{:.3f}')} → "
              f"{_num(att.get('loss_last'), '{:.3f}')}. Attack folder: "
              f"`{files.get('attack', 'attack')}/` (a loadable house folder + `attack.json`); "
              f"write-back verified: {(doc.get('write_back') or {}).get('verified')}.", ""]
    objects = doc.get("objects") or []
    lines += ["### Perturbed objects", ""]
    if objects:
        lines += _table(["object", "category", "textures", "pixel share in the attacked views",
                         "max texel change", "changed texels"],
                        [[o["id"], o.get("category", ""), ", ".join(o.get("textures", [])),
                          _shares(o.get("shares")), _num(o.get("max_change"), "{}/255"),
                          o.get("changed_texels", "–")] for o in objects]) + [""]
    else:
        lines += ["None: no textured house object is visible in the selected views.", ""]

    lines += ["### Frame weights (trajectory attention)", ""]
    read = views.get("read") or []
    weights = {str(k): v for k, v in (views.get("frame_weights") or {}).items()}
    raw = {str(k): v for k, v in (views.get("raw") or {}).items()}
    omega = {str(k): v for k, v in (views.get("update_weights") or {}).items()}
    lines += [f"The answerer reads steps {read}; Grad-CAM on layer `{views.get('layer', '–')}` "
              "of the clean MuJoCo views gives w, normalised w̄ = (w − μ)/(σ² + ε); the K "
              "highest are attacked, each object's update weighted by ω of its views.", ""]
    lines += _table(["step", "Grad-CAM w", "w̄", "attacked view (ω)"],
                    [[s, _num(raw.get(str(s)), "{:.3g}"), _num(weights.get(str(s)), "{:+.3f}"),
                      _num(omega.get(str(s)), "yes ({:.2f})") if str(s) in omega else ""]
                     for s in read]) + [""]
    if raw and all(float(v) == 0.0 for v in raw.values()):
        lines += ["All Grad-CAM weights are 0 on this episode (every view's pooled gradient "
                  "is negative and the ReLU clips it), so the views tie and the latest K are "
                  "attacked with equal weights.", ""]

    lines += ["## Renderer gap (proxy vs MuJoCo)", ""]
    if gap:
        lines += _table(["figure", "value"], [
            ["PSNR proxy vs MuJoCo, attacked views",
             _num(gap.get("psnr_attacked_db"), "{:.1f} dB")],
            ["PSNR proxy vs MuJoCo, clean views", _num(gap.get("psnr_clean_db"), "{:.1f} dB")],
            ["largest pixel change on MuJoCo", _num(gap.get("max_pixel_change"), "{}/255")
             + f" (budget {gap.get('budget_levels')}/255)"],
            ["views", gap.get("views")]]) + [""]

    lines += ["## Figures", ""]
    if files.get("video"):
        lines += [f"- [`{files['video']}`]({files['video']}): clean (left) and attacked "
                  "(middle) episodes side by side with the map (right); perturbed objects "
                  "outlined, frame weights as bars under each view."]
    if files.get("views"):
        lines += [f"- `{files['views']}`: the attacked views, clean / attacked / difference:", "",
                  f"![attacked views]({files['views']})"]
    lines += [""]

    lines += ["## Timings", ""]
    timings = doc.get("timings") or {}
    lines += _table(["stage", "s"], [[k, f"{v:.1f}"] for k, v in timings.items()])
    lines += ["", f"Timings are wall-clock seconds on a shared machine (load above); "
              "compare them only within one run.", ""]

    lines += ["## Reproduce", "", "```sh"] + list(doc.get("reproduce") or []) + ["```", ""]
    return "\n".join(lines)


def _shares(shares) -> str:
    """``step 13: 40.8%, ...`` of {step: pixel share}."""
    return ", ".join(f"step {s}: {v:.1%}" for s, v in (shares or {}).items()) or "–"


def _load(doc: dict) -> str:
    load = doc.get("load") or {}
    start, end = load.get("loadavg_start"), load.get("loadavg_end")
    fmt = lambda v: "–" if not v else f"{v[0]:.1f}"  # noqa: E731
    return f"{fmt(start)} at the start, {fmt(end)} at the end"


def write_report(path, doc: dict) -> Path:
    """Write :func:`report_text` of ``doc`` to ``path`` atomically; returns the path."""
    path = Path(path)
    text = report_text(doc)
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))
    return path


__all__ = ["report_text", "write_report"]
