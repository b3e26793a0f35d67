"""``auv-ground demo``: the product's main job end to end, as an operator would run it.

Starts ``auv-controller`` and ``auv-sim`` (lockstep, the Scenario 2 disturbance and initial
state) as processes on free loopback ports, then, over the controller's ground port and the
MAVLink protocols only: uploads the mission (default ``missions/scenario2.toml``, the paper's
helix sampled every 10 s), arms, starts it, follows it to the end with a progress bar, stops
both processes and prints the metrics of the mission beside the paper's Table 3.

Simulated time before the start: the controller paces the simulator to the wall clock while
it has nothing to follow (controller_service/node.py), so the second or so spent on the upload
and the commands is a second of the vehicle drifting in the current, not hours. The metrics
window is the mission itself: from the state at which the mission started, for its duration.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from auv_core.files import write_atomic
from auv_core.link.commands import ARM_DISARM, MISSION_START
from auv_core.link.mission_client import upload
from auv_core.mission.files import read_mission
from auv_core.mission.planner import DEFAULT_HOME, mission_limits, plan_mission
from auv_core.trajectories import scenario_initial_eta
from auv_core.vehicle import load_vehicle_params
from controller_service.gains import load_gains
from ground_tools.commands.demo import DEFAULT_MISSION
from ground_tools.metrics import run_metrics
from ground_tools.recordings import write_truth
from ground_tools.run import (
    RunError,
    exe,
    free_udp_port,
    record_from_logs,
    same_core,
    stop_on_signals,
    stop_process,
    wait_ready,
)
from ground_tools.session import LinkError, Session, result_name
from ground_tools.studies import ProgressBar, format_report
from vehicle_sim.truthlog import field, read_table

PROGRESS_TIMEOUT_S = 120.0


@dataclass(frozen=True)
class DemoSpec:
    mission: Path = DEFAULT_MISSION
    method: str = "aftfontsmc"
    out_dir: Path = Path("demo-out")
    seed: int = 1
    dt_s: float = 0.01
    rerun: str | None = None  # default: save:<out_dir>/demo.rrd


def run_demo(spec: DemoSpec) -> dict[str, Any]:
    """Run the demo; print as it goes; return the metrics document (also written as JSON)."""
    items = read_mission(spec.mission)
    limits = mission_limits(load_vehicle_params(), load_gains().guidance.u_max_m_s)
    duration = plan_mission(items, DEFAULT_HOME, limits=limits).duration_s
    out = spec.out_dir
    out.mkdir(parents=True, exist_ok=True)
    files = {n: out / n for n in ("truth.npz", "flight.npz", "sim_stats.json", "mission.waypoints",
                                  "sim.log", "controller.log", "metrics.json")}  # fmt: skip
    for f in files.values():
        f.unlink(missing_ok=True)  # a fresh store: the demo never resumes an old mission
    rerun = spec.rerun if spec.rerun is not None else f"save:{out / 'demo.rrd'}"
    recording_id = str(uuid.uuid4())
    sim_port, ground_port = free_udp_port(), free_udp_port()
    rate = f"{1.0 / spec.dt_s:g}"
    ctl_cmd = [
        exe("auv-controller"), "--vehicle", f"127.0.0.1:{sim_port}",
        "--ground", f"127.0.0.1:{ground_port}", "--method", spec.method, "--control-rate", rate,
        "--mission-store", str(files["mission.waypoints"]),
        "--flight-log", str(files["flight.npz"]), "--rerun", rerun, "--recording-id", recording_id,
    ]  # fmt: skip
    eta0 = ",".join(repr(v) for v in scenario_initial_eta(2))
    sim_cmd = [
        exe("auv-sim"), "--listen", f"127.0.0.1:{sim_port}", "--lockstep", "--scenario", "2",
        "--initial-state", eta0, "--seed", str(spec.seed), "--control-rate", rate,
        "--dt", f"{spec.dt_s:g}", "--duration", f"{duration + 3600.0:g}",
        "--truth-log", str(files["truth.npz"]), "--stats-json", str(files["sim_stats.json"]),
    ]  # fmt: skip
    print(f"auv-ground demo: {spec.mission.name}: {len(items)} items, {duration:.0f} s of "
          f"mission; method {spec.method}; logs in {out}/", flush=True)  # fmt: skip
    pin = same_core()
    wall0 = time.monotonic()
    with files["sim.log"].open("w") as sim_out, files["controller.log"].open("w") as ctl_out:
        ctl = subprocess.Popen(ctl_cmd, stdout=ctl_out, stderr=subprocess.STDOUT, preexec_fn=pin)
        sim: subprocess.Popen[bytes] | None = None
        link = Session(f"127.0.0.1:{ground_port}")
        try:
            wait_ready(ctl, link.ep, files["controller.log"])
            sim = subprocess.Popen(sim_cmd, stdout=sim_out, stderr=subprocess.STDOUT,
                                   preexec_fn=pin)  # fmt: skip
            link.wait_for({"LOCAL_POSITION_NED"}, 60.0)
            upload(link.ep, items)
            print(f"  uploaded {len(items)} items through the mission protocol", flush=True)
            for label, cmd, params in (("arm", ARM_DISARM, (1.0,)),
                                       ("start", MISSION_START, (0.0, 0.0))):  # fmt: skip
                result = link.command(cmd, *params)
                if result != 0:
                    why = "; ".join(link.texts[-2:])
                    raise RunError(f"{label}: {result_name(result)} ({why})")
                print(f"  {label}: {result_name(result)}", flush=True)
            t_start = _follow(link, sim, ctl, duration, files)
        except BaseException:
            for proc in (sim, ctl):
                if proc is not None:
                    stop_process(proc)
            raise
        finally:
            link.close()
        for proc in (sim, ctl):
            stop_process(proc)
    for name in ("truth.npz", "flight.npz"):
        if not files[name].exists():
            raise RunError(f"{name} was not written; see {files['sim.log']}, "
                           f"{files['controller.log']}")  # fmt: skip
    rec = record_from_logs(files["truth.npz"], files["flight.npz"], spec.dt_s,
                           time.monotonic() - wall0, window=(t_start, duration))  # fmt: skip
    recordings = []
    if rerun.startswith("save:"):
        recordings = [Path(rerun[5:]), out / "truth.rrd"]
        truth = read_table(files["truth.npz"])
        tau_d = field(truth, "tau_d")
        write_truth(recordings[1], recording_id=recording_id, run=spec.method,
                    t=truth["t_s"], tau_d=tau_d)  # fmt: skip
    doc = {
        "scenario": 2,
        "duration_s": duration,
        "dt_s": spec.dt_s,
        "seed": spec.seed,
        "disturbance": "scenario2",
        "transport": "udp-lockstep, mission protocol",
        "mission": str(spec.mission),
        "mission_start_s": t_start,
        "recordings": [str(r) for r in recordings],
        "runs": [{"method": spec.method, "subcase": 1, **run_metrics(rec)}],
    }
    write_atomic(files["metrics.json"], json.dumps(doc, indent=2) + "\n")
    return doc


def _follow(
    link: Session,
    sim: subprocess.Popen[bytes],
    ctl: subprocess.Popen[bytes],
    duration: float,
    files: dict[str, Path],
) -> float:
    """Watch the mission to its end; the simulation time at which it started."""
    bar = ProgressBar(1)
    update = bar.start("mission (lockstep)")
    t_start: float | None = None
    last_progress = time.monotonic()
    last_ms = -1
    shown = len(link.texts)
    while True:
        for msg in link.poll(0.1):
            kind = msg.get_type()
            if kind == "LOCAL_POSITION_NED" and msg.time_boot_ms > last_ms:
                # Progress is simulated time moving on: the controller repeats its latest
                # state at the telemetry rate even when the simulator has stalled.
                last_ms, last_progress = msg.time_boot_ms, time.monotonic()
                if t_start is not None:
                    update(min(1.0, (msg.time_boot_ms / 1000.0 - t_start) / duration))
        for text in link.texts[shown:]:
            if text.startswith("mission clock started at t ="):
                t_start = float(text.split("=", 1)[1].split()[0])
            if text.startswith("mission complete"):
                update(1.0)
                bar.finish_run()
                if t_start is None:
                    raise RunError("the mission completed but its start was not seen")
                return t_start
            if not text.startswith(("reached item", "mission started", "mission clock")):
                print(f"\n  vehicle: {text}", file=sys.stderr, flush=True)
        shown = len(link.texts)
        if time.monotonic() - last_progress > PROGRESS_TIMEOUT_S:
            raise RunError(f"no progress for {PROGRESS_TIMEOUT_S:g} s; see {files['sim.log']}, "
                           f"{files['controller.log']}")  # fmt: skip
        for proc, name, log in ((sim, "auv-sim", "sim.log"),
                                (ctl, "auv-controller", "controller.log")):  # fmt: skip
            if proc.poll() is not None:
                raise RunError(f"{name} exited with {proc.returncode} mid-mission; "
                               f"see {files[log]}")  # fmt: skip


def demo_command(spec: DemoSpec) -> int:
    """``auv-ground demo``: run, print the report and where everything is."""
    stop_on_signals()
    try:
        doc = run_demo(spec)
    except (RunError, LinkError) as exc:
        print(f"\nauv-ground demo: error: {exc}", file=sys.stderr)
        return 1
    print()
    print(format_report(doc))
    print(f"\nmission started at t = {doc['mission_start_s']:.2f} s of simulation time "
          "(after the upload, arm and start); metrics over the mission")  # fmt: skip
    out = spec.out_dir
    print(f"logs in {out}/: truth.npz (simulator), flight.npz (controller), metrics.json, "
          "sim.log, controller.log")  # fmt: skip
    if doc["recordings"]:
        files = " ".join(doc["recordings"])
        print(f"rerun recordings: {files}\n  view them: auv-ground inspect {files}")
    return 0
