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
from conftest import Controller, Processes, run_program, scale
from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (MAVLink 2 before pymavlink loads)
from auv_core.link.codec import TextAssembler, encode_mission_item
from auv_core.link.commands import (
    ACCEPTED,
    ARM_DISARM,
    DENIED,
    DO_SET_MISSION_CURRENT,
    MISSION_START,
    SET_MESSAGE_INTERVAL,
    UNSUPPORTED,
    command_long,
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
        session.poll(scale(1.5))  # MISSION_CURRENT streams meanwhile (it was what crashed)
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
