"""``auv-ground bench``: time the hot paths (:mod:`ground_tools.bench`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    bench = sub.add_parser(
        "bench",
        help="time the hot paths and print the figures (plant step, real-time factor)",
        description="Time the hot paths and print each figure as a median with its mean, p90 "
        "and p99 (KEY_mean, KEY_p90, KEY_p99), beside the floor measured in the same run; "
        "write them as JSON. Figures only: nothing is asserted.",
    )
    bench.add_argument("--json", type=Path, metavar="FILE", help="also write the figures here")
    bench.add_argument(
        "--quick", action="store_true", help="fewer repetitions and a 100 s run (smoke test)"
    )
    bench.add_argument("--only", nargs="+", metavar="GROUP",
                       help="run only these groups: plant fractional mission_path closed_loop\n"
                       "codec startup telemetry transport sweep, and soak (only when named:\n"
                       "a 3-hour simulated lockstep run of the processes with both logs on,\n"
                       "memory and cycle rate at its start and end)")  # fmt: skip
    bench.add_argument(
        "--soak-duration",
        type=float,
        metavar="S",
        help="the soak's simulated seconds (default 10800; 600 with --quick)",
    )
    bench.set_defaults(func=_cmd_bench)


def _cmd_bench(args: argparse.Namespace) -> int:
    from ground_tools.bench import run_bench

    run_bench(json_path=args.json, quick=args.quick, only=set(args.only) if args.only else None,
              soak_s=args.soak_duration)  # fmt: skip
    return 0
