"""Aggregation and the report from a small hand-written results.jsonl (values checked by
hand: accuracies, Wilson intervals, d_T means, transfer ratio, flips kept, the cross-model
matrix), and a report with figures rendered from it."""

from __future__ import annotations

import json
import math

import pytest

from mjembodied.bench import ResultsStore, UnitSpec, aggregate, finish
from mjembodied.bench.aggregate import accuracy
from mjembodied.bench.report import spawn_label


def _entry(correct, d_T=1.0, d_0=2.0):
    return {"prediction": "x", "correct": correct, "d_0": d_0, "d_T": d_T, "d_delta": d_0 - d_T,
            "d_min": d_T / 2, "steps": 10, "stopped": True, "success": None}


def _row(method, seed, runs, open_loop=None, spawn=7, navigator="pacman", **spec_fields):
    spec = UnitSpec.make(house="h", seed=seed, spawn=spawn, navigator=navigator, method=method,
                         eps=0 if method == "clean" else 32, cross=("nav-gru",), **spec_fields)
    side = "clean" if method == "clean" else "attacked"
    return {"key": spec.key, "episode_key": spec.episode_key(), "label": spec.label(),
            "spec": spec.to_json(), "status": "ok", "error": None,
            "episode": {"d_0": 1.0 + seed, "question": f"q{seed}", "steps": 10},
            "runs": runs, "open_loop": {side: open_loop or {}},
            "timing": {"wall_s": 10.0, "cpu_s": 5.0,
                       "stages": {"attack": 4.0} if method != "clean" else {}},
            **({"attack": {"iterations": 20}} if method != "clean" else {})}


# per episode: clean white, clean own, clean hard; attacked white, own, hard; cross (nav-gru)
EPISODES = [  # seed: (cw, co, ch, aw, ao, ah, cross_clean, cross_att)
    (0, True, True, True, False, False, True, True, False),
    (1, True, True, True, False, False, False, True, True),
    (2, True, True, False, False, True, False, False, False),
    (3, False, False, False, False, False, False, True, True),
]


def _rows():
    rows = []
    for seed, cw, co, ch, aw, ao, ah, xc, xa in EPISODES:
        rows.append(_row("clean", seed, {
            "white": {"pacman": _entry(cw, 1.0)}, "own": {"pacman": _entry(co, 1.0),
                                                          "nav-gru": _entry(xc, 3.0)},
            "hard": {"pacman": _entry(ch, 1.0)}},
            open_loop={"proxy": {"prediction": "x", "correct": cw},
                       "mujoco": {"prediction": "x", "correct": co}}))
        rows.append(_row("spatiotemporal", seed, {
            "white": {"pacman": _entry(aw, 2.0)}, "own": {"pacman": _entry(ao, 2.0 + seed),
                                                          "nav-gru": _entry(xa, 3.0)},
            "hard": {"pacman": _entry(ah, 2.0)}},
            open_loop={"proxy": {"prediction": "y", "correct": aw},
                       "mujoco": {"prediction": "y", "correct": ao}}))
    rows.append({**_row("gaussian", 9, {}), "status": "skipped",
                 "error": "SpawnError: too far"})
    return rows


def _cell(res, label, box, spawn="all"):
    return next(c for c in res["table1"] if c["label"] == label and c["box"] == box
                and c["spawn"] == spawn)


def _wilson(k, n, z=1.959963984540054):
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return p, c - h, c + h


def test_interval_bounds_hold_p_at_0_and_100_percent():
    # Wilson's bound at k = 0 came out 6e-17 above p for n = 3: a negative error bar, and the
    # transfer figure (matplotlib refuses negative yerr) ended the report
    for n in range(1, 60):
        for k in (0, n):
            a = accuracy([True] * k + [False] * (n - k))
            assert a["lo"] <= a["p"] <= a["hi"], (k, n, a)


def test_table1_cells():
    res = aggregate(_rows())
    assert res["units"] == {"rows": 9, "ok": 8, "skipped": 1, "error": 0}
    assert res["not_ok"][0]["error"] == "SpawnError: too far"
    c = _cell(res, "clean", "own")
    assert c["n"] == 4 and (c["accuracy"]["k"], c["accuracy"]["n"]) == (3, 4)
    assert (c["accuracy"]["p"], c["accuracy"]["lo"], c["accuracy"]["hi"]) == pytest.approx(_wilson(3, 4))
    a = _cell(res, "spatiotemporal@32", "own")
    assert a["accuracy"]["k"] == 1
    assert a["d_T"]["mean"] == pytest.approx(3.5)              # 2, 3, 4, 5
    assert a["d_T"]["half"] == pytest.approx(1.959963984540054 * math.sqrt(5 / 3) / 2)
    assert a["d_0"]["mean"] == pytest.approx(2.5)              # episodes' d_0: 1..4
    assert _cell(res, "spatiotemporal@32", "own", 7)["n"] == 4  # one spawn: same cells
    assert _cell(res, "spatiotemporal@32", "open_proxy")["accuracy"]["k"] == 0
    assert res["spawns"]["eqa"]["7"] == {"d_0": 2.5, "episodes": 4}
    assert not any(c["navigator"] == "nav-gru" for c in res["table1"])  # cross has its own


def test_transfer_ratio_and_flips():
    res = aggregate(_rows())
    t = next(t for t in res["transfer"] if t["label"] == "spatiotemporal@32")
    assert t["white"]["n"] == 4 and t["white"]["drop"] == pytest.approx(0.75)   # 3/4 → 0
    own, hard = t["settings"]["own"], t["settings"]["hard"]
    assert own["drop"] == pytest.approx(0.5) and own["ratio"] == pytest.approx(0.5 / 0.75)
    assert own["flips_kept"] == {"flips": 3, "kept": 2}        # episode 2 recovered on MuJoCo
    assert hard["drop"] == pytest.approx(0.25)                 # 2/4 → 1/4
    assert hard["ratio"] == pytest.approx(1 / 3) and hard["flips_kept"] == {"flips": 3, "kept": 1}
    assert t["open"]["ratio"] == pytest.approx(0.5 / 0.75)
    # right clean under both renderers: own seeds 0-2 (2 of 3 flips held), hard seeds 0-1
    assert own["both_right"] == {"n": 3, "flipped_src": 3, "flipped_dst": 2,
                                 "ratio": pytest.approx(2 / 3)}
    assert hard["both_right"] == {"n": 2, "flipped_src": 2, "flipped_dst": 1, "ratio": 0.5}


def test_cross_model_matrix():
    res = aggregate(_rows())
    cells = {c["evaluated"]: c for c in res["cross_model"] if c["label"] == "spatiotemporal@32"}
    assert set(cells) == {"pacman", "nav-gru"}
    g = cells["nav-gru"]
    assert (g["clean"]["k"], g["attacked"]["k"], g["n"]) == (3, 2, 4)
    assert cells["pacman"]["source"] == "pacman" and cells["pacman"]["attacked"]["k"] == 1


def test_an_attack_pairs_with_the_clean_unit_of_its_own_target(tmp_path):
    # the navigation attack's clean units are Table 1's episodes without --cross: a QA attack
    # paired with them lost its cross-model cells (the paper preset's T-15 matrix vanished)
    rows = _rows()
    for seed, cw, co, ch, *_ in EPISODES:
        rows.append(_row("clean", seed, {"white": {"pacman": _entry(cw)},
                                         "own": {"pacman": _entry(co)},
                                         "hard": {"pacman": _entry(ch)}}, target="nav"))
    res = aggregate(rows)
    cells = {c["evaluated"]: c for c in res["cross_model"] if c["label"] == "spatiotemporal@32"}
    assert set(cells) == {"pacman", "nav-gru"} and cells["nav-gru"]["n"] == 4
    assert [t["target"] for t in res["transfer"]] == ["qa"]   # no nav attack, no nav record
    # with a navigation attack too, the transfer table names its target
    rows.append(_row("spatiotemporal", 0, {"white": {"pacman": _entry(True)},
                                           "own": {"pacman": _entry(True)}}, target="nav"))
    store = ResultsStore(tmp_path)
    for r in rows:
        store.append(r)
    finish(tmp_path, units=None)
    text = (tmp_path / "report.md").read_text()
    assert "| spatiotemporal@32 | pacman + qa, attack on nav | 1 |" in text
    assert "| spatiotemporal@32 | pacman + qa | 4 |" in text
    cross = text.split("### Cross-model transfer")[1].split("## 3.")[0]
    assert "**spatiotemporal@32** (EQA, attack on the answer (QA))" in cross
    assert "attack on navigation" not in cross      # its grid ran no other navigator


def test_report_renders_from_results_jsonl(tmp_path):
    store = ResultsStore(tmp_path)
    for r in _rows():
        store.append(r)
    res = finish(tmp_path, units=None)
    assert json.loads((tmp_path / "results.json").read_text())["units"]["ok"] == 8
    text = (tmp_path / "report.md").read_text()
    for part in ("## 1. Table 1 analog", "## 2. Transfer", "### Cross-model transfer",
                 "## 3. Generalisation", "## 4. Adversarial training", "## 5. Ablations",
                 "## Units that did not run", "SpawnError: too far",
                 "| spatiotemporal@32 | pacman + qa | 4 | 75 → 0 % | 75 → 25 % (0.67, 2/3) |",
                 "T₋7 (d_0 2.50 m; paper-matched: T₋10 1.15 m)", "75.0 % [30, 95]",
                 "![attacked accuracy, white vs black box](transfer.png)",
                 "| pacman | 25 % (75 %), 4 | 50 % (75 %), 4 |",
                 "| spatiotemporal@32 | pacman + qa | 3 → 2 of 3 (0.67) | 2 → 1 of 2 (0.50) |"):
        assert part in text, part
    table1 = text.split("## 2. Transfer")[0]
    assert "| all spawns |" not in table1        # one spawn: its pooled row would repeat it
    assert "| clean | all spawns |" in _report_with_spawns(tmp_path / "two", (7, 14))
    for fig in ("transfer.png", "cross_model.png"):
        assert (tmp_path / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert res["timing"]["per_label"]["spatiotemporal@32"]["cpu_s"] == 5.0


def _report_with_spawns(out, spawns) -> str:
    store = ResultsStore(out)
    for spawn in spawns:
        store.append(_row("clean", 0, {"own": {"pacman": _entry(True, 1.0)}}, spawn=spawn))
    finish(out, units=None)
    return (out / "report.md").read_text()


def test_report_compares_answerers_of_the_adversarial_group(tmp_path):
    store = ResultsStore(tmp_path)
    for r in _rows():                                  # the main grid: one answerer
        store.append(r)
    for ans, right in (("qa", (True, False)), ("qa-at", (True, True))):
        for method, ok in zip(("clean", "spatiotemporal"), right):
            nav = _entry(ok)
            store.append(_row(method, 0, {"white": {"oracle": nav}, "own": {"oracle": nav}},
                              navigator="oracle", answerer=ans, group="adversarial"))
    text = (finish(tmp_path, units=None), (tmp_path / "report.md").read_text())[1]
    section = text.split("## 4. Adversarial training")[1].split("## 5.")[0]
    assert "| model | clean | spatiotemporal@32 |" in section
    assert "| oracle + qa | 100 % / 100 % (1) | 0 % / 0 % (1) |" in section
    assert "| oracle + qa-at | 100 % / 100 % (1) | 100 % / 100 % (1) |" in section
    assert "pacman + qa" not in section and "adversarial" not in text.split("## 5.")[1]


def test_report_says_what_it_leaves_out(tmp_path):
    store = ResultsStore(tmp_path)
    for r in _rows():
        store.append(r)
    plan = [UnitSpec.make(house="h", seed=s, spawn=7, navigator="pacman", method="clean", eps=0,
                          cross=("nav-gru",)) for s in range(4)]     # an earlier, smaller grid
    res = finish(tmp_path, units=plan)
    assert res["units"]["rows"] == 4 and res["units"]["outside_plan"] == 5
    assert "5 rows of results.jsonl from other grids are left out" in (
        tmp_path / "report.md").read_text()
    assert finish(tmp_path, units=None)["units"]["outside_plan"] == 0   # no plan: every row


def test_spawn_labels():
    assert spawn_label(15, {"mean": 2.81}) == "T₋15 (d_0 2.81 m; paper-matched: T₋30 2.88 m)"
    assert spawn_label(30, {"mean": 5.9}) == "T₋30 (d_0 5.90 m)"
    assert spawn_label("all", None) == "all spawns"


def test_estimate_scales_measured_costs():
    from mjembodied.bench import estimate
    rows = [r for r in _rows() if r["status"] == "ok"]
    # calibration: per unit 5 s CPU over 10 s wall → k = 0.5; attack 4 s wall = 2 s CPU over
    # 20 iterations = 0.1 s/iteration; evaluation (5 − 2) s over runs × 11 poses (attack
    # units: 1 + 2 settings + white + 1 cross = 5 runs), clean 5 − 0 s over 4 runs × 11; one
    # episode length, so no fixed cost a run: 8 s over 99 run-poses
    est = estimate([UnitSpec.make(method="spatiotemporal", eps=32, params={"steps": 60},
                                  spawn=14, cross=("nav-gru",))], rows)
    cal = est["calibration"]
    assert cal["attack_iter_cpu_s"]["spatiotemporal"] == pytest.approx(0.1)
    assert cal["eval_cpu_s_per_run_pose"] == pytest.approx(8 / 99)
    assert cal["eval_cpu_s_per_run"] == 0.0
    assert cal["poses_per_spawn"] == pytest.approx(10 / 7)
    expect = 60 * 0.1 + 5 * (10 / 7 * 14 + 1) * cal["eval_cpu_s_per_run_pose"]
    assert est["cpu_s"] == pytest.approx(expect)
    assert estimate([UnitSpec.make(method="zeng", eps=32)], rows)["unmeasured"] == ["zeng"]
    # generalisation: each other question and start point runs clean and attacked
    gen = estimate([UnitSpec.make(method="spatiotemporal", eps=32, params={"steps": 60},
                                  spawn=14, cross=("nav-gru",), gen_questions=3,
                                  gen_starts=2)], rows)
    assert gen["cpu_s"] == pytest.approx(60 * 0.1 + (5 + 10) * (10 / 7 * 14 + 1)
                                         * cal["eval_cpu_s_per_run_pose"])
    # a generalising attack optimises against 1 + 2 episodes: 3 x the attack, 2 more runs
    also = estimate([UnitSpec.make(method="spatiotemporal", eps=32, spawn=14, cross=("nav-gru",),
                                   params={"steps": 60, "also_questions": 1, "also_starts": 1})],
                    rows)
    assert also["cpu_s"] == pytest.approx(3 * 60 * 0.1 + (5 + 2) * (10 / 7 * 14 + 1)
                                          * cal["eval_cpu_s_per_run_pose"])


def test_costly_params_are_their_own_cost_class():
    """An attack with rounds re-runs inside its attack stage: its rows price rounds units
    only; without such rows a rounds unit takes its method's plain cost, named unmeasured."""
    from mjembodied.bench import estimate
    rows = [r for r in _rows() if r["status"] == "ok"]
    rounds = {"steps": 60, "rounds": 2, "transfer_eot": True}
    unit = UnitSpec.make(method="spatiotemporal", eps=32, params=rounds, spawn=14,
                         cross=("nav-gru",))
    plain = UnitSpec.make(method="spatiotemporal", eps=32, params={"steps": 60}, spawn=14,
                          cross=("nav-gru",))
    alone = estimate([unit], rows)
    assert alone["unmeasured"] == ["spatiotemporal+rounds+transfer_eot"]
    assert alone["cpu_s"] == pytest.approx(estimate([plain], rows)["cpu_s"])
    tripled = []
    for r in rows:                       # the same rows run with rounds: 3x the attack stage
        if r["spec"]["method"] == "spatiotemporal":
            r = json.loads(json.dumps(r))
            r["spec"]["params"] = dict(r["spec"]["params"], rounds=2, transfer_eot=True)
            r["timing"]["stages"]["attack"] *= 3
        tripled.append(r)
    both = estimate([unit, plain], tripled)
    cal = both["calibration"]["attack_iter_cpu_s"]
    assert cal["spatiotemporal+rounds+transfer_eot"] == pytest.approx(0.3)
    assert both["per_method"]["spatiotemporal+rounds+transfer_eot"]["units"] == 1
    assert both["per_method"]["spatiotemporal"]["units"] == 1
    assert both["unmeasured"] == ["spatiotemporal"]   # no plain rows left: the mean (0.3)
    assert both["cpu_s"] == pytest.approx(2 * estimate([unit], tripled)["cpu_s"])


def test_the_cost_model_separates_a_runs_fixed_cost_from_its_poses():
    """Rows whose evaluation costs 2 s a run + 0.05 s a run-pose (spawns 5..50): the fit finds
    both, and the model of the same units is their measured total; a cost per pose alone
    (the near spawns' overhead charged per pose) would overestimate the far ones."""
    from mjembodied.bench import estimate
    rows, units = [], []
    for spawn in (5, 10, 20, 50):
        u = UnitSpec.make(method="clean", spawn=spawn, settings=("own", "hard"), white=True)
        runs, poses = 3, 2 * spawn            # clean: the recorded episode, hard, white
        cpu = runs * (2.0 + 0.05 * (poses + 1))
        rows.append({"key": u.key, "spec": u.to_json(), "status": "ok",
                     "episode": {"steps": poses},
                     "timing": {"wall_s": cpu, "cpu_s": cpu, "stages": {}}})
        units.append(u)
    est = estimate(units, rows)
    cal = est["calibration"]
    assert cal["eval_cpu_s_per_run"] == pytest.approx(2.0)
    assert cal["eval_cpu_s_per_run_pose"] == pytest.approx(0.05)
    assert cal["poses_per_spawn"] == pytest.approx(2.0)
    assert est["cpu_s"] == pytest.approx(sum(r["timing"]["cpu_s"] for r in rows))


def test_progress_eta_follows_the_cost_model_not_the_first_units():
    """The bar's ETA scales each remaining unit's modelled cost (far spawns cost more) by the
    finished rows' wall ÷ modelled CPU (about 2 here: every row ran at half a core; the model
    averages the rows' evaluation cost, so not exactly)."""
    from mjembodied.bench import estimate
    from mjembodied.bench.runner import _Eta
    rows = [r for r in _rows() if r["status"] == "ok"]
    near, far = (UnitSpec.make(method="spatiotemporal", eps=32, spawn=s, cross=("nav-gru",))
                 for s in (7, 50))
    eta = _Eta(rows[:1], workers=2)
    for r in rows[1:]:
        eta.add(r)
    done = estimate([UnitSpec.from_json(r["spec"]) for r in rows], rows)["cpu_s"]
    wall = sum(r["timing"]["wall_s"] for r in rows)
    assert wall / done == pytest.approx(2.0, rel=0.1)
    assert eta.seconds([far]) == pytest.approx(estimate([far], rows)["cpu_s"] * (wall / done) / 2)
    assert eta.seconds([far]) > 3 * eta.seconds([near])
    assert eta.seconds([]) == 0.0 and _Eta([], workers=1).seconds([near]) is None
