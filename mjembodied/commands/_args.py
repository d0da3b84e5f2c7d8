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
