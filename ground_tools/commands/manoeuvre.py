"""``auv-ground manoeuvre``: open-loop trials of the vehicle model
(:mod:`ground_tools.manoeuvre`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ground_tools.commands import DISTURBANCES


def register(sub: Any) -> None:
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
        choices=DISTURBANCES,
        help="ocean disturbance (default none)",
    )
    man.add_argument("--seed", type=int, default=0, help="seed of the random disturbance term")
    man.set_defaults(func=_cmd_manoeuvre)


def _cmd_manoeuvre(args: argparse.Namespace) -> int:
    from auv_core.vehicle import load_vehicle_params
    from ground_tools.manoeuvre import print_trials
    from vehicle_sim.disturbances import make_disturbance

    params = load_vehicle_params(args.vehicle)
    dist = make_disturbance(args.disturbance, seed=args.seed)
    print_trials(params, dist)
    return 0
