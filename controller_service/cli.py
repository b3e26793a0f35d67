"""``auv-controller``: the autopilot process (AFtFoNTSMC of Xu et al., Drones 2026, 10(3), 198)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from auv_core.mission.planner import Home

DESCRIPTION = """\
The AUV2000 autopilot: consumes attitude and position over MAVLink from the simulator (or a
vehicle) on --vehicle, computes thrust, rudder, x_G and y_G with the adaptive fixed-time
fractional-order non-singular terminal sliding mode controller (or one of the paper's three
baselines), answers every state with one HIL_ACTUATOR_CONTROLS, and serves ground tools on --ground:
missions, commands, parameters, telemetry (any number of MAVLink ground stations).

Modes: manual (0, the stop mode: zero thrust, the mode at boot), hold (1: circle where the
vehicle is) and mission (2: follow the active mission's trajectory). It boots disarmed with the
mission kept in --mission-store; `auv-ground mission upload`, `arm` and `start` run one.
While nothing is followed it answers the simulator at wall-clock pace, so simulated time does
not run ahead while an operator prepares a mission.

With --scenario N the paper's analytic reference replaces the mission in mission mode; with
--autostart it arms at once in mission mode (studies and tests).
"""


DEFAULT_STORE = Path.home() / ".local" / "state" / "auv-stack" / "mission.waypoints"


def build_parser() -> argparse.ArgumentParser:
    from auv_core.arguments import number, whole
    from controller_service.gains import METHODS

    p = argparse.ArgumentParser(
        prog="auv-controller", description=DESCRIPTION,
        formatter_class=argparse.RawTextHelpFormatter,
    )  # fmt: skip
    p.add_argument("--vehicle", default="127.0.0.1:14560", metavar="HOST:PORT",
                   help="the simulator's (vehicle's) link (default 127.0.0.1:14560)")  # fmt: skip
    p.add_argument("--ground", default="127.0.0.1:14550", metavar="HOST:PORT",
                   help="listen for ground tools here (default 127.0.0.1:14550)")  # fmt: skip
    p.add_argument("--method", default="aftfontsmc", choices=METHODS,
                   help="inner-loop law (remus: the REMUS-class PID baseline)")  # fmt: skip
    p.add_argument("--sysid", type=whole(lo=1, hi=254), default=1, metavar="N",
                   help="MAVLink system id, 1-254 (default 1; one per vehicle; 255 is a\n"
                   "ground station's)")  # fmt: skip
    p.add_argument("--gains", type=Path, metavar="FILE",
                   help="gains file (default: the paper's Table 1 and 2); the parameters\n"
                   "the ground sees and sets are these gains")  # fmt: skip
    p.add_argument("--save-gains", type=Path, metavar="FILE",
                   help="write the gains here (an overlay for --gains) after every\n"
                   "accepted PARAM_SET")  # fmt: skip
    p.add_argument("--model", type=Path, metavar="PARAMS.toml",
                   help="nominal model (default: AUV2000 with documented errors)")  # fmt: skip
    p.add_argument("--scenario", type=int, choices=(1, 2),
                   help="follow the paper's analytic reference in mission mode")  # fmt: skip
    p.add_argument("--autostart", action="store_true",
                   help="arm at once in mission mode (--scenario's reference or the stored\n"
                   "mission)")  # fmt: skip
    p.add_argument("--home", default=None, metavar="LAT,LON[,ALT]",
                   help="origin of the local frame for global-frame missions, degrees and m\n"
                   "above sea level (default 43.2,5.3,0: offshore, arbitrary)")  # fmt: skip
    p.add_argument("--control-rate", type=number(lo=0.0, hi=1000.0, lo_open=True), default=100.0,
                   metavar="HZ",
                   help="states per simulated second, as the simulator sends them")  # fmt: skip
    p.add_argument("--realtime", action="store_true",
                   help="the simulator runs in real time (clears the lockstep flag)")  # fmt: skip
    p.add_argument("--mission-store", default=str(DEFAULT_STORE), metavar="FILE",
                   help=f"keep the active mission here across restarts (default {DEFAULT_STORE};\n"
                   "'none' keeps it in memory only)")  # fmt: skip
    p.add_argument("--rerun", default="off", metavar="SINK",
                   help="telemetry to rerun: off (default), save:PATH.rrd, connect:URL, spawn,\n"
                   "or serve (gRPC on 127.0.0.1 for `rerun --connect`)")  # fmt: skip
    p.add_argument(
        "--rerun-hz",
        type=number(lo=0.0, hi=1000.0, lo_open=True),
        default=20.0,
        metavar="HZ",
        help="rows per simulated second in a recording (default 20; 100: all)",
    )
    p.add_argument("--recording-id", metavar="ID",
                   help="rerun recording id (to merge with the simulator's truth)")  # fmt: skip
    p.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="sign the ground link with MAVLink 2 signing: FILE holds the 32-byte\n"
                   "secret (head -c 32 /dev/urandom > FILE; chmod 600 FILE). Writes\n"
                   "(commands, mission upload/clear/set-current, PARAM_SET) must then be\n"
                   "signed with it; telemetry, parameter and mission reads stay open to any\n"
                   "station. See the README, 'Exposing the ground port safely'.")  # fmt: skip
    p.add_argument("--flight-log", type=Path, metavar="FILE",
                   help="write t, eta, eta_d, nu, nu_c, tau, commands, sliding variables and\n"
                   "adaptive estimates here, one row per state, streamed in batches: .arrows\n"
                   "(Arrow IPC stream: pandas via pyarrow, polars.read_ipc_stream; a killed\n"
                   "run keeps all but its last half second), .csv (streamed too), or .npz\n"
                   "(converted at the end; FILE.partial.arrows until then). The folder must\n"
                   "exist.")  # fmt: skip
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from auv_core.tablelog import check_output_path, check_suffix

    if args.flight_log is not None:
        try:
            check_suffix(args.flight_log, "--flight-log")
        except ValueError as exc:
            parser.error(str(exc))
    if abs(1000.0 / args.control_rate - round(1000.0 / args.control_rate)) > 1e-9:
        parser.error("--control-rate must give a whole number of milliseconds (time_boot_ms)")
    from auv_core.link.endpoint import parse_address
    from auv_core.link.signing import load_key
    from auv_core.mission.planner import DEFAULT_HOME
    from auv_core.trajectories import scenario_reference
    from controller_service.controller import make_controller
    from controller_service.gains import load_gains
    from controller_service.node import ControllerNode, NodeConfig
    from controller_service.nominal import load_nominal_model

    try:
        if args.flight_log is not None:  # before the run, not after it with its data lost
            check_output_path(args.flight_log, "--flight-log")
        home = DEFAULT_HOME if args.home is None else _home(args.home)
        signing_key = load_key(args.signing_key) if args.signing_key is not None else None
        gains = load_gains(args.gains)
        model = load_nominal_model(args.model)
        controller = make_controller(
            method=args.method, gains=gains, model=model, dt=1.0 / args.control_rate
        )
        node = ControllerNode(
            NodeConfig(
                vehicle=parse_address(args.vehicle),
                ground=parse_address(args.ground),
                scenario=scenario_reference(args.scenario) if args.scenario else None,
                autostart=args.autostart,
                flight_log=args.flight_log,
                lockstep=not args.realtime,
                mission_store=None if args.mission_store == "none" else Path(args.mission_store),
                home=home,
                save_gains=args.save_gains,
                rerun=args.rerun,
                rerun_hz=args.rerun_hz,
                recording_id=args.recording_id,
                sysid=args.sysid,
                signing_key=signing_key,
            ),
            controller,
        )
    except (ValueError, OSError) as exc:
        print(f"auv-controller: error: {exc}", file=sys.stderr)
        return 2
    if args.autostart and not node.armed:
        node.close()
        print("auv-controller: error: --autostart needs --scenario or a stored mission that can "
              "be followed", file=sys.stderr)  # fmt: skip
        return 2
    return node.run()


def _home(text: str) -> Home:
    from auv_core.mission.planner import Home

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in (2, 3):
        raise ValueError(f"--home must be LAT,LON or LAT,LON,ALT, got {text!r}")
    return Home(*values)


if __name__ == "__main__":
    sys.exit(main())
