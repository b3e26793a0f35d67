"""The paper's studies in-process: Scenario 1 (four subcases) and Scenario 2 (four methods, and
the project's REMUS-class baseline on request).

``auv-ground reproduce`` runs them, prints Table 3 in the paper's layout beside the paper's own
numbers, and writes the JSON that scripts depend on (SI units).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from auv_core.files import npz_bytes, write_atomic
from auv_core.trajectories import scenario_initial_eta, scenario_reference
from auv_core.vehicle import VehicleParams
from controller_service.controller import make_controller
from controller_service.gains import METHODS, PAPER_METHODS, Gains
from controller_service.telemetry import Tap, actuator_limits, make_tap
from ground_tools.closed_loop import RunRecord
from ground_tools.metrics import DOF, SLIDING, metrics_of
from ground_tools.study_loop import StudyResult, run_study_loop
from ground_tools.sweep.setup import initial_state
from ground_tools.sweep.spec import InitialState
from vehicle_sim import plant
from vehicle_sim.disturbances import make_disturbance

#: Table 3 of the paper (x 10^-2): MAE and MSE per DOF and total, per method.
PAPER_TABLE3: dict[str, dict[str, dict[str, float]]] = {
    "aftfontsmc": {
        "mae": {"x": 27.74, "y": 44.13, "z": 4.27, "phi": 0.01, "theta": 0.12, "psi": 2.08,
                "total": 13.06},
        "mse": {"x": 11.88, "y": 82.26, "z": 0.21, "phi": 0.0, "theta": 0.0, "psi": 0.34,
                "total": 15.78},
    },
    "method1": {
        "mae": {"x": 34.10, "y": 52.58, "z": 5.43, "phi": 0.07, "theta": 0.32, "psi": 3.18,
                "total": 15.94},
        "mse": {"x": 17.33, "y": 97.72, "z": 0.36, "phi": 0.0, "theta": 0.01, "psi": 1.22,
                "total": 19.44},
    },
    "method2": {
        "mae": {"x": 36.48, "y": 62.03, "z": 5.37, "phi": 0.04, "theta": 0.19, "psi": 3.73,
                "total": 17.97},
        "mse": {"x": 20.08, "y": 113.69, "z": 0.35, "phi": 0.0, "theta": 0.0, "psi": 0.93,
                "total": 22.51},
    },
    "method3": {
        "mae": {"x": 39.52, "y": 70.92, "z": 5.83, "phi": 0.15, "theta": 0.25, "psi": 4.08,
                "total": 20.13},
        "mse": {"x": 34.93, "y": 124.98, "z": 0.51, "phi": 0.0, "theta": 0.01, "psi": 2.96,
                "total": 27.23},
    },
}  # fmt: skip
#: Convergence times the paper reports for Scenario 2 (Section 4.2).
PAPER_SLIDING_S = {"aftfontsmc": {"u": 14.92, "r": 8.95}, "method1": {"r": 17.88},
                   "method2": {"r": 23.53}, "method3": {"r": 26.72}}  # fmt: skip
#: Methods with no sliding variable (their rows are zero): the report prints none.
NO_SLIDING = ("remus",)


@dataclass(frozen=True)
class StudySpec:
    scenario: int
    methods: tuple[str, ...]
    duration_s: float
    dt_s: float
    seed: int
    disturbance: str | None = None  # default: the scenario's own (eq. 57 or 58)
    current_n: tuple[float, float, float] = (0.0, 0.0, 0.0)  # a constant current, m/s NED
    window_s: float = 100.0  # steady-state metrics from this time on
    start: InitialState | None = None  # default: the paper's start of each subcase


def subcases_of(spec: StudySpec) -> tuple[int, ...]:
    """The subcases a study runs: one when a start is given (it replaces the paper's)."""
    return (1,) if spec.start is not None else subcases(spec.scenario)


def subcases(scenario: int) -> tuple[int, ...]:
    return (1, 2, 3, 4) if scenario == 1 else (1,)


def run_one(
    spec: StudySpec,
    method: str,
    subcase: int,
    *,
    plant_params: VehicleParams,
    gains: Gains,
    model: VehicleParams,
    initial_state: plant.PlantState | None = None,
    progress: Callable[[float], None] | None = None,
    tap: Tap | None = None,
    run: str = "",
    record: bool = False,
) -> StudyResult:
    """One closed-loop run of a scenario with one method in the compiled study loop
    (``auv-ground reproduce``, ``sweep`` and ``tune`` all come here); ``initial_state``
    defaults to the paper's start of ``subcase``. ``record`` keeps every row (``--out``)."""
    dist = make_disturbance(
        spec.disturbance or f"scenario{spec.scenario}", seed=spec.seed, current_n=spec.current_n
    )
    controller = make_controller(method=method, gains=gains, model=model, dt=spec.dt_s)
    if initial_state is None:
        initial_state = plant.initial_state(eta=scenario_initial_eta(spec.scenario, subcase))
    return run_study_loop(
        plant_params=plant_params,
        controller=controller,
        reference=scenario_reference(spec.scenario),
        duration=spec.duration_s,
        dt=spec.dt_s,
        initial_state=initial_state,
        disturbance=dist,
        window_s=spec.window_s,
        record=record,
        progress=progress,
        tap=tap,
        run=run,
    )


class ProgressBar:
    """A one-line text progress bar on a terminal (or a line per run when not a terminal)."""

    def __init__(self, total_runs: int, stream: TextIO = sys.stderr) -> None:
        self.total, self.done, self.stream = total_runs, 0, stream
        self.label = ""
        self.tty = stream.isatty()
        self._last = -1

    def start(self, label: str) -> Callable[[float], None]:
        self.label = label
        self._last = -1
        return self.update

    def update(self, fraction: float) -> None:
        overall = (self.done + fraction) / self.total
        pct = int(overall * 100)
        if pct == self._last:
            return
        self._last = pct
        if self.tty:
            bar = "#" * (pct // 4) + "." * (25 - pct // 4)
            self.stream.write(f"\r[{bar}] {pct:3d}%  {self.label:<28}")
            self.stream.flush()
        elif pct % 10 == 0:
            self.stream.write(f"{pct:3d}%  {self.label}\n")

    def finish_run(self) -> None:
        self.done += 1
        if self.tty and self.done == self.total:
            self.stream.write("\n")


def run_study(
    spec: StudySpec,
    *,
    plant_params: VehicleParams,
    gains: Gains,
    model: VehicleParams,
    out_dir: Path | None = None,
    progress: ProgressBar | None = None,
    tap: Tap | None = None,
) -> dict[str, Any]:
    """Run every method and subcase; return the JSON document (SI units).

    ``tap`` records each run as its own subtree (:func:`run_names`), so the viewer overlays them.
    """
    runs = []
    for method in spec.methods:
        for sub in subcases_of(spec):
            label = f"{method} subcase {sub}" if spec.scenario == 1 else method
            cb = progress.start(label) if progress is not None else None
            start = None if spec.start is None else initial_state(spec.start, spec.scenario, sub)
            result = run_one(
                spec, method, sub, plant_params=plant_params, gains=gains, model=model,
                initial_state=start, progress=cb, tap=tap, run=run_name(spec.scenario, method, sub),
                record=out_dir is not None,
            )  # fmt: skip
            if progress is not None:
                progress.finish_run()
            metrics = metrics_of(result.sums, wall_s=result.wall_s)
            runs.append({"method": method, "subcase": sub, **metrics})
            if out_dir is not None:
                save_record(
                    out_dir / f"scenario{spec.scenario}_{method}_sub{sub}.npz", result.record
                )
    return {
        "scenario": spec.scenario,
        "duration_s": spec.duration_s,
        "dt_s": spec.dt_s,
        "seed": spec.seed,
        "disturbance": spec.disturbance or f"scenario{spec.scenario}",
        "current_n": list(spec.current_n),
        "window_s": spec.window_s,
        "initial_state": None if spec.start is None else spec.start.label,
        "runs": runs,
    }


def run_name(scenario: int, method: str, subcase: int) -> str:
    """The recording subtree of one run: the method, and the subcase in Scenario 1."""
    return f"{method}_subcase{subcase}" if scenario == 1 else method


def save_record(path: Path, rec: RunRecord) -> None:
    """Write a run's time series as plain arrays (NPZ), atomically."""
    arrays = {name: getattr(rec, name) for name in RunRecord.__dataclass_fields__}
    arrays["wall_s"] = np.array(rec.wall_s)
    arrays["error"] = rec.error
    write_atomic(path, npz_bytes(arrays))


def format_report(doc: dict[str, Any]) -> str:
    """Table 3 in the paper's layout (x 10^-2), beside the paper's numbers, and the rest."""
    lines: list[str] = []
    runs = doc["runs"]
    scenario = doc["scenario"]
    lines.append(
        f"Scenario {scenario}, {doc['duration_s']:g} s at dt = {doc['dt_s']:g} s, "
        f"seed {doc['seed']}, disturbance {doc['disturbance']}"
    )
    if scenario == 2:
        methods = [r["method"] for r in runs]
        head = "Index (x 10^-2)  " + "".join(f"{m:>11}" for m in methods)
        head += "   | paper: " + "".join(f"{m:>11}" for m in methods)
        lines += ["", head, "-" * len(head)]
        for metric in ("mae", "mse"):
            for key in (*DOF, "total"):
                label = f"{metric.upper()}({key}{'' if key == 'total' else '_e'})"
                ours = "".join(f"{100 * r[metric][key]:11.2f}" for r in runs)
                paper = "".join(
                    f"{PAPER_TABLE3[m][metric][key]:11.2f}" if m in PAPER_TABLE3 else " " * 11
                    for m in methods
                )
                lines.append(f"{label:<17}{ours}   |        {paper}")
        by = {r["method"]: r for r in runs}
        if "aftfontsmc" in by and len(by) > 1:
            lines.append("")
            lines.append("aftfontsmc against each method (reduction of total; paper in brackets):")
            for m, r in by.items():
                if m == "aftfontsmc":
                    continue
                parts = []
                for metric in ("mae", "mse"):
                    ours = 1.0 - by["aftfontsmc"][metric]["total"] / r[metric]["total"]
                    if m in PAPER_TABLE3:
                        cut = 1.0 - (
                            PAPER_TABLE3["aftfontsmc"][metric]["total"]
                            / PAPER_TABLE3[m][metric]["total"]
                        )
                        paper = f"[{100 * cut:+5.1f}%]"
                    else:  # not in the paper (the REMUS-class baseline)
                        paper = " " * 9
                    parts.append(f"{metric.upper()} {100 * ours:+6.1f}% {paper}")
                lines.append((f"  vs {m:<9} " + "   ".join(parts)).rstrip())
    else:
        lines += ["", f"{'subcase':<9}{'MAE total':>11}{'MSE total':>11}{'settling (s)':>14}"
                  f"{'final err (m)':>15}"]  # fmt: skip
        for r in runs:
            lines.append(
                f"{r['method'][:4] + ' ' + str(r['subcase']):<9}{100 * r['mae']['total']:11.2f}"
                f"{100 * r['mse']['total']:11.2f}{r['settling_time_s']:14.2f}"
                f"{r['final_position_error_m']:15.3f}"
            )
        lines.append("(MAE, MSE x 10^-2; settling: last time the position error exceeds 0.5 m)")
    if doc.get("initial_state") or any(doc.get("current_n") or ()):
        lines.append(f"start: {doc.get('initial_state') or 'the paper'}, current "
                     f"{doc.get('current_n')} m/s NED")  # fmt: skip
    lines.append("")
    lines.append(f"Steady state (t >= {doc.get('window_s', 100.0):g} s) and the settled verdict "
                 "(ground_tools/metrics.py):")  # fmt: skip
    for r in runs:
        steady = r["mae_steady"]["total"]
        v = r["verdict"]
        amp = (f"theta amplitude {v['theta_amplitude_deg']:.2f} deg, position amplitude "
               f"{v['position_amplitude_m']:.3f} m" if v["theta_amplitude_deg"] is not None
               else "")  # fmt: skip
        period = f", period {v['period_s']:.1f} s" if v.get("period_s") else ""
        lines.append(
            f"  {r['method']:<11}{'sub ' + str(r['subcase']) if scenario == 1 else '':<6}"
            f"MAE(total) {'-' if steady is None else f'{100 * steady:.2f}':>7}  "
            f"{v['verdict']:<12} {amp}{period}"
        )
    lines.append("")
    lines.append("Sliding-variable convergence (s, first time within 5% of its peak, after it):")
    for r in runs:
        conv = r["sliding_convergence_s"]
        ref = PAPER_SLIDING_S.get(r["method"], {}) if scenario == 2 else {}
        sub = f"sub {r['subcase']}" if scenario == 1 else ""
        if r["method"] in NO_SLIDING:
            lines.append(f"  {r['method']:<11}{sub:<6}(no sliding variable: PID loops)")
            continue
        cells = "  ".join(
            f"S_{k} {conv[k]:7.2f}" + (f" [{ref[k]:.2f}]" if k in ref else "") for k in SLIDING
        )
        lines.append(
            f"  {r['method']:<11}{'sub ' + str(r['subcase']) if scenario == 1 else '':<6}{cells}"
        )
    lines.append("")
    lines.append("Chattering index (total variation of the commands: N, rad, m, m):")
    for r in runs:
        tv = r["input_total_variation"]
        lines.append(
            f"  {r['method']:<11}{'sub ' + str(r['subcase']) if scenario == 1 else '':<6}"
            + "  ".join(f"{k} {v:10.4g}" for k, v in tv.items())
        )
    lines.append("")
    for r in runs:
        lines.append(
            f"  {r['method']:<11} wall {r['wall_s']:7.2f} s  "
            f"({r['realtime_factor']:.0f}x real time)"
        )
    return "\n".join(lines)


def reproduce(
    *,
    scenario: int,
    methods: Sequence[str] | None,
    duration_s: float,
    dt_s: float,
    seed: int,
    disturbance: str | None = None,
    plant_params: VehicleParams,
    gains: Gains,
    model: VehicleParams,
    json_path: Path | None,
    out_dir: Path | None,
    rerun: str = "off",
    rerun_hz: float = 20.0,
    start: InitialState | None = None,
    current_n: tuple[float, float, float] = (0.0, 0.0, 0.0),
    window_s: float = 100.0,
) -> dict[str, Any]:
    """The ``auv-ground reproduce`` command: run, print, write."""
    if methods is None:
        methods = PAPER_METHODS if scenario == 2 else ("aftfontsmc",)
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; choose from {', '.join(METHODS)}")
    spec = StudySpec(scenario, tuple(methods), duration_s, dt_s, seed, disturbance,
                     current_n=current_n, window_s=window_s, start=start)  # fmt: skip
    bar = ProgressBar(len(spec.methods) * len(subcases_of(spec)))
    names = [run_name(scenario, m, s) for m in spec.methods for s in subcases_of(spec)]
    tap = make_tap(rerun, runs=names, limits=actuator_limits(plant_params), hz=rerun_hz)
    t0 = time.perf_counter()
    try:
        doc = run_study(
            spec, plant_params=plant_params, gains=gains, model=model, out_dir=out_dir,
            progress=bar, tap=tap,
        )  # fmt: skip
    finally:
        tap.close()
    print(format_report(doc))
    print(f"\n{len(doc['runs'])} runs in {time.perf_counter() - t0:.1f} s")
    if json_path is not None:
        write_atomic(json_path, json.dumps(doc, indent=2) + "\n")
        print(f"wrote {json_path}")
    if out_dir is not None:
        print(f"time series in {out_dir}/")
    if tap.enabled:
        print(f"recording: {rerun.partition(':')[2] or rerun} (auv-ground inspect FILE opens it)")
    return doc
