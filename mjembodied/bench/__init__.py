"""The transfer benchmark (``mjembodied benchmark``): work units, executors, results, report.

- :class:`UnitSpec` / :func:`unit_key` — one work unit (episode × attack configuration) and
  its stable key; :func:`run_unit` — the unit as a pure function ``spec -> row``;
- :class:`Grid`, :func:`all_units`, :func:`preset` — unit lists (``quick``, ``ci``,
  ``paper``);
- :class:`ResultsStore` — ``results.jsonl``, appended atomically, resumable;
- :class:`LocalExecutor` — sequential or a process pool (issue 23 adds Ray);
- :func:`run_benchmark` — run units into a folder, then :func:`aggregate` (``results.json``)
  and :func:`write_report` (``report.md`` + PNG figures); :func:`estimate` — run time of a
  unit list from measured per-unit cost.

Example::

    from mjembodied import bench
    units = bench.all_units(bench.preset("ci"))
    bench.run_benchmark(units, "out/bench")          # resumes if out/bench has rows
"""

from .aggregate import aggregate
from .estimate import estimate
from .executor import LocalExecutor, make_executor
from .grid import Grid, all_units, house_list
from .presets import PRESETS, preset
from .report import write_report
from .runner import finish, run_benchmark
from .spec import UnitSpec, unit_key
from .store import ResultsStore, read_rows
from .unit import run_unit

__all__ = ["UnitSpec", "unit_key", "run_unit", "Grid", "all_units", "house_list", "preset",
           "PRESETS", "ResultsStore", "read_rows", "LocalExecutor", "make_executor",
           "run_benchmark", "finish", "aggregate", "write_report", "estimate"]
