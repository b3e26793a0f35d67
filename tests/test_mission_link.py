"""Missions over real sockets: auv-ground mission against a running auv-controller."""

from __future__ import annotations

import subprocess
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import Processes, auv_ground, scale

from auv_core.mission.items import MissionItem
from auv_core.mission.wpl_file import read_wpl

WPL = """QGC WPL 110
0\t1\t1\t16\t0\t0\t0\tnan\t0.0000\t0.0000\t2.0\t1
1\t0\t1\t178\t0\t1.2\t-1\t0\t0.0000\t0.0000\t0.0\t1
2\t0\t1\t16\t0\t0\t0\tnan\t30.0000\t-12.5000\t3.5\t1
3\t0\t6\t16\t0\t0\t0\tnan\t43.20174190\t5.30159350\t-4.0\t1
"""


@pytest.fixture
def controller(processes: Processes, tmp_path: Path) -> tuple[str, Path]:
    ctl = processes.controller("--mission-store", str(tmp_path / "store.waypoints"))
    return ctl.address, ctl.log


def _f32(item: MissionItem) -> MissionItem:
    return replace(item, **{k: float(np.float32(getattr(item, k)))
                            for k in ("param1", "param2", "param3", "param4", "z")})  # fmt: skip


def _mission(*args: str) -> subprocess.CompletedProcess[str]:
    return auv_ground("mission", *args)


def test_upload_download_clear_round_trip(controller: tuple[str, Path], tmp_path: Path) -> None:
    address, log = controller
    src, back = tmp_path / "plan.waypoints", tmp_path / "back.waypoints"
    src.write_text(WPL)
    up = _mission("upload", str(src), "--connect", address)
    assert up.returncode == 0, up.stderr
    down = _mission("download", "-o", str(back), "--connect", address)
    assert down.returncode == 0, down.stderr
    # Every field survives; params and z travel as float32, x and y as exact integers.
    assert repr(read_wpl(back)) == repr([_f32(it) for it in read_wpl(src)])
    assert "mission of 4 items accepted" in log.read_text()
    cleared = _mission("clear", "--connect", address)
    assert cleared.returncode == 0, cleared.stderr
    empty = _mission("download", "--connect", address)
    assert empty.returncode == 0 and "0 items" in empty.stdout


def test_rejected_upload_keeps_the_active_mission(
    controller: tuple[str, Path], tmp_path: Path
) -> None:
    address, _ = controller
    good, bad = tmp_path / "good.waypoints", tmp_path / "bad.waypoints"
    good.write_text(WPL)
    # NAV_LAND (21) is not a command this vehicle flies.
    bad.write_text(WPL.replace("2\t0\t1\t16\t", "2\t0\t1\t21\t"))
    assert _mission("upload", str(good), "--connect", address).returncode == 0
    res = _mission("upload", str(bad), "--connect", address)
    assert res.returncode == 1
    assert "MAV_MISSION_UNSUPPORTED" in res.stderr
    down = _mission("download", "--connect", address)
    assert "4 items" in down.stdout and "WAYPOINT" in down.stdout


def test_malformed_file_is_a_clear_error(tmp_path: Path) -> None:
    f = tmp_path / "x.waypoints"
    f.write_text("QGC WPL 110\n0\t1\t1\t16\t0\n")
    res = _mission("show", str(f))
    assert res.returncode == 2 and "line 2: 12 fields expected" in res.stderr


def _ack(address: str, command: int, *params: float) -> int:
    from auv_core.link.commands import command_long
    from auv_core.link.endpoint import Endpoint, parse_address

    ep = Endpoint.connect(parse_address(address), sysid=255, compid=190)
    try:
        ep.send(command_long(command, *params))
        deadline = time.monotonic() + scale(10.0)
        while time.monotonic() < deadline:
            for msg, _ in ep.poll(0.1):
                if msg.get_type() == "COMMAND_ACK" and msg.command == command:
                    assert (msg.target_system, msg.target_component) == (255, 190)
                    return int(msg.result)
        raise AssertionError("no COMMAND_ACK")
    finally:
        ep.close()


def test_arm_disarm_and_unsupported_commands(processes: Processes) -> None:
    ctl = processes.controller("--mission-store", "none", "--scenario", "2")
    address = ctl.address
    arm = auv_ground("arm", "--connect", address)
    assert arm.returncode == 0 and "ACCEPTED" in arm.stdout, arm.stderr
    assert _ack(address, 400, 0.0) == 0  # disarm: ACCEPTED
    assert _ack(address, 21) == 3  # NAV_LAND: UNSUPPORTED, not silence
    assert _ack(address, 511, 32, 100_000) == 0  # LOCAL_POSITION_NED at 10 Hz: ACCEPTED
    assert _ack(address, 511, 999, 100_000) == 3  # a message it does not stream
    ctl.stop()
    bare = processes.controller("--mission-store", "none", log="bare.log")  # nothing to follow
    assert _ack(bare.address, 400, 1.0) == 2  # arming DENIED


def test_active_mission_survives_a_restart(processes: Processes, tmp_path: Path) -> None:
    store, plan = tmp_path / "store.waypoints", tmp_path / "plan.waypoints"
    plan.write_text(WPL)
    for attempt in range(2):
        ctl = processes.controller("--mission-store", str(store), log=f"ctl{attempt}.log")
        if attempt == 0:
            assert _mission("upload", str(plan), "--connect", ctl.address).returncode == 0
        else:
            assert "active mission of 4 items" in ctl.text()
            down = _mission("download", "--connect", ctl.address)
            assert "4 items" in down.stdout
        ctl.stop()
