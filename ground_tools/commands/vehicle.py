"""``auv-ground arm | disarm | start | mode``: one command, its COMMAND_ACK, and the vehicle's
reasons."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from controller_service import modes
from ground_tools.commands import add_link_options, signing_of

VEHICLE_COMMANDS = (
    ("arm", "arm the vehicle (COMPONENT_ARM_DISARM)"),
    ("disarm", "disarm it"),
    ("start", "start the mission (MISSION_START) from --item; arm first"),
    ("mode", "set the mode (DO_SET_MODE, PX4's main and sub mode): "
     + ", ".join(modes.NAMES)),
)  # fmt: skip


def register(sub: Any) -> None:
    for name, text in VEHICLE_COMMANDS:
        a = sub.add_parser(name, help=text, description=text + ".\nExit code 0 when the "
                           "vehicle accepts, 1 when it refuses or does not answer.",
                           formatter_class=argparse.RawTextHelpFormatter)  # fmt: skip
        if name == "start":
            a.add_argument("--item", type=int, default=0, help="first mission item (default 0)")
        if name == "mode":
            a.add_argument("name", choices=tuple(modes.NAMES),
                           help="the mode:\n" + modes.help_text())  # fmt: skip
        add_link_options(a)
        a.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the ACK")
        a.set_defaults(func=_cmd_vehicle_command)


def _cmd_vehicle_command(args: argparse.Namespace) -> int:
    from auv_core.link.commands import ARM_DISARM, CUSTOM_MODE_ENABLED, DO_SET_MODE, MISSION_START
    from ground_tools.session import LinkError, Session, result_name

    params: tuple[float, ...]
    if args.command == "arm":
        cmd, params = ARM_DISARM, (1.0,)
    elif args.command == "disarm":
        cmd, params = ARM_DISARM, (0.0,)
    elif args.command == "start":
        cmd, params = MISSION_START, (float(args.item), 0.0)
    else:
        spec = modes.spec(modes.NAMES[args.name])
        cmd, params = DO_SET_MODE, (float(CUSTOM_MODE_ENABLED), float(spec.main), float(spec.sub))
    with Session(args.connect, signing_of(args)) as link:
        try:
            result = link.command(cmd, *params, timeout=args.timeout)
        except LinkError as exc:
            print(f"auv-ground: error: {exc}", file=sys.stderr)
            return 1
        link.poll(0.2)  # the STATUSTEXT that says why travels just behind the ACK
        label = args.command if args.command != "mode" else f"mode {args.name}"
        print(f"{label}: {result_name(result)}")
        for text in link.texts:
            print(f"  vehicle: {text}")
    return 0 if result == 0 else 1
