"""``auv-ground``: the operator's workstation tools.

The top-level parser and the dispatch. Each command registers its own subparser beside the
code that runs it (:mod:`ground_tools.commands`, and ``sweep`` and ``tune`` in their own
modules); the order of the registrations is the order of the commands in the help.
"""

from __future__ import annotations

import argparse
import sys

DESCRIPTION = """\
Ground tools for the AUV2000 controller stack.

Against a running auv-controller (its ground port, --connect, default 127.0.0.1:14550):
mission, arm, disarm, start, mode, status and param. The main job end to end, processes
included: demo (what `make demo` runs). The paper's studies in-process (reproduce) and through
the real processes (run), Monte Carlo sweeps over seeds, starts and model errors with their
statistics (sweep, locally or on a Dask cluster), a common tuning search for every method
(tune), the fixed-time check (fixed-time), open-loop trials of the simulated vehicle
(manoeuvre) and the benchmarks (bench).

Exit codes: 0 done, 1 the vehicle refused or did not answer (or a run failed), 2 bad input.
"""


#: The commands that run the compiled kernels in this process (a line first if still cold).
COMPILING = frozenset(("reproduce", "sweep", "tune", "bench", "run", "demo", "fixed-time",
                       "manoeuvre"))  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    from ground_tools import tune
    from ground_tools.commands import (
        bench,
        demo,
        fixed_time,
        manoeuvre,
        mission,
        param,
        recordings,
        reproduce,
        run,
        status,
        vehicle,
    )
    from ground_tools.sweep import cli as sweep

    parser = argparse.ArgumentParser(
        prog="auv-ground", description=DESCRIPTION, formatter_class=argparse.RawTextHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    registrations = (
        bench.register, reproduce.register, run.register, mission.register, vehicle.register,
        param.register, recordings.register, sweep.register, tune.register, demo.register,
        status.register, fixed_time.register, manoeuvre.register,
    )  # fmt: skip
    for register in registrations:
        register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command in COMPILING:
        from ground_tools.warmup import notice_if_cold

        notice_if_cold()
    # Imported once a command runs: --help stays clear of numpy, numba and scipy.
    from auv_core.vehicle import ParameterError

    try:
        return int(args.func(args))
    except (ParameterError, ValueError, OSError) as exc:
        print(f"auv-ground: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("auv-ground: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
