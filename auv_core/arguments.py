"""Number types for the programs' command lines, written once: each is an ``argparse`` ``type=``
that turns a bad number (NaN, an infinity, out of range) into a usage error naming the value,
exit status 2, before anything runs.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def number(*, lo: float = -math.inf, hi: float = math.inf,
           lo_open: bool = False) -> Callable[[str], float]:  # fmt: skip
    """A finite float in [lo, hi] (``lo_open``: in (lo, hi])."""
    low = "(" if lo_open else "["
    span = f"in {low}{lo:g}, {hi:g}]" if math.isfinite(lo) or math.isfinite(hi) else ""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        inside = (v > lo if lo_open else v >= lo) and v <= hi
        if not (math.isfinite(v) and inside):
            raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number {span}".strip())
        return v

    return parse


def positive(text: str) -> float:
    """A finite float > 0."""
    return number(lo=0.0, lo_open=True)(text)


def whole(*, lo: int, hi: int) -> Callable[[str], int]:
    """An integer in [lo, hi]."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{text!r}: must be in {lo}..{hi}")
        return v

    return parse
