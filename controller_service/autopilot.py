"""The vehicle's modes and what each one follows: a pure state machine between commands and law.

Modes (HEARTBEAT custom_mode; DO_SET_MODE with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):

* ``MANUAL`` (0), the stop mode: no reference, the safe output (zero thrust, rudder and masses
  centred). The mode at boot.
* ``HOLD`` (1): an orbit of ``hold_radius_m`` at ``hold_speed_m_s`` from where the vehicle is,
  at its depth, turning to starboard. An underactuated torpedo cannot hover; circling is how it
  stays put. A mission that ends, or is replaced while running, falls back to it.
* ``MISSION`` (2): the active mission's trajectory (auv_core/mission/planner.py), from the
  current item; from where the vehicle is, by a transit leg, when that item's point is more
  than ``TRANSIT_M`` away (closer, the reference starts on the path and the law closes the
  gap, as in the paper's scenarios). With ``--scenario`` the paper's analytic reference is
  followed instead.

Nothing moves unless armed. Arming in HOLD or MISSION starts that mode's reference at the next
state; MISSION_START sets the first item and enters MISSION (armed only); DO_SET_MISSION_CURRENT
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
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.mission.errors import MissionError
from auv_core.mission.items import MissionItem
from auv_core.mission.planner import NO_LIMITS, Home, MissionLimits, MissionPlan, plan_mission
from auv_core.trajectories import Reference, ReferenceSample, tangent_attitude

# MAV_RESULT values (kept here so this module stays free of the wire).
ACCEPTED, TEMPORARILY_REJECTED, DENIED = 0, 1, 2
# MAV_SEVERITY values.
CRITICAL, ERROR, WARNING, NOTICE, INFO = 2, 3, 4, 5, 6
# MISSION_STATE values of MISSION_CURRENT.
NO_MISSION, NOT_STARTED, ACTIVE, PAUSED, COMPLETE = 1, 2, 3, 4, 5


TRANSIT_M = 20.0  # m: farther than this from a mission's start, go there first


class Mode(IntEnum):
    MANUAL = 0
    HOLD = 1
    MISSION = 2


@dataclass(frozen=True)
class Orbit:
    """A horizontal circle at constant speed and depth: what the vehicle holds on.

    It starts at ``start`` (north, east, down) heading ``psi0`` and turns to starboard, so
    the vehicle enters it without a jump: centre = start + R (-sin psi0, cos psi0).
    """

    start: tuple[float, float, float]
    psi0: float
    radius_m: float = 30.0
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


class Autopilot:
    def __init__(
        self,
        *,
        home: Home,
        mission: Sequence[MissionItem] = (),
        scenario: Reference | None = None,
        autostart: bool = False,
        hold_radius_m: float = 30.0,
        hold_speed_m_s: float = 1.0,
        limits: MissionLimits = NO_LIMITS,
    ) -> None:
        self.home, self.scenario, self.limits = home, scenario, limits
        self.hold_radius_m, self.hold_speed_m_s = hold_radius_m, hold_speed_m_s
        self.armed = False
        self.mode = Mode.MANUAL
        self.current = 0
        self.complete = False
        self.events: list[tuple[int, str]] = []
        self.reached: list[int] = []
        self.fresh = False
        self._items: tuple[MissionItem, ...] = ()
        self._plan: MissionPlan | None = None
        self._run: MissionPlan | None = None  # the plan being followed (may start with a transit)
        self._plan_error: str | None = "no mission"
        self._active: _Clocked | None = None
        self._pending = False  # start the mode's reference at the next state
        self._next_point = 0
        self._last_item: int | None = None  # MISSION_START's last item, if not the end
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
        return self.armed and self.mode != Mode.MANUAL

    def next_point(self) -> FloatArray | None:
        """North, east, down of the waypoint the mission is heading for (None if none)."""
        plan = self._run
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
            self._enter(self.mode)
        return ACCEPTED

    def disarm(self) -> int:
        if self.armed:
            self.armed = False
            self._active, self._pending = None, False
            self._say("disarmed")
        return ACCEPTED

    def set_mode(self, mode: int) -> int:
        try:
            new = Mode(mode)
        except ValueError:
            self._say(f"mode {mode} unknown: 0 manual, 1 hold, 2 mission", WARNING)
            return DENIED
        if new == Mode.MISSION:
            why = self._mission_ready()
            if why is not None:
                self._say(f"mission mode refused: {why}", WARNING)
                return DENIED
            if self.complete:
                self.current, self.complete, self._next_point = 0, False, 0
        if new != self.mode:
            self._say(f"mode {new.name.lower()}")
            self._enter(new)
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
        self.mode = Mode.MISSION
        self._enter(Mode.MISSION)
        return ACCEPTED

    def set_current(self, seq: int) -> int:
        if not 0 <= seq < self.n_items:
            self._say(f"no mission item {seq}", WARNING)
            return DENIED
        self.current, self.complete = seq, False
        if self.mode == Mode.MISSION and self.following:
            self._say(f"mission restarted at item {seq}")
            self._enter(Mode.MISSION)
        return ACCEPTED

    def new_session(self) -> None:
        """The simulator started again (its time went back): nothing of the old reference holds.

        A mission holds where the vehicle is and keeps its progress (the current item): its
        reference would otherwise jump back to wherever its clock stood at the new time, and
        the operator resumes it with a mission start. A hold orbit starts afresh from where
        the vehicle is; a ``--scenario`` reference, a function of simulated time from the
        first state, starts again with the new run.
        """
        if not self.following:
            return
        if self.mode == Mode.MISSION and self.scenario is None:
            self._say(f"simulator restarted: holding, mission paused at item {self.current}; "
                      "start the mission to resume", WARNING)  # fmt: skip
            self._enter(Mode.HOLD)
            return
        what = "hold orbit" if self.mode == Mode.HOLD else "scenario reference"
        self._say(f"simulator restarted: {what} started again", WARNING)
        self._enter(self.mode)

    def _enter(self, mode: Mode) -> None:
        self.mode = mode
        self._active = None
        self._pending = self.armed and mode != Mode.MANUAL

    # -- once per state ---------------------------------------------------------------------
    def step(self, t: float, eta: FloatArray) -> ReferenceSample | None:
        if not self.following:
            return None
        if self._pending:
            self._pending = False
            self._start(t, eta)
        active = self._active
        if active is None:
            return None
        active.advance(t, eta)
        if self.mode == Mode.MISSION and self._run is not None and self.scenario is None:
            self._progress(active.tau(t), eta)
            if self.complete:
                self._say("mission complete: holding", NOTICE)
                self._enter(Mode.HOLD)
                self._pending = False
                return self._start(t, eta).sample(t)
        return active.sample(t)

    def _start(self, t: float, eta: FloatArray) -> _Clocked:
        self.fresh = True
        if self.mode == Mode.MISSION and self._mission_ready() is not None:
            self._say(f"nothing to follow ({self._mission_ready()}): holding", WARNING)
            self.mode = Mode.HOLD
        if self.mode == Mode.HOLD:
            orbit = Orbit((float(eta[0]), float(eta[1]), float(eta[2])), float(eta[5]),
                          self.hold_radius_m, self.hold_speed_m_s)  # fmt: skip
            self._active = _Clocked(orbit, t, 0.0)
        elif self.scenario is not None:
            self._active = _Clocked(self.scenario, t, 0.0)
            self._say(f"mission clock started at t = {t:.3f} s (scenario)")
        else:
            plan = self._plan
            if plan is None:  # unreachable: _mission_ready() said there is one
                raise MissionError("no mission plan")
            if not plan.covers(self.current):  # after an unlimited loiter: plan from there
                plan = plan_mission(self._items, self.home, limits=self.limits,
                                    first=self.current)  # fmt: skip
            tau0 = plan.time_of_item(self.current)
            here = (float(eta[0]), float(eta[1]), float(eta[2]))
            if float(np.linalg.norm(np.asarray(here) - plan.sample(tau0).eta_d[:3])) > TRANSIT_M:
                try:
                    plan = plan_mission(self._items, self.home, limits=self.limits,
                                        first=self.current, start=here)  # fmt: skip
                    tau0 = 0.0
                    self._say(f"transit to item {self.current}: {plan.lead_s:.0f} s")
                    for text in plan.warnings:
                        if text.startswith("the transit"):
                            self._say(text, WARNING)
                except MissionError as exc:
                    self._say(f"no transit ({exc}): starting on the path", WARNING)
            self._run = plan
            self._next_point = plan.point_of_item(self.current)
            self._active = _Clocked(plan, t, tau0, MISSION_LEASH)
            self._say(f"mission clock started at t = {t:.3f} s, item {self.current}")
        return self._active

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
