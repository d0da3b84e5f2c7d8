"""Faults of a benchmark run on the local executor: a worker SIGKILLed mid-unit (retried,
nothing stored for the cut-off try), a unit that kills every worker (given up, the others
stored, a resume retries it), Ctrl-C (finished rows intact, workers ended, resumable) and a
full disk (a clear error, no partial row).

The pool tests run a stand-in unit function (:func:`_fake_unit`: instant, a row with the
worker's pid) in place of the simulator; the Ctrl-C test runs the real CLI on the fixture
house."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjembodied.bench import LocalExecutor, ResultsStore, UnitSpec, run_benchmark
from mjembodied.bench.executor import WorkerLostError

ROOT = Path(__file__).resolve().parents[2]
HOUSE = str(ROOT / "tests" / "env" / "fixtures" / "tiny_house")
RAN = "MJEMBODIED_TEST_RAN"        # a file each counted unit appends its method to
DIE = "MJEMBODIED_TEST_DIE"        # "once:MARKER" or "always": how the pgd unit's worker dies


def _units():
    return [UnitSpec.make(house=HOUSE, navigator="oracle", method=m, eps=0 if m == "clean" else 32,
                          spawn=4, image_size=32) for m in ("clean", "gaussian", "pgd")]


def _fake_unit(spec: dict) -> dict:
    """A row as :func:`~mjembodied.bench.unit.run_unit` shapes it; the pgd unit's worker
    SIGKILLs itself as ``$MJEMBODIED_TEST_DIE`` says (``once``: on the first try only, whose
    pid goes to the marker file)."""
    u = UnitSpec.from_json(spec)
    how = os.environ.get(DIE, "")
    if u.method == "pgd" and how:
        marker = Path(how.partition(":")[2]) if how.startswith("once:") else None
        if marker is None or not marker.exists():
            if marker is not None:
                marker.write_text(str(os.getpid()))
            time.sleep(0.3)                                  # mid-unit, not at its start
            os.kill(os.getpid(), signal.SIGKILL)
    return {"key": u.key, "episode_key": u.episode_key(), "label": u.label(),
            "spec": u.to_json(), "status": "ok", "error": None, "pid": os.getpid(),
            "timing": {"wall_s": 0.3, "cpu_s": 0.1, "stages": {}}}


def _counting_unit(spec: dict) -> dict:
    """:func:`_fake_unit` that appends the unit's method to the file ``$MJEMBODIED_TEST_RAN``
    (the CLI runs even one worker in a child process)."""
    with open(os.environ[RAN], "a") as f:
        f.write(spec["method"] + "\n")
    return _fake_unit(spec)


def _lines(folder) -> list[dict]:
    """Every line of results.jsonl, each of which must be a whole JSON row."""
    text = (Path(folder) / "results.jsonl").read_text()
    assert text == "" or text.endswith("\n")
    return [json.loads(line) for line in text.splitlines()]


@pytest.fixture
def fake_unit(monkeypatch):
    monkeypatch.setattr("mjembodied.bench.unit.run_unit", _fake_unit)


@pytest.mark.parametrize("workers, isolate", [(2, False), (1, True)])
def test_a_worker_killed_mid_unit_is_retried_and_the_cut_off_try_stores_nothing(
        fake_unit, monkeypatch, tmp_path, workers, isolate):
    """Two workers, or one isolated in a child process (the benchmark CLI's way to run one
    worker: a native crash of a unit is retried rather than ending the run)."""
    marker = tmp_path / "killed_pid"
    monkeypatch.setenv(DIE, f"once:{marker}")
    units = _units()
    summary = run_benchmark(units, tmp_path / "out",
                            executor=LocalExecutor(workers=workers, isolate=isolate),
                            progress=False, report=False)
    assert summary["ran"] == 3
    rows = _lines(tmp_path / "out")
    assert sorted(r["key"] for r in rows) == sorted(u.key for u in units)  # each once
    pgd = next(r for r in rows if r["label"] == "pgd@32")
    assert marker.is_file() and int(marker.read_text()) != pgd["pid"]   # killed, then rerun


def test_a_unit_that_kills_every_worker_is_given_up_and_retried_on_resume(
        fake_unit, monkeypatch, tmp_path):
    monkeypatch.setenv(DIE, "always")
    units, out = _units(), tmp_path / "out"
    with pytest.raises(WorkerLostError) as info:
        run_benchmark(units, out, executor=LocalExecutor(workers=2, retries=1), progress=False,
                      report=False)
    message = str(info.value)
    assert "pgd@32" in message and "SIGKILL" in message and "2 tries" in message
    assert "run the same command again" in message.lower()
    assert [UnitSpec.from_json(s).method for s in info.value.lost] == ["pgd"]
    assert sorted(r["label"] for r in _lines(out)) == ["clean", "gaussian@32"]  # nothing of pgd
    monkeypatch.delenv(DIE)
    again = run_benchmark(units, out, executor=LocalExecutor(workers=2), progress=False,
                          report=False)
    assert (again["ran"], again["already_done"]) == (1, 2)
    assert sorted(r["key"] for r in _lines(out)) == sorted(u.key for u in units)


def test_a_full_disk_stops_the_run_with_a_clear_error_and_no_partial_row(tmp_path, monkeypatch):
    from mjembodied.bench import store as store_module
    from mjembodied.bench.store import ResultsWriteError
    store = ResultsStore(tmp_path / "out")
    first, second = ({"key": k, "spec": {}, "label": k} for k in ("a", "b"))
    assert store.append(first)
    before = store.path.read_bytes()

    def half_then_full(fd, data):                        # the disk fills mid-row
        os.write(fd, data[: len(data) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(store_module, "_write_all", half_then_full)
    with pytest.raises(ResultsWriteError) as info:
        store.append(second)
    message = str(info.value)
    assert str(store.path) in message and "No space left on device" in message
    assert "MiB free there" in message and "resume" in message
    assert store.path.read_bytes() == before and "b" not in store.done   # cut back: no half row
    monkeypatch.undo()
    assert store.append(second) and [r["key"] for r in store.rows()] == ["a", "b"]


def test_a_full_disk_fails_fast_in_the_cli(fake_unit, tmp_path, monkeypatch, capsys):
    """The first row that cannot be stored ends the run: one unit ran, exit code 2, the
    message names results.jsonl."""
    from mjembodied.bench import store as store_module
    from mjembodied.cli import main
    ran = tmp_path / "ran"
    monkeypatch.setenv(RAN, str(ran))

    def full(fd, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("mjembodied.bench.unit.run_unit", _counting_unit)
    monkeypatch.setattr(store_module, "_write_all", full)
    out = tmp_path / "out"
    assert main(["benchmark", "--houses", HOUSE, "--models", "oracle", "--methods",
                 "clean,gaussian,pgd", "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "\nerror: cannot write " in err and "results.jsonl" in err, err
    assert "No space left on device" in err and "Traceback" not in err
    assert len(ran.read_text().split()) == 1 and (out / "results.jsonl").read_bytes() == b""


def test_a_full_disk_before_the_first_unit_runs_nothing(tmp_path, monkeypatch):
    from mjembodied.bench.store import ResultsWriteError

    class Recorder:
        workers, started, closed = 1, False, False

        def imap(self, fn, specs):
            self.started = True
            yield from ()

        def close(self):
            self.closed = True

    def full(self, *a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Path, "write_text", full)                    # plan.json cannot be written
    executor = Recorder()
    with pytest.raises(ResultsWriteError, match="plan.json: No space left on device"):
        run_benchmark(_units(), tmp_path / "out", executor=executor, progress=False)
    assert not executor.started


def _cli(out, workers: int):
    return [sys.executable, "-m", "mjembodied.cli", "benchmark", "--houses", HOUSE, "--models",
            "oracle", "--answerers", "qa", "--methods", "clean,gaussian,pgd", "--steps", "2",
            "--image-size", "32", "--spawns", "4", "--episodes", "1", "--settings", "own",
            "--workers", str(workers), "--out", str(out)]


def _group(pgid: int) -> list[int]:
    """Pids of the live processes in process group ``pgid`` (from /proc)."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            pids.append(int(stat.parent.name))
    return pids


def _group_gone(pgid: int, timeout: float = 15.0) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.2)
    return False


def test_ctrl_c_keeps_finished_rows_ends_the_workers_and_resumes(tmp_path):
    """SIGINT to the whole process group (what Ctrl-C in a terminal sends) once a row is
    stored: exit 130 with the rows intact and no worker left; a resume completes the plan
    with no key twice."""
    out = tmp_path / "out"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    # SIGINT handled as in a terminal even where pytest itself runs with it ignored (a
    # background job of a non-interactive shell: the child would inherit SIG_IGN)
    proc = subprocess.Popen(_cli(out, workers=2), cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    results = out / "results.jsonl"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if results.is_file() and results.read_bytes().count(b"\n") >= 1:
            break
        time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()
    assert len(_group(proc.pid)) >= 3                         # the CLI and its 2 workers
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err, err
    assert _group_gone(proc.pid), "worker processes outlived the interrupted run"
    rows = _lines(out)
    assert 1 <= len(rows) < 3 and all(r["status"] == "ok" for r in rows)
    plan = [UnitSpec.from_json(u).key
            for u in json.loads((out / "plan.json").read_text())["units"]]
    again = subprocess.run(_cli(out, workers=2), cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert f"({len(rows)} were done before)" in again.stderr
    keys = [r["key"] for r in _lines(out)]
    assert len(keys) == len(set(keys)) == 3 and sorted(keys) == sorted(plan)
    assert [r for r in _lines(out)][: len(rows)] == rows             # the stored rows untouched
