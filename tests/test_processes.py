"""The stack as processes: real auv-sim and auv-controller over real UDP sockets on 127.0.0.1."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import HOST, Controller, Proc, Processes, auv_ground, scale, wait_sim_time

from auv_core.link.codec import StateSample, decode_command, encode_state, heartbeat
from auv_core.link.endpoint import Endpoint
from controller_service.flight_log import read_flight_log
from vehicle_sim.truthlog import read_table


def _ground(args: list[str]) -> subprocess.CompletedProcess[str]:
    return auv_ground(*args, timeout=600.0)


def test_lockstep_over_udp_matches_the_in_process_run(tmp_path: Path) -> None:
    udp, local = tmp_path / "udp.json", tmp_path / "local.json"
    res = _ground(["run", "--scenario", "2", "--method", "aftfontsmc", "--duration", "200",
                   "--json", str(udp)])  # fmt: skip
    assert res.returncode == 0, res.stderr
    res2 = _ground(["reproduce", "--scenario", "2", "--methods", "aftfontsmc", "--duration",
                    "200", "--json", str(local)])  # fmt: skip
    assert res2.returncode == 0, res2.stderr
    a, b = json.loads(udp.read_text()), json.loads(local.read_text())
    assert a["transport"] == "udp-lockstep" and a["cycles"] == 20000
    assert a["lockstep_cycle_us"] > 0
    ra, rb = a["runs"][0], b["runs"][0]
    for metric in ("mae", "mse"):
        assert ra[metric]["total"] == pytest.approx(rb[metric]["total"], rel=0.02), metric
    # The runs really tracked (a broken link would give metres, not centimetres).
    assert ra["final_position_error_m"] < 0.2


def test_two_lockstep_runs_give_identical_flight_logs(tmp_path: Path) -> None:
    logs = []
    for name in ("a", "b"):
        out = tmp_path / name
        res = _ground(["run", "--scenario", "2", "--duration", "20", "--out", str(out)])
        assert res.returncode == 0, res.stderr
        logs.append(read_flight_log(out / "flight.npz"))
    assert len(logs[0]["t"]) == 2000
    for key in logs[0]:
        np.testing.assert_array_equal(logs[0][key], logs[1][key], err_msg=key)


def _pair(processes: Processes, tmp_path: Path, *extra_sim: str) -> tuple[Proc, Controller]:
    ctl = processes.controller("--scenario", "2", "--autostart",
                               *(["--realtime"] if "--realtime" in extra_sim else []),
                               log="ctl.log")  # fmt: skip
    truth = str(tmp_path / "truth.npz")
    sim = processes.simulator("--scenario", "2", "--duration", "10000", "--truth-log", truth,
                              *extra_sim, port=ctl.vehicle_port)  # fmt: skip
    return sim, ctl


def _watch_as_a_new_controller(sim_port: int, advance_s: float) -> None:
    """Say hello to the simulator as a controller would (it serves one controller session, and
    takes a new one once the old has been silent for its release time) until its states have
    advanced by ``advance_s`` of simulated time; never answer them."""
    ep = Endpoint.connect((HOST, sim_port), sysid=1, compid=1)
    try:
        deadline = time.monotonic() + scale(60.0)
        first, last, hello = None, -1.0, 0.0
        while (first is None or last < first + advance_s) and time.monotonic() < deadline:
            if time.monotonic() - hello >= 0.2:
                hello = time.monotonic()
                ep.send(heartbeat(armed=False, state=4))
            for msg, _ in ep.poll(0.05):
                if msg.get_type() == "LOCAL_POSITION_NED":
                    last = msg.time_boot_ms / 1000.0
                    first = last if first is None else first
        assert first is not None and last >= first + advance_s, (first, last)
    finally:
        ep.close()


@pytest.mark.parametrize("mode", ["--lockstep", "--realtime"])
def test_killing_the_controller_puts_the_vehicle_on_the_safe_output(
    processes: Processes, tmp_path: Path, mode: str
) -> None:
    sim, ctl = _pair(processes, tmp_path, mode)
    wait_sim_time(ctl.address, 2.0)
    assert sim.returncode is None and ctl.returncode is None
    ctl.kill()
    killed = time.monotonic()
    sim.wait_log("safe output", timeout=30.0)
    # 0.5 s of silence, plus the time for the line to reach the log on a busy machine.
    assert time.monotonic() - killed < scale(3.0)
    # The simulator carries on with the safe output, one period per period of wall time; its
    # own states show how far, to a controller that says hello once the dead one is released.
    _watch_as_a_new_controller(ctl.vehicle_port, 0.3)
    sim.signal(signal.SIGTERM)
    assert sim.wait() == 0
    truth = read_table(tmp_path / "truth.npz")  # written completely on SIGTERM
    cmd = np.column_stack([truth["cmd_thrust"], truth["cmd_rudder"], truth["cmd_x_g"],
                           truth["cmd_y_g"]])  # fmt: skip
    t = truth["t_s"]
    nonzero = np.any(cmd != 0.0, axis=1)
    assert nonzero.sum() > 100  # the controller drove the vehicle before it died
    z = int(np.flatnonzero(nonzero)[-1]) + 1  # the trailing run of safe output starts here
    assert len(cmd) - z > 10  # and the simulator carried on with it
    # The last command the controller sent was held for h rows before the safe output.
    h = z - 1
    while h > 0 and np.array_equal(cmd[h - 1], cmd[z - 1]):
        h -= 1
    held_s = t[z] - t[h]
    assert held_s <= 0.5 + 0.02  # at most 0.5 s of simulated time (plus a period)
    if mode == "--lockstep":
        assert z - h == 1  # lockstep never applies a stale command: the next step is safe


def test_killing_the_simulator_leaves_the_ground_link_served(
    processes: Processes, tmp_path: Path
) -> None:
    sim, ctl = _pair(processes, tmp_path, "--lockstep")
    ground = Endpoint.connect(("127.0.0.1", ctl.ground_port), sysid=255, compid=190)
    try:
        wait_sim_time(ctl.address, 1.0)
        sim.kill()
        ctl.wait_log("vehicle link lost", timeout=30.0)
        ground.send(heartbeat(armed=False, state=4))
        beats = 0
        deadline = time.monotonic() + scale(3.5)
        while beats < 2 and time.monotonic() < deadline:
            beats += sum(m.get_type() == "HEARTBEAT" for m, _ in ground.poll(0.1))
        assert beats >= 2  # 1 Hz heartbeats continue after the vehicle link died
        assert ctl.returncode is None
    finally:
        ground.close()


def test_controller_answers_invalid_state_with_the_safe_output(processes: Processes) -> None:
    sim_ep = Endpoint.listen(("127.0.0.1", 0), sysid=1, compid=200)
    try:
        ctl = processes.controller("--scenario", "2", "--autostart",
                                   vehicle_port=sim_ep.local_address[1], log="ctl.log")  # fmt: skip
        deadline = time.monotonic() + scale(120.0)
        while not sim_ep.peers and time.monotonic() < deadline:
            sim_ep.poll(0.1)
        assert sim_ep.peers, "the controller never said hello"
        answers = {}
        for t_ms, x in ((0, 0.0), (10, float("nan"))):
            eta = np.array([x, 0.0, 2.0, 0.0, 0.0, 0.0])
            sim_ep.send_many(list(encode_state(StateSample(t_ms, eta, np.zeros(6)))))
            deadline = time.monotonic() + scale(10.0)
            while t_ms not in answers and time.monotonic() < deadline:
                for msg, _ in sim_ep.poll(0.1):
                    if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
                        c = decode_command(msg)
                        answers[c.t_us // 1000] = c
        assert answers[0].armed and np.any(answers[0].command != 0.0)  # a real command
        assert not answers[10].armed
        np.testing.assert_array_equal(answers[10].command, 0.0)
        ctl.wait_log("invalid state", timeout=30.0)
    finally:
        sim_ep.close()


def test_realtime_run_follows_the_wall_clock(tmp_path: Path) -> None:
    out = tmp_path / "rt.json"
    t0 = time.monotonic()
    res = _ground(["run", "--scenario", "2", "--duration", "3", "--realtime", "--json", str(out)])
    assert res.returncode == 0, res.stderr
    doc = json.loads(out.read_text())
    assert doc["transport"] == "udp-realtime" and doc["cycles"] == 300
    assert time.monotonic() - t0 >= 3.0  # it took at least the simulated time
    assert doc["latency_ms_p50"] is not None and doc["latency_ms_p50"] < 10.0
    # Every command arrived within its period, so the run tracks as the in-process one does.
    local = tmp_path / "local.json"
    res2 = _ground(["reproduce", "--scenario", "2", "--methods", "aftfontsmc", "--duration", "3",
                    "--json", str(local)])  # fmt: skip
    assert res2.returncode == 0, res2.stderr
    ref = json.loads(local.read_text())["runs"][0]
    assert doc["runs"][0]["mae"]["total"] == pytest.approx(ref["mae"]["total"], rel=0.05)


def test_run_reports_a_dead_child_clearly(tmp_path: Path) -> None:
    res = _ground(["run", "--scenario", "2", "--duration", "5", "--model", "/nonexistent.toml"])
    assert res.returncode != 0
    assert "auv-controller exited" in res.stderr
    assert "Traceback" not in res.stderr


def test_disarmed_controller_paces_lockstep_to_the_wall_clock(
    processes: Processes, tmp_path: Path
) -> None:
    """Waiting disarmed for an operator must not let hours of simulated time pass."""
    ctl = processes.controller(log="ctl.log")
    truth_log, stats = str(tmp_path / "truth.npz"), tmp_path / "stats.json"
    sim = processes.simulator("--duration", "10000", "--truth-log", truth_log, "--stats-json",
                              str(stats), port=ctl.vehicle_port)  # fmt: skip
    # A few seconds of simulation, as the controller's telemetry stamps them: at the wall
    # clock's pace, as many of wall time.
    wait_sim_time(ctl.address, 3.0)
    sim.signal(signal.SIGTERM)
    assert sim.wait() == 0
    # Simulated time ran at about wall-clock speed from the controller's first answer on, not
    # as fast as the link allows (about 20x here).
    factor = json.loads(stats.read_text())["realtime_factor"]
    assert 0.6 < factor < 1.4, factor
    truth = read_table(tmp_path / "truth.npz")
    assert truth["t_s"][-1] < 5.0
    for name in ("cmd_thrust", "cmd_rudder", "cmd_x_g", "cmd_y_g"):
        np.testing.assert_array_equal(truth[name], 0.0)  # disarmed: zeros
