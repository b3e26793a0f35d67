"""The rerun telemetry tap: recordings read back with rerun's own reader, against the logs."""

from __future__ import annotations

import glob
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import Controller, Proc, Processes, auv_ground, free_port, scale, wait_sim_time
from rerun.chunk import RrdReader

from auv_core.trajectories import SCENARIO2_REFERENCE, scenario_initial_eta
from auv_core.vehicle import load_vehicle_params
from controller_service.controller import make_controller
from controller_service.flight_log import read_flight_log
from controller_service.gains import load_gains
from controller_service.nominal import load_nominal_model
from controller_service.telemetry import (
    NullTap,
    TelemetryError,
    actuator_limits,
    make_tap,
    parse_sink,
    wrapped_errors,
)
from ground_tools.closed_loop import run_closed_loop
from ground_tools.recordings import read_events, read_recording, recover, report, verify
from vehicle_sim import plant
from vehicle_sim.disturbances import make_disturbance

ENTITIES = (
    "world/vehicle", "errors", "velocity/u", "velocity/v", "velocity/w", "velocity/p",
    "velocity/q", "velocity/r", "actuators/thrust", "actuators/rudder", "actuators/x_G",
    "actuators/y_G", "sliding", "adaptive",
)  # fmt: skip


def test_sinks_parse_and_off_builds_nothing() -> None:
    assert parse_sink("save:a/b.rrd") == ("save", "a/b.rrd")
    assert parse_sink("connect:rerun+http://127.0.0.1:9876/proxy")[0] == "connect"
    for bad in ("save:x.txt", "connect:", "spawn:x", "loud", ""):
        with pytest.raises(TelemetryError, match=r"use off, save:PATH\.rrd"):
            parse_sink(bad)
    assert isinstance(make_tap("off", runs=["m"]), NullTap)
    with pytest.raises(TelemetryError, match="rerun-hz"):
        make_tap("off", runs=["m"], hz=0.0)
    code = ("import sys; from controller_service.telemetry import make_tap; "
            "make_tap('off', runs=['m']); print('rerun' in sys.modules)")  # fmt: skip
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "False"  # logging off never even imports rerun


def _rows_at(t_rec: np.ndarray, t: np.ndarray) -> np.ndarray:
    idx = np.rint(t_rec / 0.01).astype(int)
    np.testing.assert_allclose(t[idx], t_rec, atol=1e-9)
    return idx


def test_in_process_run_is_recorded_entity_by_entity(tmp_path: Path) -> None:
    path = tmp_path / "run.rrd"
    params = load_vehicle_params(None)
    tap = make_tap(f"save:{path}", runs=["aftfontsmc"], limits=actuator_limits(params))
    law = make_controller(method="aftfontsmc", gains=load_gains(), model=load_nominal_model(None),
                          dt=0.01)  # fmt: skip
    rec = run_closed_loop(
        plant_params=params, controller=law, reference=SCENARIO2_REFERENCE, duration=30.0,
        dt=0.01, initial_state=plant.initial_state(eta=scenario_initial_eta(2)),
        disturbance=make_disturbance("scenario2", seed=1), tap=tap, run="aftfontsmc",
    )  # fmt: skip
    tap.close()
    ok, text = verify(path)
    assert ok, text
    data = read_recording(path)
    for name in (*ENTITIES, "disturbance"):
        assert f"/aftfontsmc/{name}" in data, name
        t_rec, _ = data[f"/aftfontsmc/{name}"]
        assert len(t_rec) == 600  # 30 s at 20 rows per simulated second
    t_rec, err = data["/aftfontsmc/errors"]
    k = _rows_at(t_rec, rec.t)
    np.testing.assert_allclose(err, wrapped_errors(rec.eta[k], rec.eta_d[k]), atol=1e-12)
    np.testing.assert_allclose(data["/aftfontsmc/world/vehicle"][1], rec.eta[k, :3], atol=1e-5)
    np.testing.assert_allclose(data["/aftfontsmc/velocity/q"][1],
                               np.column_stack([rec.nu[k, 4], rec.nu_c[k, 4]]))  # fmt: skip
    thrust = data["/aftfontsmc/actuators/thrust"][1]
    np.testing.assert_allclose(thrust[:, 0], rec.actuators[k, 0])
    np.testing.assert_array_equal(thrust[:, 1:], [[-100.0, 100.0]] * len(k))  # the limits
    np.testing.assert_allclose(data["/aftfontsmc/sliding"][1], rec.sliding[k][:, [0, 3, 4, 5]])
    np.testing.assert_allclose(data["/aftfontsmc/adaptive"][1], rec.lam[k])
    np.testing.assert_allclose(data["/aftfontsmc/disturbance"][1], rec.tau_d[k])
    reader = RrdReader(str(path))
    assert len(reader.blueprints()) == 1  # the layout travels with the recording
    static = {ch.entity_path for ch in reader.stream() if ch.is_static}
    assert {"/aftfontsmc/world/reference", "/aftfontsmc/world/vehicle/hull"} <= static
    strips = [ch for ch in reader.stream() if ch.entity_path == "/aftfontsmc/world/travelled"]
    assert sum(ch.num_rows for ch in strips) >= 1  # appended a strip per block, never whole


def test_reproduce_overlays_one_subtree_per_method(tmp_path: Path) -> None:
    path = tmp_path / "rep.rrd"
    res = auv_ground("reproduce", "--scenario", "2", "--methods", "aftfontsmc", "method2",
                     "--duration", "20", "--rerun", f"save:{path}", timeout=300.0)  # fmt: skip
    assert res.returncode == 0, res.stderr
    data = read_recording(path)
    for method in ("aftfontsmc", "method2"):
        assert len(data[f"/{method}/errors"][0]) == 400
    assert not np.allclose(data["/aftfontsmc/errors"][1], data["/method2/errors"][1])
    text = report(path, tmp_path / "figs")
    assert "aftfontsmc" in text and "method2" in text and "MAE(total)" in text
    for name in ("trajectory", "errors", "velocities", "inputs", "sliding"):
        png = tmp_path / "figs" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _start_pair(processes: Processes, rrd: Path, flight: Path) -> tuple[Controller, Proc]:
    ctl = processes.controller("--mission-store", "none", "--scenario", "2", "--autostart",
                               "--rerun", f"save:{rrd}", "--flight-log", str(flight),
                               log="ctl.log")  # fmt: skip
    sim = processes.simulator("--scenario", "2", "--duration", "40", "--initial-state",
                              "0,0,2,0,0,0", port=ctl.vehicle_port)  # fmt: skip
    return ctl, sim


def test_controller_process_records_what_it_logs(processes: Processes, tmp_path: Path) -> None:
    rrd, flight = tmp_path / "ctl.rrd", tmp_path / "flight.npz"
    ctl, sim = _start_pair(processes, rrd, flight)
    assert sim.wait(300.0) == 0
    ctl.signal(signal.SIGTERM)
    assert ctl.wait(60.0) == 0
    ok, text = verify(rrd)
    assert ok, text
    data, fl = read_recording(rrd), read_flight_log(flight)
    t_rec, err = data["/aftfontsmc/errors"]
    assert len(t_rec) == 800  # 40 s at 20 Hz
    k = _rows_at(t_rec, fl["t"])
    np.testing.assert_allclose(err, wrapped_errors(fl["eta"][k], fl["eta_d"][k]), atol=1e-12)
    np.testing.assert_allclose(data["/aftfontsmc/sliding"][1], fl["sliding"][k][:, [0, 3, 4, 5]])
    events = [text for entity, _, text in read_events(rrd) if entity == "/aftfontsmc/events"]
    assert any(e.startswith("mission clock started at t = 0.000 s") for e in events)


def test_a_killed_run_recovers_to_a_verified_recording(
    processes: Processes, tmp_path: Path
) -> None:
    rrd, flight = tmp_path / "killed.rrd", tmp_path / "flight.npz"
    ctl, sim = _start_pair(processes, rrd, flight)
    wait_sim_time(ctl.address, 20.0)  # well into the 40 s run
    ctl.kill()
    sim.stop(30.0)
    ok, _ = verify(rrd)
    assert not ok  # no footer: the writer never closed it
    fixed = recover(rrd, tmp_path / "fixed.rrd")
    ok, text = verify(fixed)
    assert ok, text
    t_rec, _ = read_recording(fixed)["/aftfontsmc/errors"]
    assert len(t_rec) > 20  # what the blocks had sent before the kill is kept
    assert np.all(np.diff(t_rec) > 0)


def test_serve_listens_on_loopback_only() -> None:
    tap = make_tap("serve", runs=["m"], log=open(os.devnull, "w"))  # noqa: SIM115
    try:
        port = int(str(tap.where).rsplit(":", 1)[1].split("/")[0])  # type: ignore[attr-defined]
        listening = []
        for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            if state == "0A" and int(local.split(":")[1], 16) == port:
                listening.append(local.split(":")[0])
        assert listening == ["0100007F"]  # 127.0.0.1, not 0.0.0.0
    finally:
        tap.close()


def test_an_absent_viewer_never_hangs_shutdown() -> None:
    t0 = time.monotonic()
    with pytest.warns(RuntimeWarning, match="rerun"):
        tap = make_tap(f"connect:rerun+http://127.0.0.1:{free_port()}/proxy", runs=["m"],
                       log=open(os.devnull, "w"))  # noqa: SIM115  # fmt: skip
        n = 100
        z = np.zeros((n, 6))
        tap.rows("m", np.arange(n) * 0.01, z, z, z, np.zeros((n, 39)))
        tap.close()
    assert time.monotonic() - t0 < scale(40.0)  # bounded: the SDK gives up after its retries


def _vulkan() -> bool:
    return bool(glob.glob("/usr/share/vulkan/icd.d/*.json") or glob.glob("/etc/vulkan/icd.d/*"))


def test_inspect_renders_a_screenshot_or_says_how(tmp_path: Path) -> None:
    rrd = tmp_path / "tiny.rrd"
    tap = make_tap(f"save:{rrd}", runs=["m"])
    n = 200
    eta = np.zeros((n, 6))
    eta[:, 0] = np.linspace(0.0, 5.0, n)
    tap.rows("m", np.arange(n) * 0.01, eta, eta, eta, np.zeros((n, 39)))
    tap.close()
    png = tmp_path / "shot.png"
    res = auv_ground("inspect", str(rrd), "--screenshot", str(png), "--size", "800x450",
                     timeout=300.0)  # fmt: skip
    if _vulkan():
        assert res.returncode == 0, res.stderr
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    else:
        assert res.returncode == 1 and "mesa-vulkan-drivers" in res.stderr


def test_the_recording_rate_keeps_one_row_per_bin_at_any_control_rate(tmp_path: Path) -> None:
    for hz, control_hz in ((30.0, 100.0), (7.0, 100.0), (20.0, 125.0)):
        path = tmp_path / f"r{hz:g}_{control_hz:g}.rrd"
        tap = make_tap(f"save:{path}", runs=["m"], hz=hz)
        n = round(10 * control_hz)  # 10 s, in two blocks
        t = np.arange(n) / control_hz
        z = np.zeros((n, 6))
        for a, b in ((0, n // 3), (n // 3, n)):
            tap.rows("m", t[a:b], z[a:b], z[a:b], z[a:b], np.zeros((b - a, 39)))
        tap.close()
        t_rec, _ = read_recording(path)["/m/errors"]
        assert len(t_rec) == round(10 * hz), (hz, control_hz)
        assert np.all(np.diff(t_rec) > 0)


def test_report_on_a_log_with_nothing_followed_says_so(tmp_path: Path) -> None:
    from controller_service.flight_log import FLIGHT_LOG, write_flight_log
    from ground_tools.recordings import RecordingError

    rows = np.zeros((5, FLIGHT_LOG.size))
    rows[:, FLIGHT_LOG["eta_d"]] = np.nan  # disarmed throughout
    write_flight_log(tmp_path / "idle.npz", rows)
    with pytest.raises(RecordingError, match="nothing was followed"):
        report(tmp_path / "idle.npz", None)
