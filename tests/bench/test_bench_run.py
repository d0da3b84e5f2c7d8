"""A tiny real benchmark on the fixture house: the CLI run, idempotent units, resume after a
kill. Oracle navigation + the shipped QA model, 32² views, clean / gaussian / pgd (2 steps),
white box + black boxes own and hard (shadows + 4× MSAA + JPEG q75)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HOUSE = str(ROOT / "tests" / "env" / "fixtures" / "tiny_house")
ARGS = ["benchmark", "--houses", HOUSE, "--models", "oracle", "--answerers", "qa",
        "--methods", "clean,gaussian,pgd", "--steps", "2", "--image-size", "32",
        "--spawns", "4", "--episodes", "1", "--settings", "own,hard", "--workers", "1"]


def _comparable(row: dict) -> dict:
    """A row without what may differ between two runs of one spec (wall / CPU time)."""
    return {k: v for k, v in row.items() if k != "timing"}


def _rows(folder) -> dict:
    from mjembodied.bench import read_rows
    return {r["key"]: _comparable(r) for r in read_rows(Path(folder) / "results.jsonl")}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The CLI run every test here compares against."""
    from mjembodied.cli import main
    out = tmp_path_factory.mktemp("bench") / "ref"
    assert main(ARGS + ["--out", str(out)]) == 0
    return out


def test_cli_run_writes_rows_results_and_report(reference, capsys):
    rows = _rows(reference)
    assert len(rows) == 3
    by = {r["label"]: r for r in rows.values()}
    assert set(by) == {"clean", "gaussian@32", "pgd@32"}
    assert all(r["status"] == "ok" for r in rows.values()), [r["error"] for r in rows.values()]
    clean, pgd = by["clean"], by["pgd@32"]
    assert clean["episode_key"] == pgd["episode_key"]                 # the same episode
    for r in (clean, pgd):
        assert set(r["runs"]) == {"white", "own", "hard"}
        e = r["runs"]["own"]["oracle"]
        assert e["d_T"] is not None and isinstance(e["correct"], bool)
    assert pgd["attack"]["levels"] == 32 and 0 < pgd["attack"]["max_change"] <= 32
    assert pgd["attack"]["iterations"] == 2 and pgd["attack"]["realisable"]
    plan = json.loads((reference / "plan.json").read_text())
    assert sorted(u["method"] for u in plan["units"]) == ["clean", "gaussian", "pgd"]
    res = json.loads((reference / "results.json").read_text())
    assert res["units"] == {"rows": 3, "ok": 3, "skipped": 0, "error": 0, "planned": 3,
                            "remaining": 0, "outside_plan": 0}
    cells = [c for c in res["table1"] if c["label"] == "clean" and c["spawn"] == 4]
    assert {c["box"] for c in cells} == {"white", "own", "hard", "open_proxy", "open_mujoco"}
    own = next(c for c in cells if c["box"] == "own")
    assert own["n"] == 1 and own["accuracy"]["k"] == int(clean["runs"]["own"]["oracle"]["correct"])
    report = (reference / "report.md").read_text()
    for text in ("## 1. Table 1 analog", "## 2. Transfer", "pgd@32", "T₋4 (d_0 "):
        assert text in report, text
    assert (reference / "transfer.png").stat().st_size > 1000
    # the report re-renders from results.jsonl alone
    (reference / "report.md").unlink()
    from mjembodied.cli import main
    assert main(["benchmark", "--report-only", "--out", str(reference)]) == 0
    again = (reference / "report.md").read_text()
    body = slice(report.index("## 1."), report.index("## Cost"))
    assert again[again.index("## 1."):again.index("## Cost")] == report[body]
    out = capsys.readouterr().out
    assert "accuracy, all spawns pooled (n): white / own / hard\n" in out
    assert "  eqa/qa oracle + qa      clean  " in out


def test_a_unit_is_a_pure_function_of_its_spec(reference):
    """Running a unit again (fresh models in this process) gives its row again."""
    from mjembodied.bench import run_unit
    rows = _rows(reference)
    row = next(r for r in rows.values() if r["label"] == "pgd@32")
    again = run_unit(row["spec"])
    from mjembodied.bench.store import jsonable
    assert _comparable(json.loads(json.dumps(jsonable(again)))) == row


def test_resume_after_a_kill_gives_the_same_results(reference, tmp_path):
    """Stop after the first stored row (as a kill would), leave a half-written line, resume:
    the rows are the reference run's, none lost, none twice."""
    from mjembodied.bench import UnitSpec, run_benchmark
    plan = json.loads((reference / "plan.json").read_text())["units"]
    units = [UnitSpec.from_json(u) for u in plan]
    out = tmp_path / "resumed"

    def kill_after_first(row):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_benchmark(units, out, progress=False, on_row=kill_after_first)
    assert len(_rows(out)) == 1
    with open(out / "results.jsonl", "a") as f:
        f.write('{"key": "half-written", "spec"')                 # killed mid-write
    summary = run_benchmark(units, out, progress=False)
    assert summary["ran"] == 2 and summary["already_done"] == 1
    text = (out / "results.jsonl").read_text()
    assert text.endswith("\n") and "half-written" not in text and text.count("\n") == 3
    assert _rows(out) == _rows(reference)
    again = run_benchmark(units, out, progress=False)              # nothing left to do
    assert again["ran"] == 0 and (out / "results.jsonl").read_text() == text


def test_retry_errors_runs_the_units_that_failed_again(reference, tmp_path):
    """A stored error row (here: the pgd row as an earlier, buggy version would have stored
    it) stays on resume, and runs again with retry_errors: its row is then the reference's."""
    from mjembodied.bench import UnitSpec, run_benchmark
    out = tmp_path / "retry"
    out.mkdir()
    lines = (reference / "results.jsonl").read_text().splitlines()
    rows = [json.loads(line) for line in lines]
    bad = next(r for r in rows if r["label"] == "pgd@32")
    broken = dict(bad, status="error", error="ValueError: a bug since fixed", runs={})
    (out / "results.jsonl").write_text("".join(json.dumps(r if r is not bad else broken) + "\n"
                                               for r in rows))
    units = [UnitSpec.from_json(u) for u in json.loads((reference / "plan.json").read_text())["units"]]
    assert run_benchmark(units, out, progress=False)["ran"] == 0
    assert _rows(out)[bad["key"]]["status"] == "error"
    summary = run_benchmark(units, out, progress=False, retry_errors=True)
    assert summary["ran"] == 1 and summary["already_done"] == 2
    assert _rows(out) == _rows(reference)
    assert (out / "results.jsonl").read_text().count("\n") == 3


def test_a_sample_runs_its_units_only_and_measures_the_grid(reference, tmp_path, capsys):
    """--sample 2: two of the three units (the plan keeps all three), rows equal to the
    reference run's; the same command again runs nothing; --estimate --sample 2 scales
    their mean CPU seconds to the grid's three units."""
    from mjembodied.bench import read_rows
    from mjembodied.bench.sample import sample
    from mjembodied.cli import main
    out = tmp_path / "sampled"
    argv = ARGS + ["--sample", "2", "--videos", "0", "--out", str(out)]
    assert main(argv) == 0
    rows = _rows(out)
    plan = json.loads((out / "plan.json").read_text())["units"]
    from mjembodied.bench import UnitSpec
    units = [UnitSpec.from_json(u) for u in plan]
    assert len(units) == 3 and set(rows) == {u.key for u in sample(units, 2, 0)}
    assert all(rows[k] == _rows(reference)[k] for k in rows)
    capsys.readouterr()
    assert main(argv) == 0 and "ran 0 units" in capsys.readouterr().err
    assert main(argv + ["--estimate"]) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    cpu = [r["timing"]["cpu_s"] for r in read_rows(out / "results.jsonl")]
    assert line.startswith("from the --sample of 2 (seed 0), measured 2: ")
    assert f"{sum(cpu) / 2:.1f} CPU s a unit" in line


@pytest.mark.slow
def test_sigkill_of_a_process_pool_run_then_resume(reference, tmp_path):
    """The real thing: SIGKILL the CLI (2 workers) once a row is stored, then resume."""
    out = tmp_path / "killed"
    args = [a if a != "1" or i == 0 or ARGS[i - 1] != "--workers" else "2"
            for i, a in enumerate(ARGS)]
    cmd = [sys.executable, "-m", "mjembodied.cli"] + args + ["--out", str(out)]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    results = out / "results.jsonl"
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None:
        if results.is_file() and results.read_text().count("\n") >= 1:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)                            # the CLI and its workers
    proc.wait()
    done = len(_rows(out))
    assert 1 <= done < 3                                          # killed mid-run
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert _rows(out) == _rows(reference)


def test_shards_run_apart_and_merge_into_the_whole_grid(reference, tmp_path, capsys):
    """--shard 0/2 and 1/2 into two folders, then --merge: the reference run's rows and
    aggregate; merging again adds nothing; a folder of another grid is left out."""
    from mjembodied.cli import main
    parts = [tmp_path / f"part{i}" for i in range(2)]
    for i, part in enumerate(parts):
        assert main(ARGS + ["--shard", f"{i}/2", "--videos", "0", "--out", str(part)]) == 0
    assert sorted(len(_rows(p)) for p in parts) == [1, 2]
    assert json.loads((parts[0] / "plan.json").read_text())["meta"]["shard"] == "0/2"
    merged = tmp_path / "merged"
    argv = ARGS + ["--merge", *map(str, parts), "--videos", "0", "--out", str(merged)]
    capsys.readouterr()
    assert main(argv) == 0
    assert "merged 3 rows from 2 folders" in capsys.readouterr().err
    assert _rows(merged) == _rows(reference)
    ref, res = (json.loads((d / "results.json").read_text()) for d in (reference, merged))
    assert res["units"] == ref["units"] and res["table1"] == ref["table1"]
    other = tmp_path / "other"
    assert main(ARGS[:-2] + ["--workers", "1", "--methods", "clean", "--spawns", "3",
                             "--videos", "0", "--out", str(other)]) == 0
    assert main(ARGS + ["--merge", *map(str, parts), str(other), "--videos", "0",
                        "--out", str(merged)]) == 0
    err = capsys.readouterr().err
    assert "merged 0 rows from 3 folders" in err and "3 already there kept; 1 rows of other" in err
    assert _rows(merged) == _rows(reference)


def test_report_only_with_a_preset_reports_over_that_grid(reference, tmp_path):
    """--report-only reads DIR/plan.json; with --preset it plans that grid instead (here
    the ci preset, none of whose units this folder ran: every row is outside it)."""
    import shutil
    from mjembodied.cli import main
    out = tmp_path / "again"
    out.mkdir()
    for name in ("results.jsonl", "plan.json"):
        shutil.copy(reference / name, out / name)
    assert main(["benchmark", "--report-only", "--out", str(out)]) == 0
    assert json.loads((out / "results.json").read_text())["units"]["planned"] == 3
    assert main(["benchmark", "--report-only", "--preset", "ci", "--out", str(out)]) == 0
    units = json.loads((out / "results.json").read_text())["units"]
    assert (units["rows"], units["planned"], units["outside_plan"]) == (0, 3, 3)
    assert (out / "plan.json").read_text() == (reference / "plan.json").read_text()
