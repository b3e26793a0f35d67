"""``auv-ground run``: a scenario through the real processes (:mod:`ground_tools.run`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ground_tools.commands import RERUN_HELP


def register(sub: Any) -> None:
    run = sub.add_parser(
        "run",
        help="run a scenario through the real processes (auv-sim + auv-controller over UDP)",
        description="Start auv-sim and auv-controller on free loopback ports, follow the "
        "scenario for --duration, stop both, and print and write the same metrics as "
        "reproduce (plus the transport's cycle count and timing).",
    )
    run.add_argument("--scenario", type=int, choices=(1, 2), required=True)
    run.add_argument("--subcase", type=int, default=1, choices=(1, 2, 3, 4),
                     help="Scenario 1's initial state (default 1)")  # fmt: skip
    run.add_argument("--method", default="aftfontsmc", help="inner-loop law (default aftfontsmc)")
    run.add_argument("--duration", type=float, default=1000.0, help="seconds (default 1000)")
    run.add_argument("--realtime", action="store_true",
                     help="real time, not lockstep (takes --duration of wall time)")  # fmt: skip
    run.add_argument("--seed", type=int, default=1, help="seed of eq. 58's random term")
    run.add_argument("--gains", type=Path, metavar="FILE", help="controller gains file")
    run.add_argument("--model", type=Path, metavar="PARAMS.toml", help="nominal model file")
    run.add_argument("--json", type=Path, metavar="FILE", help="write the metrics as JSON")
    run.add_argument("--out", type=Path, metavar="DIR", help="keep the logs of both processes")
    run.add_argument("--rerun", default="off", metavar="SINK", help=RERUN_HELP)
    run.set_defaults(func=_cmd_run)


def _cmd_run(args: argparse.Namespace) -> int:
    from ground_tools.run import RunError, RunSpec, run_command

    if args.scenario == 2 and args.subcase != 1:
        raise ValueError("Scenario 2 has a single case (--subcase 1)")
    spec = RunSpec(
        scenario=args.scenario, subcase=args.subcase, method=args.method,
        duration_s=args.duration, realtime=args.realtime, seed=args.seed, gains=args.gains,
        model=args.model, rerun=args.rerun,
    )  # fmt: skip
    try:
        run_command(spec, json_path=args.json, out_dir=args.out)
    except RunError as exc:
        print(f"auv-ground: error: {exc}", file=sys.stderr)
        return 1
    return 0
