"""``auv-ground mission``: upload, download, clear or show a mission over the mission protocol."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ground_tools.commands import add_link_options, signing_of


def register(sub: Any) -> None:
    mis = sub.add_parser(
        "mission",
        help="upload, download, clear or show a mission (.toml, .waypoints, .plan)",
        description="The MAVLink mission protocol against the controller's ground port.\n"
        "Files: this project's TOML (waypoint lists, or the paper's helix generated at a\n"
        "sampling period: see missions/README.md), QGC WPL 110 (.waypoints, as MAVProxy and\n"
        "Mission Planner write it) and QGroundControl .plan JSON. Shipped: missions/.\n"
        "Exit code 0 on success, 1 when the vehicle refuses or does not answer, 2 for a bad\n"
        "file.",
        formatter_class=argparse.RawTextHelpFormatter,
    )
    mis_sub = mis.add_subparsers(dest="action", metavar="ACTION", required=True)
    actions = (
        ("upload", "send FILE to the vehicle"),
        ("show", "print FILE"),
        ("download", "fetch the vehicle's mission"),
        ("clear", "clear it"),
    )
    for name, text in actions:
        a = mis_sub.add_parser(name, help=text)
        if name in ("upload", "show"):
            a.add_argument("file", type=Path, metavar="FILE")
        if name == "download":
            a.add_argument(
                "-o",
                "--output",
                type=Path,
                metavar="FILE",
                help="write it: .waypoints, .toml or .plan (default: print it)",
            )
        if name != "show":
            add_link_options(a)
            a.add_argument("--timeout", type=float, default=60.0, metavar="SECONDS",
                           help="give up after this long, whatever the link does\n"
                           "(default 60); a failed upload leaves the mission as it was",
                           )  # fmt: skip
        a.set_defaults(func=_cmd_mission)


def _cmd_mission(args: argparse.Namespace) -> int:
    from auv_core.link.endpoint import open_connection
    from auv_core.link.mission_client import MissionTransferError, clear, download, upload
    from auv_core.mission.files import describe_mission, read_mission, write_mission
    from auv_core.mission.planner import mission_limits
    from auv_core.vehicle import load_vehicle_params
    from controller_service.gains import load_gains
    from ground_tools.session import GROUND_COMPID, GROUND_SYSID

    # The vehicle file's limits and the default GDN_UMAX: what the controller plans with unless
    # it was started with other gains.
    limits = mission_limits(load_vehicle_params(), load_gains().guidance.u_max_m_s)
    if args.action == "show":
        print(describe_mission(read_mission(args.file), limits=limits))
        return 0
    items = read_mission(args.file) if args.action == "upload" else []
    if not args.timeout > 0.0:
        raise ValueError(f"--timeout must be a number of seconds > 0, got {args.timeout}")
    ep = open_connection(args.connect, sysid=GROUND_SYSID, compid=GROUND_COMPID,
                         signing=signing_of(args))  # fmt: skip
    try:
        if args.action == "upload":
            upload(ep, items, timeout_s=args.timeout)
            print(f"uploaded {len(items)} items to {args.connect}")
        elif args.action == "download":
            got = download(ep, timeout_s=args.timeout)
            if args.output is not None:
                write_mission(args.output, got)
                print(f"wrote {len(got)} items to {args.output}")
            else:
                print(describe_mission(got, limits=limits))
        else:
            clear(ep, timeout_s=args.timeout)
            print(f"cleared the mission on {args.connect}")
    except MissionTransferError as exc:
        print(f"auv-ground: error: {exc}", file=sys.stderr)
        return 1
    finally:
        ep.close()
    return 0
