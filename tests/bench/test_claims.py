"""The report's opening table of the paper's claims, from hand-written rows run through the
store, the aggregate and the report (the verdicts and figures checked by hand), and the claims
whose units did not run said so rather than counted as held."""

from __future__ import annotations

from mjembodied.bench import ResultsStore, UnitSpec, finish
from mjembodied.bench.claims import claims

BOXES = ("white", "own", "shadows_msaa", "hard")
RECIPE = {"rounds": 2, "transfer_eot": True}


def _entry(correct):
    return {"prediction": "x", "correct": correct, "d_0": 2.0, "d_T": 1.0, "d_delta": 1.0,
            "d_min": 0.5, "steps": 10, "stopped": True, "success": None}


def _row(method, seed, spawn, right, eps=32, params=None, group="main", navigator="pacman",
         answerer="qa"):
    """``right``: box -> whether the answer is right (``True`` for every box)."""
    spec = UnitSpec.make(house="h", seed=seed, spawn=spawn, navigator=navigator,
                         answerer=answerer, method=method, eps=0 if method == "clean" else eps,
                         params=params or {}, settings=BOXES[1:], group=group)
    ok = right if isinstance(right, dict) else dict.fromkeys(BOXES, right)
    return {"key": spec.key, "episode_key": spec.episode_key(), "label": spec.label(),
            "spec": spec.to_json(), "status": "ok", "error": None,
            "episode": {"d_0": 2.0, "question": f"q{seed}", "steps": 10},
            "runs": {b: {navigator: _entry(v)} for b, v in ok.items()}, "open_loop": {},
            "timing": {"wall_s": 1.0, "cpu_s": 1.0, "stages": {}}}


def _main_rows():
    rows = []
    for spawn in (7, 15):
        for seed in range(4):
            rows += [_row(m, seed, spawn, True) for m in ("clean", "meshadv", "zeng")]
            # one attacked answer stays right at T-15 under the hard black box: 25 % there
            hard_right = spawn == 15 and seed == 0
            rows.append(_row("spatiotemporal", seed, spawn, params=RECIPE,
                             right={**dict.fromkeys(BOXES, False), "hard": hard_right}))
            rows.append(_row("spatiotemporal", seed, spawn, seed % 2 == 0, eps=8, params=RECIPE))
    return rows


def _report(tmp_path, rows):
    store = ResultsStore(tmp_path)
    for r in rows:
        store.append(r)
    res = finish(tmp_path, units=None)
    return {c["claim"].split(" ")[0] + str(i): c for i, c in enumerate(claims(res))}, \
        (tmp_path / "report.md").read_text()


def test_main_grid_claims_and_the_rest_not_run(tmp_path, capsys):
    got, text = _report(tmp_path, _main_rows())
    rows = list(got.values())
    white, black, low, ratio, beats, nav, evr, gen_q, gen_t, at, k = rows
    assert white["holds"] is True and white["here"] == "T₋7 0.0, T₋15 0.0 % (n 4 each)"
    assert black["holds"] is False
    assert "hard: T₋7 0.0, T₋15 25.0 %" in black["here"]
    assert low["holds"] is False and "T₋7 50.0, T₋15 50.0 %" in low["here"]
    # pooled over both spawns: proxy drop 8/8, hard drop 7/8 -> 0.88 under the 0.9 goal
    assert ratio["holds"] is False
    assert "own 1.00 (8/8 flips kept)" in ratio["here"] and "hard 0.88 (7/8" in ratio["here"]
    # every margin is 100 points but T-15 hard: 75 -- all over 10
    assert beats["holds"] is True
    assert "meshadv: least 75.0 points (T₋15 hard), under 10 in 0 of 8" in beats["here"]
    for r in (nav, evr, gen_q, gen_t, at, k):
        assert r["holds"] is None and r["here"] == "not run yet", r
    head = text[text.index("## The paper's claims"):text.index("## 1.")]
    assert "2 hold, 3 do not, 6 not run yet" in head
    assert "| spatiotemporal 32/255 ≤ 5 % white box at every spawn (QA after pacman) |" in head
    from mjembodied.cli import main
    capsys.readouterr()
    assert main(["benchmark", "--report-only", "--out", str(tmp_path)]) == 0
    assert "the paper's claims: 2 hold, 3 do not, 6 not run yet (report.md, first table)\n" \
        in capsys.readouterr().out


def test_adversarial_training_and_k_claims(tmp_path):
    rows = []
    for seed in range(4):
        for ans, attacked_right in (("qa", False), ("qa-at", seed == 0)):
            rows += [_row("clean", seed, 15, True, group="adversarial", navigator="oracle",
                          answerer=ans),
                     _row("spatiotemporal", seed, 15, attacked_right, group="adversarial",
                          navigator="oracle", answerer=ans)]
        rows += [_row("clean", seed, 15, True, group="k", navigator="oracle", eps=8),
                 _row("spatiotemporal", seed, 15, seed < 2, group="k", navigator="oracle", eps=8),
                 _row("spatiotemporal", seed, 15, seed < 1, group="k", navigator="oracle", eps=8,
                      params={"k": 5})]
    got, _ = _report(tmp_path, rows)
    at, k = list(got.values())[-2:]
    assert at["holds"] is True   # 25 % under attack, no clean accuracy lost
    assert at["here"].startswith("qa-at 25.0 % under attack (qa 0.0 %); clean 100.0 against "
                                 "100.0 %, 0.0 points lost; n 4")
    assert k["holds"] is False   # K = 3 at 50 %, K = 5 at 25 %
    assert k["here"] == "K 3: 50.0, 5: 25.0 % (n 4, MuJoCo own); K = 3 is 25.0 points behind K = 5"
