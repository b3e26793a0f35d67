"""``auv-ground inspect | report``: recordings and logs (:mod:`ground_tools.recordings`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    ins = sub.add_parser(
        "inspect",
        help="open recordings (.rrd) in the rerun viewer, or render a screenshot",
        description="Open one or more .rrd files in the viewer that ships with rerun-sdk 0.41\n"
        "(files of one run share a recording id and merge). The viewer binds 127.0.0.1.\n"
        "--screenshot renders one PNG headlessly, once the viewer has loaded every file and\n"
        "drawn it (the picture has stopped changing); that needs a Vulkan driver (a software\n"
        "one, mesa-vulkan-drivers, works without a GPU).",
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ins.add_argument("files", nargs="+", type=Path, metavar="FILE.rrd")
    ins.add_argument("--screenshot", type=Path, metavar="PNG", help="render to this file and exit")
    ins.add_argument("--size", default="1600x900", metavar="WxH", help="screenshot size")
    ins.set_defaults(func=_cmd_inspect)

    rpt = sub.add_parser(
        "report",
        help="Table 3 of a recording or a log, and the paper's figures as PNG (--plots)",
        description="Metrics of a .rrd recording (its rows, at the recording's rate) or of the\n"
        "plain-data logs (the controller's --flight-log, reproduce --out files), and with\n"
        "--plots DIR the trajectory, errors, velocities, inputs and sliding variables as PNG.\n"
        "--recover first rewrites a recording whose writer was killed (rerun rrd optimize).",
        formatter_class=argparse.RawTextHelpFormatter,
    )
    rpt.add_argument("file", type=Path, metavar="FILE",
                     help=".rrd, a flight log (.arrows, .arrow, .csv, .npz), or a reproduce\n"
                     "--out .npz")  # fmt: skip
    rpt.add_argument("--plots", type=Path, metavar="DIR", help="write PNG figures here")
    rpt.add_argument("--recover", action="store_true", help="recover a killed run's .rrd first")
    rpt.set_defaults(func=_cmd_report)


def _cmd_inspect(args: argparse.Namespace) -> int:
    from ground_tools.recordings import inspect

    return inspect(args.files, args.screenshot, size=args.size)


def _cmd_report(args: argparse.Namespace) -> int:
    from ground_tools.recordings import recover, report, verify

    path = args.file
    if args.recover:
        fixed = path.with_name(path.stem + ".recovered.rrd")
        recover(path, fixed)
        ok, text = verify(fixed)
        print(f"recovered {path} as {fixed}: rerun rrd verify {'passes' if ok else 'fails'}")
        if not ok:
            print(text, file=sys.stderr)
            return 1
        path = fixed
    print(report(path, args.plots))
    return 0
