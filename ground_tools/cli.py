"""``auv-ground``: the operator's workstation tools."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from auv_core.params import ParameterError, load_vehicle_params
from vehicle_sim.disturbances import NAMES, make_disturbance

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


def _cmd_bench(args: argparse.Namespace) -> int:
    from ground_tools.bench import run_bench

    run_bench(json_path=args.json, quick=args.quick, only=set(args.only) if args.only else None)
    return 0


def _cmd_manoeuvre(args: argparse.Namespace) -> int:
    from ground_tools.manoeuvre import print_trials

    params = load_vehicle_params(args.vehicle)
    dist = make_disturbance(args.disturbance, seed=args.seed)
    print_trials(params, dist)
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from controller_service.config import load_gains
    from controller_service.nominal import load_nominal_model
    from ground_tools.studies import reproduce

    if not (args.duration > 0 and args.dt > 0):
        raise ValueError("--duration and --dt must be positive")
    from ground_tools.sweep.setup import parse_factors, parse_start, with_model_factors

    current = _current(args.current)
    if not args.window >= 0:
        raise ValueError("--window must be at least 0 s")
    model = load_nominal_model(args.model)
    if args.nominal_perturbation:
        model = with_model_factors(model, parse_factors(args.nominal_perturbation))
    reproduce(
        start=parse_start(args.initial_state) if args.initial_state else None,
        current_n=current,
        window_s=args.window,
        scenario=args.scenario,
        methods=args.methods,
        duration_s=args.duration,
        dt_s=args.dt,
        seed=args.seed,
        disturbance=args.disturbance,
        plant_params=load_vehicle_params(args.vehicle),
        gains=load_gains(args.gains),
        model=model,
        json_path=args.json,
        out_dir=args.out,
        rerun=args.rerun,
        rerun_hz=args.rerun_hz,
    )
    return 0


def _current(text: str | None) -> tuple[float, float, float]:
    """``--current N,E,D`` in m/s."""
    if not text:
        return (0.0, 0.0, 0.0)
    try:
        parts = tuple(float(p) for p in text.split(","))
    except ValueError:
        raise ValueError(f"--current {text!r}: three numbers N,E,D in m/s") from None
    if len(parts) != 3 or not all(math.isfinite(p) and abs(p) <= 5.0 for p in parts):
        raise ValueError(f"--current {text!r}: three finite numbers N,E,D within +-5 m/s")
    return (parts[0], parts[1], parts[2])


def _cmd_run(args: argparse.Namespace) -> int:
    from ground_tools.run import RunError, RunSpec, run_command

    if args.scenario == 2 and args.subcase != 1:
        raise ValueError("Scenario 2 has a single case (--subcase 1)")
    spec = RunSpec(
        scenario=args.scenario, subcase=args.subcase, method=args.method,
        duration_s=args.duration, realtime=args.realtime, seed=args.seed, gains=args.gains,
        model=args.model, rerun=args.rerun,
    )  # fmt: skip
    try:
        run_command(spec, json_path=args.json, out_dir=args.out)
    except RunError as exc:
        print(f"auv-ground: error: {exc}", file=sys.stderr)
        return 1
    return 0


def _cmd_mission(args: argparse.Namespace) -> int:
    from auv_core.link.endpoint import open_connection
    from auv_core.link.mission_client import MissionTransferError, clear, download, upload
    from auv_core.mission.files import describe_mission, read_mission, write_mission
    from auv_core.mission.planner import mission_limits
    from auv_core.params import load_vehicle_params
    from controller_service.config import load_gains

    # The vehicle file's limits and the default GDN_UMAX: what the controller plans with unless
    # it was started with other gains.
    limits = mission_limits(load_vehicle_params(), load_gains().guidance.u_max_m_s)
    if args.action == "show":
        print(describe_mission(read_mission(args.file), limits=limits))
        return 0
    items = read_mission(args.file) if args.action == "upload" else []
    ep = open_connection(args.connect, sysid=255, compid=190)
    try:
        if args.action == "upload":
            upload(ep, items)
            print(f"uploaded {len(items)} items to {args.connect}")
        elif args.action == "download":
            got = download(ep)
            if args.output is not None:
                write_mission(args.output, got)
                print(f"wrote {len(got)} items to {args.output}")
            else:
                print(describe_mission(got, limits=limits))
        else:
            clear(ep)
            print(f"cleared the mission on {args.connect}")
    except MissionTransferError as exc:
        print(f"auv-ground: error: {exc}", file=sys.stderr)
        return 1
    finally:
        ep.close()
    return 0


def _cmd_vehicle_command(args: argparse.Namespace) -> int:
    """arm, disarm, start, mode: one command, its COMMAND_ACK, and the vehicle's reasons."""
    from auv_core.link.commands import ARM_DISARM, CUSTOM_MODE_ENABLED, DO_SET_MODE, MISSION_START
    from ground_tools.session import MODES, LinkError, Session, result_name

    params: tuple[float, ...]
    if args.command == "arm":
        cmd, params = ARM_DISARM, (1.0,)
    elif args.command == "disarm":
        cmd, params = ARM_DISARM, (0.0,)
    elif args.command == "start":
        cmd, params = MISSION_START, (float(args.item), 0.0)
    else:
        cmd, params = DO_SET_MODE, (float(CUSTOM_MODE_ENABLED), float(MODES[args.name]))
    with Session(args.connect) as link:
        try:
            result = link.command(cmd, *params, timeout=args.timeout)
        except LinkError as exc:
            print(f"auv-ground: error: {exc}", file=sys.stderr)
            return 1
        link.poll(0.2)  # the STATUSTEXT that says why travels just behind the ACK
        label = args.command if args.command != "mode" else f"mode {args.name}"
        print(f"{label}: {result_name(result)}")
        for text in link.texts:
            print(f"  vehicle: {text}")
    return 0 if result == 0 else 1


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

    with Session(args.connect) as link:
        if not _heard(link, args.timeout):
            return 1
        hb = link.latest["HEARTBEAT"]
        print(f"{args.connect}: alive (MAV_TYPE {hb.type}, MAV_STATE {hb.system_status})")
    return 0


def _cmd_status(args: argparse.Namespace) -> int:
    from ground_tools.session import Session, status_fields

    with Session(args.connect) as link:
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


def _cmd_param(args: argparse.Namespace) -> int:
    """param list | get ID | set ID VALUE | save FILE against the controller."""
    from auv_core.link import param_client
    from controller_service.parameters import PARAMS
    from ground_tools.session import Session

    specs = {p.id: p for p in PARAMS}
    with Session(args.connect) as link:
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
    from controller_service.config import load_gains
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


def _cmd_demo(args: argparse.Namespace) -> int:
    from ground_tools.demo import DemoSpec, demo_command

    return demo_command(DemoSpec(mission=args.mission, method=args.method, out_dir=args.out,
                                 seed=args.seed, rerun=args.rerun))  # fmt: skip


def _cmd_fixed_time(args: argparse.Namespace) -> int:
    from controller_service.config import load_gains
    from ground_tools.fixed_time import report

    print(report(load_gains(args.gains)))
    return 0


DEFAULT_CONNECT = "127.0.0.1:14550"
RERUN_HELP = (
    "telemetry to rerun: off, save:PATH.rrd, connect:URL, spawn, or serve\n"
    "(127.0.0.1 only); one subtree per run, so the viewer overlays them"
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="auv-ground", description=DESCRIPTION, formatter_class=argparse.RawTextHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    connect_help = (
        "the controller's ground port: HOST:PORT, or a pymavlink UDP string\n"
        "(udpout:HOST:PORT, udpin:HOST:PORT) (default 127.0.0.1:14550)"
    )

    bench = sub.add_parser(
        "bench",
        help="time the hot paths and print the figures (plant step, real-time factor)",
        description="Time the plant step and an open-loop 1000 s run; print medians and write "
        "them as JSON. Figures only: nothing is asserted.",
    )
    bench.add_argument("--json", type=Path, metavar="FILE", help="also write the figures here")
    bench.add_argument(
        "--quick", action="store_true", help="fewer repetitions and a 100 s run (smoke test)"
    )
    bench.add_argument("--only", nargs="+", metavar="GROUP",
                       help="run only these groups: plant fractional mission_path closed_loop\n"
                       "telemetry transport sweep")  # fmt: skip
    bench.set_defaults(func=_cmd_bench)

    rep = sub.add_parser(
        "reproduce",
        help="run the paper's Scenario 1 or 2 in-process and print Table 3 beside the paper's",
        description="Closed-loop studies with no network: plant, controller and the analytic "
        "reference wired in one process.\nScenario 1 runs its four initial states (default "
        "method aftfontsmc); Scenario 2 compares the four methods.\nPrints Table 3 (x 10^-2) "
        "beside the paper's numbers, the reductions, sliding convergence times and a chattering "
        "index.",
        formatter_class=argparse.RawTextHelpFormatter,
    )
    rep.add_argument("--scenario", type=int, choices=(1, 2), required=True)
    rep.add_argument(
        "--methods",
        nargs="+",
        metavar="M",
        help="aftfontsmc, method1, method2, method3, remus (default: the paper's four for "
        "Scenario 2, aftfontsmc for Scenario 1; remus is the project's REMUS-class baseline)",
    )
    rep.add_argument("--duration", type=float, default=1000.0, help="seconds (default 1000)")
    rep.add_argument("--dt", type=float, default=0.01, help="control period, s (default 0.01)")
    rep.add_argument("--seed", type=int, default=1, help="seed of eq. 58's random term (default 1)")
    rep.add_argument(
        "--json", type=Path, metavar="FILE", help="write the metrics as JSON (SI units)"
    )
    rep.add_argument(
        "--disturbance",
        choices=sorted(NAMES),
        help="override the scenario's disturbance (default: eq. 57 or 58)",
    )
    rep.add_argument("--out", type=Path, metavar="DIR", help="save each run's time series (NPZ)")
    rep.add_argument(
        "--gains",
        type=Path,
        metavar="FILE",
        help="controller gains (default: Table 1 and 2; see controller_service/data/)",
    )
    rep.add_argument(
        "--model",
        type=Path,
        metavar="PARAMS.toml",
        help="the controller's nominal model (default: the vehicle with documented errors)",
    )
    rep.add_argument(
        "--vehicle",
        type=Path,
        metavar="PARAMS.toml",
        help="the simulated vehicle (default AUV2000)",
    )
    rep.add_argument("--initial-state", metavar="START",
                     help="start somewhere else (Scenario 1: instead of its four): paper,\n"
                     "on_reference, on_reference_moving, or a TOML table such as\n"
                     "'{from = \"reference\", depth_offset_m = 3}' (see studies/)")  # fmt: skip
    rep.add_argument("--current", metavar="N,E,D", help="a constant current, m/s NED")
    rep.add_argument("--window", type=float, default=100.0, metavar="S",
                     help="steady-state metrics from this time on (default 100 s)")  # fmt: skip
    rep.add_argument("--nominal-perturbation", metavar="NAME=K,...",
                     help="scale the controller's model: mass, added_mass, damping, bg\n"
                     "(e.g. mass=1.2,damping=0.8)")  # fmt: skip
    rep.add_argument("--rerun", default="off", metavar="SINK", help=RERUN_HELP)
    rep.add_argument(
        "--rerun-hz",
        type=float,
        default=20.0,
        metavar="HZ",
        help="rows per simulated second in a recording (default 20; 100: all)",
    )
    rep.set_defaults(func=_cmd_reproduce)

    run = sub.add_parser(
        "run",
        help="run a scenario through the real processes (auv-sim + auv-controller over UDP)",
        description="Start auv-sim and auv-controller on free loopback ports, follow the "
        "scenario for --duration, stop both, and print and write the same metrics as "
        "reproduce (plus the transport's cycle count and timing).",
    )
    run.add_argument("--scenario", type=int, choices=(1, 2), required=True)
    run.add_argument("--subcase", type=int, default=1, choices=(1, 2, 3, 4),
                     help="Scenario 1's initial state (default 1)")  # fmt: skip
    run.add_argument("--method", default="aftfontsmc", help="inner-loop law (default aftfontsmc)")
    run.add_argument("--duration", type=float, default=1000.0, help="seconds (default 1000)")
    run.add_argument("--realtime", action="store_true",
                     help="real time, not lockstep (takes --duration of wall time)")  # fmt: skip
    run.add_argument("--seed", type=int, default=1, help="seed of eq. 58's random term")
    run.add_argument("--gains", type=Path, metavar="FILE", help="controller gains file")
    run.add_argument("--model", type=Path, metavar="PARAMS.toml", help="nominal model file")
    run.add_argument("--json", type=Path, metavar="FILE", help="write the metrics as JSON")
    run.add_argument("--out", type=Path, metavar="DIR", help="keep the logs of both processes")
    run.add_argument("--rerun", default="off", metavar="SINK", help=RERUN_HELP)
    run.set_defaults(func=_cmd_run)

    mis = sub.add_parser(
        "mission",
        help="upload, download, clear or show a mission (.toml, .waypoints, .plan)",
        description="The MAVLink mission protocol against the controller's ground port.\n"
        "Files: this project's TOML (waypoint lists, or the paper's helix generated at a\n"
        "sampling period: see missions/README.md), QGC WPL 110 (.waypoints, as MAVProxy and\n"
        "Mission Planner write it) and QGroundControl .plan JSON. Shipped: missions/.\n"
        "Exit code 0 on success, 1 when the vehicle refuses or does not answer, 2 for a bad\n"
        "file.",
        formatter_class=argparse.RawTextHelpFormatter,
    )
    mis_sub = mis.add_subparsers(dest="action", metavar="ACTION", required=True)
    actions = (
        ("upload", "send FILE to the vehicle"),
        ("show", "print FILE"),
        ("download", "fetch the vehicle's mission"),
        ("clear", "clear it"),
    )
    for name, text in actions:
        a = mis_sub.add_parser(name, help=text)
        if name in ("upload", "show"):
            a.add_argument("file", type=Path, metavar="FILE")
        if name == "download":
            a.add_argument(
                "-o",
                "--output",
                type=Path,
                metavar="FILE",
                help="write it: .waypoints, .toml or .plan (default: print it)",
            )
        if name != "show":
            a.add_argument("--connect", default=DEFAULT_CONNECT, metavar="ADDRESS",
                           help=connect_help)  # fmt: skip
        a.set_defaults(func=_cmd_mission)

    vehicle_commands = (
        ("arm", "arm the vehicle (COMPONENT_ARM_DISARM)"),
        ("disarm", "disarm it"),
        ("start", "start the mission (MISSION_START) from --item; arm first"),
        ("mode", "set the mode (DO_SET_MODE): manual (= stop), hold or mission"),
    )
    for name, text in vehicle_commands:
        a = sub.add_parser(name, help=text, description=text + ".\nExit code 0 when the "
                           "vehicle accepts, 1 when it refuses or does not answer.",
                           formatter_class=argparse.RawTextHelpFormatter)  # fmt: skip
        if name == "start":
            a.add_argument("--item", type=int, default=0, help="first mission item (default 0)")
        if name == "mode":
            a.add_argument("name", choices=("manual", "stop", "hold", "mission"))
        a.add_argument("--connect", default=DEFAULT_CONNECT, metavar="ADDRESS", help=connect_help)
        a.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the ACK")
        a.set_defaults(func=_cmd_vehicle_command)

    par = sub.add_parser(
        "param",
        help="list, get, set or save the controller's parameters (every gain and limit)",
        description="The MAVLink parameter protocol: ids of up to 16 characters, one per gain\n"
        "(see docs/parameters.md). A value outside its range is refused and the old one kept;\n"
        "the vehicle says why. save writes a gains file that auv-controller --gains loads.\n"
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
        a.add_argument("--connect", default=DEFAULT_CONNECT, metavar="ADDRESS", help=connect_help)
        a.add_argument("--timeout", type=float, default=10.0, help="seconds (default 10)")
        a.set_defaults(func=_cmd_param)

    ins = sub.add_parser(
        "inspect",
        help="open recordings (.rrd) in the rerun viewer, or render a screenshot",
        description="Open one or more .rrd files in the viewer that ships with rerun-sdk 0.41\n"
        "(files of one run share a recording id and merge). The viewer binds 127.0.0.1.\n"
        "--screenshot renders one PNG headlessly; that needs a Vulkan driver (a software one,\n"
        "mesa-vulkan-drivers, works without a GPU).",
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
    rpt.add_argument("file", type=Path, metavar="FILE", help=".rrd, or .npz log")
    rpt.add_argument("--plots", type=Path, metavar="DIR", help="write PNG figures here")
    rpt.add_argument("--recover", action="store_true", help="recover a killed run's .rrd first")
    rpt.set_defaults(func=_cmd_report)

    from ground_tools.sweep.cli import register as register_sweep

    register_sweep(sub)
    from ground_tools.tune import register as register_tune

    register_tune(sub)

    from controller_service.config import METHODS
    from ground_tools.demo import DEFAULT_MISSION

    dm = sub.add_parser(
        "demo",
        help="the main job end to end: sim + controller, upload the Scenario 2 mission, run it",
        description="Start auv-sim and auv-controller as processes, upload the mission through "
        "the MAVLink mission\nprotocol, arm, start, follow it to the end in lockstep, stop "
        "both and print the metrics\nbeside the paper's Table 3. Ctrl-C stops everything.",
        formatter_class=argparse.RawTextHelpFormatter,
    )
    dm.add_argument("--mission", type=Path, default=DEFAULT_MISSION, metavar="FILE",
                    help="mission file (default missions/scenario2.toml)")  # fmt: skip
    dm.add_argument("--method", default="aftfontsmc",
                    choices=METHODS)  # fmt: skip
    dm.add_argument("--seed", type=int, default=1, help="seed of eq. 58's random term")
    dm.add_argument("--out", type=Path, default=Path("demo-out"), metavar="DIR",
                    help="logs and metrics go here (default ./demo-out)")  # fmt: skip
    dm.add_argument("--rerun", metavar="SINK",
                    help="telemetry: default save:DIR/demo.rrd (and DIR/truth.rrd); off, "
                    "connect:URL, spawn, serve")  # fmt: skip
    dm.set_defaults(func=_cmd_demo)

    png = sub.add_parser(
        "ping",
        help="is a simulator or controller alive? (a HEARTBEAT each way; health checks)",
        description="Send a ground station's HEARTBEAT to ADDRESS and wait for the process's\n"
        "own. Exit 0 when it answers, 1 when it does not within --timeout.",
        formatter_class=argparse.RawTextHelpFormatter,
    )
    png.add_argument("--connect", default=DEFAULT_CONNECT, metavar="ADDRESS", help=connect_help)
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
    st.add_argument("--connect", default=DEFAULT_CONNECT, metavar="ADDRESS", help=connect_help)
    st.add_argument("--timeout", type=float, default=5.0,
                    help="seconds to wait for the first HEARTBEAT")  # fmt: skip
    st.set_defaults(func=_cmd_status)

    ft = sub.add_parser(
        "fixed-time",
        help="does the manifold converge in fixed time with these gains? (Theorem 1)",
        description="Exact settling times of the manifold's integer-order error dynamics for a "
        "gain set, and the paper's eq. 39 bound for the same gains.",
    )
    ft.add_argument("--gains", type=Path, metavar="FILE", help="gains file (default Table 1)")
    ft.set_defaults(func=_cmd_fixed_time)

    man = sub.add_parser(
        "manoeuvre",
        help="open-loop trials of the vehicle model with a printed summary",
        description="Acceleration, turning circles to both sides and the moving-mass trims, "
        "run on the plant alone, each compared with the moment balance where one exists.",
    )
    man.add_argument(
        "--vehicle",
        type=Path,
        metavar="PARAMS.toml",
        help="vehicle parameter file (default: the shipped AUV2000)",
    )
    man.add_argument(
        "--disturbance",
        default="none",
        choices=sorted(NAMES),
        help="ocean disturbance (default none)",
    )
    man.add_argument("--seed", type=int, default=0, help="seed of the random disturbance term")
    man.set_defaults(func=_cmd_manoeuvre)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
