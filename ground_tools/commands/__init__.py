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

DEFAULT_CONNECT = "127.0.0.1:14550"
CONNECT_HELP = (
    "the controller's ground port: HOST:PORT, or a pymavlink UDP string\n"
    "(udpout:HOST:PORT, udpin:HOST:PORT) (default 127.0.0.1:14550)"
)
RERUN_HELP = (
    "telemetry to rerun: off, save:PATH.rrd, connect:URL, spawn, or serve\n"
    "(127.0.0.1 only); one subtree per run, so the viewer overlays them"
)
