"""``auv-ground fixed-time``: Theorem 1's settling times for a gain set
(:mod:`ground_tools.fixed_time`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    ft = sub.add_parser(
        "fixed-time",
        help="does the manifold converge in fixed time with these gains? (Theorem 1)",
        description="Exact settling times of the manifold's integer-order error dynamics for a "
        "gain set, and the paper's eq. 39 bound for the same gains.",
    )
    ft.add_argument("--gains", type=Path, metavar="FILE", help="gains file (default Table 1)")
    ft.set_defaults(func=_cmd_fixed_time)


def _cmd_fixed_time(args: argparse.Namespace) -> int:
    from controller_service.gains import load_gains
    from ground_tools.fixed_time import report

    print(report(load_gains(args.gains)))
    return 0
