"""The modes a ground station sets and shows, flown over real sockets (issue 15, part 2).

One controller + lockstep simulator for the module, and the tests in order: the modes listed
and shown (HEARTBEAT in PX4's custom_mode layout, CURRENT_MODE, AVAILABLE_MODES); a mission
paused and continued the ways MAVSDK and DO_PAUSE_CONTINUE do it, which keeps its progress;
goto (DO_REPOSITION as MAVSDK sends it) ending on an orbit round the point; a speed change;
return to launch ending at the surface near home; surface; and a quick check through the real
``mavsdk`` package. Every wait is on simulated time (with a wall allowance for a stall).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from conftest import Processes, RecordingSession, scale
from pymavlink.dialects.v20 import common as mavlink

from auv_core.link.commands import command_int, command_long
from auv_core.link.endpoint import Endpoint, parse_address
from auv_core.link.mission_client import upload
from auv_core.mission.items import DEG_E7, MissionItem
from auv_core.mission.planner import Home

NAN = math.nan
HOME = Home(43.2, 5.3, 0.0)
ACCEPTED = 0
ARMED = 128
REPLY_S, FLIGHT_S = 10.0, 300.0
#: PX4's custom_mode layout (px4_custom_mode.h): main mode in bits 16-23, sub mode in 24-31.
CUSTOM = {
    "manual": 1 << 16,
    "hold": (4 << 16) | (3 << 24),  # AUTO.LOITER
    "mission": (4 << 16) | (4 << 24),
    "rtl": (4 << 16) | (5 << 24),
    "surface": (4 << 16) | (6 << 24),  # AUTO.LAND
}
#: AVAILABLE_MODES as the vehicle lists them: (index, MAV_STANDARD_MODE, custom_mode, name);
#: a standard mode's name is left out, as the spec asks.
AVAILABLE = {
    (1, 0, CUSTOM["manual"], "Manual"),
    (2, 0, CUSTOM["hold"], "Hold"),
    (3, 6, CUSTOM["mission"], ""),  # MISSION
    (4, 5, CUSTOM["rtl"], ""),  # SAFE_RECOVERY
    (5, 7, CUSTOM["surface"], ""),  # LAND
}


def _wp(seq: int, n: float, e: float, d: float) -> MissionItem:
    return MissionItem(seq=seq, frame=1, command=16, current=0, autocontinue=1, param1=0.0,
                       param2=3.0, param3=0.0, param4=0.0, x=round(n * 1e4), y=round(e * 1e4),
                       z=d)  # fmt: skip


def _speed(seq: int, v: float) -> MissionItem:
    return MissionItem(seq=seq, frame=2, command=178, current=0, autocontinue=1, param1=1.0,
                       param2=v, param3=-1.0, param4=0.0, x=0, y=0, z=0.0)  # fmt: skip


#: North along the vehicle's start heading at 5 m: items 1..4 are its waypoints.
LINE = [_speed(0, 1.5), _wp(1, 0, 0, 5), _wp(2, 30, 0, 5), _wp(3, 60, 0, 5), _wp(4, 90, 0, 5)]


def test_the_mode_table_round_trips_and_matches_px4s_numbers() -> None:
    """Each selectable mode back from its HEARTBEAT custom_mode, its DO_SET_MODE params and
    its standard mode; goto shows as hold (PX4's reposition is AUTO.LOITER)."""
    from controller_service import modes
    from controller_service.modes import Mode

    for s in modes.SELECTABLE:
        assert modes.mode_of_custom(s.custom_mode) == s.mode
        assert modes.mode_of_px4(s.main, s.sub if s.sub else math.nan) == s.mode
        assert s.custom_mode == CUSTOM[s.name]
        if s.standard:
            assert modes.mode_of_standard(s.standard) == s.mode
    assert modes.spec(Mode.GOTO).custom_mode == CUSTOM["hold"]
    assert modes.mode_of_custom(CUSTOM["hold"]) == Mode.HOLD
    assert modes.mode_of_px4(4, math.nan) is None and modes.mode_of_px4(0, 0) is None
    assert modes.mode_of_standard(0) is None and modes.mode_of_standard(2) is None  # ORBIT
    assert modes.NAMES["stop"] == Mode.MANUAL and "goto" not in modes.NAMES


class Station(RecordingSession):
    """A ground station that waits on simulated time (the LOCAL_POSITION_NED it receives)."""

    def sim_s(self) -> float:
        pos = self.latest.get("LOCAL_POSITION_NED")
        return -math.inf if pos is None else pos.time_boot_ms / 1000.0

    def until(self, found: Callable[[], Any], what: str, sim_s: float = 30.0,
              timeout: float = FLIGHT_S) -> Any:  # fmt: skip
        """``found()`` once not None; fail after ``sim_s`` of simulated time or ``scale(timeout)``
        of wall time."""
        self.poll(0.0)
        t0, deadline = self.sim_s(), time.monotonic() + scale(timeout)
        while True:
            got = found()
            if got is not None:
                return got
            if self.sim_s() - t0 > sim_s or time.monotonic() > deadline:
                raise AssertionError(f"no {what} within {sim_s:g} s of simulated time "
                                     f"(texts: {self.texts[-8:]})")  # fmt: skip
            self.poll(0.05)

    def first(self, kind: str, mark: int, pred: Callable[[Any], bool] = lambda m: True,
              sim_s: float = 30.0) -> Any:  # fmt: skip
        return self.until(lambda: next((m for m in self.got[mark:]
                                        if m.get_type() == kind and pred(m)), None),
                          kind, sim_s)  # fmt: skip

    def text(self, needle: str, mark_texts: int, sim_s: float = 30.0) -> str:
        return str(self.until(lambda: next((t for t in self.texts[mark_texts:] if needle in t),
                                           None), f"STATUSTEXT {needle!r}", sim_s))  # fmt: skip

    def cmd(self, msg: Any) -> int:
        mark = len(self.got)
        self.ep.send(msg)
        ack = self.first("COMMAND_ACK", mark, lambda m: m.command == msg.command, sim_s=math.inf)
        return int(ack.result)

    def long(self, command: int, *params: float) -> int:
        """COMMAND_LONG with MAVSDK's NaN in every parameter not given."""
        p = [*params, *([NAN] * (7 - len(params)))]
        return self.cmd(command_long(command, *p, target=(1, 1)))

    def mode(self, mode: str) -> tuple[Any, Any]:
        """HEARTBEAT and CURRENT_MODE, requested now, showing ``mode`` (the streams run on
        wall time: in lockstep, many simulated seconds pass between two)."""
        mark = len(self.got)
        assert self.long(512, 0) == ACCEPTED and self.long(512, 436) == ACCEPTED
        hb = self.first("HEARTBEAT", mark, lambda m: m.custom_mode == CUSTOM[mode], math.inf)
        cur = self.first("CURRENT_MODE", mark, lambda m: m.custom_mode == CUSTOM[mode], math.inf)
        return hb, cur

    def now(self, msg_id: int, kind: str, pred: Callable[[Any], bool]) -> Any:
        """The message ``msg_id`` requested now (REQUEST_MESSAGE), with ``pred``."""
        mark = len(self.got)
        assert self.long(512, msg_id) == ACCEPTED
        return self.first(kind, mark, pred, math.inf)

    def position(self) -> Any:
        mark = len(self.got)
        return self.first("LOCAL_POSITION_NED", mark)

    def positions(self, seconds: float) -> np.ndarray:
        """(n, 3) positions over the next ``seconds`` of simulated time."""
        mark = len(self.got)
        t0 = self.position().time_boot_ms / 1000.0
        self.until(lambda: True if self.sim_s() - t0 >= seconds else None, "time", seconds + 5)
        return np.array([(m.x, m.y, m.z) for m in self.got[mark:]
                         if m.get_type() == "LOCAL_POSITION_NED"])  # fmt: skip


@pytest.fixture(scope="module")
def gcs(module_processes: Processes) -> Iterator[Station]:
    ctl = module_processes.controller("--mission-store", "none", "--home", "43.2,5.3,0")
    module_processes.simulator("--lockstep", "--initial-state", "0,0,5,0,0,0",
                               "--duration", "3000", port=ctl.vehicle_port)  # fmt: skip
    ep = Endpoint.connect(parse_address(ctl.address), sysid=255, compid=190)
    try:
        upload(ep, LINE, timeout_s=scale(30.0))
    finally:
        ep.close()
    with Station(ctl.address) as station:
        station.address = ctl.address  # type: ignore[attr-defined]
        station.wait_for({"LOCAL_POSITION_NED"}, scale(60.0))
        # Positions at 20 Hz of wall time, so that waits on simulated time see it go by.
        assert station.long(511, 32, 50_000) == ACCEPTED
        yield station


def test_modes_are_listed_set_and_shown(gcs: Station) -> None:
    mark = len(gcs.got)
    assert gcs.long(512, 435) == ACCEPTED
    listed = gcs.until(
        lambda: (lambda got: got if len(got) >= 5 else None)(
            [m for m in gcs.got[mark:] if m.get_type() == "AVAILABLE_MODES"]
        ),
        "AVAILABLE_MODES",
    )
    got = {(m.mode_index, m.standard_mode, m.custom_mode, m.mode_name) for m in listed}
    assert got == AVAILABLE
    assert {m.number_modes for m in listed} == {5}
    assert gcs.long(176, 1, 4, 3) == ACCEPTED  # MAVSDK's hold: AUTO.LOITER
    hb, cur = gcs.mode("hold")
    assert hb.custom_mode == (4 << 16) | (3 << 24) and hb.base_mode & 1  # CUSTOM_MODE_ENABLED
    assert (hb.type, hb.autopilot) == (12, 0)  # SUBMARINE, GENERIC: honest
    assert (cur.standard_mode, cur.intended_custom_mode) == (0, hb.custom_mode)
    assert gcs.long(262, 6) == ACCEPTED  # standard MISSION
    hb, cur = gcs.mode("mission")
    assert cur.standard_mode == 6 and hb.custom_mode == (4 << 16) | (4 << 24)
    # QGroundControl sets a generic autopilot's mode with the SET_MODE message: hold, then back.
    mark = len(gcs.got)
    gcs.ep.send(mavlink.MAVLink_set_mode_message(1, 1, CUSTOM["hold"]))
    ack = gcs.first("COMMAND_ACK", mark, lambda m: m.command == 176, sim_s=math.inf)
    assert ack.result == ACCEPTED
    assert gcs.mode("hold")[0].custom_mode == CUSTOM["hold"]
    assert gcs.long(176, 1, 1) == ACCEPTED  # PX4's MANUAL
    hb, cur = gcs.mode("manual")
    assert hb.base_mode & 64 and not hb.base_mode & ARMED  # MANUAL_INPUT_ENABLED, disarmed


def test_pause_and_continue_keep_the_missions_progress(gcs: Station) -> None:
    assert gcs.long(400, 1) == ACCEPTED
    mark, texts = len(gcs.got), len(gcs.texts)
    assert gcs.long(176, 129, 4, 4) == ACCEPTED  # MAVSDK's start_mission (armed: flag 128)
    gcs.first("MISSION_ITEM_REACHED", mark, lambda m: m.seq == 2, sim_s=60.0)
    assert gcs.long(176, 129, 4, 3) == ACCEPTED  # MAVSDK's pause_mission: hold
    gcs.text("mission paused at item 3", texts)
    gcs.mode("hold")
    paused = gcs.now(42, "MISSION_CURRENT", lambda m: m.mission_state == 4)
    assert paused.seq == 3  # progress kept: heading for item 3
    gcs.positions(10.0)  # holding a while
    mark, texts = len(gcs.got), len(gcs.texts)
    assert gcs.long(176, 129, 4, 4) == ACCEPTED  # MAVSDK's start_mission again: it resumes
    gcs.text("mission resumed at item 3", texts)
    cur = gcs.now(42, "MISSION_CURRENT", lambda m: m.mission_state == 3)
    assert cur.seq == 3  # not item 0 again
    reached = gcs.first("MISSION_ITEM_REACHED", mark, sim_s=90.0)
    assert reached.seq == 3  # the next item reached is the one it was heading for
    assert gcs.long(193, 0) == ACCEPTED  # DO_PAUSE_CONTINUE: pause
    gcs.mode("hold")
    mark, texts = len(gcs.got), len(gcs.texts)
    assert gcs.long(193, 1) == ACCEPTED  # and continue
    gcs.mode("mission")
    assert gcs.first("MISSION_ITEM_REACHED", mark, sim_s=90.0).seq == 4
    gcs.text("mission complete: holding", texts, sim_s=60.0)
    assert not [m for m in gcs.got[mark:] if m.get_type() == "MISSION_ITEM_REACHED"
                and m.seq < 3]  # fmt: skip


def test_goto_ends_orbiting_the_point_and_its_speed_changes(gcs: Station) -> None:
    here = gcs.position()
    north, east = here.x + 10.0, here.y + 60.0
    lat, lon = HOME.global_of(north, east)
    texts = len(gcs.texts)
    goto = command_int(
        192,
        0,
        NAN,
        1,
        NAN,
        0.0,
        x=round(lat * DEG_E7),
        y=round(lon * DEG_E7),
        z=-8.0,
        target=(1, 1),
    )  # MAVSDK's goto_location: AMSL -8 m, depth 8 m
    assert gcs.cmd(goto) == ACCEPTED
    hb, _ = gcs.mode("hold")  # shown as hold (AUTO.LOITER), as PX4 shows a reposition
    assert hb.custom_mode == CUSTOM["hold"]
    gcs.text("goto: arrived, orbiting the point", texts, sim_s=200.0)
    track = gcs.positions(45.0)  # a quarter of a lap and more
    r = np.hypot(track[:, 0] - north, track[:, 1] - east)
    assert abs(float(np.median(r)) - 30.0) < 5.0, r  # round the point, at the hold radius
    assert float(np.ptp(np.arctan2(track[:, 1] - east, track[:, 0] - north))) > 1.0  # going round
    assert abs(float(np.median(track[:, 2])) - 8.0) < 1.0
    assert gcs.long(178, 1, 1.4, -1, 0) == ACCEPTED  # MAVSDK's set_current_speed
    gcs.positions(20.0)  # the law settles on the new pace
    mark = len(gcs.got)
    gcs.positions(15.0)
    v = [math.hypot(m.vx, m.vy) for m in gcs.got[mark:] if m.get_type() == "LOCAL_POSITION_NED"]
    assert abs(float(np.median(v)) - 1.4) < 0.2, np.median(v)


def test_return_to_launch_comes_back_at_depth_and_surfaces_near_home(gcs: Station) -> None:
    start = gcs.position()
    texts = len(gcs.texts)
    assert gcs.long(20) == ACCEPTED  # NAV_RETURN_TO_LAUNCH, MAVSDK-style NaN params
    _, cur = gcs.mode("rtl")
    assert cur.standard_mode == 5  # SAFE_RECOVERY
    assert gcs.long(178, 1, 1.5, -1, 0) == ACCEPTED  # faster home
    dist = math.hypot(start.x, start.y)
    mark = len(gcs.got)
    gcs.text("rtl: at the surface", texts, sim_s=dist / 1.0 + 120.0)
    end = gcs.position()
    track = np.array([(m.x, m.y, m.z) for m in gcs.got[mark:]
                      if m.get_type() == "LOCAL_POSITION_NED"])  # fmt: skip
    # At depth while far from home; at the surface at the end, near home (the climb starts
    # there: 8 m at 15 deg is 30 m on).
    far = np.hypot(track[:, 0], track[:, 1]) > 40.0
    assert np.all(np.abs(track[far, 2] - start.z) < 1.5)
    assert end.z < 1.0 and math.hypot(end.x, end.y) < 45.0, (end.x, end.y, end.z)
    assert gcs.position().time_boot_ms > end.time_boot_ms  # still stepping: safe output


def test_surface_climbs_along_its_heading(gcs: Station) -> None:
    texts = len(gcs.texts)
    assert gcs.long(192, NAN, 1, NAN, NAN, NAN, NAN, -6.0) == ACCEPTED  # here, at 6 m
    gcs.text("goto: arrived", texts, sim_s=120.0)
    gcs.positions(20.0)
    low = gcs.position()
    assert low.z > 4.0
    texts = len(gcs.texts)
    assert gcs.long(262, 7) == ACCEPTED  # standard LAND: surface
    hb, cur = gcs.mode("surface")
    assert hb.custom_mode == (4 << 16) | (6 << 24) and cur.standard_mode == 7
    gcs.text("surface: at the surface", texts, sim_s=120.0)
    assert gcs.position().z < 1.0
    assert gcs.long(400, 0) == ACCEPTED and gcs.long(176, 1, 1) == ACCEPTED


def test_mavsdk_drives_the_modes_with_its_own_api(gcs: Station) -> None:
    """A quick check with the real mavsdk package (tests/test_mavsdk.py is the full one)."""
    mavsdk = pytest.importorskip("mavsdk.asyncio")
    from mavsdk.asyncio.plugins.action.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry.telemetry import FlightMode, TelemetryAsync

    address = gcs.address  # type: ignore[attr-defined]

    async def mode_becomes(tel: Any, want: Any) -> None:
        async for mode in tel.subscribe_flight_mode():
            if mode == want:
                return

    async def fly() -> list[str]:
        done = []
        cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
        async with mavsdk.Mavsdk(cfg) as sdk:
            await sdk.add_any_connection(f"udpout://{address}")
            system = await sdk.first_autopilot(timeout_s=scale(20.0))
            act, tel = ActionAsync(system), TelemetryAsync(system)
            wait = scale(20.0)
            await asyncio.wait_for(act.arm(), wait)
            done.append("arm")
            await asyncio.wait_for(act.hold(), wait)
            await asyncio.wait_for(mode_becomes(tel, FlightMode.HOLD), wait)
            done.append("hold")
            here = gcs.position()
            lat, lon = HOME.global_of(here.x + 60.0, here.y)
            await asyncio.wait_for(act.goto_location(lat, lon, -4.0, 0.0), wait)
            done.append("goto_location")
            await asyncio.wait_for(act.set_current_speed(1.2), wait)
            done.append("set_current_speed")
            await asyncio.wait_for(act.return_to_launch(), wait)
            await asyncio.wait_for(mode_becomes(tel, FlightMode.RETURN_TO_LAUNCH), wait)
            done.append("return_to_launch")
            await asyncio.wait_for(act.disarm(), wait)
            await asyncio.wait_for(act.arm_force(), wait)  # MAVSDK 4.1 sends a forced disarm
            done.append("arm_force")
            await asyncio.wait_for(act.disarm(), wait)
        return done

    assert asyncio.run(fly()) == ["arm", "hold", "goto_location", "set_current_speed",
                                  "return_to_launch", "arm_force"]  # fmt: skip
    gcs.long(176, 1, 1)
