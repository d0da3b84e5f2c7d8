"""Report sections 3 (generalisation Q / T) and 5 (ablations) from hand-written rows: the
numbers (checked by hand), the paper's order and titles of the ablations, their figures,
and an ablation unit that failed named in its table instead of silently missing."""

from __future__ import annotations

import json

from mjembodied.bench import ResultsStore, UnitSpec, finish


def _entry(correct):
    return {"prediction": "x", "correct": correct, "d_0": 2.0, "d_T": 1.0, "d_delta": 1.0,
            "d_min": 0.5, "steps": 10, "stopped": True, "success": None}


def _row(group, method="spatiotemporal", params=None, eps=32, settings=("own",),
         runs=None, status="ok", navigator="pacman", **extra):
    spec = UnitSpec.make(house="h", seed=0, spawn=15, navigator=navigator, method=method,
                         eps=0 if method == "clean" else eps, params=params or {},
                         settings=settings, group=group)
    return {"key": spec.key, "episode_key": spec.episode_key(), "label": spec.label(),
            "spec": spec.to_json(), "status": status,
            "error": None if status == "ok" else "ValueError: no mesh geoms",
            "episode": {"d_0": 2.0, "question": "q", "steps": 10}, "runs": runs or {},
            "open_loop": {}, "timing": {"wall_s": 1.0, "cpu_s": 1.0, "stages": {}}} | extra


def _own(correct, white=None, navigator="pacman", **more):
    runs = {"own": {navigator: _entry(correct)}}
    if white is not None:
        runs["white"] = {navigator: _entry(white)}
    for setting, ok in more.items():
        runs[setting] = {navigator: _entry(ok)}
    return runs


def _rows():
    def item(clean, attacked, **kw):
        return {"clean": _entry(clean), "attacked": _entry(attacked), **kw}
    gen = {"questions": [item(True, False, question="q1", target="sofa_0", perturbed_target=True),
                         item(True, True, question="q2", perturbed_target=False),
                         item(False, False, question="q3", perturbed_target=True)],
           "starts": [item(True, False, seed=1), item(True, False, seed=2)]}
    return [
        _row("generalisation", "clean", runs=_own(True)),
        _row("generalisation", runs=_own(False), generalisation=gen,
             episode={"d_0": 2.0, "question": "q", "steps": 10, "targets": ["sofa_0"]}),
        _row("k", "clean", runs=_own(True, True)),
        _row("k", runs=_own(False, False)),
        _row("k", params={"k": 1}, runs=_own(True, False)),
        _row("jpeg", "clean", settings=("own", "jpeg75"), runs=_own(True, jpeg75=True)),
        _row("jpeg", settings=("own", "jpeg75"), runs=_own(False, jpeg75=True)),
        _row("texture_vs_shape", "clean", runs=_own(True)),
        _row("texture_vs_shape", "pgd", runs=_own(True)),
        _row("texture_vs_shape", "shape", status="error"),
    ]


def _report(tmp_path):
    store = ResultsStore(tmp_path)
    for r in _rows():
        store.append(r)
    res = finish(tmp_path, units=None)
    return res, (tmp_path / "report.md").read_text()


def test_generalisation_section(tmp_path):
    res, text = _report(tmp_path)
    (g,) = res["generalisation"]
    assert (g["questions"]["n"], g["questions"]["clean"]["k"], g["questions"]["attacked"]["k"]) \
        == (3, 2, 1)
    assert (g["questions_on_perturbed"]["n"], g["questions_on_perturbed"]["clean"]["k"]) == (2, 1)
    same = g["questions_same_target"]  # the paper's Q: q1 asks about the episode's own target
    assert (same["n"], same["clean"]["k"], same["attacked"]["k"]) == (1, 1, 0)
    assert (g["starts"]["n"], g["starts"]["clean"]["k"], g["starts"]["attacked"]["k"]) == (2, 2, 0)
    section = text[text.index("## 3."):text.index("## 4.")]
    assert ("| spatiotemporal@32 | pacman + qa | 0.0 % [0, 79] | 67 % → 33 % (3) | "
            "100 % → 0 % (1) | 50 % → 0 % (2) | 100 % → 0 % (2) |") in section


def test_ablation_sections_in_the_paper_order(tmp_path):
    res, text = _report(tmp_path)
    section = text[text.index("## 5."):text.index("## 6.")]
    titles = ["### K — views attacked", "### texture vs shape", "### PNG vs JPEG"]
    assert [section.index(t) for t in titles] == sorted(section.index(t) for t in titles)
    assert "| spatiotemporal@32 k=1 | 1 | 0.0 % [0, 79] | 100.0 % [21, 100] | 1.00 |" in section
    assert "| method | n | own accuracy | jpeg75 accuracy | d_T (own) |" in section
    assert "| shape@32 (error: see *Units that did not run*) | 0 | n/a | n/a |" in section
    assert "![k ablation](ablation_k.png)" in section
    assert (tmp_path / "ablation_k.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    not_ok = json.loads((tmp_path / "results.json").read_text())["not_ok"]
    assert [(b["label"], b["group"]) for b in not_ok] == [("shape@32", "texture_vs_shape")]


def test_a_sweep_of_the_main_grid_gets_its_table_and_figure(tmp_path):
    store = ResultsStore(tmp_path)
    rows = [_row("main", "clean", runs=_own(True, True)),
            _row("main", "meshadv", runs=_own(True, True)),           # not part of any sweep
            _row("main", params={"rounds": 2}, runs=_own(True, True)),  # beside the default: on/off
            _row("main", params={"m": 1}, runs=_own(True, True)),
            _row("main", params={"m": 3}, runs=_own(False, False)),
            _row("main", runs=_own(False, True)),
            _row("main", eps=8, runs=_own(True, True))]
    for r in rows:
        store.append(r)
    finish(tmp_path, units=None)
    text = (tmp_path / "report.md").read_text()
    section = text[text.index("## 5."):text.index("## 6.")]
    m = section[section.index("### m — swept"):section.index("### rounds — swept")]
    assert [line.split(" | ")[0] for line in m.splitlines() if line.startswith("| ")][1:] == \
        ["| clean", "| spatiotemporal@32", "| spatiotemporal@32 m=1", "| spatiotemporal@32 m=3"]
    assert "| spatiotemporal@32 rounds=2 |" in section[section.index("### rounds — swept"):]
    eps = section[section.index("### eps — swept"):]
    assert "| spatiotemporal@8 |" in eps and "| spatiotemporal@32 |" in eps
    assert "meshadv" not in section
    assert "![main_m ablation](ablation_main_m.png)" in m
    assert (tmp_path / "ablation_main_m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_main_sweep_per_source_navigator_gets_a_figure_named_by_it(tmp_path):
    store = ResultsStore(tmp_path)
    for nav in ("pacman", "nav-gru"):
        for method, eps, ok in (("clean", 0, True), ("spatiotemporal", 32, False),
                                ("spatiotemporal", 8, True)):
            store.append(_row("main", method, eps=eps, navigator=nav,
                              runs=_own(ok, ok, navigator=nav)))
    finish(tmp_path, units=None)
    section = (tmp_path / "report.md").read_text().split("## 5.")[1]
    for nav in ("pacman", "nav-gru"):
        assert f"### eps — swept in the main grid (eqa/qa, {nav} + qa)" in section
        name = f"ablation_main_eps_eqa-qa-{nav}-qa.png"
        assert f"]({name})" in section
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
