"""Benchmarks: scripts that print measured tables (and write JSON with ``--out``).

Run each as a module from the repository root, e.g. ``python -m benchmarks.agents --help``;
they import each other as ``benchmarks.<name>`` (no ``sys.path`` edits). Timings are never
asserted in tests.
"""
