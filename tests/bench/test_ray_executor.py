"""The Ray executor on a local Ray instance (2 CPUs, started here): the same rows as the
local executor for the same specs (timings aside), a worker killed mid-task retried, a task
that kills every worker given up; the CLI's executor options and their errors."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import pytest

import ray  # in the test extra: pip install -e ".[test]"
from mjembodied.bench import read_rows
from mjembodied.bench.executor import ExecutorError, WorkerLostError, make_executor
from mjembodied.bench.ray_executor import RayExecutor
from mjembodied.cli import main

ROOT = Path(__file__).resolve().parents[2]
HOUSE = str(ROOT / "tests" / "env" / "fixtures" / "tiny_house")
ARGS = ["benchmark", "--houses", HOUSE, "--models", "oracle", "--answerers", "qa",
        "--methods", "clean,pgd", "--steps", "2", "--image-size", "32", "--spawns", "4",
        "--episodes", "1", "--settings", "own,hard"]

# Ray workers do not have this folder on sys.path: ship this module's functions by value.
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False)
    yield
    ray.shutdown()


def _die(spec: dict) -> dict:
    """A stand-in unit whose worker SIGKILLs itself: ``marker`` → on the first try only
    (its pid written there), ``always`` → every try."""
    marker = spec.get("marker")
    if spec.get("always") or (marker and not Path(marker).exists()):
        if marker:
            Path(marker).write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return {"name": spec["name"], "pid": os.getpid()}


def _comparable(folder) -> dict:
    return {r["key"]: {k: v for k, v in r.items() if k != "timing"}
            for r in read_rows(Path(folder) / "results.jsonl")}


def test_ray_gives_the_local_executors_rows(local_ray, tmp_path):
    """The CLI with --executor ray on the running instance: rows stream to results.jsonl
    and equal a sequential local run's, field for field but the timings."""
    assert main(ARGS + ["--workers", "1", "--out", str(tmp_path / "local")]) == 0
    assert main(ARGS + ["--executor", "ray", "--out", str(tmp_path / "ray")]) == 0
    local, remote = _comparable(tmp_path / "local"), _comparable(tmp_path / "ray")
    assert len(local) == 2 and all(r["status"] == "ok" for r in local.values()), local
    assert remote == local
    assert ray.is_initialized()                       # a Ray it did not start is left running


def test_a_ray_worker_killed_mid_task_is_retried(local_ray, tmp_path):
    marker = tmp_path / "killed_pid"
    ex = RayExecutor(retries=2)
    assert ex.workers == 2
    rows = {row["name"]: row for _, row in ex.imap(_die, [{"name": "a", "marker": str(marker)},
                                                          {"name": "b"}])}
    assert set(rows) == {"a", "b"}
    assert marker.is_file() and int(marker.read_text()) != rows["a"]["pid"]


def test_a_task_that_kills_every_ray_worker_is_given_up(local_ray):
    ex = RayExecutor(retries=1)
    got = []
    with pytest.raises(WorkerLostError) as info:
        for _, row in ex.imap(_die, [{"name": "x", "always": True}, {"name": "b"}]):
            got.append(row["name"])
    assert got == ["b"] and info.value.lost == [{"name": "x", "always": True}]
    assert "2 tries" in str(info.value) and "WorkerCrashedError" in str(info.value)


def test_a_missing_ray_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)             # import ray → ImportError
    with pytest.raises(ExecutorError, match=r'pip install -e "\.\[ray\]"'):
        make_executor("ray", workers=2)


def test_executor_names_and_addresses_are_checked(tmp_path, capsys):
    with pytest.raises(ExecutorError, match="unknown executor 'rey'; did you mean 'ray'"):
        make_executor("rey")
    with pytest.raises(ExecutorError, match="nothing answers there"):
        make_executor("ray", address="127.0.0.1:1")
    out = tmp_path / "o"
    assert main(["benchmark", "--preset", "ci", "--ray-address", "127.0.0.1:6379",
                 "--out", str(out)]) == 2
    assert "--ray-address is for the Ray executor: add --executor ray" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["benchmark", "--preset", "ci", "--executor", "dask", "--out", str(out)])
    assert "invalid choice: 'dask' (choose from 'local', 'ray')" in capsys.readouterr().err
    assert not out.exists()
