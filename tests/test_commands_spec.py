"""Commands read per common.xml's parameter conventions, over real sockets (issue 15, part 1).

A ground station as MAVSDK 4.1 is (what it was measured to send): NaN in every unused
parameter. Each command this vehicle takes is accepted so; what it cannot take is refused with
the MAV_RESULT the spec names (DENIED for invalid parameters, TEMPORARILY_REJECTED for "not
now", FAILED for a missing item or standard mode, UNSUPPORTED for an unknown command). One
controller + lockstep simulator for the module; the tests leave it disarmed in manual.
"""

from __future__ import annotations

import importlib.metadata
import math
import time
from collections.abc import Iterator
from typing import Any

import pytest
from conftest import Processes, RecordingSession, scale
from pymavlink.dialects.v20 import development as mavlink

from auv_core.link.commands import command_int, command_long
from auv_core.link.endpoint import Endpoint, parse_address
from auv_core.link.mission_client import upload
from auv_core.mission.items import DEG_E7, MissionItem
from auv_core.mission.planner import Home

NAN = math.nan
HOME = Home(43.2, 5.3, 0.0)
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
ARMED = 128
REPLY_S = 10.0


def _wp(seq: int, n: float, e: float, d: float) -> MissionItem:
    return MissionItem(seq=seq, frame=1, command=16, current=0, autocontinue=1, param1=0.0,
                       param2=2.0, param3=0.0, param4=0.0, x=round(n * 1e4), y=round(e * 1e4),
                       z=d)  # fmt: skip


@pytest.fixture(scope="module")
def link(module_processes: Processes) -> Iterator[RecordingSession]:
    ctl = module_processes.controller("--mission-store", "none", "--home", "43.2,5.3,0")
    module_processes.simulator("--lockstep", "--initial-state", "0,0,5,0,0,0",
                               "--duration", "600", port=ctl.vehicle_port)  # fmt: skip
    ep = Endpoint.connect(parse_address(ctl.address), sysid=255, compid=190)
    try:
        upload(ep, [_wp(0, 0, 0, 5), _wp(1, 60, 0, 5), _wp(2, 60, 60, 5)], timeout_s=scale(30))
    finally:
        ep.close()
    with RecordingSession(ctl.address) as session:
        session.wait_for({"LOCAL_POSITION_NED"}, scale(60.0))
        yield session


def _ack(link: RecordingSession, msg: Any, command: int) -> int:
    mark = len(link.got)
    link.ep.send(msg)
    deadline = scale(REPLY_S)
    end = time.monotonic() + deadline
    while time.monotonic() < end:
        link.poll(0.05)
        for m in link.got[mark:]:
            if m.get_type() == "COMMAND_ACK" and m.command == command:
                return int(m.result)
    raise AssertionError(f"no COMMAND_ACK for {command} within {deadline:g} s")


def _long(link: RecordingSession, command: int, *params: float) -> int:
    """COMMAND_LONG with MAVSDK's NaN in every parameter not given."""
    p = [*params, *([NAN] * (7 - len(params)))]
    return _ack(link, command_long(command, *p, target=(1, 1)), command)


def _after(link: RecordingSession, mark: int, kind: str, count: int = 1) -> list[Any]:
    """The messages of ``kind`` received since ``mark``, once there are ``count``."""
    end = time.monotonic() + scale(REPLY_S)
    while time.monotonic() < end:
        got = [m for m in link.got[mark:] if m.get_type() == kind]
        if len(got) >= count:
            return got
        link.poll(0.05)
    raise AssertionError(f"fewer than {count} {kind} within {scale(REPLY_S):g} s")


def _armed(link: RecordingSession) -> bool:
    mark = len(link.got)
    assert _long(link, 512, 0) == ACCEPTED  # a HEARTBEAT now
    return bool(_after(link, mark, "HEARTBEAT")[-1].base_mode & ARMED)


def test_arm_and_disarm_with_nan_params_and_the_force_magic(link: RecordingSession) -> None:
    # Seen failing first: "param1 and param2 must be numbers" (DENIED) for MAVSDK's arm.
    assert _long(link, 400, 1) == ACCEPTED and _armed(link)
    assert _long(link, 400, 0) == ACCEPTED and not _armed(link)
    assert _long(link, 400, 1, 21196) == ACCEPTED and _armed(link)  # a forced arm arms
    # MAVSDK 4.1's arm_force() sends this, which is also its kill(): a forced disarm.
    assert _long(link, 400, 0, 21196) == ACCEPTED and not _armed(link)
    for bad in ((NAN,), (2,), (1, 5), (0.5,)):
        assert _long(link, 400, *bad) == DENIED, bad
    assert not _armed(link)


def test_autopilot_version_says_what_the_vehicle_does(link: RecordingSession) -> None:
    mark = len(link.got)
    assert _long(link, 512, 148) == ACCEPTED  # REQUEST_MESSAGE as MAVSDK sends it
    v = _after(link, mark, "AUTOPILOT_VERSION")[0]
    mark = len(link.got)
    assert _long(link, 520, 1) == ACCEPTED  # REQUEST_AUTOPILOT_CAPABILITIES
    assert _after(link, mark, "AUTOPILOT_VERSION")[0].capabilities == v.capabilities
    assert _long(link, 520, 3) == DENIED
    caps = int(v.capabilities)
    for claimed in ("MISSION_INT", "COMMAND_INT", "MAVLINK2", "PARAM_ENCODE_BYTEWISE"):
        assert caps & getattr(mavlink, f"MAV_PROTOCOL_CAPABILITY_{claimed}"), claimed
    for not_claimed in ("PARAM_ENCODE_C_CAST", "MISSION_FENCE", "MISSION_RALLY",
                        "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED", "FTP"):  # fmt: skip
        assert not caps & getattr(mavlink, f"MAV_PROTOCOL_CAPABILITY_{not_claimed}"), not_claimed
    major, minor, patch = (int(x) for x in importlib.metadata.version("auv-stack").split(".")[:3])
    sw = int(v.flight_sw_version)
    assert (sw >> 24, (sw >> 16) & 255, (sw >> 8) & 255) == (major, minor, patch)
    assert v.uid != 0


def test_every_buildable_message_can_be_requested(link: RecordingSession) -> None:
    for msg_id, kind in ((242, "HOME_POSITION"), (436, "CURRENT_MODE"), (0, "HEARTBEAT"),
                         (42, "MISSION_CURRENT"), (1, "SYS_STATUS"), (30, "ATTITUDE")):  # fmt: skip
        mark = len(link.got)
        assert _long(link, 512, msg_id) == ACCEPTED, kind
        assert _after(link, mark, kind), kind
    mark = len(link.got)
    assert _long(link, 512, 435) == ACCEPTED  # AVAILABLE_MODES, param2 NaN: all of them
    listed = _after(link, mark, "AVAILABLE_MODES", count=5)
    assert sorted(m.mode_index for m in listed) == [1, 2, 3, 4, 5]
    assert {m.number_modes for m in listed} == {5}
    mark = len(link.got)
    assert _long(link, 512, 435, 2) == ACCEPTED
    assert [m.mode_index for m in _after(link, mark, "AVAILABLE_MODES")] == [2]
    assert _long(link, 512, 435, 9) == DENIED  # no mode 9
    assert _long(link, 512, 2_000_000) == UNSUPPORTED  # no such message here
    assert _long(link, 31_999) == UNSUPPORTED  # no such command


def test_mode_commands_read_as_px4_and_the_standard_modes(link: RecordingSession) -> None:
    assert _long(link, 176, 1, 4, 3) == ACCEPTED  # MAVSDK's hold: AUTO.LOITER
    assert _long(link, 176, 129, 1) == ACCEPTED  # manual, SAFETY_ARMED in param1 ignored
    assert _long(link, 176, 1, 4, 99) == DENIED  # no such sub mode
    assert _long(link, 176, 1, 7) == DENIED  # no such main mode
    assert _long(link, 176, 0, 4, 3) == DENIED  # not a custom mode
    assert _long(link, 262, 2) == FAILED  # standard ORBIT: not this vehicle's (spec: FAILED)
    assert _long(link, 262, NAN) == DENIED
    assert _long(link, 262, 6, 0, 0, 0, 0, 0) == ACCEPTED  # standard MISSION
    assert _long(link, 176, 1, 1) == ACCEPTED


def test_guided_commands_not_now_or_invalid(link: RecordingSession) -> None:
    """Disarmed: RTL, goto, speed changes are "not now"; invalid parameters are DENIED."""
    lat, lon = round(43.2005 * DEG_E7), round(5.3 * DEG_E7)
    goto = command_int(192, 0, NAN, 1, NAN, 0.0, x=lat, y=lon, z=-5.0, target=(1, 1))
    assert _ack(link, goto, 192) == TEMPORARILY_REJECTED
    local = command_int(192, 1, NAN, 1, NAN, 0.0, x=lat, y=lon, z=-5.0, target=(1, 1))
    assert _ack(link, local, 192) == DENIED  # a local frame: no position of DO_REPOSITION
    assert _long(link, 192, NAN, 4) == DENIED  # a reposition flag that does not exist
    assert _long(link, 20) == TEMPORARILY_REJECTED  # NAV_RETURN_TO_LAUNCH: arm first
    assert _long(link, 178, 1, 1.0, -1, 0) == TEMPORARILY_REJECTED  # MAVSDK's speed change
    assert _long(link, 178, 1, -1, -1, 0) == ACCEPTED  # -1: no change
    assert _long(link, 178, 2, 1.0) == DENIED  # a climb speed
    assert _long(link, 178, 1, 0.0) == DENIED
    assert _long(link, 193, NAN) == DENIED and _long(link, 193, 2) == DENIED
    assert _long(link, 224, 9) == FAILED  # no item 9 (spec: FAILED)
    assert _long(link, 224, -1) == ACCEPTED  # the present item
    assert _long(link, 300) == DENIED  # MISSION_START with NaN items: it must say where


def test_armed_goto_speed_and_return_are_taken(link: RecordingSession) -> None:
    assert _long(link, 400, 1) == ACCEPTED
    try:
        lat, lon = round(43.2008 * DEG_E7), round(5.3 * DEG_E7)
        goto = command_int(192, 0, NAN, 1, NAN, 0.0, x=lat, y=lon, z=-6.0, target=(1, 1))
        assert _ack(link, goto, 192) == ACCEPTED
        assert _long(link, 178, 1, 1.2, -1, 0) == ACCEPTED
        assert _long(link, 178, 1, 9.0, -1, 0) == DENIED  # above the vehicle's limit
        assert _long(link, 178, 1, -2) == ACCEPTED  # back to the default
        far = command_int(192, 0, NAN, 1, NAN, NAN, x=round(44.5 * DEG_E7), y=lon, z=-6.0,
                          target=(1, 1))  # fmt: skip
        assert _ack(link, far, 192) == DENIED  # 144 km: beyond the vehicle's range
        deep = command_int(192, 0, NAN, 1, NAN, NAN, x=lat, y=lon, z=-500.0, target=(1, 1))
        assert _ack(link, deep, 192) == DENIED  # below its depth rating
        assert _long(link, 192, NAN, 1, NAN, NAN, NAN, NAN, NAN) == ACCEPTED  # orbit here
        assert _long(link, 193, 0) == ACCEPTED  # pause
        assert _long(link, 193, 1) == ACCEPTED  # continue the goto
        assert _long(link, 20) == ACCEPTED  # NAV_RETURN_TO_LAUNCH
    finally:
        assert _long(link, 400, 0) == ACCEPTED
        assert _long(link, 176, 1, 1) == ACCEPTED
