"""``mjembodied benchmark`` options: errors a user can act on, the grid the options build,
``--estimate`` (no simulation here)."""

from __future__ import annotations

import json

import pytest

from mjembodied.cli import build_parser, main


def _grids(*argv):
    from mjembodied.commands.benchmark import grids_from_args
    return grids_from_args(build_parser().parse_args(["benchmark", *argv, "--out", "x"]))


def test_options_build_the_grid():
    (g,) = _grids("--task", "nav", "--houses", "eval:2", "--spawns", "7,15", "--models",
                  "pacman,nav-gru", "--methods", "spatiotemporal", "--eps", "8,32", "--steps", "5",
                  "--param", "spatiotemporal.k=1", "--settings", "own,jpeg50", "--cross", "all")
    assert (g.task, g.target, g.spawns, g.eps) == ("eqa", "nav", (7, 15), (8, 32))
    assert g.houses == ("eval_10000", "eval_10001")
    assert g.params == {"spatiotemporal": {"k": 1, "steps": 5}}
    assert g.cross == ("pacman", "nav-gru", "nav-react", "vis-vgg")
    units = g.units()
    assert {u.label() for u in units} == {"clean", "spatiotemporal@8 k=1", "spatiotemporal@32 k=1"}
    assert all(u.settings == ("own", "jpeg50") for u in units)
    (evr,) = _grids("--task", "evr")
    assert evr.navigators == ("oracle",) and evr.spawns == (6,)
    assert evr.units()[0].answerer == "evr"
    quick = _grids("--preset", "quick", "--episodes", "1")
    assert quick[0].episodes == 1 and quick[0].spawns == (7, 10)


def test_a_group_of_a_preset_keeps_its_units_keys():
    from mjembodied.bench.grid import all_units
    whole = {u.key for u in all_units(_grids("--preset", "paper"))}
    part = all_units(_grids("--preset", "paper", "--group", "generalisation,k"))
    assert {u.group for u in part} == {"generalisation", "k"} and len(part) == 72 + 144
    assert {u.key for u in part} <= whole


def test_sweep_runs_each_value_once_beside_the_other_methods():
    from mjembodied.bench.grid import all_units
    grids = _grids("--methods", "meshadv,spatiotemporal", "--param", "spatiotemporal.rounds=2",
                   "--sweep", "spatiotemporal.m=1,3,default", "--sweep", "spatiotemporal.k=2")
    labels = [u.label() for u in all_units(grids)]
    assert sorted(labels) == ["clean", "meshadv@32", "spatiotemporal@32 k=2 rounds=2",
                              "spatiotemporal@32 m=1 rounds=2", "spatiotemporal@32 m=3 rounds=2",
                              "spatiotemporal@32 rounds=2"]
    with pytest.raises(SystemExit):  # argparse: usage and the expected form on stderr
        _grids("--sweep", "spatiotemporal.k=")


@pytest.mark.parametrize("argv, message", [
    (["--sweep", "zeng.k=1,2"], "'zeng' is not among --methods"),
    (["--methods", "clean,spatiotemporl"], "did you mean 'spatiotemporal'"),
    (["--models", "pacmn"], "did you mean 'pacman'"),
    (["--houses", "eval:0"], "expected eval:N with N >= 1"),
    (["--settings", "shadow"], "unknown black-box setting 'shadow'"),
    (["--estimate", "--preset", "ci"], "--costs: no results.jsonl"),
    (["--preset", "paper", "--group", "generalisaton"], "did you mean 'generalisation'"),
    (["--group", "main"], "give --preset too"),
    (["--shard", "2/2"], "--shard: expected I/N with 0 <= I < N"),
    (["--shard", "a/b"], "--shard: expected I/N"),
    (["--merge", "nowhere"], "--merge: no results.jsonl in nowhere"),
    (["--merge", "nowhere", "--shard", "0/2"], "without --shard, --sample or --limit"),
])
def test_bad_options_are_user_errors(argv, message, tmp_path, capsys):
    assert main(["benchmark", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err, err
    assert not (tmp_path / "o").exists()


def test_estimate_from_measured_rows(tmp_path, capsys):
    from mjembodied.bench import ResultsStore, UnitSpec
    store = ResultsStore(tmp_path / "costs")
    for method, iters in (("clean", 0), ("pgd", 5)):
        spec = UnitSpec.make(method=method, eps=0 if method == "clean" else 32, spawn=7)
        store.append({"key": spec.key, "spec": spec.to_json(), "label": spec.label(),
                      "status": "ok", "episode": {"steps": 9},
                      "attack": {"iterations": iters} if iters else None,
                      "timing": {"wall_s": 8.0, "cpu_s": 4.0,
                                 "stages": {"attack": 2.0} if iters else {}}})
    assert main(["benchmark", "--preset", "ci", "--estimate", "--costs", str(tmp_path / "costs"),
                 "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("3 units; estimated ") and "gaussian" in out
    assert "not measured" in out and "gaussian" in out.split("not measured")[1]
    assert not (tmp_path / "o").exists()                        # nothing run, nothing written
    assert json.loads((tmp_path / "costs" / "results.jsonl").read_text().splitlines()[0])["key"]


def test_a_sample_is_uniform_seeded_and_scales_to_the_grid():
    from mjembodied.bench import UnitSpec
    from mjembodied.bench.sample import sample, sampled_estimate
    units = [UnitSpec.make(method="clean", spawn=s, seed=e) for s in range(1, 11) for e in range(10)]
    a = sample(units, 20, seed=3)
    assert a == sample(units, 20, seed=3) and a != sample(units, 20, seed=4)
    assert len({u.key for u in a}) == 20 and a == [u for u in units if u in a]  # plan order
    assert sample(units, 500) == units
    # every unit costs its spawn: the sample's mean x 100, the interval around it
    rows = [{"key": u.key, "timing": {"cpu_s": float(u.spawn)}} for u in a]
    est = sampled_estimate(units, 20, 3, rows + [{"key": "other", "timing": {"cpu_s": 1e6}}],
                           workers=2)
    mean = sum(u.spawn for u in a) / 20
    assert est["measured"] == 20 and est["cpu_s"] == pytest.approx(100 * mean)
    lo, hi = est["cpu_ci"]
    assert lo < 550 < hi and hi - lo < 400 and est["wall_s"] == pytest.approx(50 * mean)
    with pytest.raises(ValueError, match="only 1 of the 20 sampled units are measured"):
        sampled_estimate(units, 20, 3, rows[:1])
    with pytest.raises(ValueError, match="--sample must be >= 1"):
        sample(units, 0)


def test_shards_are_disjoint_balanced_seeded_and_cover_the_grid():
    from mjembodied.bench import UnitSpec
    from mjembodied.bench.shard import shard
    units = [UnitSpec.make(method=m, spawn=s) for m in ("clean", "pgd", "gaussian")
             for s in range(1, 34)]
    parts = [shard(units, i, 4) for i in range(4)]
    assert sorted(len(p) for p in parts) == [24, 25, 25, 25]
    keys = [u.key for p in parts for u in p]
    assert len(set(keys)) == len(units) and set(keys) == {u.key for u in units}
    assert all(p == [u for u in units if u in p] for p in parts)         # plan order
    assert parts[1] == shard(units, 1, 4) and parts[1] != shard(units, 1, 4, seed=1)
    assert all(len({u.method for u in p}) == 3 for p in parts)           # not one method each
    with pytest.raises(ValueError, match="need 0 <= index < count"):
        shard(units, 4, 4)


def test_estimate_counts_the_units_already_run_into_out(tmp_path, capsys):
    from mjembodied.bench import ResultsStore
    from mjembodied.bench.grid import all_units
    units = all_units(_grids("--preset", "ci"))
    store = ResultsStore(tmp_path / "run")
    for u in units[:2]:
        store.append({"key": u.key, "spec": u.to_json(), "label": u.label(), "status": "ok",
                      "episode": {"steps": 9}, "attack": None,
                      "timing": {"wall_s": 8.0, "cpu_s": 4.0, "stages": {}}})
    assert main(["benchmark", "--preset", "ci", "--estimate", "--out", str(tmp_path / "run")]) == 0
    last = capsys.readouterr().out.splitlines()[-1]
    assert last.startswith(f"in {tmp_path / 'run'}: 2 of these units done; the other 1: ")
