"""``auv-sim``: the AUV2000 simulator process."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from auv_core.arguments import number, positive, whole
from auv_core.kinematics import SingularAttitudeError
from auv_core.link.endpoint import parse_address
from auv_core.tablelog import check_output_path, check_suffix
from auv_core.trajectories import scenario_initial_eta
from auv_core.vehicle import ParameterError, VehicleParams, load_vehicle_params
from vehicle_sim import plant
from vehicle_sim.disturbances import NAMES, Disturbance, make_disturbance
from vehicle_sim.truthlog import TRUTH, open_truth_log

DESCRIPTION = """\
Simulate the 6-DOF AUV2000 (Fossen model, moving-mass roll/pitch actuators, rudder,
propeller, ocean disturbances of the paper's eq. 57/58).

By default it serves the MAVLink vehicle link on --listen: it publishes ATTITUDE and
LOCAL_POSITION_NED once per control period and applies the HIL_ACTUATOR_CONTROLS that answer
them, in lockstep (as fast as the controller answers; the default) or in real time. With them
go its instruments: the depth sensor's SCALED_PRESSURE ([depth_sensor] rate_hz of simulated
time, default 10 Hz) and the battery's BATTERY_STATUS (1 Hz of simulated time; the energy the
propeller, the actuators and the hotel load draw, from the vehicle file's [battery]). Without a
controller it can also run open loop (--open-loop), with no network.
Units: SI, angles in radians; eta = x,y,z (NED, m), phi,theta,psi (rad).
"""

SCENARIO_DISTURBANCE = {1: "scenario1", 2: "scenario2"}


def _floats(text: str, n: int, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} {text!r}: must be {n} comma-separated "
                                         "numbers") from None  # fmt: skip
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{what} {text!r}: must be {n} comma-separated finite "
                                         "numbers")  # fmt: skip
    return values


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="auv-sim", description=DESCRIPTION, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument(
        "--vehicle",
        type=Path,
        metavar="PARAMS.toml",
        help="vehicle parameter file (default: the shipped AUV2000)",
    )
    dist = parser.add_mutually_exclusive_group()
    dist.add_argument(
        "--scenario", type=int, choices=(1, 2), help="use the disturbance of the paper's scenario"
    )
    dist.add_argument("--disturbance", choices=sorted(NAMES), help="disturbance by name")
    parser.add_argument(
        "--current",
        type=lambda s: _floats(s, 3, "--current"),
        default=[0.0, 0.0, 0.0],
        metavar="N,E,D",
        help="constant current in NED, m/s (default 0,0,0)",
    )
    parser.add_argument(
        "--initial-state",
        type=lambda s: _floats(s, 6, "--initial-state"),
        metavar="x,y,z,phi,theta,psi",
        help="initial eta (m, rad); the vehicle starts at rest (default: the scenario's, or 0)",
    )
    parser.add_argument(
        "--open-loop",
        type=lambda s: _floats(s, 4, "--open-loop"),
        metavar="T,R,XG,YG",
        help="run without a controller under this constant normalized command in [-1, 1]:\n"
        "thrust, rudder, x_G, y_G",
    )
    parser.add_argument(
        "--listen",
        default="127.0.0.1:14560",
        metavar="HOST:PORT",
        help="vehicle link address (default 127.0.0.1:14560)",
    )
    parser.add_argument(
        "--controller", metavar="HOST:PORT",
        help="serve only the controller sending from this address (default: the first that\n"
        "says hello: a HEARTBEAT of a submarine autopilot, component 1); every other sender\n"
        "is ignored and counted",
    )  # fmt: skip
    parser.add_argument(
        "--controller-sysid", type=whole(lo=1, hi=255), metavar="N",
        help="serve only a controller with this MAVLink system id (1-255)",
    )  # fmt: skip
    parser.add_argument(
        "--safe-after", type=number(lo=0.0, hi=3600.0, lo_open=True), default=0.5, metavar="S",
        help="wall-clock silence of the controller after which the plant gets the safe output\n"
        "(default 0.5 s; in lockstep a longer one keeps a run repeatable on a stalled machine)",
    )  # fmt: skip
    timing = parser.add_mutually_exclusive_group()
    timing.add_argument(
        "--lockstep", dest="lockstep", action="store_true", default=True,
        help="advance only on the controller's reply (default)",
    )  # fmt: skip
    timing.add_argument(
        "--realtime", dest="lockstep", action="store_false", help="follow the wall clock"
    )
    parser.add_argument(
        "--control-rate", type=number(lo=0.0, hi=1000.0, lo_open=True), default=100.0,
        metavar="HZ",
        help="state messages per simulated second (default 100)",
    )  # fmt: skip
    parser.add_argument(
        "--stats-json", type=Path, metavar="FILE",
        help="write cycle count, timing, latency and jitter figures here at the end\n"
        "(its folder must exist: checked before the run)",
    )  # fmt: skip
    parser.add_argument(
        "--dt",
        type=positive,
        default=0.01,
        help="integration step (s), at most the control period",
    )
    parser.add_argument(
        "--duration", type=number(lo=0.0, hi=1e9, lo_open=True), default=100.0,
        help="run length (s), default 100",
    )  # fmt: skip
    parser.add_argument(
        "--seed", type=whole(lo=0, hi=2**63 - 1), default=0,
        help="seed of the random disturbance term and of the depth sensor's noise (a whole\n"
        "number >= 0)",
    )  # fmt: skip
    parser.add_argument(
        "--truth-log", type=Path, metavar="FILE",
        help="write ground truth here, one row per period, streamed in batches as the run goes:\n"
        ".arrows (Arrow IPC stream: pandas via pyarrow, polars.read_ipc_stream; a killed\n"
        "run keeps all but its last half second), .csv (streamed too), or .npz (converted\n"
        "at the end; FILE.partial.arrows until then). The folder must exist.",
    )  # fmt: skip
    return parser


def _serve(
    args: argparse.Namespace,
    params: VehicleParams,
    dist: Disturbance,
    eta0: tuple[float, ...],
    parser: argparse.ArgumentParser,
) -> int:
    from vehicle_sim.node import SimConfig, SimNode

    if abs(1000.0 / args.control_rate - round(1000.0 / args.control_rate)) > 1e-9:
        parser.error("--control-rate must give a whole number of milliseconds (time_boot_ms)")
    if args.dt > 1.0 / args.control_rate + 1e-12:
        parser.error("--dt must not exceed the control period 1/--control-rate")
    try:
        listen = parse_address(args.listen)
        controller = None if args.controller is None else parse_address(args.controller)
        node = SimNode(
            SimConfig(
                listen=listen,
                params=params,
                disturbance=dist,
                initial_eta=eta0,
                lockstep=args.lockstep,
                dt=args.dt,
                control_rate_hz=args.control_rate,
                duration_s=args.duration,
                truth_log=args.truth_log,
                stats_json=args.stats_json,
                controller=controller,
                controller_sysid=args.controller_sysid,
                stale_s=args.safe_after,
                seed=args.seed,
            )
        )
    except (ValueError, OSError) as exc:
        print(f"auv-sim: error: {exc}", file=sys.stderr)
        return 2
    return node.run()


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.truth_log is not None:
            check_suffix(args.truth_log, "--truth-log")
    except ValueError as exc:
        parser.error(str(exc))
    n = round(args.duration / args.dt)
    if n < 1:
        parser.error("--duration must be at least one --dt")
    try:
        params = load_vehicle_params(args.vehicle)
        name = args.disturbance or SCENARIO_DISTURBANCE.get(args.scenario, "none")
        dist = make_disturbance(name, seed=args.seed, current_n=args.current)
        eta0 = args.initial_state
        if eta0 is None:
            eta0 = scenario_initial_eta(args.scenario) if args.scenario else [0.0] * 6
        state = plant.initial_state(eta=eta0)
        # Every output path before the run, not after it with the run's data lost.
        for flag, path in (("--truth-log", args.truth_log), ("--stats-json", args.stats_json)):
            if path is not None:
                check_output_path(path, flag)
    except (ParameterError, ValueError) as exc:
        print(f"auv-sim: error: {exc}", file=sys.stderr)
        return 2
    if args.open_loop is None:
        return _serve(args, params, dist, tuple(eta0), parser)

    try:
        log = open_truth_log(args.truth_log, dist, what="--truth-log")
    except ValueError as exc:
        print(f"auv-sim: error: {exc}", file=sys.stderr)
        return 2
    row = np.empty(TRUTH.size)
    wall0 = time.perf_counter()
    k = 0
    status = 0
    try:
        for k in range(n + 1):
            t = k * args.dt
            row[TRUTH["t"]] = t
            row[TRUTH["eta"]], row[TRUTH["nu"]] = state.eta, state.nu
            row[TRUTH["actuators"]] = state.actuators
            row[TRUTH["cmd_state_t"]] = np.nan  # open loop: no reply to any state
            if k < n:
                state = plant.step(state, args.open_loop, t, args.dt, params, dist)
            # the command applied over [t, t + dt], as the plant accepted it
            row[TRUTH["command"]] = state.command
            log.append(row)  # its tau_d is filled in as the batch is written
        k = n + 1
    except KeyboardInterrupt:
        print(f"auv-sim: interrupted at t = {k * args.dt:.2f} s", file=sys.stderr)
        status = 130
    except SingularAttitudeError as exc:
        print(f"auv-sim: stopped at t = {k * args.dt:.2f} s: {exc}", file=sys.stderr)
        status = 1
    wall = time.perf_counter() - wall0
    log.close()
    if args.truth_log is not None:
        print(f"wrote {log.rows} rows to {args.truth_log}")
    eta = state.eta
    print(
        f"t = {(k - 1) * args.dt:.2f} s  eta = [{', '.join(f'{v:.3f}' for v in eta)}]  "
        f"u = {state.nu[0]:.3f} m/s  ({(k - 1) * args.dt / max(wall, 1e-9):.0f}x real time)"
    )
    if state.clipped_commands or state.rejected_commands:
        print(f"commands clipped: {state.clipped_commands}, rejected: {state.rejected_commands}")
    return status


if __name__ == "__main__":
    sys.exit(main())
