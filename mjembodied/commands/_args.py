"""argparse value types shared by the subcommands: a bad value is an argparse error (exit
code 2, the option named) before any work runs."""

from __future__ import annotations

import argparse


def _int_at_least(low: int, what: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be {what} (>= {low}), got {value}")
        return value
    parse.__name__ = f"int>={low}"
    return parse


nonnegative_int = _int_at_least(0, "0 or more")
positive_int = _int_at_least(1, "1 or more")


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return value


image_size = _int_at_least(8, "at least 8 pixels")


def add_executor_arguments(parser, what: str, same: str, cluster_needs: str = "") -> None:
    """``--executor local|ray`` and ``--ray-address`` (benchmark, train): ``what`` runs there,
    ``same`` says what is the same either way, ``cluster_needs`` what a cluster's nodes need
    besides mjembodied. Check them with :func:`check_executor`."""
    from ..bench.executor import EXECUTORS
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help=f"where {what} run: local (this machine: --workers processes; default) "
                             "or ray (Ray tasks: a local Ray instance with --workers CPUs, or the "
                             "cluster at --ray-address; needs pip install -e \".[ray]\"); " + same)
    parser.add_argument("--ray-address", default=None, metavar="ADDR",
                        help="with --executor ray: the running Ray cluster to use (HOST:PORT from "
                             "'ray start --head', auto, or ray://HOST:PORT; every node needs "
                             f"mjembodied installed{cluster_needs}); default: start a local Ray "
                             "instance on this machine")


def check_executor(args) -> None:
    """ValueError for ``--ray-address`` without ``--executor ray``."""
    if args.ray_address is not None and args.executor != "ray":
        raise ValueError("--ray-address is for the Ray executor: add --executor ray (or leave "
                         "--ray-address out to run on this machine)")
