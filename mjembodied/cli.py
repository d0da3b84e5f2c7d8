"""``mjembodied`` command line. Each subcommand lives in ``mjembodied/commands/<name>.py``
and defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``; they are
discovered here, so adding a command touches no other file.

Output paths are checked before a command runs: every ``--out`` (and each other option a
command lists) must be writable, or the command is refused with exit code 2 before any work.
A command may define ``outputs(args) -> {dest: "dir" | "file"}``; the default is
``{"out": "dir"}`` when the command has an ``--out``.

Errors a user can fix (bad values, missing files, no GL backend, a spawn too far: exceptions
that the project raises with a message) print ``error: ...`` on stderr and exit with code 2,
without a traceback; ``--debug`` shows the traceback. Errors raised inside other libraries
(most likely bugs) keep their traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata as md
import importlib.util
import pkgutil
import sys
from pathlib import Path

from . import __version__, commands
from .io import check_output_dir, check_output_file
from .render.backend import BackendError

# Exceptions that carry a message meant for the user when the project raises them.
USER_ERRORS = (ValueError, BackendError, FileNotFoundError, FileExistsError, NotADirectoryError,
               IsADirectoryError, PermissionError)
EXIT_USAGE = 2


def _command_modules():
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if not info.name.startswith("_"):
            yield importlib.import_module(f"{commands.__name__}.{info.name}")


def _version() -> str:
    try:
        mujoco = md.version("mujoco")
    except md.PackageNotFoundError:
        mujoco = "not installed"
    return f"mjembodied {__version__} (mujoco {mujoco}, Python {sys.version.split()[0]})"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjembodied",
        description="MuJoCo embodied simulator with adversarial texture attacks.",
        epilog="Errors print 'error: ...' and exit with code 2; add --debug (before the "
               "command) for the traceback.")
    parser.add_argument("--version", action="version", version=_version())
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error instead of its message")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _command_modules():
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_run=module.run, _outputs=getattr(module, "outputs", None))
    return parser


def check_outputs(args) -> None:
    """Refuse (``OutputPathError``) any output path of ``args`` that cannot be written."""
    outputs = args._outputs(args) if args._outputs else {"out": "dir"}
    for dest, kind in outputs.items():
        value = getattr(args, dest, None)
        if value is None:
            continue
        option = "--" + dest.replace("_", "-")
        (check_output_file if kind == "file" else check_output_dir)(value, option=option)


def _project_dirs() -> list[Path]:
    dirs = [Path(__file__).resolve().parent]
    for pkg in ("mjembodied.agents", "mjembodied.attacks"):
        try:
            spec = importlib.util.find_spec(pkg)
        except (ImportError, ValueError):
            spec = None
        if spec is not None and spec.submodule_search_locations:
            dirs += [Path(p).resolve() for p in spec.submodule_search_locations]
    return dirs


def raised_by_project(exc: BaseException) -> bool:
    """Whether the innermost Python frame of ``exc``'s traceback is project code (so its
    message was written for the user) rather than a library's."""
    tb = exc.__traceback__
    if tb is None:
        return True
    while tb.tb_next is not None:
        tb = tb.tb_next
    path = Path(tb.tb_frame.f_code.co_filename).resolve()
    return any(d == path.parent or d in path.parents for d in _project_dirs())


def user_message(exc: BaseException, args) -> str:
    """The message of ``exc`` in the CLI's words (options, not Python attributes)."""
    spawn = getattr(args, "spawn", None)
    world = sys.modules.get("mjembodied.nav.world")  # loaded if a SpawnError was raised
    if world is not None and isinstance(exc, world.SpawnError) and spawn is not None:
        longest = exc.longest
        if longest is not None and longest < spawn:
            return (f"--spawn {spawn} is farther than this episode allows: the longest spawn "
                    f"found for it is about {longest} actions; use --spawn {longest} or less "
                    "(or another --seed or --house)")
        return f"--spawn {spawn}: {exc}"
    return str(exc)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        check_outputs(args)
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except USER_ERRORS as e:
        if args.debug or not raised_by_project(e):
            raise
        print(f"error: {user_message(e, args)}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
