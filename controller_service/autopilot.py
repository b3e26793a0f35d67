"""The vehicle's modes and what each one follows: a pure state machine between commands and law.

The modes (controller_service/modes.py holds their table: wire numbers, standard modes, names):

* ``MANUAL``, the stop mode: no reference, the safe output (zero thrust, rudder and masses
  centred). The mode at boot.
* ``HOLD``: an orbit of ``hold_radius_m`` at ``hold_speed_m_s`` from where the vehicle is,
  at its depth, turning to starboard. An underactuated torpedo cannot hover; circling is how it
  stays put. A mission that ends, or is replaced while running, falls back to it. Holding
  during a mission is its pause: the mission keeps its progress (the current item).
* ``MISSION``: the active mission's trajectory (auv_core/mission/planner.py), from the
  current item; from where the vehicle is, by a transit leg, when that item's point is more
  than ``TRANSIT_M`` away (closer, the reference starts on the path and the law closes the
  gap, as in the paper's scenarios). With ``--scenario`` the paper's analytic reference is
  followed instead. Mission mode after a pause resumes from the current item; after the
  mission has completed it starts it again from item 0.
* ``RTL``: back to home (the NED origin) at the present depth, then up to the surface along
  the heading it arrived on, then the safe output at the surface (a vehicle on the surface
  is one that can be recovered, and a low battery, which calls :meth:`Autopilot.
  return_to_launch`, should not orbit at depth until it is flat).
* ``SURFACE``: up to the surface along the present heading, then the safe output.
* ``GOTO`` (DO_REPOSITION): to a point at a depth (the present one unless given), then an
  orbit of ``hold_radius_m`` centred on the point. It enters the orbit on its tangent (the
  transit ends on the circle, heading along it); from closer than ``GOTO_NEAR`` radii it
  goes to the point itself and orbits through it.

RTL, surface and goto are planned with the mission planner (synthetic NAV_WAYPOINT and
DO_CHANGE_SPEED items), so the vehicle's limits apply to them as to a mission: a point out of
range or depth, or a leg steeper than the vehicle climbs, is refused (DENIED, with why). The
surface is ``min_depth_m`` of the limits (0 without), reached at ``SURFACE_CLIMB`` of the
vehicle's steepest climb. A speed change (DO_CHANGE_SPEED) applies to what is followed now
(a mission's legs from here to the next speed item, an orbit, a transit) until the next mode
change, as the spec says.

Nothing moves unless armed. Arming in a mode starts that mode's reference at the next state
(RTL, surface and goto are taken only while armed: they act from where the vehicle is);
MISSION_START sets the first item and enters MISSION (armed only); DO_SET_MISSION_CURRENT
moves the current item and, while a mission runs, restarts its reference from that item.
Whenever a new reference starts, ``fresh`` tells the caller to reset the law's memory (its
integrals and fractional history belong to the old reference).

``step(t, eta)`` is called once per state with the simulation time; it returns the reference
sample to follow or None for the safe output, and records what happened in ``events``
(severity, text) and ``reached`` (item seqs for MISSION_ITEM_REACHED).

Item reached, as MAVLink means it: the *vehicle* reaches the item it is heading for (the
current item) when it is within the item's acceptance radius, or once it is past the plane
through the waypoint normal to the bisector of its legs (it missed the sphere:
:meth:`MissionPlan.passed`); the STATUSTEXT gives its distance from the waypoint then.
Items are reached in order, several in one state if need be. The reference runs on its own
time law meanwhile, on a leash (:class:`Leash`): it slows, and waits, when the vehicle falls
more than ``free_m`` behind it. The mission is complete once the vehicle has reached its last
item and the reference has finished (any dwell there included). A vehicle that lags never completes
early: the reference waits at the last point, the vehicle comes round to it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.mission.errors import MissionError
from auv_core.mission.items import Command, Frame, MissionItem, xy_to_int
from auv_core.mission.planner import (
    DEFAULT_HOLD_RADIUS_M,
    DEFAULT_SPEED,
    NO_LIMITS,
    Home,
    MissionLimits,
    MissionPlan,
    plan_mission,
)
from auv_core.trajectories import Reference, ReferenceSample, tangent_attitude
from controller_service.modes import Mode

__all__ = ["Autopilot", "Mode", "Orbit"]

# MAV_RESULT values (kept here so this module stays free of the wire).
ACCEPTED, TEMPORARILY_REJECTED, DENIED, FAILED = 0, 1, 2, 4
# MAV_SEVERITY values.
CRITICAL, ERROR, WARNING, NOTICE, INFO = 2, 3, 4, 5, 6
# MISSION_STATE values of MISSION_CURRENT.
NO_MISSION, NOT_STARTED, ACTIVE, PAUSED, COMPLETE = 1, 2, 3, 4, 5


TRANSIT_M = 20.0  # m: farther than this from a mission's start, go there first
SURFACE_CLIMB = 0.75  # of the vehicle's steepest climb: the climb to the surface
SURFACE_DONE_M = 0.5  # m: at most this deep is at the surface already
GOTO_NEAR = 1.2  # orbit radii: closer to a goto's point, orbit through it, not round it
GUIDED = (Mode.RTL, Mode.SURFACE, Mode.GOTO)  # the modes that follow a plan of their own


@dataclass(frozen=True)
class Orbit:
    """A horizontal circle at constant speed and depth: what the vehicle holds on.

    It starts at ``start`` (north, east, down) heading ``psi0`` and turns to starboard, so
    the vehicle enters it without a jump: centre = start + R (-sin psi0, cos psi0).
    """

    start: tuple[float, float, float]
    psi0: float
    radius_m: float = DEFAULT_HOLD_RADIUS_M
    speed_m_s: float = 1.0

    def sample(self, t: float) -> ReferenceSample:
        r, v = self.radius_m, self.speed_m_s
        cn = self.start[0] - r * math.sin(self.psi0)
        ce = self.start[1] + r * math.cos(self.psi0)
        w = v / r
        phi = self.psi0 - math.pi / 2.0 + w * t
        c, s = math.cos(phi), math.sin(phi)
        vel = np.array([-v * s, v * c, 0.0])
        acc = np.array([-v * w * c, -v * w * s, 0.0])
        theta, psi, theta_dot, psi_dot = tangent_attitude(vel, acc)
        eta_d = np.array([cn + r * c, ce + r * s, self.start[2], 0.0, theta, psi])
        eta_d_dot = np.array([vel[0], vel[1], 0.0, 0.0, theta_dot, psi_dot])
        return ReferenceSample(eta_d=eta_d, eta_d_dot=eta_d_dot, p_ddot=acc)


@dataclass(frozen=True)
class Leash:
    """How far a mission's reference may run ahead of the vehicle before it waits.

    A mission's reference is a time law; a vehicle that falls behind it (from rest at the
    start, against a current, at a leg speed near GDN_UMAX where the guidance has nothing
    left to catch up with) would otherwise follow a point metres ahead of it, and round a
    corner that point's chord cuts inside the turn. So the mission clock is governed by the
    along-track lag (the vehicle's distance behind the reference, along its direction of
    travel), as ArduPilot's waypoint leash and the virtual target of path-following laws
    do: at full pace up to ``free_m``, slowing linearly to a stop at ``stop_m``, its pace
    changing by at most ``pace_rate_per_s`` so that the reference's velocity stays
    continuous. Measured (tests/test_missions_flown.py, long_legs at 1.5 m/s from rest): a
    9 m lag at the first corner without it, cross-track 0.98 m RMS on the next leg.
    """

    free_m: float = 2.0
    stop_m: float = 8.0
    pace_rate_per_s: float = 0.2

    def pace(self, lag_m: float) -> float:
        """The pace (0 to 1) the clock heads for at an along-track lag of ``lag_m``."""
        return min(max((self.stop_m - lag_m) / (self.stop_m - self.free_m), 0.0), 1.0)


MISSION_LEASH = Leash()


class _Clocked:
    """A reference started at ``t0`` of simulation time, ``tau0`` into its own time, whose
    clock runs at ``pace`` (1 unless a :class:`Leash` governs it): ``advance`` moves it on
    once per state; ``sample`` scales the derivatives by the pace, as the chain rule says."""

    def __init__(self, ref: Reference, t0: float, tau0: float, leash: Leash | None = None) -> None:
        self.ref, self.leash = ref, leash
        self._t, self._tau, self.pace = t0, tau0, 1.0

    def tau(self, t: float) -> float:
        """The reference's time at ``t`` (on from the last state at the present pace)."""
        return self._tau + self.pace * (t - self._t)

    def advance(self, t: float, eta: FloatArray) -> None:
        dt = t - self._t
        if self.leash is None or dt <= 0.0:  # free-running; or the same state again, or older
            return
        self._tau, self._t = self._tau + self.pace * dt, t
        s = self.ref.sample(self._tau)
        v = s.eta_d_dot[:3]
        speed = float(np.linalg.norm(v))
        target = 1.0  # standing still (a dwell), the reference waits anyway
        if speed > 1e-6:
            lag = float(np.dot(s.eta_d[:3] - np.asarray(eta[:3], dtype=np.float64), v)) / speed
            target = self.leash.pace(lag)
        step = self.leash.pace_rate_per_s * dt
        self.pace = min(max(target, self.pace - step), self.pace + step)

    def sample(self, t: float) -> ReferenceSample:
        s = self.ref.sample(self.tau(t))
        if self.pace == 1.0:
            return s
        return ReferenceSample(eta_d=s.eta_d, eta_d_dot=s.eta_d_dot * self.pace,
                               p_ddot=s.p_ddot * self.pace**2)  # fmt: skip


def _waypoint(point: Sequence[float]) -> MissionItem:
    """A synthetic NAV_WAYPOINT at north, east, down (local frame), default acceptance."""
    frame = Frame.LOCAL_NED
    return MissionItem(seq=0, frame=frame, command=Command.NAV_WAYPOINT, current=0,
                       autocontinue=1, param1=0.0, param2=0.0, param3=0.0, param4=math.nan,
                       x=xy_to_int(float(point[0]), frame), y=xy_to_int(float(point[1]), frame),
                       z=float(point[2]))  # fmt: skip


def _speed_item(seq: int, speed_m_s: float) -> MissionItem:
    """A synthetic DO_CHANGE_SPEED (ground speed) of ``speed_m_s``."""
    return MissionItem(seq=seq, frame=Frame.MISSION, command=Command.DO_CHANGE_SPEED, current=0,
                       autocontinue=1, param1=1.0, param2=speed_m_s, param3=-1.0, param4=0.0,
                       x=0, y=0, z=0.0)  # fmt: skip


def _orbit_entry(here: FloatArray, centre: Sequence[float], radius: float) -> tuple[
        tuple[float, float], float]:  # fmt: skip
    """Where a straight leg from ``here`` meets the starboard circle round ``centre`` on its
    tangent, and the heading there: the point T of the circle with (T - here) normal to
    (T - centre), of the two the one an :class:`Orbit` from T turns round ``centre``."""
    dn, de = float(here[0]) - centre[0], float(here[1]) - centre[1]
    d = math.hypot(dn, de)
    beta, alpha = math.atan2(de, dn), math.acos(min(radius / d, 1.0))
    best: tuple[float, tuple[float, float], float] | None = None
    for side in (1.0, -1.0):
        tn = centre[0] + radius * math.cos(beta + side * alpha)
        te = centre[1] + radius * math.sin(beta + side * alpha)
        psi = math.atan2(te - float(here[1]), tn - float(here[0]))
        miss = math.hypot(tn - radius * math.sin(psi) - centre[0],
                          te + radius * math.cos(psi) - centre[1])  # fmt: skip
        if best is None or miss < best[0]:
            best = (miss, (tn, te), psi)
    assert best is not None
    return best[1], best[2]


@dataclass(frozen=True)
class _Guided:
    """What RTL, surface or goto is to do: the kind, and a goto's point and orbit."""

    mode: Mode
    target: tuple[float, float, float | None] = (0.0, 0.0, None)  # a goto's north, east, depth
    speed_m_s: float | None = None  # a goto's speed (None: the default)
    radius_m: float | None = None  # a goto's orbit radius (None: hold_radius_m)


class Autopilot:
    def __init__(
        self,
        *,
        home: Home,
        mission: Sequence[MissionItem] = (),
        scenario: Reference | None = None,
        autostart: bool = False,
        hold_radius_m: float = DEFAULT_HOLD_RADIUS_M,
        hold_speed_m_s: float = 1.0,
        limits: MissionLimits = NO_LIMITS,
    ) -> None:
        self.home, self.scenario, self.limits = home, scenario, limits
        self.hold_radius_m, self.hold_speed_m_s = hold_radius_m, hold_speed_m_s
        self.armed = False
        self.mode = Mode.MANUAL
        self.intended = Mode.MANUAL  # the mode last commanded (CURRENT_MODE)
        self.current = 0
        self.complete = False
        self.events: list[tuple[int, str]] = []
        self.reached: list[int] = []
        self.fresh = False
        self.speed_m_s: float | None = None  # DO_CHANGE_SPEED's, until the next mode change
        self._items: tuple[MissionItem, ...] = ()
        self._plan: MissionPlan | None = None
        self._run: MissionPlan | None = None  # the plan being followed (may start with a transit)
        self._plan_error: str | None = "no mission"
        self._active: _Clocked | None = None
        self._pending = False  # start the mode's reference at the next state
        self._respeed = False  # rebuild the reference at the next state (a new speed)
        self._next_point = 0
        self._last_item: int | None = None  # MISSION_START's last item, if not the end
        self._guided: _Guided | None = None  # what RTL, surface or goto is doing
        self._after: Orbit | None = None  # a goto's orbit, once its transit is done
        self._paused: _Guided | None = None  # a goto paused (DO_PAUSE_CONTINUE continues it)
        self._stopped = False  # RTL or surface done: the safe output, at the surface
        self._here: tuple[float, FloatArray] | None = None  # the latest (t, eta) stepped
        self.set_mission(mission, quiet=True)
        if autostart:
            self.mode = Mode.MISSION
            self.arm()

    # -- what the ground sees -------------------------------------------------------------
    @property
    def n_items(self) -> int:
        return len(self._items)

    @property
    def items(self) -> tuple[MissionItem, ...]:
        return self._items

    @property
    def mission_state(self) -> int:
        if not self._items:
            return NO_MISSION
        if self.complete:
            return COMPLETE
        if self.mode == Mode.MISSION and self.armed:
            return ACTIVE
        return PAUSED if self._next_point > 0 else NOT_STARTED

    @property
    def following(self) -> bool:
        return self.armed and self.mode != Mode.MANUAL and not self._stopped

    def next_point(self) -> FloatArray | None:
        """North, east, down of the waypoint the vehicle is heading for (None if none): the
        mission's, or the end of a return, climb or goto transit."""
        plan = self._run
        if self.mode in GUIDED and self._active is not None:
            ref = self._active.ref
            if isinstance(ref, MissionPlan):
                return np.asarray(ref.points[-1])
            return None
        if plan is None or self.scenario is not None or self.mode != Mode.MISSION:
            return None
        for seq, point in zip(plan.seqs, plan.points, strict=True):
            if seq >= self.current:
                return np.asarray(point)
        return None

    def path_ahead(self, t: float, horizon_s: float = 1000.0, step_s: float = 1.0) -> FloatArray:
        """Points (n, 3) of the reference being followed from ``t`` on: to a mission's end,
        one lap of an orbit, or ``horizon_s`` of an analytic reference (for telemetry)."""
        active = self._active
        if active is None:
            return np.zeros((0, 3))
        span = horizon_s
        if isinstance(active.ref, Orbit):
            span = 2.0 * np.pi * active.ref.radius_m / active.ref.speed_m_s
        elif isinstance(active.ref, MissionPlan):
            span = max(active.ref.duration_s - active.tau(t), 0.0)
            if math.isinf(span):  # it ends on an unlimited loiter
                span = horizon_s
        times = t + np.arange(0.0, span + step_s, step_s)
        return np.array([active.sample(float(u)).eta_d[:3] for u in times])

    def position(self) -> FloatArray | None:
        """North, east, down of the latest state (None before the first)."""
        return None if self._here is None else np.asarray(self._here[1][:3])

    def _say(self, text: str, severity: int = INFO) -> None:
        self.events.append((severity, text))

    # -- the mission -------------------------------------------------------------------------
    def set_mission(self, items: Sequence[MissionItem], *, quiet: bool = False) -> None:
        """A new active mission (an accepted upload, a clear, or the stored one at boot)."""
        self._items = tuple(items)
        self.current, self.complete, self._next_point, self._last_item = 0, False, 0, None
        self._run = None
        self._replan(quiet=quiet)
        if self.mode == Mode.MISSION and self.scenario is None and self.following:
            self._say("mission replaced: holding; start it to follow", NOTICE)
            self._enter(Mode.HOLD)

    def restore_progress(self, current: int) -> None:
        """The stored mission's progress after a restart: it resumes from item ``current``
        once armed and started (a mission start or mission mode); it boots disarmed."""
        if not 0 <= current < self.n_items:
            return
        self.current = current
        plan = self._plan
        if plan is not None:
            self._next_point = plan.point_of_item(current)

    def set_limits(self, limits: MissionLimits) -> None:
        """New vehicle limits (e.g. GDN_UMAX changed): they apply from the next start."""
        self.limits = limits
        self._replan(quiet=False)

    def _replan(self, *, quiet: bool) -> None:
        self._plan, self._plan_error = None, "no mission"
        if not self._items:
            return
        try:
            self._plan = plan_mission(self._items, self.home, limits=self.limits)
            self._plan_error = None
        except MissionError as exc:
            self._plan_error = str(exc)
            if not quiet:
                self._say(f"mission cannot be followed: {exc}", WARNING)
            return
        if not quiet:
            for text in self._plan.warnings:
                self._say(text, WARNING)

    @property
    def plan(self) -> MissionPlan | None:
        return self._plan

    @property
    def run(self) -> MissionPlan | None:
        """The plan being followed: ``plan``, or one from the current item with a transit."""
        return self._run

    @property
    def armable(self) -> bool:
        """Arming would be accepted now: there is a path to follow (SYS_STATUS's pre-arm
        check)."""
        return self._mission_ready() is None

    def _mission_ready(self) -> str | None:
        """None if MISSION mode has something to follow, else why not."""
        if self.scenario is not None:
            return None
        return self._plan_error

    # -- commands: each returns a MAV_RESULT -------------------------------------------------
    def arm(self) -> int:
        why = self._mission_ready()
        if why is not None:
            self._say(f"arming refused: {why} (upload a mission or use --scenario)", WARNING)
            return DENIED
        if not self.armed:
            self.armed = True
            self._say("armed")
            if self.mode in GUIDED:  # what it was doing was from where it was then
                self._say(f"{self.mode.name.lower()} ended by the disarm: holding", NOTICE)
                self.mode = self.intended = Mode.HOLD
            self._enter(self.mode)
        return ACCEPTED

    def disarm(self) -> int:
        if self.armed:
            self.armed = False
            self._active, self._pending = None, False
            self._say("disarmed")
        return ACCEPTED

    def set_mode(self, mode: int) -> int:
        """Enter ``mode`` (a :class:`Mode`) as commanded (DO_SET_MODE, the standard modes)."""
        try:
            new = Mode(mode)
        except ValueError:
            self._say(f"mode {mode} unknown", WARNING)
            return DENIED
        if new == Mode.GOTO:
            self._say("goto needs a point: send DO_REPOSITION", WARNING)
            return DENIED
        if new == Mode.RTL:
            return self._guide(_Guided(Mode.RTL), "return to launch", intended=True)
        if new == Mode.SURFACE:
            return self._guide(_Guided(Mode.SURFACE), "surface", intended=True)
        if new == Mode.MISSION:
            why = self._mission_ready()
            if why is not None:
                self._say(f"mission mode refused: {why}", WARNING)
                return DENIED
            if self.complete:
                self.current, self.complete, self._next_point = 0, False, 0
        self.intended = new
        if new != self.mode:
            if new == Mode.HOLD and self.mode == Mode.MISSION and self.following:
                self._say(f"mission paused at item {self.current}: holding")
            elif new == Mode.MISSION and self._next_point > 0:
                self._say(f"mission resumed at item {self.current}")
            else:
                self._say(f"mode {new.name.lower()}")
            self._enter(new)
        return ACCEPTED

    def return_to_launch(self, why: str) -> int:
        """Return to home at the present depth, then surface (module docstring); a MAV_RESULT.

        For a failsafe: the mode last commanded (CURRENT_MODE's intended mode) stays as it
        was. TEMPORARILY_REJECTED while disarmed or before the first state."""
        return self._guide(_Guided(Mode.RTL), f"return to launch ({why})", intended=False)

    def surface(self, why: str) -> int:
        """Climb to the surface along the present heading, then the safe output (module
        docstring); a MAV_RESULT. For a failsafe, as :meth:`return_to_launch`."""
        return self._guide(_Guided(Mode.SURFACE), f"surface ({why})", intended=False)

    def goto(self, north: float, east: float, depth: float | None, *,
             speed_m_s: float | None = None, radius_m: float | None = None) -> int:  # fmt: skip
        """DO_REPOSITION: to (north, east) at ``depth`` (None: the present one), at
        ``speed_m_s`` (None: the default), then orbit the point (``radius_m``, None:
        hold_radius_m). A MAV_RESULT (DENIED with why for what the vehicle cannot fly)."""
        if radius_m is not None and radius_m < self.limits.min_turn_radius_m:
            self._say(f"goto refused: orbit radius {radius_m:g} m below the vehicle's "
                      f"{self.limits.min_turn_radius_m:g} m turn radius", WARNING)  # fmt: skip
            return DENIED
        what = f"goto N {north:.1f} E {east:.1f} m" + (
            f", depth {depth:.1f} m" if depth is not None else " at the present depth"
        )
        job = _Guided(Mode.GOTO, (north, east, depth), speed_m_s, radius_m)
        return self._guide(job, what, intended=True)

    def pause_continue(self, go_on: bool) -> int:
        """DO_PAUSE_CONTINUE: pause (hold, a mission's progress and a goto's point kept) or
        continue what was paused (a goto, else the mission from its current item)."""
        if not go_on:
            paused = self._guided if self.mode == Mode.GOTO and self.following else None
            result = self.set_mode(Mode.HOLD)
            self._paused = paused
            return result
        job, self._paused = self._paused, None
        if job is not None and self.mode == Mode.HOLD:
            return self._guide(job, "goto continued", intended=True)
        if self.mode == Mode.MISSION:
            return ACCEPTED
        if self.complete or (not self._items and self.scenario is None):
            self._say("continue refused: no mission to continue"
                      + (" (it is complete)" if self.complete else ""), WARNING)  # fmt: skip
            return FAILED
        return self.set_mode(Mode.MISSION)

    def change_speed(self, speed_m_s: float | None) -> int:
        """DO_CHANGE_SPEED as a command: the speed of what is followed now (None: back to
        its default), until the next mode change. DENIED with why outside the limits."""
        if not self.following or self._here is None:
            self._say("speed change refused: nothing is being followed", WARNING)
            return TEMPORARILY_REJECTED
        if self.mode == Mode.MISSION and self.scenario is not None:
            self._say("speed change refused: the scenario's reference has its own time law",
                      WARNING)  # fmt: skip
            return DENIED
        lim = self.limits
        if speed_m_s is not None and not lim.min_speed_m_s <= speed_m_s <= lim.max_speed_m_s:
            self._say(f"speed change refused: {speed_m_s:g} m/s is outside the vehicle's "
                      f"{lim.min_speed_m_s:g}..{lim.max_speed_m_s:g} m/s "
                      f"({lim.speed_source})", WARNING)  # fmt: skip
            return DENIED
        if speed_m_s is not None and speed_m_s <= 0.0:
            self._say("speed change refused: a torpedo steers only while it moves", WARNING)
            return DENIED
        self.speed_m_s = speed_m_s
        self._respeed = True
        self._say(f"speed {speed_m_s:g} m/s" if speed_m_s is not None else "default speed")
        return ACCEPTED

    def _guide(self, job: _Guided, what: str, *, intended: bool) -> int:
        """Start RTL, surface or goto from where the vehicle is, if it can be planned."""
        if not self.armed or self._here is None:
            self._say(f"{what} refused: " + ("arm first" if not self.armed
                                             else "no state yet"), WARNING)  # fmt: skip
            return TEMPORARILY_REJECTED
        try:
            self._guided_plan(job, self._here[1])
        except MissionError as exc:
            self._say(f"{what} refused: {exc}", WARNING)
            return DENIED
        self._guided, self._paused = job, None
        if intended:
            self.intended = job.mode
        self._say(what)
        self._enter(job.mode, again=True)
        return ACCEPTED

    def start_mission(self, first: int, last: int) -> int:
        why = self._mission_ready()
        if why is not None:
            self._say(f"mission start refused: {why}", WARNING)
            return DENIED
        if not self.armed:
            self._say("mission start refused: arm first", WARNING)
            return DENIED
        if self.scenario is None and not 0 <= first < self.n_items:
            self._say(f"mission start refused: no item {first}", WARNING)
            return DENIED
        plan = self._plan
        bounded = 0 < last < self.n_items - 1
        if plan is not None and bounded and not any(first <= s <= last for s in plan.seqs):
            self._say(f"mission start refused: no waypoint in items {first}-{last}", WARNING)
            return DENIED
        self.current, self.complete = first, False
        self._last_item = last if 0 < last < self.n_items - 1 and last >= first else None
        self._say(f"mission started at item {first}")
        self.intended = Mode.MISSION
        self._enter(Mode.MISSION, again=True)
        return ACCEPTED

    def set_current(self, seq: int) -> int:
        if not 0 <= seq < self.n_items:
            self._say(f"no mission item {seq}", WARNING)
            return DENIED
        self.current, self.complete = seq, False
        if self.mode == Mode.MISSION and self.following and self.scenario is None:
            self._say(f"mission restarted at item {seq}")
            self._enter(Mode.MISSION, again=True)
        return ACCEPTED

    def new_session(self) -> None:
        """The simulator started again (its time went back): nothing of the old reference holds.

        A mission holds where the vehicle is and keeps its progress (the current item): its
        reference would otherwise jump back to wherever its clock stood at the new time, and
        the operator resumes it with a mission start. A return, climb or goto holds too (it
        was planned from where the vehicle was). A hold orbit starts afresh from where the
        vehicle is; a ``--scenario`` reference, a function of simulated time from the first
        state, starts again with the new run.
        """
        self._here = None
        if not self.following:
            return
        if self.mode == Mode.MISSION and self.scenario is None:
            self._say(f"simulator restarted: holding, mission paused at item {self.current}; "
                      "start the mission to resume", WARNING)  # fmt: skip
            self._enter(Mode.HOLD)
            return
        if self.mode in GUIDED:
            self._say(f"simulator restarted: {self.mode.name.lower()} ended, holding", WARNING)
            self._enter(Mode.HOLD)
            return
        what = "hold orbit" if self.mode == Mode.HOLD else "scenario reference"
        self._say(f"simulator restarted: {what} started again", WARNING)
        self._enter(self.mode)

    def _enter(self, mode: Mode, *, again: bool = False) -> None:
        """Enter ``mode`` (``again``: start its reference afresh even if it is the present one).
        A speed change lasts until the mode changes."""
        if mode != self.mode or again:
            self.speed_m_s, self._respeed = None, False
        if mode not in GUIDED:
            self._guided = None
        self.mode = mode
        self._active, self._after, self._stopped = None, None, False
        self._pending = self.armed and mode != Mode.MANUAL

    # -- once per state ---------------------------------------------------------------------
    def step(self, t: float, eta: FloatArray) -> ReferenceSample | None:
        self._here = (t, eta)
        if not self.following:
            return None
        if self._pending:
            self._pending = False
            self._respeed = False
            self._start(t, eta)
        elif self._respeed:
            self._respeed = False
            self._new_speed(t, eta)
        active = self._active
        if active is None:
            return None
        active.advance(t, eta)
        if self.mode == Mode.MISSION and self._run is not None and self.scenario is None:
            self._progress(active.tau(t), eta)
            if self.complete:
                self._say("mission complete: holding", NOTICE)
                self.intended = Mode.HOLD
                self._enter(Mode.HOLD)
                self._pending = False
                return self._start(t, eta).sample(t)
        elif (self.mode in GUIDED and isinstance(active.ref, MissionPlan)
              and self._arrived(active.ref, active.tau(t), eta)):  # fmt: skip
            return self._guided_done(t)
        return active.sample(t)

    def _arrived(self, plan: MissionPlan, tau: float, eta: FloatArray) -> bool:
        """A guided plan is done once its reference has finished and the vehicle has reached
        its last point (within its acceptance radius, or past it)."""
        k = len(plan.points) - 1
        here = np.asarray(eta[:3], dtype=np.float64)
        near = float(np.linalg.norm(here - plan.points[k])) <= plan.acceptance_m[k]
        return tau >= plan.duration_s and (near or plan.passed(k, here))

    def _guided_done(self, t: float) -> ReferenceSample | None:
        if self.mode == Mode.GOTO and self._after is not None:
            self._say("goto: arrived, orbiting the point")
            self._active = _Clocked(self._after, t, 0.0)
            return self._active.sample(t)
        self._say(f"{self.mode.name.lower()}: at the surface, safe output", NOTICE)
        self._active, self._stopped = None, True
        return None

    def _start(self, t: float, eta: FloatArray) -> _Clocked:
        self.fresh = True
        if self.mode == Mode.MISSION and self._mission_ready() is not None:
            self._say(f"nothing to follow ({self._mission_ready()}): holding", WARNING)
            self.mode = Mode.HOLD
        if self.mode in GUIDED and self._guided is not None:
            try:
                plan, self._after = self._guided_plan(self._guided, eta)
                self._active = _Clocked(plan, t, 0.0, MISSION_LEASH)
                return self._active
            except MissionError as exc:
                self._say(f"{self.mode.name.lower()} cannot be planned from here ({exc}): "
                          "holding", WARNING)  # fmt: skip
                self.mode, self._guided = Mode.HOLD, None
        if self.mode in (Mode.HOLD, *GUIDED):
            self.mode = Mode.HOLD
            orbit = Orbit((float(eta[0]), float(eta[1]), float(eta[2])), float(eta[5]),
                          self.hold_radius_m, self._speed(self.hold_speed_m_s))  # fmt: skip
            self._active = _Clocked(orbit, t, 0.0)
        elif self.scenario is not None:
            self._active = _Clocked(self.scenario, t, 0.0)
            self._say(f"mission clock started at t = {t:.3f} s (scenario)")
        else:
            self._active = self._start_mission(t, eta, transit=False)
        return self._active

    def _speed(self, default: float) -> float:
        return self.speed_m_s if self.speed_m_s is not None else default

    def _start_mission(self, t: float, eta: FloatArray, *, transit: bool) -> _Clocked:
        """The mission's reference from the current item; from here by a transit leg when
        ``transit`` or when the item's point is farther than TRANSIT_M."""
        plan = self._plan
        if plan is None:  # unreachable: _mission_ready() said there is one
            raise MissionError("no mission plan")
        if not plan.covers(self.current):  # after an unlimited loiter: plan from there
            plan = plan_mission(self._mission_items(), self.home, limits=self.limits,
                                first=self.current)  # fmt: skip
        tau0 = plan.time_of_item(self.current)
        here = (float(eta[0]), float(eta[1]), float(eta[2]))
        far = float(np.linalg.norm(np.asarray(here) - plan.sample(tau0).eta_d[:3])) > TRANSIT_M
        if transit or far or self.speed_m_s is not None:
            try:
                plan = plan_mission(self._mission_items(), self.home, limits=self.limits,
                                    first=self.current, start=here)  # fmt: skip
                tau0 = 0.0
                if far:
                    self._say(f"transit to item {self.current}: {plan.lead_s:.0f} s")
                for text in plan.warnings:
                    if text.startswith("the transit"):
                        self._say(text, WARNING)
            except MissionError as exc:
                self._say(f"no transit ({exc}): starting on the path", WARNING)
        self._run = plan
        self._next_point = plan.point_of_item(self.current)
        self._say(f"mission clock started at t = {t:.3f} s, item {self.current}")
        return _Clocked(plan, t, tau0, MISSION_LEASH)

    def _mission_items(self) -> list[MissionItem]:
        """The mission's items, with a commanded speed in force from the current item on
        (the mission's next speed item overrides it)."""
        items = list(self._items)
        if self.speed_m_s is not None:
            at = next((k for k, it in enumerate(items) if it.seq >= self.current), len(items))
            items.insert(at, _speed_item(self.current, self.speed_m_s))
        return items

    def _new_speed(self, t: float, eta: FloatArray) -> None:
        """A speed change, applied to the reference being followed from where it is now."""
        active = self._active
        if active is None:
            return
        if isinstance(active.ref, Orbit):
            orbit = active.ref
            s = active.sample(t)  # the orbit goes on round the same centre, from here
            start = (float(s.eta_d[0]), float(s.eta_d[1]), float(s.eta_d[2]))
            self._active = _Clocked(Orbit(start, float(s.eta_d[5]), orbit.radius_m,
                                          self._speed(self.hold_speed_m_s)), t, 0.0)  # fmt: skip
        elif self.mode == Mode.MISSION:
            self.fresh = True
            self._active = self._start_mission(t, eta, transit=True)
        else:
            self._start(t, eta)

    def _guided_plan(self, job: _Guided, eta: FloatArray) -> tuple[MissionPlan, Orbit | None]:
        """The plan of RTL, surface or goto from ``eta`` (and a goto's orbit after it);
        MissionError (MissionRefused: what the vehicle cannot fly) if there is none."""
        lim = self.limits
        surface = max(lim.min_depth_m, 0.0)
        depth = min(max(float(eta[2]), lim.min_depth_m), lim.max_depth_m)
        here = (float(eta[0]), float(eta[1]), depth)
        speed = self._speed(job.speed_m_s if job.speed_m_s is not None else DEFAULT_SPEED)
        climb = SURFACE_CLIMB * min(lim.max_climb_rad, math.radians(30.0))
        points = [here]
        after: Orbit | None = None
        if job.mode == Mode.GOTO:
            north, east, z = job.target
            z = depth if z is None else z
            radius = job.radius_m if job.radius_m is not None else self.hold_radius_m
            if math.hypot(north - here[0], east - here[1]) > GOTO_NEAR * radius:
                (tn, te), psi = _orbit_entry(np.asarray(here), (north, east), radius)
                points.append((tn, te, z))
            elif math.hypot(north - here[0], east - here[1]) >= 1.0:
                points.append((north, east, z))
                psi = math.atan2(east - here[1], north - here[0])
            else:  # the point is here: a short leg on along the heading to its depth
                psi, run = float(eta[5]), max(1.0, abs(z - depth) / math.tan(climb))
                points.append((here[0] + run * math.cos(psi), here[1] + run * math.sin(psi), z))
            orbit_speed = self._speed(self.hold_speed_m_s)
            after = Orbit(points[-1], psi, radius, orbit_speed)
        else:
            psi = float(eta[5])
            if job.mode == Mode.RTL and math.hypot(here[0], here[1]) > 1.0:
                points.append((0.0, 0.0, depth))
                psi = math.atan2(-here[1], -here[0])
            rise = depth - surface
            if rise > SURFACE_DONE_M:
                run = rise / math.tan(climb)
                end = points[-1]
                points.append((end[0] + run * math.cos(psi), end[1] + run * math.sin(psi),
                               surface))  # fmt: skip
        if len(points) < 2:
            points.append((here[0] + 0.5 * math.cos(psi), here[1] + 0.5 * math.sin(psi), depth))
        items = [_speed_item(0, speed), *(_waypoint(p) for p in points)]
        items = [replace(it, seq=k) for k, it in enumerate(items)]
        return plan_mission(items, self.home, limits=lim), after

    def _progress(self, tau: float, eta: FloatArray) -> None:
        plan = self._run
        if plan is None:
            return
        end = len(plan.seqs) - 1
        if self._last_item is not None:
            end = max((i for i, s in enumerate(plan.seqs) if s <= self._last_item), default=-1)
        if end < 0:  # no waypoint up to the last item: nothing to do
            self.complete, self._last_item = True, None
            return
        here = np.asarray(eta[:3], dtype=np.float64)
        while self._next_point <= end:
            k = self._next_point
            if not plan.reachable(k, tau):
                break
            miss = float(np.linalg.norm(here - plan.points[k]))
            radius = plan.acceptance_m[k]
            if miss <= radius:
                how = f"within its {radius:g} m"
            elif plan.passed(k, here):
                how = f"passed it, outside its {radius:g} m"
            else:
                break
            seq = plan.seqs[k]
            self._next_point += 1
            self.reached.append(seq)
            self._say(f"reached item {seq}, {miss:.1f} m off ({how})")
            self.current = plan.seqs[min(k + 1, end)] if k < end else seq
        # Done once the vehicle has reached the last waypoint and the reference (with any
        # dwell there) has finished.
        if self._next_point > end and tau >= plan.depart_s[end]:
            self.complete, self._last_item = True, None
