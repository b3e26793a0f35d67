"""Issue 15: MAVSDK flies the vehicle through its own high-level API, as a MAVSDK user would.

The real ``mavsdk`` package (PyPI 4.1, the native binding: no mavsdk_server, no gRPC) talks to a
real ``auv-controller`` over UDP on the loopback, with a real ``auv-sim`` behind it: once in
lockstep (the whole flight) and once in real time (a shorter flight; the whole one is under
``-m slow``). Only MAVSDK's plugins are used, as a user's script would use them: ``telemetry``,
``mission`` (typed MissionItems: metres, degrees, m/s; never ``mission_raw``), ``action`` and
``param``; never ``mavlink_direct``.

What MAVSDK 4.1 puts on the wire for these calls (seen through a logging relay): arm and disarm
are COMMAND_LONG 400 with params 2-7 NaN; ``hold``, ``pause_mission``, ``start_mission`` and
``return_to_launch`` set PX4 modes with DO_SET_MODE (param2 main mode 4 AUTO, param3 sub mode 3
LOITER, 4 MISSION, 5 RTL), which is why the controller reports its modes in PX4's custom-mode
layout (MAVSDK drives every non-ArduPilot autopilot so); ``set_current_speed`` is
COMMAND_LONG 178; ``goto_location`` is COMMAND_INT 192 DO_REPOSITION (altitude AMSL). A
mission item becomes a NAV_WAYPOINT in frame 3 (MAV_FRAME_GLOBAL_RELATIVE_ALT: lat/lon degE7,
altitude relative to home, so a depth is a negative ``relative_altitude_m``; param1 the hold,
0 when it flies through and 0.5 s otherwise, param2 its acceptance radius, param4 its yaw, NaN
when free), followed by a DO_CHANGE_SPEED (frame 2, MAV_FRAME_MISSION) when the item sets
``speed_m_s`` and a NAV_DELAY (frame 2) when it sets ``loiter_time_s``; MAVSDK warns when an
item both flies through and loiters, and needs nothing else of the other fields (NaN, NONE and
its defaults come back from a download as they went). A refused PARAM_SET is retried six
times and then reported as TIMEOUT, unless the vehicle answers PARAM_ERROR, which MAVSDK
reports as the error it names (VALUE_OUT_OF_RANGE, DOES_NOT_EXIST).

The lockstep simulator runs as fast as the two processes exchange messages once the vehicle
follows something, so every wait here is on MAVSDK's own streams (mission progress, position,
flight mode) or on simulated time (the ``timestamp_us`` MAVSDK gives an attitude is the
vehicle's ``time_boot_ms``, simulated time), each under a wall-clock deadline that only stops a
stalled run (``scale()``). MAVSDK's log goes to the test's failure messages, not to stdout.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import sys
from collections import deque
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import pytest
from conftest import PairSpec, Proc, Processes, StartPairs, scale

from auv_core.mission.planner import Home

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is not installed (pip install -e '.[test]')")

from mavsdk import logging as mavsdk_logging  # noqa: E402
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, System  # noqa: E402
from mavsdk.asyncio.plugins.action.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission.mission import MissionAsync  # noqa: E402
from mavsdk.asyncio.plugins.param.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.action import ActionError  # noqa: E402
from mavsdk.plugins.mission import MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.param import ParamError, ParamResult  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode  # noqa: E402

T = TypeVar("T")
README = Path(__file__).parents[1] / "README.md"

#: Where the vehicle starts: at rest, 2 m deep, heading north, at the home origin.
START_DEPTH_M = 2.0
INITIAL_ETA = f"0,0,{START_DEPTH_M:g},0,0,0"
#: A float and an INT32 parameter, their shipped defaults, and values out of their ranges
#: (docs/parameters.md: GDN_PSCALE (0, 10], GDN_AWRATE [0, 1]).
FLOAT_PARAM, FLOAT_DEFAULT, FLOAT_OTHER, FLOAT_TOO_BIG = "GDN_PSCALE", 0.3, 0.35, 50.0
INT_PARAM, INT_DEFAULT, INT_OTHER, INT_TOO_BIG = "GDN_AWRATE", 1, 0, 7


@dataclass(frozen=True)
class Waypoint:
    """A mission item in the local frame (north, east, depth in metres), as a test writes it."""

    north_m: float
    east_m: float
    depth_m: float
    speed_m_s: float | None = None
    loiter_time_s: float | None = None
    acceptance_radius_m: float = 3.0

    def item(self, home: Home) -> MissionItem:
        lat, lon = home.global_of(self.north_m, self.east_m)
        return MissionItem(latitude_deg=lat, longitude_deg=lon,
                           relative_altitude_m=-self.depth_m, speed_m_s=self.speed_m_s,
                           # MAVSDK warns that flying through and loitering conflict.
                           is_fly_through=self.loiter_time_s is None,
                           loiter_time_s=self.loiter_time_s,
                           acceptance_radius_m=self.acceptance_radius_m)  # fmt: skip


#: Short legs, two speeds, a loiter, a change of depth, and a last leg heading south-west: the
#: heading goes past 180 deg turning to starboard, where an unwrapped yaw leaves MAVSDK's range.
MISSION = (
    Waypoint(0.0, 0.0, START_DEPTH_M, speed_m_s=1.0),
    Waypoint(20.0, 0.0, START_DEPTH_M, speed_m_s=1.2, loiter_time_s=5.0),
    Waypoint(20.0, 20.0, 3.0),
    Waypoint(-5.0, 0.0, START_DEPTH_M),
)
#: Where the lockstep flight sends the vehicle with goto_location (north, east, depth), 100 m
#: from where the mission ends: the vehicle goes there and orbits it (DO_REPOSITION, as PX4's
#: reposition does), at the hold radius (30 m), so coming within ORBITING_M of it shows the
#: goto, and coming back within RETURNED_M of home afterwards the return to launch.
GOTO = (-5.0, 100.0, START_DEPTH_M)
ORBITING_M = 40.0
RETURNED_M = 10.0
#: GLOBAL_POSITION_INT per second of wall time while flying: in lockstep the vehicle covers
#: tens of metres in a wall second, and the waits on its position must not miss it.
POSITION_HZ = 50.0
#: The pause: once MAVSDK's progress reaches this item (in lockstep the one after the loiter,
#: with 52 m of legs left, about 47 s), for this much simulated time: in lockstep longer than
#: the rest of the mission would take, so a pause that did not hold would show.
PAUSE_AT = {"lockstep": 2, "realtime": 1}
PAUSE_S = {"lockstep": 60.0, "realtime": 3.0}


# -- a MAVSDK ground station ------------------------------------------------------------------
@dataclass
class Station:
    """One MAVSDK instance, its plugins on the vehicle, and the event loop they run in."""

    timing: str  # "lockstep" or "realtime"
    loop: asyncio.AbstractEventLoop
    sdk: Mavsdk
    system: System
    telemetry: TelemetryAsync
    mission: MissionAsync
    action: ActionAsync
    param: ParamAsync
    log: deque[str]
    procs: tuple[Proc, ...]
    ground: str  # the controller's ground port, HOST:PORT
    home_seen: Home | None = None

    def run(self, work: Awaitable[T], timeout: float = 60.0, what: str = "") -> T:
        """The result of ``work``, or AssertionError (with MAVSDK's latest log and the
        processes' state) when it has not finished within ``scale(timeout)`` of wall time."""

        async def bounded() -> T:
            return await asyncio.wait_for(work, scale(timeout))

        try:
            return self.loop.run_until_complete(bounded())
        except TimeoutError:
            for proc in self.procs:
                proc.check_alive()
            raise AssertionError(f"{what or work!r}: not done within {scale(timeout):g} s; "
                                 f"MAVSDK said:\n{self.said()}") from None  # fmt: skip

    def said(self) -> str:
        return "\n".join(self.log)

    def first(
        self, stream: AsyncIterator[T], pred: Callable[[T], bool], what: str, timeout: float = 60.0
    ) -> T:
        """The first update of a MAVSDK subscription that satisfies ``pred``."""

        async def scan() -> T:
            async with contextlib.aclosing(stream) as updates:  # type: ignore[type-var]
                async for update in updates:
                    if pred(update):
                        return update
            raise AssertionError(f"{what}: the stream ended")

        return self.run(scan(), timeout, what)

    def home(self) -> Home:
        """Home as MAVSDK reports it (HOME_POSITION comes every 5 s: the first one is kept)."""
        if self.home_seen is None:
            h = self.first(self.telemetry.subscribe_home(),
                           lambda h: math.isfinite(h.latitude_deg), "home position")  # fmt: skip
            self.home_seen = Home(h.latitude_deg, h.longitude_deg, h.absolute_altitude_m)
        return self.home_seen

    def battery(self) -> Any:
        """The first battery reading with the charge drawn (BATTERY_STATUS). Until the
        simulator's battery has reported, SYS_STATUS says "voltage unknown" (UINT16_MAX), which
        MAVSDK 4.1 shows as 65.535 V."""
        return self.first(self.telemetry.subscribe_battery(),
                          lambda b: math.isfinite(b.capacity_consumed_ah), "battery")  # fmt: skip

    def mode(self, mode: FlightMode) -> None:
        self.first(self.telemetry.subscribe_flight_mode(), lambda m: m == mode, f"mode {mode.name}")

    def armed(self, armed: bool) -> None:
        self.first(self.telemetry.subscribe_armed(), lambda a: a == armed, f"armed {armed}")

    def sim_time_s(self, after_s: float = -math.inf) -> float:
        """Simulated time, s, of the first attitude MAVSDK reports stamped after ``after_s``."""
        a = self.first(self.telemetry.subscribe_attitude_euler(),
                       lambda a: a.timestamp_us / 1e6 > after_s,
                       f"simulated time past {after_s:g} s", timeout=120.0)  # fmt: skip
        return float(a.timestamp_us / 1e6)

    def wait_sim(self, span_s: float) -> None:
        self.sim_time_s(self.sim_time_s() + span_s)

    def horizontal_m(self, home: Home, north: float, east: float) -> Callable[[Any], float]:
        """Horizontal distance of a MAVSDK position from a point north and east of home."""

        def dist(p: Any) -> float:
            n, e = home.ned_of(p.latitude_deg, p.longitude_deg)
            return math.hypot(n - north, e - east)

        return dist

    def close(self) -> None:
        for plugin in (self.telemetry, self.mission, self.action, self.param):
            plugin.destroy()
        self.sdk.destroy()
        self.loop.close()


def connect(timing: str, ground: str, procs: tuple[Proc, ...]) -> Station:
    """A MAVSDK ground station on the controller's ground port, once it has found the
    autopilot. MAVSDK's log is kept (the last lines) instead of printed."""
    log: deque[str] = deque(maxlen=200)

    def keep(level: Any, message: str, file: str | None, line: int) -> bool:
        log.append(f"[{level.name}] {message}")
        return True  # not printed

    mavsdk_logging.log_subscribe(keep)
    loop = asyncio.new_event_loop()

    async def start() -> tuple[Mavsdk, System | None]:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        await sdk.add_any_connection(f"udpout://{ground}")
        return sdk, await sdk.first_autopilot(timeout_s=scale(60.0))

    sdk, system = loop.run_until_complete(start())
    assert system is not None, f"MAVSDK found no autopilot at {ground}:\n" + "\n".join(log)
    return Station(timing, loop, sdk, system, TelemetryAsync(system), MissionAsync(system),
                   ActionAsync(system), ParamAsync(system), log, procs, ground)  # fmt: skip


@pytest.fixture(scope="module", params=["lockstep", "realtime"])
def station(
    request: pytest.FixtureRequest,
    lockstep_pairs: StartPairs,
    module_processes: Processes,
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[Station]:
    """A controller and a simulator (in lockstep, or in real time) and MAVSDK on its ground
    port: one of each per timing for the whole module, stopped before the next starts."""
    timing = request.param
    sim_args = ("--initial-state", INITIAL_ETA, "--duration", "3600")
    if timing == "lockstep":
        (pair,) = lockstep_pairs([PairSpec(tmp_path_factory.mktemp("lockstep"), sim_args)])
        procs: tuple[Proc, ...] = (pair.ctl, *(() if pair.sim is None else (pair.sim,)))
        ground, stop = pair.ctl.address, pair.stop
    else:
        ctl = module_processes.controller("--mission-store", "none", "--realtime",
                                          log="realtime/controller.log")  # fmt: skip
        sim = module_processes.simulator("--realtime", *sim_args, port=ctl.vehicle_port,
                                         log="realtime/sim.log")  # fmt: skip
        procs, ground = (ctl, sim), ctl.address

        def stop() -> None:
            sim.stop()
            ctl.stop()

    st = connect(timing, ground, procs)
    try:
        yield st
    finally:
        st.close()
        stop()


def mission_plan(home: Home) -> MissionPlan:
    return MissionPlan([w.item(home) for w in MISSION])


def assert_same_items(got: list[MissionItem], sent: list[MissionItem]) -> None:
    """Every field of every item as sent: NaN for NaN, lat/lon to the wire's 1e-7 deg."""
    assert len(got) == len(sent), (len(got), len(sent))
    for k, (g, s) in enumerate(zip(got, sent, strict=True)):
        for name, want in vars(s).items():
            have = getattr(g, name)
            if isinstance(want, float):
                tol = 1.01e-7 if name in ("latitude_deg", "longitude_deg") else 1e-6
                same = (math.isnan(want) and math.isnan(have)) or abs(have - want) <= tol
            else:
                same = have == want
            assert same, f"item {k} {name}: sent {want!r}, downloaded {have!r}"


# -- the tests, in the order a user goes: look, configure, plan, fly --------------------------
def test_telemetry_at_rest(station: Station) -> None:
    """Connected: where it is (home, 2 m deep), attitude in range, the boot mode (MANUAL,
    disarmed), a battery with charge, and health that says positions and home are known."""
    tel, home = station.telemetry, station.home()
    pos = station.first(tel.subscribe_position(), lambda p: math.isfinite(p.latitude_deg),
                        "position")  # fmt: skip
    assert station.horizontal_m(home, 0.0, 0.0)(pos) < 0.5, vars(pos)
    assert pos.relative_altitude_m == pytest.approx(-START_DEPTH_M, abs=0.5), vars(pos)
    att = station.first(tel.subscribe_attitude_euler(), lambda a: math.isfinite(a.yaw_deg),
                        "attitude")  # fmt: skip
    assert all(-180.0 <= v <= 180.0 for v in (att.roll_deg, att.pitch_deg, att.yaw_deg)), vars(att)
    assert abs(att.yaw_deg) < 5.0, vars(att)  # heading north, as it starts
    assert station.run(tel.flight_mode()) == FlightMode.MANUAL, station.said()
    assert station.run(tel.armed()) is False
    battery = station.battery()
    assert 0.0 < battery.voltage_v < 65.0 and 0.0 < battery.remaining_percent <= 100.0, (
        vars(battery))  # fmt: skip
    health = station.first(tel.subscribe_health(),
                           lambda h: h.is_global_position_ok and h.is_home_position_ok,
                           "health: global position and home")  # fmt: skip
    assert health.is_local_position_ok, vars(health)


def test_parameters_float_and_int(station: Station) -> None:
    """``param``: a float and an INT32 parameter read, set and read back (INT32 as the ints
    they are), and refusals reported as errors at once: out of range, unknown id."""
    param = station.param
    assert station.run(param.get_param_float(FLOAT_PARAM)) == pytest.approx(FLOAT_DEFAULT)
    assert station.run(param.get_param_int(INT_PARAM)) == INT_DEFAULT, station.said()
    try:
        station.run(param.set_param_float(FLOAT_PARAM, FLOAT_OTHER))
        assert station.run(param.get_param_float(FLOAT_PARAM)) == pytest.approx(FLOAT_OTHER)
        station.run(param.set_param_int(INT_PARAM, INT_OTHER))
        assert station.run(param.get_param_int(INT_PARAM)) == INT_OTHER
    finally:
        station.run(param.set_param_float(FLOAT_PARAM, FLOAT_DEFAULT))
        station.run(param.set_param_int(INT_PARAM, INT_DEFAULT))
    refusals: list[tuple[Callable[[], Awaitable[Any]], ParamResult]] = [
        (lambda: param.set_param_float(FLOAT_PARAM, FLOAT_TOO_BIG), ParamResult.VALUE_OUT_OF_RANGE),
        (lambda: param.set_param_int(INT_PARAM, INT_TOO_BIG), ParamResult.VALUE_OUT_OF_RANGE),
        (lambda: param.get_param_float("NO_SUCH_PARAM"), ParamResult.DOES_NOT_EXIST),
    ]
    for refused, why in refusals:
        with pytest.raises(ParamError) as err:
            station.run(refused())
        assert err.value.result == why, f"{err.value}; MAVSDK said:\n{station.said()}"
    # Nothing refused was applied.
    assert station.run(param.get_param_float(FLOAT_PARAM)) == pytest.approx(FLOAT_DEFAULT)
    assert station.run(param.get_param_int(INT_PARAM)) == INT_DEFAULT


def test_mission_uploads_and_downloads_unchanged(station: Station) -> None:
    """``mission``: a plan with speeds, a loiter, acceptance radii and a depth change goes up and
    comes back field for field; the vehicle is armable with it and not without one."""
    tel, plan = station.telemetry, mission_plan(station.home())
    station.run(station.mission.clear_mission())
    station.first(tel.subscribe_health(), lambda h: not h.is_armable, "not armable, no mission")
    station.run(station.mission.upload_mission(plan), what="upload_mission")
    got = station.run(station.mission.download_mission(), what="download_mission")
    assert_same_items(got.mission_items, plan.mission_items)
    station.first(tel.subscribe_health(), lambda h: h.is_armable, "armable with a mission")


def test_flies_the_mission(station: Station) -> None:
    """``action`` and ``mission``: arm, start, pause (hold) and continue, the mission followed
    through ``mission_progress`` to its end with the attitude in range all the way, a speed
    change, hold, goto, return to launch, disarm. In real time the flight stops after the
    pause and continue (the whole one is the slow test below)."""
    _fly(station, whole=station.timing == "lockstep")


@pytest.mark.slow
def test_flies_the_whole_mission_in_real_time(station: Station) -> None:
    """The lockstep flight of :func:`test_flies_the_mission`, in real time (about 4 min)."""
    if station.timing != "realtime":
        pytest.skip("the lockstep flight is whole already")
    _fly(station, whole=True)


def _fly(station: Station, *, whole: bool) -> None:
    tel, mission, action = station.telemetry, station.mission, station.action
    home = station.home()
    station.run(mission.upload_mission(mission_plan(home)), what="upload_mission")
    total = len(MISSION)
    battery0 = station.battery()

    station.run(tel.set_rate_position(POSITION_HZ), what="set_rate_position")
    # The attitude too, so that a lockstep flight, many times faster than real time, is seen
    # often enough on the wall clock to show every leg's heading.
    station.run(tel.set_rate_attitude_euler(POSITION_HZ), what="set_rate_attitude_euler")
    station.run(tel.set_rate_attitude_quaternion(POSITION_HZ), what="set_rate_attitude_quaternion")
    station.run(action.arm(), what="arm")
    station.armed(True)
    station.run(mission.start_mission(), what="start_mission")
    station.mode(FlightMode.MISSION)
    pause_at = PAUSE_AT[station.timing]
    station.first(mission.subscribe_mission_progress(), lambda p: p.current >= pause_at,
                  f"item {pause_at} current")  # fmt: skip

    # Paused for longer than the rest of the mission takes: it does not end meanwhile.
    station.run(mission.pause_mission(), what="pause_mission")
    station.mode(FlightMode.HOLD)
    station.wait_sim(PAUSE_S[station.timing])
    progress = station.run(mission.mission_progress())
    assert progress.current < total and not station.run(mission.is_mission_finished()), (
        vars(progress))  # fmt: skip
    assert station.run(tel.flight_mode()) == FlightMode.HOLD
    station.run(mission.start_mission(), what="continue (start_mission)")
    station.mode(FlightMode.MISSION)

    if whole:
        station.run(action.set_current_speed(1.0), what="set_current_speed")
        yaws = _follow_to_the_end(station, total)
        assert min(yaws) < -90.0, min(yaws)  # the south-west leg was flown, its yaw wrapped
        assert station.run(mission.is_mission_finished())

    station.run(action.hold(), what="hold")
    station.mode(FlightMode.HOLD)
    if whole:
        target = GOTO
        lat, lon = home.global_of(target[0], target[1])
        station.run(action.goto_location(lat, lon, home.alt_m - target[2], math.nan),
                    what="goto_location")  # fmt: skip
        to_target = station.horizontal_m(home, target[0], target[1])
        station.first(tel.subscribe_position(), lambda p: to_target(p) < ORBITING_M,
                      f"within {ORBITING_M:g} m of the goto point", timeout=120.0)  # fmt: skip
    station.run(action.return_to_launch(), what="return_to_launch")
    station.mode(FlightMode.RETURN_TO_LAUNCH)
    if whole:
        to_home = station.horizontal_m(home, 0.0, 0.0)
        station.first(tel.subscribe_position(), lambda p: to_home(p) < RETURNED_M,
                      f"back within {RETURNED_M:g} m of home", timeout=120.0)  # fmt: skip

    station.run(action.disarm(), what="disarm")
    station.armed(False)
    battery1 = station.run(tel.battery())
    drawn = battery1.capacity_consumed_ah - battery0.capacity_consumed_ah
    assert drawn > 0.0, (vars(battery0), vars(battery1))


def _follow_to_the_end(station: Station, total: int) -> list[float]:
    """Follow ``mission_progress`` until the last item is done; every attitude MAVSDK reports
    meanwhile in range. The yaws, degrees."""
    angles: list[tuple[float, float, float]] = []

    async def collect() -> None:
        async with contextlib.aclosing(station.telemetry.subscribe_attitude_euler()) as s:
            async for a in s:
                angles.append((a.roll_deg, a.pitch_deg, a.yaw_deg))

    async def follow() -> None:
        watcher = asyncio.ensure_future(collect())
        try:
            async with contextlib.aclosing(station.mission.subscribe_mission_progress()) as s:
                async for p in s:
                    if p.current == p.total == total:
                        return
        finally:
            watcher.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watcher

    station.run(follow(), timeout=180.0, what="mission progress to the end")
    assert angles, "no attitude while the mission ran"
    out = [a for a in angles if not all(-180.0 <= v <= 180.0 for v in a)]
    assert not out, f"{len(out)} of {len(angles)} attitudes out of range, e.g. {out[:3]}"
    return [yaw for _, _, yaw in angles]


def readme_script() -> str:
    """The MAVSDK script of the README's "Ground stations" section (its first python block)."""
    section = README.read_text().split("\n## Ground stations\n", 1)[1].split("\n## ", 1)[0]
    return section.split("```python\n", 1)[1].split("\n```", 1)[0]


@pytest.mark.slow
def test_readme_script_flies(station: Station, processes: Processes, tmp_path: Path) -> None:
    """The README's MAVSDK script, run as a user runs it, flies its mission to the end and
    comes back to the surface (in lockstep; in real time it would take minutes). Slow (30-90
    s): its calls are the flight test's, this guards the README against drifting from them."""
    if station.timing != "lockstep":
        pytest.skip("the README's mission takes minutes in real time")
    script = tmp_path / "fly.py"
    script.write_text(readme_script())
    fly = processes.start([sys.executable, str(script), f"udpout://{station.ground}"],
                          log="fly.log", env={**os.environ, "PYTHONUNBUFFERED": "1"})  # fmt: skip
    code = fly.wait(timeout=300.0)
    out = fly.text()
    assert code == 0, out[-3000:]
    assert "mission done: 3/3" in out and "back at the surface, disarmed" in out, out[-3000:]
    station.armed(False)  # as this station sees it too


def test_action_refusal_is_reported(station: Station) -> None:
    """A command the vehicle refuses comes back as MAVSDK's error at once, not a timeout:
    arming with no mission."""
    station.run(station.mission.clear_mission())
    with pytest.raises(ActionError) as err:
        station.run(station.action.arm())
    assert err.value.result.name == "COMMAND_DENIED", err.value
