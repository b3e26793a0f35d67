"""``auv-controller``: the autopilot process (AFtFoNTSMC of Xu et al., Drones 2026, 10(3), 198)."""

from __future__ import annotations

import argparse
import sys

DESCRIPTION = """\
The AUV2000 autopilot: consumes attitude and position over MAVLink from the simulator (or a
vehicle), computes thrust, rudder, x_G and y_G with the adaptive fixed-time fractional-order
non-singular terminal sliding mode controller (or one of the paper's three baselines), and
serves missions, commands and parameters to ground tools on its ground port.

Not built yet: the control law, the vehicle link and the ground link each arrive with their
own issue. This command exists so that the installed scripts and their help are stable.
"""


def build_parser() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(
        prog="auv-controller",
        description=DESCRIPTION,
        formatter_class=argparse.RawTextHelpFormatter,
    )


def main(argv: list[str] | None = None) -> int:
    build_parser().parse_args(argv)
    print("auv-controller: the controller service is not built yet (see --help)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
