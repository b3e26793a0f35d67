"""``auv-ground run``: the paper's scenarios through the real processes and UDP sockets.

Starts ``auv-sim`` and ``auv-controller`` as child processes on free loopback ports, watches
the controller's ground link for progress, stops both cleanly (also on Ctrl-C, or when either
dies, saying which), and computes the same metrics as ``auv-ground reproduce`` from the logs:
ground truth from the simulator, references, sliding variables and commands from the
controller.
"""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from auv_core.files import write_atomic
from auv_core.link.codec import heartbeat
from auv_core.link.endpoint import Endpoint
from auv_core.trajectories import scenario_initial_eta
from controller_service.flight_log import read_flight_log
from ground_tools.closed_loop import RunRecord
from ground_tools.metrics import run_metrics
from ground_tools.studies import ProgressBar, format_report
from vehicle_sim.truthlog import field, read_table

GROUND_SYSID, GROUND_COMPID = 255, 190  # a ground control station's ids


class RunError(RuntimeError):
    """A child process failed; the message says which and where its log is."""


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class RunSpec:
    scenario: int
    subcase: int
    method: str
    duration_s: float
    realtime: bool
    seed: int = 1
    dt_s: float = 0.01
    gains: Path | None = None
    model: Path | None = None
    rerun: str = "off"  # the controller's telemetry sink; save: also gets the truth beside it


def same_core(index: int = 0) -> Any:
    """preexec_fn pinning a child to one of this process's CPUs, the first by default (Linux).

    The two processes strictly alternate (in real time too, within each period); on one core
    the sender hands the CPU straight to the receiver instead of waking another core for every
    message (DESIGN.md §8 measured 150 us per exchange across cores, 60-80 us on one).
    ``index`` picks another of this process's CPUs (modulo their count), so that several pairs
    running at once spread over the cores, one pair to a core.
    """
    import os

    cpu = None
    if hasattr(os, "sched_setaffinity"):
        cpus = sorted(os.sched_getaffinity(0))
        cpu = cpus[index % len(cpus)]

    def setup() -> None:
        _die_with_parent()
        if cpu is not None:
            os.sched_setaffinity(0, {cpu})

    return setup


def _die_with_parent() -> None:
    """Ask Linux to SIGTERM this child if its parent dies (no orphaned controller on a port)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


#: The simulator's --safe-after in a lockstep run (s of wall-clock silence).
LOCKSTEP_SAFE_AFTER_S = 60.0


def exe(name: str) -> str:
    local = Path(sys.executable).parent / name
    return str(local) if local.exists() else name


def run_processes(spec: RunSpec, workdir: Path, *, quiet: bool = False) -> dict[str, Any]:
    """Run the two processes to the end of the scenario; return the JSON document."""
    sim_port, ground_port = free_udp_port(), free_udp_port()
    truth, flight, stats = workdir / "truth.npz", workdir / "flight.npz", workdir / "sim_stats.json"
    eta0 = ",".join(repr(v) for v in scenario_initial_eta(spec.scenario, spec.subcase))
    rate = f"{1.0 / spec.dt_s:g}"
    sim_cmd = [
        exe("auv-sim"), "--listen", f"127.0.0.1:{sim_port}", "--scenario", str(spec.scenario),
        "--initial-state", eta0, "--duration", f"{spec.duration_s:g}", "--seed", str(spec.seed),
        "--control-rate", rate, "--dt", f"{spec.dt_s:g}", "--truth-log", str(truth),
        "--stats-json", str(stats), "--realtime" if spec.realtime else "--lockstep",
    ]  # fmt: skip
    if not spec.realtime:
        # A lockstep study waits for its controller: a busy machine stalling it past the
        # default 0.5 s would put the plant on the safe output and the run would no longer be
        # the same run. A controller that died is caught here anyway (RunError).
        sim_cmd += ["--safe-after", f"{LOCKSTEP_SAFE_AFTER_S:g}"]
    ctl_cmd = [
        exe("auv-controller"), "--vehicle", f"127.0.0.1:{sim_port}",
        "--ground", f"127.0.0.1:{ground_port}", "--method", spec.method,
        "--scenario", str(spec.scenario), "--autostart", "--control-rate", rate,
        "--flight-log", str(flight),
    ]  # fmt: skip
    recording_id = str(uuid.uuid4())
    ctl_cmd += ["--rerun", spec.rerun, "--recording-id", recording_id]
    if spec.realtime:
        ctl_cmd.append("--realtime")
    if spec.gains is not None:
        ctl_cmd += ["--gains", str(spec.gains)]
    if spec.model is not None:
        ctl_cmd += ["--model", str(spec.model)]
    sim_log, ctl_log = workdir / "sim.log", workdir / "controller.log"
    bar = ProgressBar(1)
    update = bar.start(f"{spec.method} over UDP") if not quiet else None
    with sim_log.open("w") as sim_out, ctl_log.open("w") as ctl_out:
        pin = same_core()
        # The controller first: once its heartbeat arrives it has loaded the law and is ready,
        # so the simulator (whose clock starts at once in real time) never waits on it.
        ctl = subprocess.Popen(ctl_cmd, stdout=ctl_out, stderr=subprocess.STDOUT, preexec_fn=pin)
        ground = Endpoint.connect(("127.0.0.1", ground_port), sysid=GROUND_SYSID,
                                  compid=GROUND_COMPID)  # fmt: skip
        sim: subprocess.Popen[bytes] | None = None
        try:
            wait_ready(ctl, ground, ctl_log)
            sim = subprocess.Popen(sim_cmd, stdout=sim_out, stderr=subprocess.STDOUT,
                                   preexec_fn=pin)  # fmt: skip
            _watch(sim, ctl, ground, spec, update, sim_log, ctl_log)
        except BaseException:
            for proc in (ctl, sim):
                if proc is not None:
                    stop_process(proc)
            raise
        finally:
            ground.close()
        stop_process(ctl)
    if ctl.returncode != 0:
        raise RunError(f"auv-controller exited with {ctl.returncode}; see {ctl_log}")
    for path in (truth, flight, stats):
        if not path.exists():
            raise RunError(f"{path.name} was not written; see {sim_log}, {ctl_log}")
    if update is not None:
        bar.finish_run()
    doc = _document(spec, truth, flight, stats)
    if spec.rerun.startswith("save:"):
        from ground_tools.recordings import write_truth

        table = read_table(truth)
        tau_d = field(table, "tau_d")
        beside = Path(spec.rerun[5:]).with_name(Path(spec.rerun[5:]).stem + ".truth.rrd")
        write_truth(beside, recording_id=recording_id, run=spec.method, t=table["t_s"],
                    tau_d=tau_d)  # fmt: skip
        doc["recordings"] = [spec.rerun[5:], str(beside)]
    return doc


def wait_ready(ctl: subprocess.Popen[bytes], ground: Endpoint, ctl_log: Path) -> None:
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:
        ground.send(heartbeat(armed=False, state=4))
        if any(m.get_type() == "HEARTBEAT" for m, _ in ground.poll(0.2)):
            return
        if ctl.poll() is not None:
            raise RunError(f"auv-controller exited with {ctl.returncode} at start; see {ctl_log}")
    raise RunError(f"auv-controller did not come up within 120 s; see {ctl_log}")


PROGRESS_TIMEOUT_S = 120.0


def _watch(
    sim: subprocess.Popen[bytes],
    ctl: subprocess.Popen[bytes],
    ground: Endpoint,
    spec: RunSpec,
    update: Any,
    sim_log: Path,
    ctl_log: Path,
) -> None:
    last_hello = 0.0
    last_progress = time.monotonic()
    last_ms = -1
    while True:
        now = time.monotonic()
        if now - last_hello > 1.0:
            ground.send(heartbeat(armed=False, state=4))
            last_hello = now
        for msg, _ in ground.poll(0.1):
            if msg.get_type() == "LOCAL_POSITION_NED" and msg.time_boot_ms > last_ms:
                # Progress is simulated time moving on: the controller repeats its latest
                # state at the telemetry rate even when the simulator has stalled.
                last_ms, last_progress = msg.time_boot_ms, time.monotonic()
                if update is not None:
                    update(min(1.0, msg.time_boot_ms / 1000.0 / spec.duration_s))
        if time.monotonic() - last_progress > PROGRESS_TIMEOUT_S:
            raise RunError(f"no progress for {PROGRESS_TIMEOUT_S:g} s; see {sim_log}, {ctl_log}")
        if sim.poll() is not None:
            if sim.returncode != 0:
                raise RunError(f"auv-sim exited with {sim.returncode}; see {sim_log}")
            return
        if ctl.poll() is not None:
            raise RunError(f"auv-controller died (exit {ctl.returncode}) mid-run; see {ctl_log}")


def stop_process(proc: subprocess.Popen[bytes], timeout: float = 10.0) -> None:
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def record_from_logs(
    truth: Path, flight: Path, dt_s: float, wall_s: float, window: tuple[float, float] | None = None
) -> RunRecord:
    """The simulator's truth joined with the controller's flight log, row by row in time.

    ``window`` (start, duration) keeps only that span of simulation time and starts the
    record's clock at its start (a mission that began after a wait).
    """
    gt = read_table(truth)
    fl = read_flight_log(flight)
    if len(fl["t"]) == 0:
        raise RunError("the controller logged no state")
    # Join the logs on time: row k of the truth log is t = k dt. In lockstep the controller
    # answered every state; in real time it may have missed some, which the join skips.
    idx = np.rint(fl["t"] / dt_s).astype(int)
    keep = idx < len(gt["t_s"]) - 1
    if window is not None:
        start, duration = window
        keep &= (fl["t"] >= start - 1e-9) & (fl["t"] < start + duration - 1e-9)
        if not np.any(keep):
            raise RunError(f"the logs hold nothing from t = {start:g} s")
    idx = idx[keep]
    if not np.allclose(gt["t_s"][idx], fl["t"][keep], atol=5e-4):
        raise RunError("the simulator's and the controller's logs do not line up in time")
    eta, nu, tau_d = (field(gt, name)[idx] for name in ("eta", "nu", "tau_d"))
    t = fl["t"][keep] - (window[0] if window is not None else 0.0)
    return RunRecord(
        t=t, eta=eta, eta_d=fl["eta_d"][keep], nu=nu,
        nu_c=fl["nu_c"][keep], tau=fl["tau"][keep], command=fl["command"][keep],
        actuators=fl["actuators"][keep], sliding=fl["sliding"][keep], lam=fl["lam"][keep],
        tau_d=tau_d, wall_s=wall_s,
    )  # fmt: skip


def _document(spec: RunSpec, truth: Path, flight: Path, stats_path: Path) -> dict[str, Any]:
    stats = json.loads(stats_path.read_text())
    rec = record_from_logs(truth, flight, spec.dt_s, float(stats["wall_s"]))
    entry = {"method": spec.method, "subcase": spec.subcase, **run_metrics(rec)}
    return {
        "scenario": spec.scenario,
        "duration_s": spec.duration_s,
        "dt_s": spec.dt_s,
        "seed": spec.seed,
        "disturbance": f"scenario{spec.scenario}",
        "transport": "udp-realtime" if spec.realtime else "udp-lockstep",
        "cycles": stats["cycles"],
        "lockstep_cycle_us": None if spec.realtime else stats["cycle_us"],
        "latency_ms_p50": stats["latency_ms_p50"],
        "latency_ms_p99": stats["latency_ms_p99"],
        "period_jitter_ms_p99": stats["period_jitter_ms_p99"],
        "runs": [entry],
    }


def _terminate(signum: int, frame: Any) -> None:
    del frame
    raise KeyboardInterrupt(f"signal {signum}")


def stop_on_signals() -> None:
    """Ctrl-C (SIGINT) and SIGTERM raise KeyboardInterrupt, so a run stops its children.

    SIGINT explicitly: a job started in the background by a non-interactive shell inherits it
    ignored, and Python then leaves it so; ``kill -INT`` must still stop the run.
    """
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _terminate)


def run_command(spec: RunSpec, *, json_path: Path | None, out_dir: Path | None) -> dict[str, Any]:
    """``auv-ground run``: run, print the metrics, write the JSON, keep the logs in --out."""
    stop_on_signals()
    workdir = out_dir if out_dir is not None else Path(tempfile.mkdtemp(prefix="auv-run-"))
    workdir.mkdir(parents=True, exist_ok=True)
    try:
        doc = run_processes(spec, workdir)
    finally:
        if out_dir is None:
            shutil.rmtree(workdir, ignore_errors=True)
    print(format_report(doc))
    cyc = doc["lockstep_cycle_us"]
    print(f"\n{doc['transport']}: {doc['cycles']} cycles"
          + (f", {cyc:.0f} us per cycle" if cyc else "")
          + f"; state-to-command latency p50 {doc['latency_ms_p50']:.3f} ms, "
          f"p99 {doc['latency_ms_p99']:.3f} ms")  # fmt: skip
    if json_path is not None:
        write_atomic(json_path, json.dumps(doc, indent=2) + "\n")
        print(f"wrote {json_path}")
    if out_dir is not None:
        print(f"logs in {out_dir}/ (truth.npz, flight.npz, sim.log, controller.log)")
    if doc.get("recordings"):
        print(f"rerun recordings: {' '.join(doc['recordings'])}")
    return doc
