"""The README and docs/ as a user meets them: links resolve inside the repository, the test
command is the one CI runs, and the command lines shown parse with the real CLI."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
PAGES = [README, *DOCS]
# Commands the docs may name before they exist (the attack work adds them).
PLANNED_COMMANDS = {"attack", "benchmark", "demo"}

_FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _without_code(text: str) -> str:
    return re.sub(r"`[^`\n]*`", "", _FENCE.sub("", text))


def _slug(heading: str) -> str:
    """GitHub's anchor for a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    return {_slug(m.group(1)) for m in re.finditer(r"^#+ (.+)$", _FENCE.sub("", page.read_text()),
                                                   re.M)}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_links_point_to_files_inside_the_repository(page):
    links = _LINK.findall(_without_code(page.read_text()))
    for link in links:
        target, _, anchor = link.partition("#")
        assert "://" not in target and not target.startswith("/"), \
            f"{page.name}: link {link!r} leaves the repository; link a file inside it"
        path = (page.parent / target).resolve() if target else page
        assert path.is_relative_to(ROOT), f"{page.name}: link {link!r} points outside the repository"
        assert path.exists(), f"{page.name}: link {link!r}: {path.relative_to(ROOT)} does not exist"
        if anchor and path.suffix == ".md":
            assert anchor in _anchors(path), \
                f"{page.name}: link {link!r}: no heading with anchor #{anchor} in {path.name}"
    if page == README:
        assert links, "the README links no documentation"


def _bash_blocks(text: str) -> list[str]:
    return [m.group(1) for m in re.finditer(r"^```bash\n(.*?)^```", text, re.S | re.M)]


def test_readme_test_command_is_what_ci_runs():
    blocks = [b.strip() for b in _bash_blocks(README.read_text())]
    test_cmds = [b for b in blocks if '".[test]"' in b and "pytest" in b]
    assert len(test_cmds) == 1, "the README shows one command that installs the test extra"
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    start = ci.index("# --- the README's test command (keep identical) ---")
    ci_cmd = ci[start + 1]
    assert ci_cmd.startswith(test_cmds[0]), \
        f".ci/run runs\n  {ci_cmd}\nbut the README says\n  {test_cmds[0]}"
    assert ci_cmd[len(test_cmds[0]):].strip() == "|| rc=$?"


def _command_lines(page: Path) -> list[str]:
    """``mjembodied ...`` command lines: every one in a fenced block (split on ``&&``), and in
    the README also inline ones that write results (they carry ``--out``)."""
    text = page.read_text()
    lines = []
    for block in _FENCE.findall(text):
        for line in block.splitlines():
            for part in line.lstrip("$ ").split("&&"):
                part = part.strip()
                if part.startswith("mjembodied "):
                    lines.append(part)
    if page == README:
        lines += [s for s in re.findall(r"`(mjembodied [^`]+)`", text) if "--out" in s]
    return lines


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_command_lines_parse_with_the_cli(page, capsys):
    from mjembodied.cli import build_parser

    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    for line in _command_lines(page):
        argv = shlex.split(line, comments=True)[1:]
        if argv and argv[0] not in commands:
            assert argv[0] in PLANNED_COMMANDS, f"{page.name}: {line!r}: no command {argv[0]!r}"
            continue
        try:
            parser.parse_args(argv)
        except SystemExit as exc:
            pytest.fail(f"{page.name}: {line!r} does not parse (exit {exc.code}): "
                        f"{capsys.readouterr().err.strip()}")


def test_benchmark_scripts_named_in_the_docs_exist():
    named = set()
    for page in PAGES:
        text = page.read_text()
        # lower-case names only: ``benchmarks.NAME`` is a placeholder
        named |= {f"benchmarks/{m}.py" for m in re.findall(r"benchmarks/([a-z_][a-z0-9_]*)\.py", text)}
        named |= {f"benchmarks/{m}.py" for m in re.findall(r"-m\s+benchmarks\.([a-z_][a-z0-9_]*)", text)}
    assert named, "the docs name no benchmark"
    missing = sorted(p for p in named if not (ROOT / p).is_file())
    assert not missing, f"the docs name benchmarks that do not exist: {missing}"


def test_readme_is_a_guide_not_a_log():
    lines = README.read_text().splitlines()
    assert len(lines) <= 260, (f"README.md has {len(lines)} lines; keep it a guide of about "
                               "250 and move measurements to docs/benchmarks.md or docs/agents.md")


def _python_blocks(text: str) -> list[str]:
    return [m.group(1) for m in re.finditer(r"^```python\n(.*?)^```", text, re.S | re.M)]


@pytest.mark.parametrize("index", range(len(_python_blocks(README.read_text()))))
def test_readme_python_examples_run(index, tmp_path):
    """Each README Python block runs as a user would paste it (fresh interpreter, empty
    working folder, a private house cache)."""
    import os
    import subprocess
    import sys

    code = _python_blocks(README.read_text())[index]
    env = dict(os.environ, MJEMBODIED_CACHE=str(tmp_path / "cache"), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"README Python block {index} fails:\n{proc.stderr[-3000:]}"
