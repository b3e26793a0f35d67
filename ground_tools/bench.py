"""Benchmarks printed on demand (``auv-ground bench``): figures, never assertions.

Every timing key is a median over many repetitions measured in this one run, reported with its
mean, p90 and p99 beside it (``KEY_mean``, ``KEY_p90``, ``KEY_p99``): on a shared machine the
mean runs well above the median, and the tail says how much. Where two things are compared they
run in interleaved rounds, and each figure is printed beside the floor measured in the same run
(:data:`FLOORS`): the bare UDP ping-pong under the lockstep exchange, the interpreter's start
under ``--help``, the step-by-step loop beside the compiled study loop.
"""

from __future__ import annotations

import json
import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from auv_core import kernels
from auv_core.files import write_atomic
from auv_core.vehicle import VehicleParams, load_vehicle_params
from vehicle_sim import matrix_plant, plant
from vehicle_sim.actuators import targets_from_command
from vehicle_sim.disturbances import make_disturbance

# An open-loop cruise in a steady turn: every term of the model is active.
_COMMAND = np.array([0.6, 0.15, 0.2, -0.3])


def _samples_s(fn: Callable[[], object], repeats: int) -> list[float]:
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return samples


def timing(key: str, samples_s: Any, scale: float = 1e6) -> dict[str, float]:
    """``key`` (the median) with ``key_mean``, ``key_p90`` and ``key_p99``, of samples in s
    times ``scale`` (1e6: us)."""
    a = np.asarray(samples_s, dtype=np.float64) * scale
    if a.size == 0:
        raise ValueError(f"no samples for {key}")
    p50, p90, p99 = np.percentile(a, [50.0, 90.0, 99.0])
    return {key: float(p50), f"{key}_mean": float(np.mean(a)), f"{key}_p90": float(p90),
            f"{key}_p99": float(p99)}  # fmt: skip


def _timed(key: str, fn: Callable[[], object], repeats: int) -> dict[str, float]:
    return timing(key, _samples_s(fn, repeats))


def _cruising_state(p: VehicleParams) -> plant.PlantState:
    state = plant.initial_state(eta=(0, 0, 2, 0, 0, 0), nu=(1.5, 0, 0, 0, 0, 0))
    dist = make_disturbance("scenario2", seed=1)
    for k in range(200):
        state = plant.step(state, _COMMAND, 0.01 * k, 0.01, p, dist)
    return state


def bench_plant(p: VehicleParams, *, repeats: int = 20000, duration_s: float = 1000.0) -> dict:
    """plant_step_us, plant_realtime_factor and the figures that put them in context."""
    dist = make_disturbance("scenario2", seed=1)
    state = _cruising_state(p)
    dt = 0.01

    step = _timed("plant_step_us", lambda: plant.step(state, _COMMAND, 12.34, dt, p, dist), repeats)

    packed = kernels.pack_params(p)
    targets = targets_from_command(_COMMAND, p)
    seed = np.int64(dist.seed)

    def kernel_call() -> object:
        return kernels.rk4(
            state.x, targets, 12.34, dt, 1, packed, dist.coef, dist.hold_s, seed, dist.current_n
        )

    kernel = _timed("plant_kernel_step_us", kernel_call, repeats)
    ref = _timed(
        "plant_reference_numpy_step_us",
        lambda: matrix_plant.rk4(np.asarray(state.x), targets, 12.34, dt, 1, p, dist),
        300,
    )

    start = plant.initial_state(eta=(0, 0, 2, 0, 0, 0))
    t0 = time.perf_counter()
    plant.simulate(start, _COMMAND, t0=0.0, duration=duration_s, dt=dt, params=p, disturbance=dist)
    wall = time.perf_counter() - t0
    return {
        **step,
        "plant_realtime_factor": duration_s / wall,
        **kernel,
        **ref,
        "plant_open_loop_run_s": duration_s,
        "plant_open_loop_wall_s": wall,
    }


#: Groups that run only when asked for by name (``--only``): they take a long time.
ON_DEMAND = {"soak"}


def run_bench(
    *,
    json_path: Path | None,
    quick: bool = False,
    only: set[str] | None = None,
    soak_s: float | None = None,
) -> dict[str, Any]:
    """Run every benchmark (but the ON_DEMAND ones, unless in ``only``), print the figures,
    and write them to ``json_path``. ``soak_s``: the soak's simulated length (default three
    hours, ten minutes with ``quick``)."""
    p = load_vehicle_params()
    # Warm-up: compile (or load from the numba cache) before timing anything.
    plant.step(plant.initial_state(), _COMMAND, 0.0, 0.01, p, make_disturbance("none"))
    results: dict[str, Any] = {}
    repeats = 2000 if quick else 20000
    duration = 100.0 if quick else 1000.0
    groups: dict[str, Callable[[], dict[str, Any]]] = {
        "plant": lambda: bench_plant(p, repeats=repeats, duration_s=duration),
        "fractional": lambda: bench_fractional(steps=20_000 if quick else 100_000),
        "mission_path": lambda: bench_mission_path(repeats=2000 if quick else 20_000),
        "closed_loop": lambda: bench_closed_loop(
            duration_s=100.0 if quick else 1000.0,
            rounds=2 if quick else 3,
            rss_duration_s=500.0 if quick else 5000.0,
        ),
        "codec": lambda: bench_codec(repeats=1000 if quick else 5000),
        "startup": lambda: bench_startup(repeats=3 if quick else 7),
        "telemetry": lambda: bench_telemetry(
            duration_s=100.0 if quick else 300.0, repeats=2 if quick else 5
        ),
        "transport": lambda: bench_transport(
            cycles=1000 if quick else 5000,
            lockstep_s=10.0 if quick else 60.0,
            realtime_s=3.0 if quick else 10.0,
            rounds=2 if quick else 4,
        ),
        "sweep": lambda: bench_sweep(points=4 if quick else 8, rounds=1 if quick else 2),
        "soak": lambda: bench_soak(
            duration_s=soak_s if soak_s is not None else 600.0 if quick else SOAK_S
        ),
    }
    unknown = set(only or ()) - set(groups)
    if unknown:
        raise ValueError(f"unknown benchmark group {sorted(unknown)}; known: {', '.join(groups)}")
    for name, fn in groups.items():
        if (only is None and name not in ON_DEMAND) or (only is not None and name in only):
            results.update(fn())
    results["machine_cores"] = _cores()
    results["quick"] = quick
    print(format_results(results))
    if json_path is not None:
        write_atomic(json_path, json.dumps(results, indent=2) + "\n")
        print(f"wrote {json_path}")
    return results


def format_results(results: dict[str, Any]) -> str:
    """One line a key; a figure with a floor in :data:`FLOORS` shows it beside."""
    width = max(len(k) for k in results)
    lines = []
    for key, value in results.items():
        shown = f"{value:.3f}" if isinstance(value, float) else str(value)
        floor = FLOORS.get(key)
        if floor is not None and isinstance(results.get(floor), float):
            shown = f"{shown:<12}  (floor {floor} {results[floor]:.3f})"
        lines.append(f"{key:<{width}}  {shown}")
    return "\n".join(lines)


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def rss_mb(pid: int | str = "self") -> float:
    """Resident set size of process ``pid`` (this one by default) now, MB, from /proc (Linux);
    NaN where there is no /proc or the process has gone."""
    import os

    try:
        with open(f"/proc/{pid}/statm", encoding="ascii") as fh:
            pages = int(fh.read().split()[1])
    except OSError:
        return float("nan")
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def bench_mission_path(*, repeats: int = 20_000) -> dict[str, float]:
    """mission_path_sample_us: one sample of the Scenario 2 mission's path (once per period)."""
    from auv_core.mission.files import read_mission
    from auv_core.mission.planner import DEFAULT_HOME, plan_mission
    from ground_tools.demo import DEFAULT_MISSION

    plan = plan_mission(read_mission(DEFAULT_MISSION), DEFAULT_HOME)
    ts = iter(np.linspace(0.0, plan.duration_s, repeats + 1000))
    plan.sample(0.0)  # compile or load the kernel first
    return _timed("mission_path_sample_us", lambda: plan.sample(float(next(ts))), repeats)


def bench_fractional(*, steps: int = 100_000) -> dict[str, float]:
    """fractional_step_us: 6 channels, both orders (D^a and D^(a-1)), early and late in a run."""
    from auv_core.fractional import FastFractional

    d = FastFractional(0.5, 6, 0.01, caputo=True)
    i = FastFractional(-0.5, 6, 0.01)
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, 6)
    marks = {10_000: 0.0, steps: 0.0}
    window: list[float] = []
    for k in range(1, steps + 1):
        t0 = time.perf_counter()
        d.step(x)
        i.step(x)
        window.append(time.perf_counter() - t0)
        if k in marks:
            marks[k] = statistics.median(window[-5000:]) * 1e6
    return {
        **timing("fractional_step_us", window[-5000:]),
        "fractional_step_us_at_10k_steps": marks[10_000],
        f"fractional_step_us_at_{steps // 1000}k_steps": marks[steps],
    }


def bench_closed_loop(
    *, duration_s: float = 1000.0, rounds: int = 3, rss_duration_s: float = 5000.0
) -> dict[str, Any]:
    """The in-process real-time factor of the compiled study loop beside the step-by-step
    loop's (interleaved rounds, medians), the controller step's percentiles, and the RSS
    growth over a long study in the compiled loop (its records bounded)."""
    from auv_core.trajectories import ReferenceSample, scenario_initial_eta, scenario_reference
    from controller_service.controller import Controller, make_controller
    from controller_service.gains import load_gains
    from controller_service.nominal import load_nominal_model
    from ground_tools.closed_loop import run_closed_loop
    from ground_tools.studies import StudySpec, run_one

    p, gains, model = load_vehicle_params(), load_gains(), load_nominal_model()
    spec = StudySpec(2, ("aftfontsmc",), duration_s, 0.01, 1)
    run_one(StudySpec(2, ("aftfontsmc",), 1.0, 0.01, 1), "aftfontsmc", 1, plant_params=p,
            gains=gains, model=model)  # fmt: skip
    ref = scenario_reference(2)
    dist = make_disturbance("scenario2", seed=1)
    start = plant.initial_state(eta=scenario_initial_eta(2))
    compiled, stepwise = [], []
    for _ in range(rounds):
        compiled.append(run_one(spec, "aftfontsmc", 1, plant_params=p, gains=gains,
                                model=model).wall_s)  # fmt: skip
        law = make_controller(method="aftfontsmc", gains=gains, model=model, dt=0.01)
        stepwise.append(run_closed_loop(plant_params=p, controller=law, reference=ref,
                                        duration=duration_s, dt=0.01, initial_state=start,
                                        disturbance=dist).wall_s)  # fmt: skip
    rtf, rtf_step = (
        duration_s / statistics.median(compiled),
        duration_s / statistics.median(stepwise),
    )

    # The controller alone, timed step by step in a closed loop.
    ctrl = Controller(method="aftfontsmc", gains=gains, model=model, dt=0.01)
    state = start
    samples = []
    for k in range(20_000):
        t = 0.01 * k
        s = ref.sample(t)
        sample = ReferenceSample(s.eta_d, s.eta_d_dot, s.p_ddot)
        t0 = time.perf_counter()
        out = ctrl.step(sample, state.eta, state.nu)
        samples.append(time.perf_counter() - t0)
        state = plant.step(state, out.command, t, 0.01, p, dist)

    before = rss_mb()
    long = run_one(StudySpec(2, ("aftfontsmc",), rss_duration_s, 0.01, 1), "aftfontsmc", 1,
                   plant_params=p, gains=gains, model=model)  # fmt: skip
    grown = rss_mb() - before
    return {
        **timing("controller_step_us", samples),
        "closed_loop_realtime_factor": rtf,
        "closed_loop_realtime_factor_step_by_step": rtf_step,
        "closed_loop_compiled_vs_step_by_step": rtf / rtf_step,
        "closed_loop_step_us": 1e6 * 0.01 / rtf,
        "closed_loop_rss_growth_mb": grown,
        "closed_loop_rss_window_s": rss_duration_s,
        "closed_loop_rss_run_realtime_factor": rss_duration_s / long.wall_s,
    }


def bench_telemetry(*, duration_s: float = 300.0, repeats: int = 3) -> dict[str, float]:
    """The tap's cost on the in-process closed loop, runs interleaved side by side.

    telemetry_overhead_pct: wall time with ``save:`` (including the final flush) against
    ``off``; telemetry_off_cost_pct: ``off`` (a NullTap) against no tap argument at all;
    rrd_bytes_per_sim_second: the size of the saved recording over the simulated time.
    """
    import tempfile
    from collections import defaultdict

    from controller_service.gains import load_gains
    from controller_service.nominal import load_nominal_model
    from controller_service.telemetry import actuator_limits, make_tap
    from ground_tools.studies import StudySpec, run_one

    p, gains, model = load_vehicle_params(), load_gains(), load_nominal_model()
    spec = StudySpec(2, ("aftfontsmc",), duration_s, 0.01, 1)
    short_spec = StudySpec(2, ("aftfontsmc",), duration_s / 3.0, 0.01, 1)
    walls: dict[str, list[float]] = defaultdict(list)
    size = 0
    with tempfile.TemporaryDirectory() as tmp:
        # off against none differs by a check per simulated second: many short pairs, so the
        # medians see it through the machine's noise; save against off in full-length runs.
        plan = [("none", "off")] * (4 * repeats) + [("off", "save")] * repeats
        for k, modes in enumerate(plan):
            for mode in modes:
                path = Path(tmp) / f"bench{k}.rrd"
                sink = f"save:{path}" if mode == "save" else "off"
                short = modes == ("none", "off")
                t0 = time.perf_counter()
                tap = make_tap(sink, runs=["aftfontsmc"], limits=actuator_limits(p))
                run_one(short_spec if short else spec, "aftfontsmc", 1, plant_params=p,
                        gains=gains, model=model, tap=None if mode == "none" else tap,
                        run="aftfontsmc")  # fmt: skip
                tap.close()
                walls[f"{mode}_short" if short else mode].append(time.perf_counter() - t0)
                if mode == "save":
                    size = path.stat().st_size
    med = {m: float(np.median(w)) for m, w in walls.items()}
    return {
        "telemetry_overhead_pct": 100.0 * (med["save"] / med["off"] - 1.0),
        "telemetry_off_cost_pct": 100.0 * (med["off_short"] / med["none_short"] - 1.0),
        "rrd_bytes_per_sim_second": size / duration_s,
        "telemetry_bench_duration_s": duration_s,
    }


def _pingpong_round(sizes: tuple[int, int, int], cycles: int) -> list[float]:
    """One round of the bare UDP ping-pong (:mod:`ground_tools.pingpong`), another process."""
    import socket
    import subprocess
    import sys

    from ground_tools.pingpong import HOST, drive
    from ground_tools.run import same_core

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    sock.settimeout(30.0)
    peer = subprocess.Popen(
        [sys.executable, "-m", "ground_tools.pingpong", "--port", str(sock.getsockname()[1]),
         "--reply-size", str(sizes[2]), "--cycles", str(cycles)],
        preexec_fn=same_core(),
    )  # fmt: skip
    try:
        times = drive(sock, sizes, cycles)
    finally:
        sock.close()
        peer.wait(timeout=30)
    return times


def _echo_round(cycles: int) -> list[float]:
    """One round of the MAVLink echo (:mod:`ground_tools.echo`): the project's endpoint and
    codecs and nothing else, another process."""
    import subprocess
    import sys

    from auv_core.link.endpoint import Endpoint
    from ground_tools.echo import drive
    from ground_tools.run import same_core

    ep = Endpoint.listen(("127.0.0.1", 0), sysid=1, compid=200)
    echo = subprocess.Popen(
        [sys.executable, "-m", "ground_tools.echo", "--connect",
         f"127.0.0.1:{ep.local_address[1]}", "--cycles", str(cycles)],
        preexec_fn=same_core(),
    )  # fmt: skip
    try:
        times = drive(ep, cycles)
    finally:
        echo.wait(timeout=30)
        ep.close()
    return times


def _pinned(fn: Callable[[], Any]) -> Any:
    """``fn()`` with this process on one core, as `auv-ground run` pins the lockstep pair."""
    import os

    cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    if cpus is not None:
        os.sched_setaffinity(0, {min(cpus)})
    try:
        return fn()
    finally:
        if cpus is not None:
            os.sched_setaffinity(0, cpus)


def bench_transport(
    *, cycles: int = 5000, lockstep_s: float = 60.0, realtime_s: float = 10.0, rounds: int = 4
) -> dict[str, Any]:
    """The floors (a bare UDP ping-pong, the MAVLink echo) in interleaved rounds, the full
    lockstep stack between them, and real time at 100 Hz.

    The sim reports the lockstep cycle as a mean (``lockstep_cycle_us_mean``) and the
    state-to-reply round trip of every cycle as percentiles (``lockstep_reply_us``, p50;
    what the ping-pong floor measures too); ``lockstep_vs_floor_ratio`` is the lockstep's
    median over the ping-pong's median. Where the sim's stats carry the cycle's own
    percentiles (``cycle_us_p50``, ...), those are the median.
    """
    import tempfile

    from ground_tools.pingpong import lockstep_sizes
    from ground_tools.run import RunSpec, run_processes

    sizes = lockstep_sizes()
    per = max(100, cycles // rounds)
    pong: list[float] = []
    echo: list[float] = []
    for _ in range(rounds):  # interleaved, so both see the same machine
        pong += _pinned(lambda: _pingpong_round(sizes, per))
        echo += _pinned(lambda: _echo_round(per))
    with tempfile.TemporaryDirectory() as tmp:
        lock = run_processes(RunSpec(2, 1, "aftfontsmc", lockstep_s, realtime=False), Path(tmp),
                             quiet=True)  # fmt: skip
        stats = json.loads((Path(tmp) / "sim_stats.json").read_text(encoding="utf-8"))
    with tempfile.TemporaryDirectory() as tmp:
        real = run_processes(RunSpec(2, 1, "aftfontsmc", realtime_s, realtime=True), Path(tmp),
                             quiet=True)  # fmt: skip
    floor = timing("udp_pingpong_us", pong)
    mavlink_echo = timing("mavlink_echo_cycle_us", echo)
    mean = float(lock["lockstep_cycle_us"])
    reply = {f"lockstep_reply_us_p{q}": 1e3 * float(stats[f"latency_ms_p{q}"])
             for q in (50, 99) if stats.get(f"latency_ms_p{q}") is not None}  # fmt: skip
    cycle = {f"lockstep_cycle_us_p{q}": float(stats[f"cycle_us_p{q}"])
             for q in (50, 90, 99) if stats.get(f"cycle_us_p{q}") is not None}  # fmt: skip
    median = cycle.get("lockstep_cycle_us_p50", reply.get("lockstep_reply_us_p50", mean))
    return {
        **floor,
        "udp_pingpong_bytes": list(sizes),
        **mavlink_echo,
        "lockstep_cycle_us": median,
        "lockstep_cycle_us_mean": mean,
        **reply,
        **cycle,
        "lockstep_vs_floor_ratio": median / floor["udp_pingpong_us"],
        "lockstep_vs_echo_ratio": median / mavlink_echo["mavlink_echo_cycle_us"],
        "lockstep_realtime_factor": 0.01 / (mean * 1e-6),
        "realtime_latency_ms_p50": real["latency_ms_p50"],
        "realtime_latency_ms_p99": real["latency_ms_p99"],
        "realtime_period_jitter_ms_p99": real["period_jitter_ms_p99"],
    }


def codec_candidates() -> dict[str, tuple[Callable[[], list[bytes]], Callable[[bytes], int]]]:
    """The codecs of the vehicle link to time, by name: (encode one cycle's three frames,
    decode bytes to a message count). pymavlink now; the hook for the compiled codec
    (auv_core/link/fastcodec.py, issue 16) is the entry it adds here beside it, the same pair."""
    from auv_core.link.codec_timing import pymavlink_cycle

    return {"pymavlink": pymavlink_cycle()}


def bench_codec(*, repeats: int = 5000) -> dict[str, Any]:
    """codec_us_per_message: encode plus decode of the vehicle link's three messages, per
    message, for each codec of :func:`codec_candidates` (None for one not there yet)."""
    out: dict[str, Any] = {}
    for name, (encode, decode) in codec_candidates().items():
        if decode(b"".join(encode())) != 3:
            raise RuntimeError(f"the {name} codec did not decode its own three frames")

        def cycle(e: Callable[[], list[bytes]] = encode, d: Callable[[bytes], int] = decode) -> int:
            return d(b"".join(e()))

        per = [s / 3.0 for s in _samples_s(cycle, repeats)]
        key = "codec_us_per_message" if name == "pymavlink" else f"codec_us_per_message_{name}"
        out.update(timing(key, per))
    # The compiled codec beside pymavlink's, in rounds of its own (both keys, same run).
    from auv_core.link.fastcodec_bench import benchmark

    out.update(benchmark(rounds=max(30, repeats // 20)))
    return out


def _first_output_s(argv: list[str], env: dict[str, str]) -> float:
    """Wall time from start to the first line a process writes (stdout or stderr); then it
    is stopped."""
    import subprocess

    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    try:
        line = proc.stdout.readline() if proc.stdout is not None else b""
        took = time.perf_counter() - t0
        if not line:
            raise RuntimeError(f"{' '.join(argv)} printed nothing")
        return took
    finally:
        proc.kill()
        proc.wait()


def bench_startup(*, repeats: int = 7) -> dict[str, Any]:
    """cold_first_output_s: a first `auv-ground reproduce --scenario 2 --methods aftfontsmc
    --duration 10` with an empty numba cache, to its first line (the compile notice); help_s:
    `auv-ground --help`; each beside the floor, the interpreter's bare start (`python -c pass`),
    medians of interleaved runs."""
    import os
    import subprocess
    import sys
    import tempfile

    from ground_tools.run import exe

    ground = exe("auv-ground")
    cold, helps, bare = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        bare.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        subprocess.run([ground, "--help"], check=True, stdout=subprocess.DEVNULL)
        helps.append(time.perf_counter() - t0)
    for _ in range(max(1, repeats // 2)):
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            cold.append(_first_output_s([ground, "reproduce", "--scenario", "2", "--methods",
                                         "aftfontsmc", "--duration", "10"], env))  # fmt: skip
    return {
        **timing("help_s", helps, 1.0),
        **timing("python_start_s", bare, 1.0),
        **timing("cold_first_output_s", cold, 1.0),
    }


#: Figure -> the floor measured in the same run, printed beside it.
FLOORS = {
    "lockstep_cycle_us": "udp_pingpong_us",
    "mavlink_echo_cycle_us": "udp_pingpong_us",
    "closed_loop_realtime_factor": "closed_loop_realtime_factor_step_by_step",
    "help_s": "python_start_s",
    "cold_first_output_s": "python_start_s",
    "plant_step_us": "plant_kernel_step_us",
}


def bench_sweep(*, points: int = 8, rounds: int = 2, duration_s: float = 500.0) -> dict[str, Any]:
    """sweep_parallel_efficiency and sweep_points_per_s: the same points on 1 and 2 workers.

    Rounds alternate 1 and 2 workers (a fresh output folder each time, so nothing resumes)
    and the medians are compared: speed-up over one worker divided by the worker count.
    """
    import tempfile

    from ground_tools.sweep.runner import run_points
    from ground_tools.sweep.spec import sweep_from_dict

    spec = {"sweep": {"scenario": 2, "duration_s": duration_s},
            "axes": {"seed": list(range(1, points + 1))}}  # fmt: skip
    pts = list(sweep_from_dict(spec, source="<bench>", base=Path(".")).points)
    workers = min(2, _cores())
    times: dict[int, list[float]] = {1: [], workers: []}
    for _ in range(rounds):
        for n in (1, workers):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                run_points(pts, out_dir=Path(tmp), workers=n, stream=None)
                times[n].append(time.perf_counter() - t0)
    t1, tn = statistics.median(times[1]), statistics.median(times[workers])
    return {
        "sweep_points": points,
        "sweep_point_sim_s": duration_s,
        "sweep_workers": workers,
        "sweep_wall_1_worker_s": t1,
        "sweep_wall_s": tn,
        "sweep_points_per_s": points / tn,
        "sweep_points_per_s_1_worker": points / t1,
        "sweep_parallel_efficiency": (t1 / tn) / workers,
    }


#: The soak's simulated length by default: three hours of lockstep.
SOAK_S = 3 * 3600.0


def bench_soak(*, duration_s: float = SOAK_S, window_s: float = 0.5) -> dict[str, Any]:
    """A long lockstep run of the real processes with both logs on (Arrow streams).

    soak_rss_growth_mb: the resident memory of the simulator plus the controller at the end
    of the run against the start (after the first 10 %, the imports and first batches), and
    each process's own. soak_cycles_per_s_start / _end: the median rate over ``window_s``
    windows of wall time in the first and the last 10 % of simulated time, with the windows'
    cycle time p50 and p90 (us); _end_vs_start is their ratio. The logs are read back at the
    end: every row must be there.
    """
    import subprocess
    import tempfile

    from auv_core.link.codec import heartbeat
    from auv_core.link.endpoint import Endpoint
    from auv_core.trajectories import scenario_initial_eta
    from controller_service.flight_log import read_flight_log
    from ground_tools.run import (
        GROUND_COMPID,
        GROUND_SYSID,
        exe,
        free_udp_port,
        same_core,
        stop_process,
        wait_ready,
    )
    from vehicle_sim.truthlog import read_table

    rate_hz = 100.0
    if not (math.isfinite(duration_s) and duration_s >= 60.0):
        raise ValueError(f"a soak runs at least 60 simulated seconds, got {duration_s!r}")
    samples: list[tuple[float, float, float, float]] = []  # (wall, sim t, rss sim, rss ctl)
    with tempfile.TemporaryDirectory(prefix="auv-soak-") as tmp:
        work = Path(tmp)
        truth, flight = work / "truth.arrows", work / "flight.arrows"
        sim_port, ground_port = free_udp_port(), free_udp_port()
        eta0 = ",".join(repr(v) for v in scenario_initial_eta(2))
        ctl_cmd = [exe("auv-controller"), "--vehicle", f"127.0.0.1:{sim_port}", "--ground",
                   f"127.0.0.1:{ground_port}", "--scenario", "2", "--autostart",
                   "--mission-store", "none", "--flight-log", str(flight)]  # fmt: skip
        sim_cmd = [exe("auv-sim"), "--listen", f"127.0.0.1:{sim_port}", "--lockstep",
                   "--scenario", "2", "--initial-state", eta0, "--seed", "1",
                   "--duration", f"{duration_s:g}", "--truth-log", str(truth)]  # fmt: skip
        pin = same_core()
        with (work / "ctl.log").open("w") as ctl_out, (work / "sim.log").open("w") as sim_out:
            ctl = subprocess.Popen(ctl_cmd, stdout=ctl_out, stderr=subprocess.STDOUT,
                                   preexec_fn=pin)  # fmt: skip
            ground = Endpoint.connect(("127.0.0.1", ground_port), sysid=GROUND_SYSID,
                                      compid=GROUND_COMPID)  # fmt: skip
            sim: subprocess.Popen[bytes] | None = None
            try:
                wait_ready(ctl, ground, work / "ctl.log")
                sim = subprocess.Popen(sim_cmd, stdout=sim_out, stderr=subprocess.STDOUT,
                                       preexec_fn=pin)  # fmt: skip
                sim_t, next_sample, last_hello = 0.0, 0.0, 0.0
                while sim.poll() is None:
                    now = time.monotonic()
                    if now - last_hello >= 1.0:
                        ground.send(heartbeat(armed=False, state=4))
                        last_hello = now
                    for msg, _ in ground.poll(0.05):
                        if msg.get_type() == "LOCAL_POSITION_NED":
                            sim_t = max(sim_t, msg.time_boot_ms / 1000.0)
                    if ctl.poll() is not None:
                        raise RuntimeError(f"auv-controller exited with {ctl.returncode}")
                    if sim_t > 0.0 and now >= next_sample:
                        samples.append((now, sim_t, rss_mb(sim.pid), rss_mb(ctl.pid)))
                        next_sample = now + window_s
                if sim.returncode != 0:
                    raise RuntimeError(f"auv-sim exited with {sim.returncode}")
            finally:
                ground.close()
                for proc in (sim, ctl):
                    if proc is not None:
                        stop_process(proc, timeout=60.0)
        rows = {"truth": len(read_table(truth)["t_s"]), "flight": len(read_flight_log(flight)["t"])}
        sizes = {name: path.stat().st_size / 1e6 for name, path in (("truth", truth),
                                                                   ("flight", flight))}  # fmt: skip
    wall, t, rss_sim, rss_ctl = (np.array(col) for col in zip(*samples, strict=True))
    # The last sample with both alive is the end; the first past 10 % is the start.
    alive = np.isfinite(rss_sim) & np.isfinite(rss_ctl)
    end = int(np.flatnonzero(alive)[-1])
    start = int(np.flatnonzero(alive & (t >= 0.1 * duration_s))[0])
    per_window = np.diff(t) * rate_hz / np.diff(wall)  # cycles per wall second, in time order
    mid_t = 0.5 * (t[1:] + t[:-1])
    if len(per_window) < 6:
        raise RuntimeError(f"only {len(per_window)} windows of {window_s:g} s: soak for longer")
    # The windows in the first and the last 10 % of simulated time (three at least).
    first = per_window[: max(3, int(np.sum(mid_t <= 0.1 * duration_s)))]
    last = per_window[-max(3, int(np.sum(mid_t >= 0.9 * duration_s))) :]

    def cycle_us(rates: np.ndarray, q: float) -> float:
        # The slow windows are the high percentiles of the cycle time.
        return float(np.percentile(1e6 / rates, q))

    growth_sim, growth_ctl = rss_sim[end] - rss_sim[start], rss_ctl[end] - rss_ctl[start]
    c0, c1 = float(np.median(first)), float(np.median(last))
    return {
        "soak_simulated_s": duration_s,
        "soak_wall_s": float(wall[-1] - wall[0]),
        "soak_rss_window_s": float(t[end] - t[start]),
        "soak_rss_growth_mb": float(growth_sim + growth_ctl),
        "soak_rss_growth_mb_sim": float(growth_sim),
        "soak_rss_growth_mb_controller": float(growth_ctl),
        "soak_rss_start_mb_sim": float(rss_sim[start]),
        "soak_rss_start_mb_controller": float(rss_ctl[start]),
        "soak_cycles_per_s_start": c0,
        "soak_cycles_per_s_end": c1,
        "soak_cycles_per_s_end_vs_start": c1 / c0,
        "soak_cycle_us_start_p50": cycle_us(first, 50),
        "soak_cycle_us_start_p90": cycle_us(first, 90),
        "soak_cycle_us_end_p50": cycle_us(last, 50),
        "soak_cycle_us_end_p90": cycle_us(last, 90),
        "soak_truth_rows": rows["truth"],
        "soak_flight_rows": rows["flight"],
        "soak_truth_log_mb": sizes["truth"],
        "soak_flight_log_mb": sizes["flight"],
    }
