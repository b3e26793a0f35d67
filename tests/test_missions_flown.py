"""Issue 12: harsh missions flown over MAVLink, judged on the simulator's ground truth.

Each mission of ``tests/data/missions/`` is flown as an operator would: ``auv-sim`` in lockstep
(the Scenario 2 disturbance, seed 1, from rest at 2 m heading north, its truth log on) and
``auv-controller`` as processes, the mission uploaded through the mission protocol, armed and
started (MISSION_START) before the simulator's first state, so that it begins at t = 0 and every
run flies the same, then a wait on simulated time until MISSION_CURRENT says complete. The
flights run at once, one controller + simulator pair to a core in turn.

They are judged on the truth log against the straight lines between the waypoints as planned,
not against the controller's own reference: for each leg, away from the corners (farther than
``max(acceptance radius, 1.5 x minimum turn radius)`` from every waypoint, and later than
``JOIN_S`` after the start, while the vehicle joins the path), the cross-track error (the
horizontal distance to the leg's line) RMS, and on level legs the depth error |z - z_leg| RMS
and the pitch oscillation, the amplitude (p99 - p1) / 2 of theta less its linear trend. Every
judged leg must be within the issue's bounds. A mission that misses one is a strict xfail
(``XFAIL``) whose reason gives what was measured; each test prints its table of legs (``-s``),
and a failure shows it.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import Pair, PairSpec, StartPairs

from auv_core.kinematics import FloatArray
from auv_core.link.commands import ARM_DISARM, MISSION_START
from auv_core.link.mission_client import upload
from auv_core.mission.files import read_mission
from auv_core.mission.items import MissionItem
from auv_core.mission.planner import DEFAULT_HOME, MissionPlan, mission_limits, plan_mission
from auv_core.vehicle import load_vehicle_params
from controller_service.gains import load_gains
from vehicle_sim.truthlog import read_table

MISSIONS_DIR = Path(__file__).parent / "data" / "missions"
LIMITS = mission_limits(load_vehicle_params(), load_gains().guidance.u_max_m_s)
ACCEPTED, MISSION_STATE_COMPLETE = 0, 5
INITIAL_ETA = "0,0,2,0,0,0"  # at rest on the first waypoint of every mission, heading north

# The bounds.
CROSS_TRACK_RMS_M = 0.5
DEPTH_RMS_M = 0.25
PITCH_OSC_DEG = 3.0
# Where a leg is judged.
JOIN_S = 30.0  # after the start, while the vehicle joins the path
CORNER_TURN_RADII = 1.5  # a corner's region: 1.5 min turn radii, or its acceptance radius
LEVEL_TOL_M = 1e-6  # a leg whose ends differ less in depth is level
MIN_JUDGED_S = 1.0  # a leg with less than this judged is too short to judge
# In simulated time: the mission must be complete by its planned duration and this much more.
LATE_FRACTION, LATE_S = 0.2, 60.0


@dataclass(frozen=True)
class LegMetrics:
    """One judged leg, from waypoint ``leg`` to ``leg + 1`` (0-based path points)."""

    leg: int
    level: bool
    seconds: float  # judged span
    cross_track_rms_m: float
    cross_track_mean_m: float  # to starboard +: how much of the RMS is a steady offset
    depth_rms_m: float | None  # level legs only
    pitch_osc_deg: float | None  # level legs only


def corner_radii(plan: MissionPlan, min_turn_radius_m: float) -> FloatArray:
    """The radius round each waypoint within which the vehicle is in a corner, not on a leg."""
    acc = np.asarray(plan.acceptance_m, dtype=np.float64)
    return np.maximum(acc, CORNER_TURN_RADII * min_turn_radius_m)


def judge(
    truth: dict[str, FloatArray],
    points: FloatArray,
    radii: FloatArray,
    window: tuple[float, float],
) -> list[LegMetrics]:
    """The metrics of every leg with at least ``MIN_JUDGED_S`` judged, from a truth log.

    ``points``: (n, 3) north, east, down of the waypoints; ``radii``: (n,) the corner region
    round each; ``window``: the simulated times (start, end) to judge, the join excluded by
    the caller. A sample belongs to the leg nearest it in 3-D and is judged when it is outside
    every corner region.
    """
    t = truth["t_s"]
    keep = (t >= window[0]) & (t <= window[1])
    t = t[keep]
    p = np.column_stack([truth["x_m"], truth["y_m"], truth["z_m"]])[keep]
    theta = truth["theta_rad"][keep]
    a, b = points[:-1], points[1:]
    seg = b - a
    length = np.linalg.norm(seg, axis=1)
    u = seg / length[:, None]
    # Distance of every sample to every leg's segment: (samples, legs).
    s = np.einsum("ilk,lk->il", p[:, None, :] - a[None, :, :], u)
    s_clip = np.clip(s, 0.0, length[None, :])
    foot = a[None, :, :] + s_clip[:, :, None] * u[None, :, :]
    nearest = np.argmin(np.linalg.norm(p[:, None, :] - foot, axis=2), axis=1)
    to_wp = np.linalg.norm(p[:, None, :] - points[None, :, :], axis=2)
    clear = np.all(to_wp > radii[None, :], axis=1)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    out = []
    for k in range(len(seg)):
        on = clear & (nearest == k)
        if np.count_nonzero(on) * dt < MIN_JUDGED_S:
            continue
        h = seg[k, :2] / np.linalg.norm(seg[k, :2])  # every leg here moves horizontally
        rel = p[on, :2] - a[k, :2]
        cross = rel[:, 1] * h[0] - rel[:, 0] * h[1]  # to starboard of the leg: +
        level = abs(float(seg[k, 2])) < LEVEL_TOL_M
        depth = pitch = None
        if level:
            depth = _rms(p[on, 2] - a[k, 2])
            th = theta[on]
            trend = np.polyval(np.polyfit(t[on], th, 1), t[on])
            lo, hi = np.percentile(th - trend, [1.0, 99.0])
            pitch = math.degrees(float(hi - lo) / 2.0)
        out.append(LegMetrics(k, level, float(np.count_nonzero(on) * dt), _rms(cross),
                              float(np.mean(cross)), depth, pitch))  # fmt: skip
    return out


def _rms(x: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def failures(legs: Sequence[LegMetrics]) -> list[str]:
    """Each bound a leg misses: "leg 3 cross-track 0.62 m RMS > 0.5"."""
    out = []
    for m in legs:
        name = f"leg {m.leg}-{m.leg + 1}"
        if m.cross_track_rms_m >= CROSS_TRACK_RMS_M:
            out.append(f"{name} cross-track {m.cross_track_rms_m:.3f} m RMS >= "
                       f"{CROSS_TRACK_RMS_M}")  # fmt: skip
        if m.depth_rms_m is not None and m.depth_rms_m >= DEPTH_RMS_M:
            out.append(f"{name} depth {m.depth_rms_m:.3f} m RMS >= {DEPTH_RMS_M}")
        if m.pitch_osc_deg is not None and m.pitch_osc_deg >= PITCH_OSC_DEG:
            out.append(f"{name} pitch oscillation {m.pitch_osc_deg:.2f} deg >= {PITCH_OSC_DEG}")
    return out


def table(name: str, legs: Sequence[LegMetrics]) -> str:
    rows = [f"{name}: leg, level, judged s, cross-track RMS m (mean), depth RMS m, pitch osc deg"]
    for m in legs:
        depth = f"{m.depth_rms_m:.3f}" if m.depth_rms_m is not None else "-"
        pitch = f"{m.pitch_osc_deg:.2f}" if m.pitch_osc_deg is not None else "-"
        rows.append(f"  {m.leg}-{m.leg + 1}  {'level' if m.level else 'slope'}  "
                    f"{m.seconds:6.1f}  {m.cross_track_rms_m:.3f} ({m.cross_track_mean_m:+.3f})  "
                    f"{depth}  {pitch}")  # fmt: skip
    return "\n".join(rows)


# -- the judge on known truth ---------------------------------------------------------------------
Series = Callable[[FloatArray], FloatArray]


def _synthetic(
    points: FloatArray, speed: float, offset: Series, dz: float, theta: Series
) -> dict[str, FloatArray]:
    """A truth log along ``points`` at ``speed``: ``offset(t)`` to starboard, ``dz`` deeper."""
    dt = 0.01
    pieces = []
    t0 = 0.0
    for a, b in itertools.pairwise(points):
        length = float(np.linalg.norm(b - a))
        tt = np.arange(0.0, length / speed, dt)
        u = (b - a) / length
        right = np.array([-u[1], u[0], 0.0]) / np.linalg.norm(u[:2])
        pos = a + np.outer(tt * speed, u) + np.outer(offset(t0 + tt), right) + [0.0, 0.0, dz]
        pieces.append(np.column_stack([t0 + tt, pos]))
        t0 += length / speed
    rows = np.vstack(pieces)
    return {"t_s": rows[:, 0], "x_m": rows[:, 1], "y_m": rows[:, 2], "z_m": rows[:, 3],
            "theta_rad": theta(rows[:, 0])}  # fmt: skip


SQUARE = np.array([[0.0, 0.0, 5.0], [100.0, 0.0, 5.0], [100.0, 100.0, 5.0], [40.0, 100.0, 9.0]])


def test_the_judge_measures_a_known_offset_depth_error_and_pitch_swing() -> None:
    """0.3 m to starboard, 0.2 m deep, pitch a trend and a 2 deg swing: the judge says exactly so.

    The swing is a cosine even about the middle of each level leg's judged span, over whole
    periods, so the linear detrend takes nothing from it: (p99 - p1) / 2 = 2 sin(0.49 pi) deg.
    """

    def theta(t: FloatArray) -> FloatArray:
        return 0.01 + 1e-4 * t + math.radians(2.0) * np.cos(2 * math.pi * (t - 57.5) / 5.0)

    truth = _synthetic(SQUARE, 1.0, lambda t: np.full_like(t, 0.3), 0.2, theta)
    legs = judge(truth, SQUARE, np.full(4, 15.0), (JOIN_S, math.inf))
    assert [m.leg for m in legs] == [0, 1, 2]
    assert [m.level for m in legs] == [True, True, False]
    for m in legs:
        assert m.cross_track_rms_m == pytest.approx(0.3, abs=1e-9)
        assert m.cross_track_mean_m == pytest.approx(0.3, abs=1e-9)
    # The join and the corner regions are left out: leg 0 from 30 s on, until 15 m short of
    # its end (85 s); leg 1 from 15 m past its start to 15 m short of its end (115-185 s).
    assert legs[0].seconds == pytest.approx(100.0 - 30.0 - 15.0, abs=0.05)
    assert legs[1].seconds == pytest.approx(100.0 - 2 * 15.0, abs=0.05)
    for m in legs[:2]:
        assert m.depth_rms_m == pytest.approx(0.2, abs=1e-9)
        assert m.pitch_osc_deg == pytest.approx(2.0 * math.sin(0.49 * math.pi), rel=2e-3)
    assert legs[2].depth_rms_m is None and legs[2].pitch_osc_deg is None
    assert failures(legs) == []


def test_the_judge_names_the_leg_and_the_metric_that_misses() -> None:
    """A 0.7 m sine sway: cross-track RMS 0.7 / sqrt(2) = 0.495 m, just inside the bound; a
    0.8 m one (0.566 m) and 0.3 m too deep are outside, and each miss names its leg."""
    radii = np.full(4, 15.0)

    def sway(amplitude: float) -> Series:
        return lambda t: amplitude * np.sin(2 * math.pi * t / 5.0)

    inside = judge(_synthetic(SQUARE, 1.0, sway(0.7), 0.0, np.zeros_like), SQUARE, radii,
                   (0.0, math.inf))  # fmt: skip
    # Whole periods on the level legs; the sloped leg's 30.1 s span nearly.
    assert [m.cross_track_rms_m for m in inside] == pytest.approx([0.7 / math.sqrt(2)] * 3,
                                                                   rel=3e-3)  # fmt: skip
    assert failures(inside) == []
    outside = judge(_synthetic(SQUARE, 1.0, sway(0.8), 0.3, np.zeros_like), SQUARE, radii,
                    (0.0, math.inf))  # fmt: skip
    assert [" ".join(f.split()[:3]) for f in failures(outside)] == [
        "leg 0-1 cross-track", "leg 0-1 depth", "leg 1-2 cross-track", "leg 1-2 depth",
        "leg 2-3 cross-track",
    ]  # fmt: skip
    assert failures(outside)[0] == "leg 0-1 cross-track 0.566 m RMS >= 0.5"


# -- the flights ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Mission:
    name: str
    items: list[MissionItem]
    plan: MissionPlan

    @classmethod
    def load(cls, name: str) -> Mission:
        items = read_mission(MISSIONS_DIR / f"{name}.toml")
        return cls(name, items, plan_mission(items, DEFAULT_HOME, limits=LIMITS))


@dataclass
class Flight:
    mission: Mission
    pair: Pair
    t_start: float | None = None  # simulated time of the mission clock's start
    complete: bool = False  # MISSION_CURRENT said so
    t_done: float | None = None  # simulated time of the first state after it did
    t_sim: float = 0.0  # the latest simulated time seen
    reached: list[int] = field(default_factory=list)  # MISSION_ITEM_REACHED, as they came
    reached_said: list[int] = field(default_factory=list)  # the "reached item N" STATUSTEXTs
    seen: int = 0  # messages of the session taken in
    wall_s: float = 0.0
    error: str | None = None  # why it did not complete, if it did not


def _ready(mission: Mission) -> Callable[[Pair], None]:
    """Upload ``mission`` through the mission protocol, arm and start it."""

    def prepare(pair: Pair) -> None:
        upload(pair.session.ep, mission.items)
        for cmd, params in ((ARM_DISARM, (1.0,)), (MISSION_START, (0.0, 0.0))):
            result = pair.session.command(cmd, *params)
            assert result == ACCEPTED, (mission.name, cmd, pair.session.texts[-3:])

    return prepare


def _fly_all(pairs: list[Pair], missions: list[Mission], wall_deadline: float) -> list[Flight]:
    """Wait on simulated time until each mission completes; stop each pair when it has."""
    flights = [Flight(m, p) for m, p in zip(missions, pairs, strict=True)]
    wall0 = time.monotonic()
    flying = list(flights)
    while flying:
        for f in list(flying):
            try:
                _follow(f)
                if time.monotonic() > wall_deadline:
                    raise AssertionError(f"stalled: the wall deadline passed at simulated t = "
                                         f"{f.t_sim:.0f} s")  # fmt: skip
            except AssertionError as exc:
                f.error = f"{exc}; reached {f.reached}; logs in {f.pair.spec.workdir}"
            if f.t_done is not None or f.error is not None:
                f.wall_s = time.monotonic() - wall0
                f.pair.stop()  # frees its core for the flights still going
                flying.remove(f)
    return flights


def _follow(f: Flight) -> None:
    """Take in what the flight's ground station received since the last call."""
    session = f.pair.session
    session.poll(0.02)
    for msg in session.got[f.seen :]:
        kind = msg.get_type()
        if kind == "LOCAL_POSITION_NED":
            f.t_sim = max(f.t_sim, msg.time_boot_ms / 1000.0)
            if f.complete and f.t_done is None:
                f.t_done = f.t_sim  # the first state sent after the news: no earlier
        elif kind == "MISSION_ITEM_REACHED":
            f.reached.append(int(msg.seq))
        elif kind == "MISSION_CURRENT" and msg.mission_state == MISSION_STATE_COMPLETE:
            f.complete = True  # it carries no time
    f.seen = len(session.got)
    for text in session.texts:
        if f.t_start is None and text.startswith("mission clock started at t ="):
            f.t_start = float(text.split("=", 1)[1].split()[0].rstrip(","))
        # The event is said at once; MISSION_CURRENT streams at 1 Hz of wall time, hundreds of
        # simulated seconds apart in lockstep, so waiting for it alone can outlast the run.
        if text.startswith("mission complete"):
            f.complete = True
    f.reached_said = [int(text.split()[2].rstrip(",")) for text in session.texts
                      if text.startswith("reached item ")]  # fmt: skip
    f.pair.check_alive()
    if f.t_start is not None and f.t_done is None:
        late = f.t_start + (1.0 + LATE_FRACTION) * f.mission.plan.duration_s + LATE_S
        assert f.t_sim < late, (f"not complete {f.t_sim - f.t_start:.0f} s into a "
                                f"{f.mission.plan.duration_s:.0f} s mission")  # fmt: skip


# The missions, and what each measured when it missed a bound (issue 12's report).
SLOW: set[str] = set()
XFAIL: dict[str, str] = {}
NAMES = ["depth_step", "steep_dive_climb", "long_legs", "tight_turns", "lawnmower"]


def _param(name: str) -> Any:
    marks = []
    if name in SLOW:
        marks.append(pytest.mark.slow)
    if name in XFAIL:
        marks.append(pytest.mark.xfail(strict=True, reason=XFAIL[name]))
    return pytest.param(name, marks=marks, id=name)


@pytest.fixture(scope="module")
def flights(
    request: pytest.FixtureRequest,
    lockstep_pairs: StartPairs,
    scaled: Callable[[float], float],
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[str, Flight]:
    """Every mission whose test was selected, flown at once."""
    selected = {item.callspec.params["name"] for item in request.session.items
                if isinstance(item, pytest.Function) and item.module is request.module
                and hasattr(item, "callspec") and "name" in item.callspec.params}  # fmt: skip
    missions = [Mission.load(n) for n in NAMES if n in selected]
    root = tmp_path_factory.mktemp("flown")
    specs = []
    for m in missions:
        # The pair is stopped as soon as the flight completes: a long run costs nothing, and
        # the telemetry that says so arrives a wall-time period, many simulated seconds, late.
        duration = (1.0 + LATE_FRACTION) * m.plan.duration_s + LATE_S + 600.0
        specs.append(PairSpec(root / m.name, sim_args=(
            "--scenario", "2", "--seed", "1", "--initial-state", INITIAL_ETA,
            "--duration", f"{duration:.0f}"), prepare=_ready(m)))  # fmt: skip
    pairs = lockstep_pairs(specs)
    # In lockstep a pair runs many times faster than real time; 1 s of wall per 2 s of
    # simulation, for all at once, is the allowance of a stall, not the expected pace.
    simulated = sum(m.plan.duration_s for m in missions)
    deadline = time.monotonic() + scaled(60.0 + 0.5 * simulated)
    return {f.mission.name: f for f in _fly_all(pairs, missions, deadline)}


@pytest.mark.parametrize("name", [_param(n) for n in NAMES])
def test_a_mission_flown_over_mavlink_holds_the_lines_between_its_waypoints(
    name: str, flights: dict[str, Flight]
) -> None:
    f = flights[name]
    plan = f.mission.plan
    assert f.error is None, f.error
    assert f.t_start is not None and f.t_done is not None
    # Every waypoint, in order. Each is said twice, in a MISSION_ITEM_REACHED and in a
    # STATUSTEXT, and over UDP either may not arrive: one lawnmower flight lacked the
    # MISSION_ITEM_REACHED of item 7 that its controller's log says it reached.
    assert f.reached == sorted(f.reached) and f.reached_said == sorted(f.reached_said)
    assert sorted(set(f.reached) | set(f.reached_said)) == list(plan.seqs), f
    truth = read_table(f.pair.truth)
    assert truth["t_s"][-1] >= f.t_done - 0.5  # the log covers the mission
    # Up to the reference's end: the mission completes no earlier (the vehicle has reached
    # the last item by then), and MISSION_CURRENT, streamed at 1 Hz of wall time, says so
    # tens of simulated seconds late, into the hold orbit that follows.
    end = f.t_start + plan.duration_s
    assert f.t_done >= end
    legs = judge(truth, plan.points, corner_radii(plan, LIMITS.min_turn_radius_m),
                 (f.t_start + JOIN_S, end))  # fmt: skip
    report = (f"{table(name, legs)}\n  flown in {f.t_done - f.t_start:.0f} s simulated, "
              f"{f.wall_s:.0f} s of wall time")  # fmt: skip
    print(f"\n{report}")
    n_legs = len(plan.points) - 1
    assert len(legs) >= n_legs // 2, f"only {[m.leg for m in legs]} of {n_legs} legs judged"
    missed = failures(legs)
    assert not missed, "; ".join(missed) + "\n" + report
