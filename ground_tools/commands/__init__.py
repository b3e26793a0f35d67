"""The commands of ``auv-ground``, one module each: ``register(sub)`` adds the command's
subparser (its options, defaults and help) to the top-level parser's subparsers and points it
at the function that runs it, beside that function.

:mod:`ground_tools.cli` builds the top-level parser, calls the registrations in the order the
help lists the commands, and dispatches. What a command needs to run is imported inside its
function, so that ``auv-ground --help`` and a command that needs little start quickly;
``sweep`` and ``tune`` register from their own modules (:mod:`ground_tools.sweep.cli`,
:mod:`ground_tools.tune`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from auv_core.link.signing import LinkSigning

DEFAULT_CONNECT = "127.0.0.1:14550"
CONNECT_HELP = (
    "the controller's ground port: HOST:PORT, or a pymavlink UDP string\n"
    "(udpout:HOST:PORT, udpin:HOST:PORT) (default 127.0.0.1:14550)"
)
RERUN_HELP = (
    "telemetry to rerun: off, save:PATH.rrd, connect:URL, spawn, or serve\n"
    "(127.0.0.1 only); one subtree per run, so the viewer overlays them"
)
#: The names of vehicle_sim.disturbances.NAMES, sorted, written out so that --help need not
#: import the compiled kernels (tests/test_bench_stats.py holds the two together).
DISTURBANCES = ("eq57", "eq58", "none", "scenario1", "scenario2")
SIGNING_HELP = (
    "sign what is sent with MAVLink 2 signing: FILE holds the controller's\n"
    "32-byte key (auv-controller --signing-key); needed for writes when the\n"
    "controller signs"
)


def add_link_options(parser: Any) -> None:
    """``--connect`` and ``--signing-key``: how a command reaches the controller."""
    parser.add_argument("--connect", default=DEFAULT_CONNECT, metavar="ADDRESS",
                        help=CONNECT_HELP)  # fmt: skip
    parser.add_argument("--signing-key", type=Path, metavar="FILE", help=SIGNING_HELP)


def signing_of(args: Any) -> LinkSigning | None:
    """The signing state for ``--signing-key`` (None without it); ValueError for a bad key."""
    from auv_core.link.signing import LinkSigning, load_key

    path = getattr(args, "signing_key", None)
    return None if path is None else LinkSigning(load_key(path))
