"""``auv-ground demo``: the main job end to end (:mod:`ground_tools.demo`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

#: The demo's mission (ground_tools.demo uses it), here so that --help need not import the demo
#: and its numpy and scipy. ground_tools/missions links to the top-level missions/ and ships as
#: package data, so the default is there in a checkout and in every install alike.
DEFAULT_MISSION = Path(__file__).resolve().parents[1] / "missions" / "scenario2.toml"


def register(sub: Any) -> None:
    from controller_service.gains import METHODS

    dm = sub.add_parser(
        "demo",
        help="the main job end to end: sim + controller, upload the Scenario 2 mission, run it",
        description="Start auv-sim and auv-controller as processes, upload the mission through "
        "the MAVLink mission\nprotocol, arm, start, follow it to the end in lockstep, stop "
        "both and print the metrics\nbeside the paper's Table 3. Ctrl-C stops everything.",
        formatter_class=argparse.RawTextHelpFormatter,
    )
    dm.add_argument("--mission", type=Path, default=DEFAULT_MISSION, metavar="FILE",
                    help="mission file (default missions/scenario2.toml)")  # fmt: skip
    dm.add_argument("--method", default="aftfontsmc",
                    choices=METHODS)  # fmt: skip
    dm.add_argument("--seed", type=int, default=1, help="seed of eq. 58's random term")
    dm.add_argument("--out", type=Path, default=Path("demo-out"), metavar="DIR",
                    help="logs and metrics go here (default ./demo-out)")  # fmt: skip
    dm.add_argument("--rerun", metavar="SINK",
                    help="telemetry: default save:DIR/demo.rrd (and DIR/truth.rrd); off, "
                    "connect:URL, spawn, serve")  # fmt: skip
    dm.set_defaults(func=_cmd_demo)


def _cmd_demo(args: argparse.Namespace) -> int:
    from ground_tools.demo import DemoSpec, demo_command

    return demo_command(DemoSpec(mission=args.mission, method=args.method, out_dir=args.out,
                                 seed=args.seed, rerun=args.rerun))  # fmt: skip
