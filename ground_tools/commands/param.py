"""``auv-ground param``: list, get, set or save the controller's parameters."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ground_tools.commands import add_link_options, signing_of


def register(sub: Any) -> None:
    par = sub.add_parser(
        "param",
        help="list, get, set or save the controller's parameters (every gain and limit)",
        description="The MAVLink parameter protocol: ids of up to 16 characters, one per gain\n"
        "(see docs/parameters.md). A value outside its range is refused and the old one kept;\n"
        "the vehicle's PARAM_ERROR and its reason are printed (VALUE_OUT_OF_RANGE,\n"
        "DOES_NOT_EXIST, PERMISSION_DENIED while armed for FNT_ALPHA and GDN_MODE, ...).\n"
        "Integer values are encoded as the vehicle announces in AUTOPILOT_VERSION (this\n"
        "controller: bytewise). save writes a gains file that auv-controller --gains loads.\n"
        "Exit code 0 on success, 1 when refused or unanswered.",
        formatter_class=argparse.RawTextHelpFormatter,
    )
    par_sub = par.add_subparsers(dest="action", metavar="ACTION", required=True)
    for name, text in (("list", "every parameter, its value, range and meaning"),
                       ("get", "one parameter"), ("set", "change one"),
                       ("save", "write them all as a gains file")):  # fmt: skip
        a = par_sub.add_parser(name, help=text)
        if name == "list":
            a.add_argument("prefix", nargs="?", help="only ids starting with this (e.g. FNT_)")
        if name in ("get", "set"):
            a.add_argument("id", metavar="ID")
        if name == "set":
            a.add_argument("value", type=float, metavar="VALUE")
        if name == "save":
            a.add_argument("file", type=Path, metavar="FILE.toml")
        add_link_options(a)
        a.add_argument("--timeout", type=float, default=10.0, help="seconds (default 10)")
        a.set_defaults(func=_cmd_param)


def _cmd_param(args: argparse.Namespace) -> int:
    """param list | get ID | set ID VALUE | save FILE against the controller."""
    from auv_core.link import param_client
    from controller_service.parameters import PARAMS
    from ground_tools.session import Session

    specs = {p.id: p for p in PARAMS}
    with Session(args.connect, signing_of(args)) as link:
        try:
            pid = (getattr(args, "id", None) or "").upper()
            if args.action == "get":
                print(f"{pid} = {param_client.get(link.ep, pid, args.timeout):g}")
            elif args.action == "set":
                now = param_client.set(link.ep, pid, args.value, args.timeout)
                print(f"{pid} = {now:g}")
            else:
                values = param_client.fetch_all(link.ep, args.timeout)
                if args.action == "save":
                    print(_save_params(args.file, values))
                    return 0
                prefix = (args.prefix or "").upper()
                for pid, value in values.items():
                    if pid.startswith(prefix):
                        spec = specs.get(pid)
                        extra = f"  {spec.range_text:<16} {spec.description}" if spec else ""
                        print(f"{pid:<16} {value:<12g}{extra}")
        except param_client.ParamTransferError as exc:
            print(f"auv-ground: error: {exc}", file=sys.stderr)
            return 1
    return 0


def _save_params(path: Path, values: dict[str, float]) -> str:
    """Write the vehicle's parameters as a gains overlay that --gains loads."""
    from auv_core.link.param_protocol import wire_equal
    from controller_service.gains import load_gains
    from controller_service.parameters import ParamError, ParamTable, write_gains_overlay

    table = ParamTable.from_gains(load_gains())
    todo = {k: v for k, v in values.items() if not wire_equal(table.value(k), v)}
    changed = len(todo)
    for _ in range(2):  # a second pass for pairs checked together (u_min <= u_max)
        for pid, value in list(todo.items()):
            try:
                table.gains = table.set(pid, value)
                del todo[pid]
            except ParamError:
                continue
    if todo:
        raise ValueError(f"cannot save {', '.join(todo)}: refused by the gains checks")
    write_gains_overlay(path, table.gains)
    return (f"wrote {path}: {changed} of {len(values)} parameters differ from the defaults; "
            f"load it with auv-controller --gains {path}")  # fmt: skip
