"""``auv-ground ping | status``: is the process alive, and what is the vehicle doing."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from ground_tools.commands import add_link_options, signing_of


def register(sub: Any) -> None:
    png = sub.add_parser(
        "ping",
        help="is a simulator or controller alive? (a HEARTBEAT each way; health checks)",
        description="Send a ground station's HEARTBEAT to ADDRESS and wait for the process's\n"
        "own. Exit 0 when it answers, 1 when it does not within --timeout.",
        formatter_class=argparse.RawTextHelpFormatter,
    )
    add_link_options(png)
    png.add_argument("--timeout", type=float, default=3.0, help="seconds (default 3)")
    png.set_defaults(func=_cmd_ping)

    st = sub.add_parser(
        "status",
        help="watch the vehicle: mode, position, errors, mission progress (live line)",
        description="A live one-line view of the vehicle (mode, arming, time, position, speed, "
        "tracking error, mission item) with its STATUSTEXT messages; Ctrl-C ends it.\n"
        "--once prints a table and exits (1 if the vehicle is silent).",
        formatter_class=argparse.RawTextHelpFormatter,
    )
    st.add_argument("--once", action="store_true", help="print one table and exit")
    add_link_options(st)
    st.add_argument("--timeout", type=float, default=5.0,
                    help="seconds to wait for the first HEARTBEAT")  # fmt: skip
    st.set_defaults(func=_cmd_status)


def _heard(link: Any, timeout: float) -> bool:
    """Whether the vehicle's HEARTBEAT arrives within ``timeout`` (else say so)."""
    from ground_tools.session import LinkError

    try:
        link.wait_for({"HEARTBEAT"}, timeout)
    except LinkError as exc:
        print(f"auv-ground: error: {exc}", file=sys.stderr)
        return False
    return True


def _cmd_ping(args: argparse.Namespace) -> int:
    """Is a process alive? It answers our HEARTBEAT with its own (container health checks)."""
    from ground_tools.session import Session

    with Session(args.connect, signing_of(args)) as link:
        if not _heard(link, args.timeout):
            return 1
        hb = link.latest["HEARTBEAT"]
        print(f"{args.connect}: alive (MAV_TYPE {hb.type}, MAV_STATE {hb.system_status})")
    return 0


def _cmd_status(args: argparse.Namespace) -> int:
    from ground_tools.session import Session, status_fields

    with Session(args.connect, signing_of(args)) as link:
        if not _heard(link, args.timeout):
            return 1
        if args.once:
            # Wait a little for the streams that follow the first heartbeat.
            deadline = time.monotonic() + 2.0
            want = {"LOCAL_POSITION_NED", "MISSION_CURRENT"}
            while time.monotonic() < deadline and not want <= link.latest.keys():
                link.poll(0.1)
            fields = status_fields(link.latest)
            width = max(len(k) for k in fields)
            for key, value in fields.items():
                print(f"{key:<{width}}  {value}")
            return 0
        tty = sys.stdout.isatty()
        last_line, last_print, shown = "", 0.0, 0
        while True:
            link.poll(0.1)
            for text in link.texts[shown:]:
                print(("\r\033[K" if tty else "") + f"vehicle: {text}", flush=True)
            shown = len(link.texts)
            now = time.monotonic()
            silent = now - link.ep.peers[next(iter(link.ep.peers))].last_heard if link.ep.peers \
                else 0.0  # fmt: skip
            f = status_fields(link.latest)
            line = " | ".join(v for k, v in f.items() if k in (
                "mode", "armed", "time", "position", "speed", "error", "mission"))  # fmt: skip
            if silent > 3.0:
                line = f"no message from {args.connect} for {silent:.0f} s"
            if tty:
                print("\r\033[K" + line, end="", flush=True)
            elif line != last_line and now - last_print >= 1.0:
                print(line, flush=True)
                last_line, last_print = line, now
