"""``auv-ground reproduce``: the paper's scenarios in-process (:mod:`ground_tools.studies`)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from ground_tools.commands import DISTURBANCES, RERUN_HELP


def register(sub: Any) -> None:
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
        choices=DISTURBANCES,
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


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from auv_core.vehicle import load_vehicle_params
    from controller_service.gains import load_gains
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
