"""Issue 15, deliverable 4: the mission items ground stations send, planned and flown.

Planner level: the loiters (NAV_LOITER_TIME, _TURNS, _UNLIM) and NAV_DELAY are orbits whose
length follows from their radius, turns and time; NAV_RETURN_TO_LAUNCH goes home at depth and
climbs there; DO_JUMP repeats items, bounded; what the vehicle cannot do is refused naming the
item. Over real sockets: an unsupported item is refused with MAV_MISSION_UNSUPPORTED and a
STATUSTEXT that names it; what MAVSDK's mission plugin uploads (speeds, acceptance radius, yaw,
a loiter time) is accepted and downloads unchanged; a short lockstep flight with a loiter and a
jump reaches every item in order.
"""

from __future__ import annotations

import asyncio
import math
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import (
    Pair,
    PairSpec,
    Processes,
    StartPairs,
    as_sent,
    scale,
    upload_by_hand,
)
from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (MAVLink 2 before pymavlink loads)
from auv_core.link.codec import command_name
from auv_core.link.commands import ARM_DISARM, MISSION_START
from auv_core.link.endpoint import Endpoint, parse_address
from auv_core.link.mission_client import download, upload
from auv_core.mission.errors import MissionError, MissionRefused
from auv_core.mission.items import (
    MAX_JUMP_REPEAT,
    Command,
    Frame,
    MissionItem,
    MissionResult,
    refusal,
    xy_to_int,
)
from auv_core.mission.planner import (
    DEFAULT_HOLD_RADIUS_M,
    DEFAULT_HOME,
    MAX_FLOWN_ITEMS,
    mission_limits,
    plan_mission,
)
from auv_core.vehicle import load_vehicle_params
from controller_service.autopilot import ACCEPTED, Autopilot, Mode
from controller_service.gains import load_gains

LIMITS = mission_limits(load_vehicle_params(), load_gains().guidance.u_max_m_s)
LOCAL, MISSION = Frame.LOCAL_NED, Frame.MISSION
NAN = math.nan


def item(seq: int, command: int, params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, NAN),
         north: float = 0.0, east: float = 0.0, down: float = 0.0,
         frame: int = LOCAL) -> MissionItem:  # fmt: skip
    x, y = (xy_to_int(north, frame), xy_to_int(east, frame)) if frame == LOCAL else (0, 0)
    return MissionItem(seq, frame, command, int(seq == 0), 1, *params, x, y, down)


def wp(seq: int, north: float, east: float, down: float = 2.0) -> MissionItem:
    return item(seq, Command.NAV_WAYPOINT, (0.0, 2.0, 0.0, NAN), north, east, down)


def loiter(seq: int, command: int, p1: float, radius: float, north: float, east: float,
           down: float = 2.0) -> MissionItem:  # fmt: skip
    return item(seq, command, (p1, 0.0, radius, NAN), north, east, down)


def speed(seq: int, m_s: float) -> MissionItem:
    return item(seq, Command.DO_CHANGE_SPEED, (1.0, m_s, -1.0, 0.0), frame=MISSION)


def jump(seq: int, to: int, times: float) -> MissionItem:
    return item(seq, Command.DO_JUMP, (float(to), times, 0.0, 0.0), frame=MISSION)


def delay(seq: int, seconds: float) -> MissionItem:
    return item(seq, Command.NAV_DELAY, (seconds, -1.0, -1.0, -1.0), frame=MISSION)


def _samples(plan, t0: float, t1: float, dt: float = 0.05):  # type: ignore[no-untyped-def]
    ts = np.arange(t0, t1, dt)
    got = [plan.sample(float(t)) for t in ts]
    return ts, np.array([s.eta_d for s in got]), np.array([s.eta_d_dot for s in got])


# -- the planner ---------------------------------------------------------------------------------
def test_loiter_turns_is_an_orbit_of_that_many_turns_round_its_point() -> None:
    """Straight through, two turns of 25 m at 1.5 m/s: out on a half circle of 12.5 m, two laps
    of 25 m, back on another: (pi 25 + 4 pi 25) / 1.5 s, on a circle about the point."""
    items = [wp(0, 0, 0), speed(1, 1.5), wp(2, 30, 0),
             loiter(3, Command.NAV_LOITER_TURNS, 2.0, 25.0, 60, 0), wp(4, 90, 0)]  # fmt: skip
    plan = plan_mission(items, DEFAULT_HOME, limits=LIMITS)
    assert plan.seqs == (0, 2, 3, 4)
    loop_s = 5.0 * math.pi * 25.0 / 1.5
    assert plan.depart_s[2] - plan.arrive_s[2] == pytest.approx(loop_s)
    assert plan.duration_s == pytest.approx(90.0 / 1.5 + loop_s)
    out = math.pi * 12.5 / 1.5  # the way out to the orbit
    _, eta, vel = _samples(plan, plan.arrive_s[2] + out, plan.depart_s[2] - out)
    r = np.hypot(eta[:, 0] - 60.0, eta[:, 1])
    np.testing.assert_allclose(r, 25.0, atol=1e-9)  # on the orbit round item 3's point
    np.testing.assert_allclose(np.linalg.norm(vel[:, :3], axis=1), 1.5, atol=1e-9)
    assert np.all(vel[:, 5] > 0.0)  # radius > 0: turning to starboard (clockwise from above)
    laps = (np.unwrap(eta[:, 5])[-1] - np.unwrap(eta[:, 5])[0]) / (2 * math.pi)
    assert laps == pytest.approx(2.0, abs=0.01)
    # It leaves as it came: through the point, heading along the path, the heading continuous.
    for t in (plan.arrive_s[2], plan.depart_s[2]):
        s = plan.sample(t)
        np.testing.assert_allclose(s.eta_d[:3], [60.0, 0.0, 2.0], atol=1e-9)
        assert math.remainder(s.eta_d[5], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    _, whole, _ = _samples(plan, 0.0, plan.duration_s, 0.01)
    assert np.max(np.abs(np.diff(np.unwrap(whole[:, 5])))) <= 1.01 * 0.01 * 1.5 / 12.5


def test_loiter_time_orbits_at_least_that_long_and_a_negative_radius_turns_to_port() -> None:
    """200 s on 20 m at 1 m/s, to port, leaving east: at least 200 s, less than a lap more."""
    items = [wp(0, 0, 0), loiter(1, Command.NAV_LOITER_TIME, 200.0, -20.0, 40, 0), wp(2, 40, 40)]
    plan = plan_mission(items, DEFAULT_HOME, limits=LIMITS)
    loop_s = plan.depart_s[1] - plan.arrive_s[1]
    assert 200.0 <= loop_s < 200.0 + 2 * math.pi * 20.0
    # Out and back on half circles (pi 20 m), then three quarters of a lap to port to leave
    # east, plus whole laps: the orbit's arc is 20 (3 pi / 2 + 2 pi k).
    laps = (loop_s - math.pi * 20.0 - 20.0 * 1.5 * math.pi) / (2 * math.pi * 20.0)
    assert laps == pytest.approx(round(laps), abs=1e-9)
    _, _, vel = _samples(plan, plan.arrive_s[1] + 0.5, plan.depart_s[1] - 0.5)
    assert np.all(vel[:, 5] < 0.0)  # to port all the way
    assert plan.path.corners[0].kind == "loop"


def test_mavsdk_loiter_time_is_a_delay_orbiting_the_waypoint_before_it() -> None:
    """MAVSDK writes a MissionItem's loiter_time_s as NAV_DELAY after the waypoint (and its speed
    between them): an orbit of the hold radius round that waypoint, no point of its own."""
    items = [wp(0, 0, 0), speed(1, 1.0), wp(2, 50, 0), speed(3, 1.2), delay(4, 20.0),
             wp(5, 50, 60)]  # fmt: skip
    plan = plan_mission(items, DEFAULT_HOME, limits=LIMITS)
    assert plan.seqs == (0, 2, 5)
    loop_s = plan.depart_s[1] - plan.arrive_s[1]
    # The shortest orbit of 30 m at the arriving 1 m/s: pi 30 + a quarter lap to leave east.
    assert loop_s == pytest.approx((math.pi * DEFAULT_HOLD_RADIUS_M) * 1.5) and loop_s >= 20.0
    assert plan.arrive_s[2] == pytest.approx(plan.depart_s[1] + 60.0 / 1.2)


def test_an_unlimited_loiter_ends_the_plan_and_a_later_item_is_planned_from_there() -> None:
    items = [wp(0, 0, 0), wp(1, 40, 0), loiter(2, Command.NAV_LOITER_UNLIM, 0.0, 0.0, 80, 0),
             wp(3, 80, 60), wp(4, 0, 60)]  # fmt: skip
    plan = plan_mission(items, DEFAULT_HOME, limits=LIMITS)
    assert plan.seqs == (0, 1, 2) and plan.stops_at == 2
    assert math.isinf(plan.duration_s)  # never complete by itself
    assert plan.covers(2) and not plan.covers(3)
    late = plan.sample(plan.arrive_s[2] + 1e6)  # a million seconds on: still orbiting item 2
    assert np.hypot(late.eta_d[0] - 80.0, late.eta_d[1]) == pytest.approx(DEFAULT_HOLD_RADIUS_M)
    assert np.linalg.norm(late.eta_d_dot[:3]) == pytest.approx(1.0)
    rest = plan_mission(items, DEFAULT_HOME, limits=LIMITS, first=3)  # the operator moves on
    assert rest.seqs == (3, 4) and math.isfinite(rest.duration_s)


def test_return_to_launch_goes_home_at_depth_then_climbs_to_the_surface() -> None:
    items = [wp(0, 0, 0, 5.0), wp(1, 100, 0, 8.0), item(2, Command.NAV_RETURN_TO_LAUNCH,
             frame=MISSION), wp(3, 200, 0, 8.0)]  # fmt: skip
    plan = plan_mission(items, DEFAULT_HOME, limits=LIMITS)
    assert plan.seqs == (0, 1, 2) and plan.stops_at == 2  # nothing after the return
    np.testing.assert_allclose(plan.points[2], [0.0, 0.0, 8.0])  # home, at the present depth
    end = plan.sample(plan.duration_s + 10.0)
    np.testing.assert_allclose(end.eta_d[:3], [0.0, 0.0, 0.0], atol=1e-9)  # home, surfaced
    _, eta, vel = _samples(plan, plan.arrive_s[2], plan.duration_s)
    climb = np.arctan2(-vel[:, 2], np.linalg.norm(vel[:, :2], axis=1))
    assert np.max(climb) <= LIMITS.max_climb_rad + 1e-9 and np.min(eta[:, 2]) >= -1e-9
    assert np.max(np.hypot(eta[:, 0], eta[:, 1])) <= DEFAULT_HOLD_RADIUS_M + 1e-9


def test_a_jump_repeats_its_items_and_is_bounded() -> None:
    items = [wp(0, 0, 0), wp(1, 40, 0), wp(2, 40, 40), jump(3, 1, 2), wp(4, 0, 40)]
    plan = plan_mission(items, DEFAULT_HOME, limits=LIMITS)
    assert plan.seqs == (0, 1, 2, 1, 2, 1, 2, 4)  # items 1-2 flown three times
    assert plan.point_of_item(2) == 2 and plan.time_of_item(4) == plan.arrive_s[-1]
    rest = plan_mission(items, DEFAULT_HOME, limits=LIMITS, first=2)  # a restart: counters anew
    assert rest.seqs == (2, 1, 2, 1, 2, 4)
    # A jump whose repeats would make the mission too long, or to nothing, is refused by name.
    many = [wp(0, 0, 0), wp(1, 40, 0), wp(2, 40, 40), wp(3, 0, 40), jump(4, 0, MAX_JUMP_REPEAT),
            jump(5, 0, MAX_JUMP_REPEAT)]  # fmt: skip
    with pytest.raises(MissionRefused) as exc:
        plan_mission(many, DEFAULT_HOME, limits=LIMITS)
    assert exc.value.refusal.seq == 5 and exc.value.refusal.field == "param2"
    assert f"longer than {MAX_FLOWN_ITEMS} items" in str(exc.value)
    with pytest.raises(MissionRefused, match="item 3: jumps to item 9"):
        plan_mission([*items[:3], jump(3, 9, 1)], DEFAULT_HOME, limits=LIMITS)


@pytest.mark.parametrize(
    ("bad", "field", "words"),
    [
        (jump(3, 1, -1.0), "param2", "repeats for ever"),
        (jump(3, 1, 1.5), "param2", "not a whole number"),
        (
            item(3, Command.NAV_DELAY, (-1.0, 12.0, 30.0, 0.0), frame=MISSION),
            "param1",
            "time of day",
        ),
        (
            item(3, Command.NAV_DELAY, (10.0, 12.0, 30.0, 0.0), frame=MISSION),
            "param2",
            "time of day",
        ),
        (loiter(3, Command.NAV_LOITER_TURNS, 0.0, 30.0, 0, 0), "param1", "turns"),
        (item(3, 2500, frame=MISSION), "command", "command 2500 (MAV_CMD_VIDEO_START_CAPTURE)"),
        (item(3, 2000, frame=MISSION), "command", "(MAV_CMD_IMAGE_START_CAPTURE) is not a"),
        (item(3, 1000, frame=MISSION), "command", "(MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW)"),
    ],
)
def test_an_item_the_vehicle_cannot_read_is_refused_naming_it(bad, field, words) -> None:  # type: ignore[no-untyped-def]
    why = refusal(bad, command_name)
    assert why is not None and why.seq == 3 and why.field == field
    assert why.text.startswith("item 3: ") and words in why.text


def test_an_orbit_tighter_than_the_vehicle_can_turn_is_refused() -> None:
    items = [wp(0, 0, 0), loiter(1, Command.NAV_LOITER_TIME, 10.0, 15.0, 40, 0), wp(2, 40, 40)]
    with pytest.raises(MissionRefused, match="item 1: orbit radius 15 m below 20 m") as exc:
        plan_mission(items, DEFAULT_HOME, limits=LIMITS)
    assert exc.value.refusal.field == "param3"
    with pytest.raises(MissionError, match="at least two waypoints"):
        plan_mission([wp(0, 0, 0), delay(1, 5.0)], DEFAULT_HOME, limits=LIMITS)


def _fly(ap: Autopilot, t0: float, t1: float, eta: np.ndarray) -> np.ndarray:
    """Step ``ap`` with a vehicle that is where its reference was a step before."""
    for t in np.arange(t0, t1, 0.5):
        ref = ap.step(float(t), eta)
        if ref is not None:
            eta = ref.eta_d
    return eta


def test_an_unlimited_loiter_holds_the_mission_until_the_operator_moves_on() -> None:
    items = [wp(0, 0, 0), wp(1, 40, 0), loiter(2, Command.NAV_LOITER_UNLIM, 0.0, 0.0, 80, 0),
             wp(3, 80, 60), wp(4, 40, 60)]  # fmt: skip
    ap = Autopilot(home=DEFAULT_HOME, mission=items, limits=LIMITS)
    assert ap.arm() == ACCEPTED and ap.start_mission(0, 0) == ACCEPTED
    eta = _fly(ap, 0.0, 3000.0, np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0]))
    assert ap.reached == [0, 1, 2] and not ap.complete and ap.mode == Mode.MISSION
    assert np.hypot(eta[0] - 80.0, eta[1]) <= DEFAULT_HOLD_RADIUS_M + 1e-9  # still orbiting
    assert len(ap.path_ahead(3000.0)) > 0  # an endless plan still has a path ahead to show
    assert ap.set_current(3) == ACCEPTED  # the operator moves on
    _fly(ap, 3000.0, 3400.0, eta)
    assert ap.reached == [0, 1, 2, 3, 4] and ap.complete


def test_a_waypoint_inside_an_orbit_is_reached_after_it_not_while_orbiting() -> None:
    """The next waypoint 15 m on, inside the 30 m orbit: the orbit crosses its plane, but it is
    reached only once the orbit is over (on the way out of it)."""
    items = [wp(0, 0, 0), loiter(1, Command.NAV_LOITER_TURNS, 1.0, 0.0, 40, 0), wp(2, 55, 0),
             wp(3, 80, 0)]  # fmt: skip
    ap = Autopilot(home=DEFAULT_HOME, mission=items, limits=LIMITS)
    plan = ap.plan
    assert plan is not None and ap.arm() == ACCEPTED and ap.start_mission(0, 0) == ACCEPTED
    eta = np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
    t, when = 0.0, {}
    while not ap.complete and t < 1000.0:
        ref = ap.step(t, eta)
        eta = ref.eta_d if ref is not None else eta
        for seq in ap.reached:
            when.setdefault(seq, t)
        t += 0.5
    assert ap.reached == [0, 1, 2, 3]
    assert when[2] >= plan.depart_s[1]  # not before the orbit round item 1 is done


# -- over the wire -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ground(module_processes: Processes) -> str:
    return module_processes.controller("--mission-store", "none", log="items.log").address


def _client(address: str) -> Endpoint:
    return Endpoint.connect(parse_address(address), sysid=255, compid=190)


def test_an_unsupported_item_is_refused_over_the_wire_naming_it(ground: str) -> None:
    items = [wp(0, 0, 0), wp(1, 40, 0), item(2, 2500, frame=MISSION), wp(3, 40, 40)]
    ep = _client(ground)
    try:
        result, texts = upload_by_hand(ep, items)
    finally:
        ep.close()
    assert result == mavlink.MAV_MISSION_UNSUPPORTED == MissionResult.UNSUPPORTED
    assert any("upload refused: item 2: command 2500 (MAV_CMD_VIDEO_START_CAPTURE) is not a "
               "command this vehicle supports" in t for t in texts), texts  # fmt: skip


def test_the_new_items_upload_and_download_unchanged(ground: str) -> None:
    items = [wp(0, 0, 0), speed(1, 1.2), wp(2, 40, 0), delay(3, 15.0),
             loiter(4, Command.NAV_LOITER_TURNS, 1.0, -25.0, 80, 0),
             loiter(5, Command.NAV_LOITER_TIME, 30.0, 0.0, 80, 50), jump(6, 2, 1),
             loiter(7, Command.NAV_LOITER_UNLIM, 0.0, 30.0, 0, 50),
             item(8, Command.NAV_RETURN_TO_LAUNCH, frame=MISSION)]  # fmt: skip
    ep = _client(ground)
    try:
        upload(ep, items, timeout_s=scale(30.0))
        got = download(ep, timeout_s=scale(30.0))
    finally:
        ep.close()
    assert repr(got) == repr(as_sent(items))


async def _mavsdk_round_trip(port: int) -> tuple[list[object], list[object]]:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission.mission import MissionAsync
    from mavsdk.asyncio.plugins.mission_raw.mission_raw import MissionRawAsync
    from mavsdk.plugins.mission import MissionItem as Item
    from mavsdk.plugins.mission import MissionPlan

    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as sdk:
        await sdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=scale(30.0))
        lat, lon = DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg
        plan = [
            Item(lat, lon, -2.0, speed_m_s=1.0, is_fly_through=True, acceptance_radius_m=3.0),
            Item(lat + 5e-4, lon, -3.0, speed_m_s=1.2, is_fly_through=False, loiter_time_s=20.0),
            Item(lat + 5e-4, lon + 5e-4, -3.0, is_fly_through=True, yaw_deg=90.0),
        ]
        mission = MissionAsync(system)
        await asyncio.wait_for(mission.upload_mission(MissionPlan(plan)), scale(60.0))
        back = await asyncio.wait_for(mission.download_mission(), scale(60.0))
        raw = await asyncio.wait_for(MissionRawAsync(system).download_mission(), scale(60.0))
        return [*plan], [*back.mission_items, raw]


FIELDS = ("latitude_deg", "longitude_deg", "relative_altitude_m", "speed_m_s", "is_fly_through",
          "loiter_time_s", "acceptance_radius_m", "yaw_deg")  # fmt: skip


def test_a_mavsdk_mission_with_speeds_and_a_loiter_time_is_accepted_unchanged(
    ground: str,
) -> None:
    """MAVSDK's own mission plugin (not mission_raw): speeds, acceptance radius, fly-through,
    yaw and loiter_time_s (a NAV_DELAY) are accepted, and its download gives the plan back."""
    pytest.importorskip("mavsdk")
    sent, got = asyncio.run(_mavsdk_round_trip(int(ground.rsplit(":", 1)[1])))
    *back, raw = got
    assert len(back) == len(sent)
    for a, b in zip(sent, back, strict=True):
        for name in FIELDS:
            x, y = getattr(a, name), getattr(b, name)
            if isinstance(x, float) and math.isnan(x):
                continue  # unset: MAVSDK reads back what the items say (e.g. the speed in force)
            assert y == pytest.approx(x, abs=1e-6), (name, x, y)
    commands = [int(it.command) for it in raw]
    assert Command.NAV_DELAY in commands and Command.DO_CHANGE_SPEED in commands


# -- a flight ------------------------------------------------------------------------------------
# A triangle flown twice (the jump), then an orbit of 20 m at the end: 153 s at 1.5 m/s.
FLIGHT = [wp(0, 0, 0), speed(1, 1.5), wp(2, 30, 0), wp(3, 45, 22), wp(4, 20, 35), jump(5, 2, 1),
          loiter(6, Command.NAV_LOITER_TIME, 0.0, 20.0, 0, 50)]  # fmt: skip


def _prepare(pair: Pair) -> None:
    upload(pair.session.ep, FLIGHT)
    for cmd, params in ((ARM_DISARM, (1.0,)), (MISSION_START, (0.0, 0.0))):
        assert pair.session.command(cmd, *params) == 0, pair.session.texts[-3:]


def test_a_lockstep_flight_with_a_loiter_and_a_jump_reaches_every_item_in_order(
    lockstep_pairs: StartPairs, tmp_path: Path
) -> None:
    plan = plan_mission(FLIGHT, DEFAULT_HOME, limits=LIMITS)
    assert plan.seqs == (0, 2, 3, 4, 2, 3, 4, 6)
    sim_args = ("--scenario", "2", "--seed", "1", "--initial-state", "0,0,2,0,0,0",
                "--duration", f"{2.0 * plan.duration_s + 120.0:g}")  # fmt: skip
    (pair,) = lockstep_pairs([PairSpec(tmp_path / "flight", sim_args=sim_args, prepare=_prepare)])
    deadline = time.monotonic() + scale(300.0)
    session = pair.session
    while not any(t.startswith("mission complete") for t in session.texts):
        assert time.monotonic() < deadline, (session.texts[-5:], pair.spec.workdir)
        session.poll(0.1)
        pair.check_alive()
        t_sim = max((m.time_boot_ms / 1000.0 for m in session.got
                     if m.get_type() == "LOCAL_POSITION_NED"), default=0.0)  # fmt: skip
        assert t_sim < 1.5 * plan.duration_s + 60.0, (f"not complete at t = {t_sim:.0f} s",
                                                      session.texts[-5:])  # fmt: skip
    reached = [int(m.seq) for m in session.got if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == list(plan.seqs), (reached, session.texts)
    said = [int(t.split()[2].rstrip(",")) for t in session.texts if t.startswith("reached item")]
    assert said == list(plan.seqs)
