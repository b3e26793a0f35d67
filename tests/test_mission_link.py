"""Missions over real sockets: auv-ground mission against a running auv-controller."""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from auv_core.link.mission import MissionItem
from ground_tools.missions import read_wpl
from ground_tools.run import free_udp_port

BIN = Path(sys.executable).parent

WPL = """QGC WPL 110
0\t1\t1\t16\t0\t0\t0\tnan\t0.0000\t0.0000\t2.0\t1
1\t0\t1\t178\t0\t1.2\t-1\t0\t0.0000\t0.0000\t0.0\t1
2\t0\t1\t16\t0\t0\t0\tnan\t30.0000\t-12.5000\t3.5\t1
3\t0\t6\t16\t0\t0\t0\tnan\t47.39774190\t8.54559350\t-4.0\t1
"""


@pytest.fixture
def controller(tmp_path: Path):  # type: ignore[no-untyped-def]
    port = free_udp_port()
    log = tmp_path / "ctl.log"
    with log.open("w") as fh:
        proc = subprocess.Popen([str(BIN / "auv-controller"), "--vehicle",
                                 f"127.0.0.1:{free_udp_port()}", "--ground", f"127.0.0.1:{port}"],
                                stdout=fh, stderr=subprocess.STDOUT)  # fmt: skip
    deadline = time.monotonic() + 120
    while "ground link on" not in log.read_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    yield f"127.0.0.1:{port}", log
    proc.terminate()
    proc.wait(timeout=20)


def _f32(item: MissionItem) -> MissionItem:
    return replace(item, **{k: float(np.float32(getattr(item, k)))
                            for k in ("param1", "param2", "param3", "param4", "z")})  # fmt: skip


def _mission(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN / "auv-ground"), "mission", *args], capture_output=True,
                          text=True, timeout=60, check=False)  # fmt: skip


def test_upload_download_clear_round_trip(controller, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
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


def test_rejected_upload_keeps_the_active_mission(controller, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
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
