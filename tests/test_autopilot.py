"""Missions as trajectories, the home origin, and the modes: pure, against known truth."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from auv_core.mission.errors import MissionError, MissionRefused
from auv_core.mission.items import MissionItem
from auv_core.mission.planner import DEFAULT_SPEED, Home, mission_limits, plan_mission
from auv_core.trajectories import SCENARIO2_REFERENCE, Reference, scenario_initial_eta
from auv_core.vehicle import load_vehicle_params
from controller_service.autopilot import (
    ACCEPTED,
    ACTIVE,
    COMPLETE,
    DENIED,
    MISSION_LEASH,
    NO_MISSION,
    NOT_STARTED,
    Autopilot,
    Mode,
    Orbit,
)
from controller_service.controller import make_controller
from controller_service.gains import load_gains
from controller_service.nominal import load_nominal_model
from ground_tools.closed_loop import RunRecord, run_closed_loop
from ground_tools.metrics import run_metrics
from vehicle_sim import plant
from vehicle_sim.disturbances import make_disturbance

HOME = Home(45.0, 5.0, 0.0)


def wp(seq: int, north: float, east: float, down: float, frame: int = 1,
       radius: float = 1.0) -> MissionItem:  # fmt: skip
    if frame == 1:
        x, y = round(north * 1e4), round(east * 1e4)
    else:
        x, y = round(north * 1e7), round(east * 1e7)  # here north, east are lat, lon
    return MissionItem(seq, frame, 16, int(seq == 0), 1, 0.0, radius, 0.0, math.nan, x, y, down)


def speed(seq: int, v: float) -> MissionItem:
    return MissionItem(seq, 1, 178, 0, 1, 1.0, v, -1.0, 0.0, 0, 0, 0.0)


def loiter(seq: int, north: float, east: float, down: float, seconds: float) -> MissionItem:
    return MissionItem(seq, 1, 19, 0, 1, seconds, 0.0, 0.0, 0.0,
                       round(north * 1e4), round(east * 1e4), down)  # fmt: skip


def test_home_plane_matches_the_wgs84_degree_lengths() -> None:
    # Lengths of one degree at 45 deg latitude on WGS-84: 111 132.95 m of latitude and
    # 78 846.84 m of longitude (the standard tabulated values).
    north, _ = HOME.ned_of(45.001, 5.0)
    _, east = HOME.ned_of(45.0, 5.001)
    assert north == pytest.approx(111.13295, abs=2e-3)
    assert east == pytest.approx(78.84684, abs=2e-3)
    lat, lon = HOME.global_of(1234.5, -678.9)
    back = HOME.ned_of(lat, lon)
    np.testing.assert_allclose(back, (1234.5, -678.9), atol=1e-9)


def test_home_across_the_antimeridian() -> None:
    home = Home(-10.0, 179.9995, 0.0)
    _, east = home.ned_of(-10.0, -179.9995)
    assert east == pytest.approx(0.001 * 111319.49 * math.cos(math.radians(10.0)), rel=1e-3)


def test_local_waypoints_with_speeds_and_a_loiter() -> None:
    items = [wp(0, 0, 0, 2), speed(1, 0.5), wp(2, 10, 0, 2), speed(3, 2.0), wp(4, 20, 0, 2),
             loiter(5, 20, 0, 2, 30.0), wp(6, 30, 0, 2)]  # fmt: skip
    plan = plan_mission(items, HOME)
    assert plan.seqs == (0, 2, 4, 6)  # the loiter merged into the waypoint it sits on
    # The loiter is an orbit of the hold radius (30 m) at 2 m/s: straight on, the shortest
    # loop (out and back on two half circles of 15 m) already lasts more than its 30 s.
    loop_s = math.pi * 30.0 / 2.0
    np.testing.assert_allclose(plan.arrive_s, [0.0, 20.0, 25.0, 30.0 + loop_s], atol=1e-6)
    assert plan.duration_s == pytest.approx(30.0 + loop_s)
    during = plan.sample(40.0)  # orbiting round (20, 0, 2), never standing still
    assert 0.0 < np.linalg.norm(during.eta_d[:3] - [20.0, 0.0, 2.0]) <= 30.0 + 1e-9
    assert np.linalg.norm(during.eta_d_dot[:3]) == pytest.approx(2.0)
    assert plan.sample(25.0 + loop_s + 2.5).eta_d[0] == pytest.approx(25.0)  # left, at 2 m/s
    assert plan.time_of_item(3) == pytest.approx(25.0)  # a non-waypoint item: the next point
    assert plan_mission([wp(0, 0, 0, 1), wp(1, 5, 0, 1)], HOME).duration_s == pytest.approx(
        5.0 / DEFAULT_SPEED
    )


def test_global_frames_become_ned_around_home() -> None:
    lat, lon = HOME.global_of(100.0, 50.0)
    rel = wp(1, lat, lon, -6.0, frame=6)  # altitude relative to home: depth 6 m
    amsl = MissionItem(2, 5, 16, 0, 1, 0, 1, 0, math.nan, round(lat * 1e7), round(lon * 1e7) + 1000,
                       -3.0)  # fmt: skip
    plan = plan_mission([wp(0, 0, 0, 1), rel, amsl], Home(45.0, 5.0, 2.0))
    np.testing.assert_allclose(plan.path.points[1], [100.0, 50.0, 6.0], atol=0.02)  # degE7: 1 cm
    assert plan.path.points[2][2] == pytest.approx(5.0)  # home 2 m above the sea, item at -3 m


@pytest.mark.parametrize(
    ("items", "message"),
    [
        ([wp(0, 0, 0, 1)], "at least two waypoints"),
        ([wp(0, 0, 0, 1), wp(1, 0, 0, 1)], "item 1: the same point"),
        ([wp(0, 0, 0, 1), MissionItem(1, 1, 21, 0, 1, 0, 0, 0, 0, 0, 0, 0.0)], "item 1: command"),
        ([wp(0, 0, 0, 1), wp(1, 1, 1, 1, frame=2)], "item 1: frame 2"),
    ],
)
def test_unfollowable_missions_say_why(items: list[MissionItem], message: str) -> None:
    with pytest.raises(MissionError, match=message):
        plan_mission(items, HOME)


def test_orbit_starts_on_the_vehicle_and_keeps_radius_and_speed() -> None:
    orbit = Orbit((5.0, -3.0, 7.0), psi0=0.7, radius_m=30.0, speed_m_s=1.2)
    s0 = orbit.sample(0.0)
    np.testing.assert_allclose(s0.eta_d[:3], [5.0, -3.0, 7.0], atol=1e-12)
    assert s0.eta_d[5] == pytest.approx(0.7)
    centre = np.array([5.0 - 30.0 * math.sin(0.7), -3.0 + 30.0 * math.cos(0.7)])
    for t in (13.0, 100.0, 400.0):
        s = orbit.sample(t)
        assert np.linalg.norm(s.eta_d[:2] - centre) == pytest.approx(30.0)
        assert np.linalg.norm(s.eta_d_dot[:3]) == pytest.approx(1.2)
        assert s.eta_d_dot[5] == pytest.approx(1.2 / 30.0)  # turning to starboard


def _square() -> list[MissionItem]:
    return [wp(0, 0, 0, 2), wp(1, 20, 0, 2), wp(2, 20, 20, 2), wp(3, 0, 20, 2)]


def test_modes_arming_and_a_mission_to_its_end() -> None:
    ap = Autopilot(home=HOME)
    eta = np.zeros(6)
    assert ap.mode == Mode.MANUAL and ap.mission_state == NO_MISSION
    assert ap.arm() == DENIED and not ap.armed  # nothing to follow
    assert ap.set_mode(Mode.MISSION) == DENIED
    ap.set_mission(_square())
    assert ap.start_mission(0, 0) == DENIED  # not armed
    assert ap.arm() == ACCEPTED
    assert ap.step(0.0, eta) is None  # armed in manual: the safe output
    assert ap.mission_state == NOT_STARTED
    assert ap.start_mission(0, 0) == ACCEPTED and ap.mode == Mode.MISSION
    ref = ap.step(10.0, eta)  # the mission clock starts at this state
    assert ref is not None and ap.fresh and ap.mission_state == ACTIVE
    np.testing.assert_allclose(ref.eta_d[:3], [0.0, 0.0, 2.0], atol=1e-9)
    assert ap.reached == [0]  # on the first waypoint's plane (2 m off, its radius is 1 m)
    plan = ap.plan
    assert plan is not None
    # The vehicle follows the reference half a metre below it: each waypoint is reached as
    # it comes within the 1 m acceptance radius.
    below = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    for t in np.arange(10.0, 10.0 + plan.duration_s + 1.0, 0.5):
        ap.step(float(t), plan.sample(float(t) - 10.0).eta_d + below)
    assert ap.reached == [0, 1, 2, 3]
    texts = [text for _, text in ap.events]
    assert all("within its 1 m" in x for x in texts if x.startswith("reached item") and
               not x.startswith("reached item 0"))  # fmt: skip
    assert "mission complete: holding" in texts
    assert ap.mode == Mode.HOLD and ap.mission_state == COMPLETE
    hold = ap.step(100.0, eta)
    assert hold is not None and hold.eta_d[2] == pytest.approx(2.5)  # orbit where it ended


def test_set_current_restarts_and_a_new_mission_holds() -> None:
    ap = Autopilot(home=HOME, mission=_square())
    eta = np.zeros(6)
    ap.arm()
    ap.set_mode(Mode.MISSION)
    ap.step(0.0, eta)
    assert ap.set_current(2) == ACCEPTED
    ref = ap.step(1.0, np.array([18.0, 18.0, 2.0, 0.0, 0.0, 0.0]))  # near item 2: no transit
    assert ref is not None and ap.plan is not None
    # Restarted at item 2: where the path passes it, the middle of its corner's blend.
    at_item = ap.plan.sample(ap.plan.time_of_item(2)).eta_d
    np.testing.assert_allclose(ref.eta_d, at_item, atol=1e-9)
    assert 0.0 < np.linalg.norm(ref.eta_d[:2] - [20.0, 20.0]) < 1.0  # inside its radius
    assert ap.set_current(9) == DENIED
    ap.set_mission([wp(0, 0, 0, 1), wp(1, 50, 0, 1)])
    assert ap.mode == Mode.HOLD  # never follow a replaced mission half-way
    assert ap.set_mode(7) == DENIED
    assert ap.disarm() == ACCEPTED and ap.step(2.0, eta) is None


def test_autostart_follows_the_scenario_from_the_first_state() -> None:
    ap = Autopilot(home=HOME, scenario=SCENARIO2_REFERENCE, autostart=True)
    assert ap.armed and ap.mode == Mode.MISSION
    ref = ap.step(0.0, np.zeros(6))
    assert ref is not None
    np.testing.assert_array_equal(ref.eta_d, SCENARIO2_REFERENCE.sample(0.0).eta_d)


def _track(reference: Reference, duration: float, eta0: Sequence[float]) -> RunRecord:
    """AFtFoNTSMC following ``reference`` in process, Scenario 2's disturbance, from rest."""
    law = make_controller(
        method="aftfontsmc", gains=load_gains(), model=load_nominal_model(None), dt=0.01
    )
    return run_closed_loop(
        plant_params=load_vehicle_params(None),
        controller=law,
        reference=reference,
        duration=duration,
        dt=0.01,
        initial_state=plant.initial_state(eta=tuple(eta0)),
        disturbance=make_disturbance("scenario2", seed=1),
    )


def test_a_mission_sampled_from_the_helix_tracks_as_well_as_the_helix() -> None:
    """Issue 5: total MAE of the Scenario 2 mission within 5% of the analytic helix."""
    ref = SCENARIO2_REFERENCE
    v = float(np.linalg.norm(ref.sample(0.0).eta_d_dot[:3]))
    items = [speed(0, v)]
    for k, t in enumerate(np.arange(0.0, 1001.0, 10.0)):
        p = ref.sample(float(t)).eta_d
        items.append(wp(k + 1, p[0], p[1], p[2]))
    plan = plan_mission(items, HOME)
    totals = []
    for reference in (ref, plan):
        rec = _track(reference, 1000.0, scenario_initial_eta(2, 1))
        totals.append(run_metrics(rec)["mae"]["total"])
    assert totals[1] == pytest.approx(totals[0], rel=0.05)


def test_a_far_start_gets_a_transit_leg_and_a_near_one_none() -> None:
    ap = Autopilot(home=HOME, mission=_square())
    ap.arm()
    ap.set_mode(Mode.MISSION)
    far = np.array([-200.0, 0.0, 2.0, 0.0, 0.0, 0.0])
    ref = ap.step(0.0, far)
    assert ref is not None
    np.testing.assert_allclose(ref.eta_d[:3], far[:3], atol=1e-9)  # starts where the vehicle is
    assert any(text.startswith("transit to item 0") for _, text in ap.events)
    assert ap.reached == []
    for t in np.arange(0.0, 240.0, 0.5):
        ap.step(float(t), far)
    assert ap.reached == []  # a vehicle that does not move reaches nothing
    follow = Autopilot(home=HOME, mission=_square())
    follow.arm()
    follow.set_mode(Mode.MISSION)
    follow.step(0.0, far)
    run = follow.run
    assert run is not None and run.lead_s == pytest.approx(200.0)
    for t in np.arange(0.0, 240.0, 0.5):
        follow.step(float(t), run.sample(float(t)).eta_d)  # a vehicle on the reference
    assert follow.reached[:2] == [0, 1]  # 200 m straight at 1 m/s, then the first leg of 20 m
    near = Autopilot(home=HOME, mission=_square())
    near.arm()
    near.set_mode(Mode.MISSION)
    start = near.step(0.0, np.array([3.0, 4.0, 2.0, 0.0, 0.0, 0.0]))
    assert start is not None
    np.testing.assert_allclose(start.eta_d[:3], [0.0, 0.0, 2.0], atol=1e-9)  # on the path


def test_a_mission_started_at_an_item_skips_the_ones_before() -> None:
    plan = plan_mission(_square(), HOME, first=2)
    assert plan.seqs == (2, 3)
    with_transit = plan_mission(_square(), HOME, first=2, start=(50.0, 20.0, 2.0))
    assert with_transit.seqs == (2, 3)
    assert with_transit.lead_s == pytest.approx(30.0 / DEFAULT_SPEED)
    mid = with_transit.sample(15.0)
    np.testing.assert_allclose(mid.eta_d[:3], [35.0, 20.0, 2.0], atol=1e-9)  # straight
    assert with_transit.arrive_s[0] == pytest.approx(30.0)


def test_a_start_with_no_waypoint_up_to_its_last_item_is_refused() -> None:
    items = [wp(0, 0, 0, 2), wp(1, 20, 0, 2), speed(2, 1.0), wp(3, 20, 20, 2), wp(4, 0, 20, 2)]
    ap = Autopilot(home=HOME, mission=items)
    ap.arm()
    assert ap.start_mission(2, 2) == DENIED  # item 2 is a speed change: nothing to fly
    assert ap.start_mission(2, 3) == ACCEPTED
    assert ap.step(0.0, np.array([500.0, 0.0, 2.0, 0.0, 0.0, 0.0])) is not None  # a transit


def test_after_a_descent_the_depth_settles_on_the_level_leg() -> None:
    # A strict xfail until issue 12: with the outer loop of paper notes section 3 the depth
    # overshot and swung after this 3 m descent over 20 m (1.21 m at worst on the level leg,
    # 0.36 m on average). Bounded by the shifter's authority (section 8) it holds 0.10 m.
    items = [speed(0, 1.0), wp(1, 0, 0, 2), wp(2, 20, 0, 5), wp(3, 40, 0, 5)]
    plan = plan_mission(items, HOME)
    rec = _track(plan, plan.duration_s, (0.0, 0.0, 2.0, 0.0, 0.0, 0.0))
    level = (rec.t > plan.arrive_s[1]) & (rec.t < plan.arrive_s[2])
    assert np.max(np.abs(rec.eta[level, 2] - rec.eta_d[level, 2])) < 0.3


# -- what the vehicle can fly -----------------------------------------------------------------
LIMITS = mission_limits(load_vehicle_params(None), 1.5)  # the shipped vehicle, GDN_UMAX 1.5


def _refusal(items: list[MissionItem]) -> tuple[int, str, str]:
    with pytest.raises(MissionRefused) as info:
        plan_mission(items, HOME, limits=LIMITS)
    r = info.value.refusal
    return r.seq, r.field, r.text


def test_the_limits_come_from_the_vehicle_file_and_gdn_umax() -> None:
    assert LIMITS.max_speed_m_s == 1.5 and LIMITS.speed_source == "GDN_UMAX"
    assert (LIMITS.min_depth_m, LIMITS.max_depth_m) == (0.0, 100.0)
    assert LIMITS.max_climb_rad == pytest.approx(math.radians(20.0), abs=1e-6)
    assert LIMITS.min_turn_radius_m == 10.0
    fast = mission_limits(load_vehicle_params(None), 2.5)  # GDN_UMAX above the vehicle's 2 m/s
    assert fast.max_speed_m_s == 2.0 and fast.speed_source == "operating.max_speed_m_s"


def test_a_speed_above_the_vehicle_is_refused_naming_the_item() -> None:
    items = [wp(0, 0, 0, 5), speed(1, 2.0), wp(2, 100, 0, 5)]
    assert _refusal(items) == (1, "param2", "item 1: speed 2.0 m/s above the vehicle's 1.5 m/s "
                               "(GDN_UMAX)")  # fmt: skip
    plan_mission([wp(0, 0, 0, 5), speed(1, 1.5), wp(2, 100, 0, 5)], HOME, limits=LIMITS)


@pytest.mark.parametrize(
    ("depth", "text"),
    [(120.0, "item 1: depth 120.0 m below the vehicle's 100.0 m maximum"),
     (-1.0, "item 1: depth -1.0 m above the vehicle's 0.0 m minimum")],
)  # fmt: skip
def test_a_waypoint_outside_the_depth_band_is_refused(depth: float, text: str) -> None:
    assert _refusal([wp(0, 0, 0, 5), wp(1, 2000, 0, depth)]) == (1, "z", text)


def test_a_leg_or_a_turn_steeper_than_the_vehicle_is_refused() -> None:
    steep = [wp(0, 0, 0, 2), wp(1, 10, 0, 12)]
    assert _refusal(steep) == (1, "z", "item 1: the leg to it descends at 45.0 deg, steeper "
                               "than the vehicle's 20.0 deg")  # fmt: skip
    plan_mission([wp(0, 0, 0, 2), wp(1, 100, 0, 38)], HOME, limits=LIMITS)  # 19.8 deg: flyable


def test_a_turn_no_blend_can_fly_is_a_turn_on_the_spot() -> None:
    # Two legs at 18 deg turning 90 deg: a blend cuts the corner, so it would descend at 27 deg.
    g = 100.0 * math.tan(math.radians(18.0))
    turn = [wp(0, 0, 0, 2), wp(1, 100, 0, 2 + g, radius=20.0), wp(2, 100, 100, 2 + 2 * g)]
    plan = plan_mission(turn, HOME, limits=LIMITS)
    assert [c.kind for c in plan.path.corners] == ["turn"]
    # The legs turn by acos(sin(18 deg)^2) = 84.5 deg, at the vehicle's turn rate (1 m/s on its
    # 20 m acceptance radius, larger than the 10 m minimum turn radius): 29.5 s.
    angle = math.acos(math.sin(math.radians(18.0)) ** 2)
    assert plan.depart_s[1] - plan.arrive_s[1] == pytest.approx(angle * 20.0)
    assert plan.warnings[0] == (
        "item 1: no blend can turn 85 deg there within the vehicle's "
        "20 deg climb: the reference stops on it and turns round in 30 s"
    )
    # Out and back (GOOD in tests/test_mission_rejections.py): 176 deg, a loop in the vertical
    # plane of the two legs if blended; a turn on the spot instead, heading through starboard.
    back = plan_mission([wp(0, 0, 0, 2), wp(1, 30, 0, 2), wp(2, 0, 0, 4)], HOME, limits=LIMITS)
    assert [c.kind for c in back.path.corners] == ["turn"]
    mid = back.sample(0.5 * (back.arrive_s[1] + back.depart_s[1]))
    np.testing.assert_allclose(mid.eta_d[:3], [30.0, 0.0, 2.0], atol=1e-12)
    assert mid.eta_d[5] == pytest.approx(math.pi / 2, abs=0.05)  # half way round: east
    assert abs(mid.eta_d[4]) < math.radians(4.0)  # and never pitched steeply


def test_turns_the_acceptance_radius_cannot_hold_are_flown_and_said() -> None:
    survey = [(0, 0, 2), (60, 0, 12), (160, 0, 12), (180, 20, 12), (160, 40, 12), (60, 40, 12),
              (0, 40, 2)]  # fmt: skip
    plan = plan_mission([wp(k, *p, radius=2.0) for k, p in enumerate(survey)], HOME,
                        limits=LIMITS)  # fmt: skip
    assert plan.warnings == ("items 2, 3, 4: the turn starts outside the acceptance radius (the "
                             "vehicle's 10 m turn radius); reached when passed",)  # fmt: skip
    square = plan_mission(_square(), HOME, limits=LIMITS)  # 20 m legs: too short for 10 m
    assert square.warnings[1] == ("items 1, 2: legs too short for the vehicle's 10 m turn "
                                  "radius: turning on 7.9, 7.9 m")  # fmt: skip


def test_a_stored_mission_beyond_the_limits_cannot_be_armed() -> None:
    ap = Autopilot(home=HOME, mission=[wp(0, 0, 0, 5), speed(1, 2.0), wp(2, 100, 0, 5)],
                   limits=LIMITS)  # fmt: skip
    assert ap.arm() == DENIED
    assert "item 1: speed 2.0 m/s above" in ap.events[-1][1]
    ap.set_limits(mission_limits(load_vehicle_params(None), 2.0))  # GDN_UMAX raised
    assert ap.arm() == ACCEPTED


# -- item reached: the vehicle's, as MAVLink means it ----------------------------------------
def _started(items: list[MissionItem]) -> Autopilot:
    ap = Autopilot(home=HOME, mission=items)
    ap.arm()
    assert ap.start_mission(0, 0) == ACCEPTED
    return ap


def test_a_vehicle_passing_wide_of_a_waypoint_reaches_it_at_its_plane() -> None:
    """Before: 'reached' came when the reference passed, whatever the vehicle's distance."""
    items = [wp(0, 0, 0, 5, radius=2.0), wp(1, 40, 0, 5, radius=2.0), wp(2, 80, 0, 5)]
    ap = _started(items)
    plan = ap.plan
    assert plan is not None
    wide = np.array([0.0, 4.2, 0.0, 0.0, 0.0, 0.0])  # 4.2 m to starboard of the track
    ap.step(0.0, plan.sample(0.0).eta_d + wide)
    assert ap.reached == [0] and ap.current == 1  # item 0: past its plane at the start
    for t in np.arange(0.0, 39.9, 0.1):  # the reference is past item 1 at t = 40 s: the
        ap.step(float(t), plan.sample(float(t) - 1.0).eta_d + wide)  # vehicle, 1 s behind
    assert ap.reached == [0]  # not yet: 4.2 m off, and not past its plane
    ap.step(41.05, plan.sample(40.05).eta_d + wide)
    assert ap.reached == [0, 1] and ap.current == 2
    assert ap.events[-1] == (6, "reached item 1, 4.2 m off (passed it, outside its 2 m)")
    near = _started(items)
    assert near.plan is not None
    near.step(0.0, near.plan.sample(0.0).eta_d)
    for t in np.arange(0.0, 38.45, 0.1):
        near.step(float(t), near.plan.sample(float(t)).eta_d)
    assert near.reached == [0, 1]  # on the track: as it enters the sphere, 2 m before it
    text = next(x for _, x in near.events if x.startswith("reached item 1"))
    assert text in ("reached item 1, 2.0 m off (within its 2 m)",
                    "reached item 1, 1.9 m off (within its 2 m)")  # fmt: skip


def test_a_sharp_turn_is_not_reached_from_the_incoming_leg() -> None:
    # 143 deg at item 1: a vehicle still on the first leg is past the plane normal to the
    # outgoing leg long before the waypoint; it is not past the bisector's.
    items = [wp(0, 0, 0, 5, radius=2.0), wp(1, 100, 0, 5, radius=2.0), wp(2, 60, 30, 5)]
    ap = _started(items)
    ap.step(0.0, np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0]))
    for x in np.arange(0.0, 97.5, 0.5):
        ap.step(x, np.array([x, 0.0, 5.0, 0.0, 0.0, 0.0]))
    assert ap.reached == [0]
    ap.step(98.5, np.array([98.5, 0.0, 5.0, 0.0, 0.0, 0.0]))
    assert ap.reached == [0, 1]


def test_items_are_reached_in_order_and_the_mission_waits_for_the_vehicle() -> None:
    items = [wp(0, 0, 0, 5), wp(1, 20, 0, 5), wp(2, 40, 0, 5), wp(3, 60, 0, 5)]
    ap = _started(items)
    ap.step(0.0, np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0]))
    ap.step(1.0, np.array([45.0, 3.0, 5.0, 0.0, 0.0, 0.0]))  # past items 1 and 2 at once
    assert ap.reached == [0, 1, 2]
    texts = [x for _, x in ap.events if x.startswith("reached")]
    assert texts[1:] == ["reached item 1, 25.2 m off (passed it, outside its 1 m)",
                         "reached item 2, 5.8 m off (passed it, outside its 1 m)"]  # fmt: skip
    for t in np.arange(2.0, 120.0, 1.0):  # the reference would end at 60 s; the vehicle lags
        ref = ap.step(float(t), np.array([50.0, 3.0, 5.0, 0.0, 0.0, 0.0]))
    assert not ap.complete and ap.mode == Mode.MISSION and ap.current == 3
    # On its leash, the reference has stopped stop_m ahead of the vehicle, short of the end.
    assert ref is not None
    assert ref.eta_d[0] == pytest.approx(50.0 + MISSION_LEASH.stop_m, abs=0.1)
    assert np.abs(ref.eta_d_dot).max() < 1e-3  # waiting, all but stopped
    ap.step(121.0, np.array([60.5, 3.0, 5.0, 0.0, 0.0, 0.0]))  # comes round past the last
    assert ap.reached == [0, 1, 2, 3] and not ap.complete  # the reference is still to finish
    t = 121.0
    while not ap.complete and t < 150.0:  # it picks up pace (0.2 /s) and runs out its 2 m
        t += 0.5
        ap.step(t, np.array([60.5, 3.0, 5.0, 0.0, 0.0, 0.0]))
    assert ap.mode == Mode.HOLD and ap.mission_state == COMPLETE and t < 130.0, t


def test_the_leash_slows_the_reference_by_the_lag_and_keeps_its_velocity_continuous() -> None:
    """A vehicle 5 m behind (halfway from free_m to stop_m) gets a reference at half pace,
    reached at the pace rate, velocity scaled with it; one back on the reference, full pace."""
    leash = MISSION_LEASH
    assert leash.pace(leash.free_m) == 1.0 and leash.pace(leash.stop_m) == 0.0
    assert leash.pace(0.5 * (leash.free_m + leash.stop_m)) == pytest.approx(0.5)
    assert leash.pace(-10.0) == 1.0 and leash.pace(100.0) == 0.0
    items = [wp(0, 0, 0, 5), wp(1, 200, 0, 5)]
    ap = _started(items)
    ap.step(0.0, np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0]))
    half = 0.5 * (leash.free_m + leash.stop_m)
    dt, x_ref, speeds = 0.01, 0.0, []
    for k in range(1, 4000):  # the vehicle kept 5 m behind where the reference was
        ref = ap.step(k * dt, np.array([x_ref - half, 0.0, 5.0, 0.0, 0.0, 0.0]))
        assert ref is not None
        x_ref = float(ref.eta_d[0])
        speeds.append(float(ref.eta_d_dot[0]))
    assert speeds[0] == pytest.approx(1.0, abs=0.01)  # the default speed, its pace just easing
    steps = np.abs(np.diff(speeds))
    assert steps.max() <= leash.pace_rate_per_s * dt * 1.0 + 1e-9  # 1 m/s: no jump in velocity
    assert speeds[-1] == pytest.approx(0.5 * speeds[0], rel=0.02)
