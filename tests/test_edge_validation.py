"""Validation at the edge (issue 14, findings 1, 4 and the file and argument parts of 8), over
real sockets and real processes: every field a command or a mission item uses is checked when
it arrives and answered with the MAV_RESULT / MAV_MISSION_RESULT of the field at fault, and a
STATUSTEXT naming it; nothing that was accepted fails later; bad arguments and bad files are
clear errors, never a traceback or a dead controller.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
from conftest import Controller, Processes, run_program, scale, upload_by_hand
from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (MAVLink 2 before pymavlink loads)
from auv_core.link.commands import (
    ACCEPTED,
    ARM_DISARM,
    DENIED,
    DO_SET_MISSION_CURRENT,
    MISSION_START,
    SET_MESSAGE_INTERVAL,
    UNSUPPORTED,
)
from auv_core.link.endpoint import Endpoint, parse_address
from auv_core.link.mission_client import download, upload
from auv_core.mission.items import MissionItem
from ground_tools.session import Session

REPLY_S = 20.0
GOOD = [
    MissionItem(0, 1, 16, 1, 1, 0.0, 1.0, 0.0, math.nan, 0, 0, 2.0),
    MissionItem(1, 1, 16, 0, 1, 0.0, 1.0, 0.0, math.nan, 300_000, 0, 2.0),
    MissionItem(2, 1, 16, 0, 1, 0.0, 1.0, 0.0, math.nan, 300_000, 300_000, 2.0),
]


def _alive(ctl: Controller, session: Session) -> None:
    """The controller runs and still sends its 1 Hz HEARTBEAT."""
    session.latest.pop("HEARTBEAT", None)
    session.wait_for({"HEARTBEAT"}, scale(REPLY_S))
    ctl.check_alive()


def _command(session: Session, command: int, *params: float) -> tuple[int, list[str]]:
    """The MAV_RESULT of a command, and the STATUSTEXTs that came up to its ACK."""
    mark = len(session.texts)
    result = session.command(command, *params, timeout=scale(REPLY_S))
    session.poll(scale(0.3))  # a STATUSTEXT sent with the ACK
    return result, session.texts[mark:]


# -- finding 1: a command parameter out of its wire range --------------------------------------
@pytest.fixture(scope="module")
def scenario_controller(module_processes: Processes) -> Controller:
    return module_processes.controller("--scenario", "2", "--mission-store", "none",
                                       log="scenario_controller.log")  # fmt: skip


@pytest.mark.parametrize(
    ("command", "params", "field"),
    [
        (MISSION_START, (70000.0, 0.0), "param1 = 70000"),
        (MISSION_START, (-1.0, 0.0), "param1 = -1"),
        (MISSION_START, (0.0, 1e30), "param2 = 1e+30"),
        (MISSION_START, (0.5, 0.0), "param1 = 0.5"),
        (DO_SET_MISSION_CURRENT, (70000.0,), "param1 = 70000"),
        (ARM_DISARM, (math.nan,), "param1 = nan"),
        (SET_MESSAGE_INTERVAL, (30.0, 1.0), "param2 = 1"),  # 1 MHz
        (SET_MESSAGE_INTERVAL, (30.0, math.inf), "param2 = inf"),
        (SET_MESSAGE_INTERVAL, (1e30, 0.0), "param1 = 1e+30"),
    ],
)
def test_a_command_parameter_out_of_range_is_denied_and_the_controller_lives(
    scenario_controller: Controller, command: int, params: tuple[float, ...], field: str
) -> None:
    with Session(scenario_controller.address) as session:
        assert session.command(ARM_DISARM, 1.0, timeout=scale(REPLY_S)) == ACCEPTED
        result, texts = _command(session, command, *params)
        assert result == DENIED
        assert any(field in t for t in texts), texts
        _alive(scenario_controller, session)
        assert _command(session, MISSION_START, 0.0, 0.0)[0] == ACCEPTED  # still obeys
        session.latest.pop("MISSION_CURRENT", None)  # it streams (packing it was what crashed)
        session.wait_for({"MISSION_CURRENT"}, scale(REPLY_S))
        assert session.latest["MISSION_CURRENT"].seq == 0
        _alive(scenario_controller, session)


def test_unused_parameters_are_ignored_and_unknown_commands_unsupported(
    scenario_controller: Controller,
) -> None:
    with Session(scenario_controller.address) as session:
        # NaN in parameters the command does not use: the spec's "unset", not an error.
        assert session.command(ARM_DISARM, 0.0, math.nan, math.nan,
                               timeout=scale(REPLY_S)) == ACCEPTED  # fmt: skip
        assert session.command(mavlink.MAV_CMD_GET_HOME_POSITION, math.nan, math.nan,
                               timeout=scale(REPLY_S)) == ACCEPTED  # fmt: skip
        assert session.command(mavlink.MAV_CMD_NAV_LAND, math.nan,
                               timeout=scale(REPLY_S)) == UNSUPPORTED  # fmt: skip
        _alive(scenario_controller, session)


# -- finding 4: hostile but well-formed missions --------------------------------------------------
@pytest.fixture(scope="module")
def ground(module_processes: Processes) -> Controller:
    return module_processes.controller("--mission-store", "none", log="mission_controller.log")


def _client(address: str) -> Endpoint:
    return Endpoint.connect(parse_address(address), sysid=255, compid=190)


def _with_speed(speed: float) -> list[MissionItem]:
    speed_item = MissionItem(1, 2, 178, 0, 1, 1.0, speed, -1.0, 0.0, 0, 0, 0.0)
    items = [GOOD[0], speed_item, *GOOD[1:]]
    return [MissionItem(**{**it.__dict__, "seq": k}) for k, it in enumerate(items)]  # type: ignore[arg-type]


def _replace(i: int, **kw: object) -> list[MissionItem]:
    items = list(GOOD)
    items[i] = MissionItem(**{**items[i].__dict__, **kw})  # type: ignore[arg-type]
    return items


@pytest.mark.parametrize(
    ("items", "result", "text"),
    [
        (_replace(1, z=1e30), mavlink.MAV_MISSION_INVALID_PARAM7,
         "item 1: depth 1e+30 m below the vehicle's 100.0 m maximum"),
        (_replace(1, z=-1e30), mavlink.MAV_MISSION_INVALID_PARAM7,
         "item 1: depth -1e+30 m above the vehicle's 0.0 m minimum"),
        (_replace(1, command=19, param1=1e30), mavlink.MAV_MISSION_INVALID_PARAM1,
         "item 1: param1 loiter time 1e+30 s is not in 0..86400 s"),
        (_replace(1, command=19, param1=math.nan), mavlink.MAV_MISSION_INVALID_PARAM1,
         "item 1: param1 loiter time nan s is not in 0..86400 s"),
        (_replace(2, command=19, param1=-5.0), mavlink.MAV_MISSION_INVALID_PARAM1,
         "item 2: param1 loiter time -5 s"),
        (_replace(2, param2=1e30), mavlink.MAV_MISSION_INVALID_PARAM2,
         "item 2: param2 acceptance radius 1e+30 m"),
        # outside the vehicle's operating area, or too slow to steer
        (_replace(2, x=200_000_000), mavlink.MAV_MISSION_INVALID_PARAM5_X,  # 20 km north
         "item 2: 20000.0 m from home, beyond the vehicle's 10000 m range"),
        (_replace(1, frame=6, x=432_000_000, y=-1_000_000_000),  # 100 deg west of home
         mavlink.MAV_MISSION_INVALID_PARAM6_Y, "m from home, beyond the vehicle's 10000 m range"),
        (_with_speed(1e-30), mavlink.MAV_MISSION_INVALID_PARAM2,
         "item 1: speed 1e-30 m/s below the vehicle's 0.3 m/s minimum"),
    ],
)  # fmt: skip
def test_a_hostile_mission_is_refused_and_the_valid_one_stays_flyable(
    ground: Controller, items: list[MissionItem], result: int, text: str
) -> None:
    ep = _client(ground.address)
    try:
        upload(ep, GOOD, timeout_s=scale(30.0))
        got, texts = upload_by_hand(ep, items)
        assert got == result
        assert any(text in t for t in texts), texts
        assert [(it.command, it.param1, it.z) for it in download(ep, timeout_s=scale(30.0))] == [
            (it.command, it.param1, it.z) for it in GOOD
        ]  # the old mission stays
    finally:
        ep.close()
    with Session(ground.address) as session:  # ... and can still be flown
        assert session.command(ARM_DISARM, 1.0, timeout=scale(REPLY_S)) == ACCEPTED
        assert session.command(ARM_DISARM, 0.0, timeout=scale(REPLY_S)) == ACCEPTED
        _alive(ground, session)


# -- finding 8 (files): an unwritable store, an unreadable one ------------------------------------
def test_an_unwritable_store_fails_the_upload_and_the_controller_runs_on(
    processes: Processes, tmp_path: Path
) -> None:
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the store's folder should be\n")
    ctl = processes.controller("--mission-store", str(blocker / "mission.waypoints"))
    ep = _client(ctl.address)
    try:
        got, texts = upload_by_hand(ep, GOOD)
        assert got == mavlink.MAV_MISSION_ERROR
        assert any("mission store" in t and "cannot be written" in t for t in texts), texts
        assert download(ep, timeout_s=scale(30.0)) == []  # nothing was accepted
        ep.send(mavlink.MAVLink_mission_clear_all_message(1, 1, 0))  # also writes the store
    finally:
        ep.close()
    with Session(ctl.address) as session:
        _alive(ctl, session)


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (b"QGC WPL 110\n\xff\xfe\x00 not text\n", "not UTF-8"),
        (b"QGC WPL 110\n0\t1\t1\t16\t0\t1\t0\tnan\t0\t2.0\t1\n", "12 fields expected"),
        (b"QGC WPL 110\n0\t1\t1\t16\t0\t1\t0\tnan\t1e300\t0\t2.0\t1\n", "item 0: x"),
        (b"QGC WPL 110\n0\t1\t1\t19\tnan\t1\t0\tnan\t0\t0\t2.0\t1\n", "loiter time nan"),
    ],
)
def test_an_unreadable_store_boots_with_no_mission_and_says_why(
    processes: Processes, tmp_path: Path, content: bytes, why: str
) -> None:
    store = tmp_path / "mission.waypoints"
    store.write_bytes(content)
    ctl = processes.controller("--mission-store", str(store))
    ctl.wait_log("ignoring the stored mission")
    assert why in ctl.text()  # on stderr
    with Session(ctl.address) as session:
        deadline = time.monotonic() + scale(REPLY_S)
        while not any(why in t for t in session.texts) and time.monotonic() < deadline:
            session.poll(0.1)
        assert any("ignoring the stored mission" in t and why in t for t in session.texts)
        _alive(ctl, session)
    ep = _client(ctl.address)
    try:
        assert download(ep, timeout_s=scale(30.0)) == []
    finally:
        ep.close()


# -- finding 8 (arguments): every numeric option of both programs ---------------------------------
SIM_BAD = [
    ("--duration", "nan"), ("--duration", "inf"), ("--duration", "-inf"), ("--duration", "-1"),
    ("--duration", "0"),
    ("--dt", "nan"), ("--dt", "inf"), ("--dt", "-0.01"), ("--dt", "0"),
    ("--control-rate", "nan"), ("--control-rate", "inf"), ("--control-rate", "0"),
    ("--control-rate", "-100"), ("--seed", "-1"), ("--seed", "1.5"), ("--seed", "nan"),
    ("--current", "nan,0,0"), ("--initial-state", "0,0,0,0,0,inf"),
    ("--open-loop", "nan,0,0,0"),
]  # fmt: skip
CTL_BAD = [
    ("--sysid", "0"), ("--sysid", "255"), ("--sysid", "nan"), ("--control-rate", "nan"),
    ("--control-rate", "inf"), ("--control-rate", "0"), ("--rerun-hz", "nan"),
    ("--rerun-hz", "inf"), ("--rerun-hz", "-1"), ("--rerun-hz", "0"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("program", "option", "value"),
    [("auv-sim", *o) for o in SIM_BAD] + [("auv-controller", *o) for o in CTL_BAD],
)
def test_a_bad_number_on_the_command_line_is_a_usage_error(
    program: str, option: str, value: str
) -> None:
    out = run_program(program, f"{option}={value}", "--listen" if program == "auv-sim" else
                      "--ground", "127.0.0.1:9", timeout=60.0)  # fmt: skip
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    assert "usage:" in out.stderr and option in out.stderr and value in out.stderr, out.stderr
