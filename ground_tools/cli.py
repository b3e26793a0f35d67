"""``auv-ground``: the operator's workstation tools."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from auv_core.params import ParameterError, load_vehicle_params
from vehicle_sim.disturbances import NAMES, make_disturbance

DESCRIPTION = """\
Ground tools for the AUV2000 controller stack.

Today: open-loop trials of the simulated vehicle and the benchmarks. Mission upload and
download, arm/start, status, parameters and the paper's studies arrive with their issues.
"""


def _cmd_bench(args: argparse.Namespace) -> int:
    from ground_tools.bench import run_bench

    run_bench(json_path=args.json, quick=args.quick)
    return 0


def _cmd_manoeuvre(args: argparse.Namespace) -> int:
    from ground_tools.manoeuvre import print_trials

    params = load_vehicle_params(args.vehicle)
    dist = make_disturbance(args.disturbance, seed=args.seed)
    print_trials(params, dist)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="auv-ground", description=DESCRIPTION, formatter_class=argparse.RawTextHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    bench = sub.add_parser(
        "bench",
        help="time the hot paths and print the figures (plant step, real-time factor)",
        description="Time the plant step and an open-loop 1000 s run; print medians and write "
        "them as JSON. Figures only: nothing is asserted.",
    )
    bench.add_argument("--json", type=Path, metavar="FILE", help="also write the figures here")
    bench.add_argument(
        "--quick", action="store_true", help="fewer repetitions and a 100 s run (smoke test)"
    )
    bench.set_defaults(func=_cmd_bench)

    man = sub.add_parser(
        "manoeuvre",
        help="open-loop trials of the vehicle model with a printed summary",
        description="Acceleration, turning circles to both sides and the moving-mass trims, "
        "run on the plant alone, each compared with the moment balance where one exists.",
    )
    man.add_argument(
        "--vehicle",
        type=Path,
        metavar="PARAMS.toml",
        help="vehicle parameter file (default: the shipped AUV2000)",
    )
    man.add_argument(
        "--disturbance",
        default="none",
        choices=sorted(NAMES),
        help="ocean disturbance (default none)",
    )
    man.add_argument("--seed", type=int, default=0, help="seed of the random disturbance term")
    man.set_defaults(func=_cmd_manoeuvre)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ParameterError, ValueError) as exc:
        print(f"auv-ground: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("auv-ground: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
