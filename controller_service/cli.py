"""``auv-controller``: the autopilot process (AFtFoNTSMC of Xu et al., Drones 2026, 10(3), 198)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DESCRIPTION = """\
The AUV2000 autopilot: consumes attitude and position over MAVLink from the simulator (or a
vehicle) on --vehicle, computes thrust, rudder, x_G and y_G with the adaptive fixed-time
fractional-order non-singular terminal sliding mode controller (or one of the paper's three
baselines), answers every state with one HIL_ACTUATOR_CONTROLS, and serves ground tools on
--ground (heartbeats and telemetry today; missions, commands and parameters come with the
ground link).

With --scenario N --autostart it arms at once and follows the paper's analytic reference
(studies and tests). Without --autostart it waits disarmed and answers with zeros.
"""


DEFAULT_STORE = Path.home() / ".local" / "state" / "auv-stack" / "mission.waypoints"


def build_parser() -> argparse.ArgumentParser:
    from controller_service.config import METHODS

    p = argparse.ArgumentParser(
        prog="auv-controller", description=DESCRIPTION,
        formatter_class=argparse.RawTextHelpFormatter,
    )  # fmt: skip
    p.add_argument("--vehicle", default="127.0.0.1:14560", metavar="HOST:PORT",
                   help="the simulator's (vehicle's) link (default 127.0.0.1:14560)")  # fmt: skip
    p.add_argument("--ground", default="127.0.0.1:14550", metavar="HOST:PORT",
                   help="listen for ground tools here (default 127.0.0.1:14550)")  # fmt: skip
    p.add_argument("--method", default="aftfontsmc", choices=METHODS, help="inner-loop law")
    p.add_argument("--gains", type=Path, metavar="FILE",
                   help="gains file (default: the paper's Table 1 and 2)")  # fmt: skip
    p.add_argument("--model", type=Path, metavar="PARAMS.toml",
                   help="nominal model (default: AUV2000 with documented errors)")  # fmt: skip
    p.add_argument("--scenario", type=int, choices=(1, 2),
                   help="the paper's analytic reference to follow when armed")  # fmt: skip
    p.add_argument("--autostart", action="store_true",
                   help="arm at once and follow --scenario's reference")  # fmt: skip
    p.add_argument("--control-rate", type=float, default=100.0, metavar="HZ",
                   help="states per simulated second, as the simulator sends them")  # fmt: skip
    p.add_argument("--realtime", action="store_true",
                   help="the simulator runs in real time (clears the lockstep flag)")  # fmt: skip
    p.add_argument("--mission-store", default=str(DEFAULT_STORE), metavar="FILE",
                   help=f"keep the active mission here across restarts (default {DEFAULT_STORE};\n"
                   "'none' keeps it in memory only)")  # fmt: skip
    p.add_argument("--flight-log", type=Path, metavar="FILE",
                   help="write t, eta, eta_d, nu, nu_c, tau, commands, sliding variables and\n"
                   "adaptive estimates here at the end (.npz or .csv)")  # fmt: skip
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.autostart and args.scenario is None:
        parser.error("--autostart needs --scenario: missions arrive with the ground link")
    if args.flight_log is not None and args.flight_log.suffix.lower() not in (".npz", ".csv"):
        parser.error("--flight-log: use a .npz or .csv file name")
    if not 0 < args.control_rate <= 1000:
        parser.error("--control-rate must be in (0, 1000] Hz")
    if abs(1000.0 / args.control_rate - round(1000.0 / args.control_rate)) > 1e-9:
        parser.error("--control-rate must give a whole number of milliseconds (time_boot_ms)")
    from auv_core.link.endpoint import parse_address
    from auv_core.trajectories import scenario_reference
    from controller_service.config import load_gains
    from controller_service.fast import make_controller
    from controller_service.node import ControllerNode, NodeConfig
    from controller_service.nominal import load_nominal_model

    try:
        gains = load_gains(args.gains)
        model = load_nominal_model(args.model)
        controller = make_controller(
            method=args.method, gains=gains, model=model, dt=1.0 / args.control_rate
        )
        node = ControllerNode(
            NodeConfig(
                vehicle=parse_address(args.vehicle),
                ground=parse_address(args.ground),
                reference=scenario_reference(args.scenario) if args.scenario else None,
                autostart=args.autostart,
                flight_log=args.flight_log,
                lockstep=not args.realtime,
                mission_store=None if args.mission_store == "none" else Path(args.mission_store),
            ),
            controller,
        )
    except (ValueError, OSError) as exc:
        print(f"auv-controller: error: {exc}", file=sys.stderr)
        return 2
    return node.run()


if __name__ == "__main__":
    sys.exit(main())
