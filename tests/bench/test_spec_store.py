"""Unit specs, their keys, black-box settings, grids and the results store (no simulation)."""

from __future__ import annotations

import json

import pytest

from mjembodied.bench import Grid, ResultsStore, UnitSpec, all_units, preset, read_rows
from mjembodied.bench.settings import Setting, canonical_setting, parse_setting


def test_key_is_stable_and_follows_every_field():
    a = UnitSpec.make(method="pgd", eps=16, params={"steps": 5, "alpha": 0.1})
    b = UnitSpec.make(eps=16, params={"alpha": 0.1, "steps": 5}, method="pgd")
    assert a == b and a.key == b.key and len(a.key) == 16
    # the key survives the JSON round trip a results row makes
    assert UnitSpec.from_json(json.loads(json.dumps(a.to_json()))).key == a.key
    for change in ({"eps": 8}, {"seed": 1}, {"spawn": 7}, {"params": {"steps": 6, "alpha": 0.1}},
                   {"settings": ("own",)}, {"navigator": "nav-gru"}, {"group": "k"},
                   {"answerer": "qa@/tmp/at.pt"}, {"question": "what color is the sofa?"}):
        assert UnitSpec.make(**{**a.to_json(), **change}).key != a.key, change


def test_normalisation():
    c = UnitSpec.make(method="clean", eps=32, params={"steps": 3}, gen_questions=2,
                      cross=("pacman", "nav-gru", "nav-gru"))
    assert (c.eps, c.params, c.gen_questions) == (0, (), 0)   # clean: no budget, no params
    assert c.cross == ("nav-gru",)                            # the main navigator left out
    assert UnitSpec.make(task="evr").target == "evr"
    assert UnitSpec.make(settings=("jpeg75+shadows",)).settings == ("shadows+jpeg75",)
    # params keep nested values through the JSON round trip
    p = UnitSpec.make(method="pgd", params={"objects": ["a", "b"], "w": {"x": 1}})
    assert p.to_json()["params"] == {"objects": ["a", "b"], "w": {"x": 1}}
    assert UnitSpec.from_json(p.to_json()) == p
    assert p.episode_key() == c.episode_key()  # same episode, other method
    assert UnitSpec.make(method="spatiotemporal", eps=32, params={"k": 1, "steps": 20}).label() \
        == "spatiotemporal@32 k=1"
    with pytest.raises(ValueError, match="unknown unit field"):
        UnitSpec.make(bogus=1)
    with pytest.raises(ValueError, match="unknown task"):
        UnitSpec.make(task="eqq")


def test_settings():
    assert parse_setting("own") == Setting()
    assert parse_setting("hard") == Setting(True, 4, 75)
    assert parse_setting("msaa8+jpeg50") == Setting(False, 8, 50)
    assert parse_setting("hard").env_kwargs() == {"shadows": True, "msaa": 4}
    assert canonical_setting("jpeg75+msaa4+shadows") == "hard"
    assert canonical_setting("png") == "own"
    for bad in ("shadow", "jpeg0", "jpeg101", "msaa"):
        with pytest.raises(ValueError, match="unknown black-box setting"):
            parse_setting(bad)


def test_grid_units_share_episodes_and_add_clean():
    g = Grid(houses=("h1", "h2"), spawns=(7, 10), episodes=2, navigators=("pacman",),
             methods=("pgd",), eps=(8, 16), params={"pgd": {"steps": 3}})
    units = g.units()
    assert len(units) == 2 * 2 * 2 * (1 + 2)                 # clean added, pgd at two budgets
    assert len({u.key for u in units}) == len(units)
    per_episode = {}
    for u in units:
        per_episode.setdefault(u.episode_key(), []).append(u.label())
    assert all(v == ["clean", "pgd@8", "pgd@16"] for v in per_episode.values())
    assert {u.seed for u in units} == {0, 1}
    # variants and duplicates across grids
    k = Grid(methods=("spatiotemporal",), variants=(("k=1", {"k": 1}),), group="k")
    assert [u.label() for u in k.units()] == ["clean", "spatiotemporal@32", "spatiotemporal@32 k=1"]
    assert len(all_units([k, k])) == 3


def test_presets():
    quick = all_units(preset("quick"))
    assert {u.method for u in quick} == {"clean", "gaussian", "pgd", "spatiotemporal"}
    assert {u.spawn for u in quick} == {7, 10} and len(quick) == 24
    paper = preset("paper")
    main = [u for u in all_units(paper) if u.group == "main" and u.task == "eqa" and u.target == "qa"]
    assert {u.spawn for u in main} == {7, 15, 29, 10, 30, 50}
    assert {u.navigator for u in main} == {"pacman", "nav-gru", "nav-react", "vis-vgg"}
    # Table 1 runs the headline's closed-loop recipe; the navigation attack the plain attack
    attacked = [u for u in main if u.method == "spatiotemporal"]
    assert {u.eps for u in attacked} == {8, 32}
    assert all(dict(u.params) == {"rounds": 2, "transfer_eot": True} for u in attacked)
    nav = [u for u in all_units(paper) if u.target == "nav" and u.method != "clean"]
    assert nav and all("rounds" not in dict(u.params) for u in nav)
    robust = [u for u in all_units(paper) if u.group == "adversarial"]
    assert {u.answerer for u in robust} == {"qa", "qa-gt", "qa-at"} and len(robust) == 12 * 2 * 3 * 3
    over = preset("paper", navigators=("pacman",))
    assert over[0].navigators == ("pacman",) and over[2].navigators == ("oracle",)  # EVR kept
    with pytest.raises(ValueError, match="did you mean 'quick'"):
        preset("quik")


def _row(key, **extra):
    return {"key": key, "spec": {"method": "clean"}, "status": "ok", **extra}


def test_store_appends_reads_and_never_repeats(tmp_path):
    store = ResultsStore(tmp_path)
    assert store.append(_row("a", x=1.5, nan=float("nan")))
    assert not store.append(_row("a", x=2))                   # a key is written once
    assert store.append(_row("b"))
    rows = read_rows(tmp_path / "results.jsonl")
    assert [r["key"] for r in rows] == ["a", "b"] and rows[0]["x"] == 1.5
    assert rows[0]["nan"] is None                            # NaN stored as null (valid JSON)
    assert ResultsStore(tmp_path).done == {"a", "b"}          # a new store sees them
    with pytest.raises(ValueError, match="needs its unit 'key'"):
        store.append({"status": "ok"})


def test_store_cuts_a_killed_write_and_resumes(tmp_path):
    path = tmp_path / "results.jsonl"
    store = ResultsStore(tmp_path)
    store.append(_row("a"))
    full = json.dumps(_row("b"))
    with open(path, "a") as f:                                # killed halfway through a line
        f.write(full[: len(full) // 2])
    assert [r["key"] for r in read_rows(path)] == ["a"]       # the partial line is not a row
    store = ResultsStore(tmp_path)                            # reopening cuts it off
    assert path.read_text().count("\n") == 1 and store.done == {"a"}
    store.append(_row("b"))
    assert [r["key"] for r in read_rows(path)] == ["a", "b"]
    # a duplicate key written by hand keeps its first row
    with open(path, "a") as f:
        f.write(json.dumps(_row("a", late=True)) + "\n")
    assert [r.get("late") for r in read_rows(path)] == [None, None]
    # damage in the middle is named, not skipped
    path.write_text(json.dumps(_row("a")) + "\n{oops\n" + json.dumps(_row("c")) + "\n")
    with pytest.raises(ValueError, match="results.jsonl:2 is not a JSON row"):
        read_rows(path)
