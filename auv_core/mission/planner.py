"""The one mission planner: a mission's trajectory around the home origin, and what the vehicle
can fly.

The controller follows what :func:`plan_mission` makes (controller_service/autopilot.py), and
``auv-ground mission show``, the demo and the studies describe and time missions with the same
function, so they can never disagree with it. A mission (typed items,
auv_core/mission/items.py) becomes a time-parameterized reference (DESIGN.md §4):

* ``NAV_WAYPOINT`` items are the points of the path (auv_core/mission/path.py): straight legs,
  each corner blended inside the waypoint's acceptance radius (param2; ``DEFAULT_ACCEPTANCE_M``
  when 0 or unset) by a curve no tighter than the vehicle's minimum turn radius, densely
  sampled curves kept as splines. In MAV_FRAME_LOCAL_NED an item gives north, east and the
  depth (:func:`item_position` reads the integers through auv_core/mission/items.py's scale
  helpers). In the global frames it gives latitude, longitude and the altitude, which for a
  submarine is minus the depth: relative to home
  (GLOBAL_RELATIVE_ALT, and its _INT twin) depth = -z; above mean sea level (GLOBAL,
  GLOBAL_INT) depth = home altitude - z. Latitude and longitude become north and east of the
  home origin on the local tangent plane (WGS-84 radii of curvature at home): good to
  millimetres over the few kilometres of an AUV mission.
* ``DO_CHANGE_SPEED`` (param2, m/s; -1 leaves it) sets the speed of the legs that follow it:
  a leg takes the speed in force when its end waypoint is read. Before any, ``DEFAULT_SPEED``.
  A waypoint's hold time (param1) and yaw (param4) are read and ignored: the vehicle cannot
  stop, and its heading is the path's (a loiter or a delay is how it waits).
* The loiters are orbits round their point (auv_core/mission/path.py, ``Loop``): out of the
  point on a half circle, round it, back through it along the next leg, at the speed in force.
  param3 is the radius (its sign the direction: > 0 starboard, as MAVLink's "clockwise"
  seen from above; 0 or NaN: ``hold_radius_m``, the autopilot's hold orbit), at least twice
  the vehicle's minimum turn radius. ``NAV_LOITER_TIME`` (param1, s) orbits at least that long
  all told; ``NAV_LOITER_TURNS`` (param1 turns) circles that many times; ``NAV_LOITER_UNLIM``
  never ends: the plan stops there (``stops_at``; its duration is infinite, so the mission
  never completes by itself) and the operator moves on with DO_SET_MISSION_CURRENT (a start
  from a later item is planned from that item) or a mode change. An orbit ends where its way
  back leaves along the next leg, so it lasts a little longer than asked. A loiter at the
  waypoint just before it (within 1 cm) orbits that waypoint; elsewhere it is a point of its
  own.
* ``NAV_DELAY`` (param1, s; the time-of-day form, params 2-4, is refused by
  auv_core/mission/items.py) orbits the waypoint before it that long, on ``hold_radius_m``
  (MAVSDK's ``loiter_time_s`` is a NAV_DELAY after its waypoint).
* ``NAV_RETURN_TO_LAUNCH`` ends the mission as the RTL mode does: a leg home at the depth
  of the waypoint before it, then a climb to the surface (the vehicle's ``min_depth_m``, or
  0) on an orbit of ``hold_radius_m`` round home, no steeper than ``max_climb_rad``, a lap at
  least. Nothing after it is flown.
* ``DO_JUMP`` (param1: the item, param2: how many times) repeats the items from param1: the
  mission is flown as if they were written out again (a jump's counter starts afresh with each
  plan), so the plan's points repeat their seqs. A count of -1 (for ever) is refused by the
  item check; a jump to no item, or one whose repeats make more than ``MAX_FLOWN_ITEMS`` items
  flown, is refused here naming the jump.

What the vehicle can fly (:class:`MissionLimits`: the vehicle file's ``[operating]`` table and
the guidance's surge cap GDN_UMAX) is checked by :func:`plan_mission`, which refuses
(:class:`MissionRefused`, naming the item and the field at fault) a speed above the lower of
GDN_UMAX and ``operating.max_speed_m_s`` or below ``min_speed_m_s`` (too slow to steer), a
waypoint outside [``min_depth_m``, ``max_depth_m``] or farther than ``max_range_m`` from
home, and a leg or corner whose path would climb or descend steeper than
``max_climb_rad``. The controller applies the same check to every upload, so such a mission
is refused with a MISSION_ACK error before it ever replaces the active one. Turns that the
acceptance radius cannot hold (the blend starts outside it) or that the legs are too short
for (blended tighter than the minimum turn radius) are flown and reported as warnings.

"Item reached" is the vehicle's, not the reference's (controller_service/autopilot.py): within
the item's acceptance radius, or past the plane through the waypoint normal to the bisector
of its two legs (:meth:`MissionPlan.passed`).

A mission may be started from any item, and from wherever the vehicle is: ``start`` adds a
transit leg from the vehicle's position to the first waypoint (at that leg's speed), so a
vehicle a kilometre away is not told to be there at once. The caller decides when a transit
is worth it (controller_service/autopilot.py: farther than ``TRANSIT_M``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.mission.errors import MissionError, MissionRefused
from auv_core.mission.items import (
    LOITER_COMMANDS,
    POSITIONAL_COMMANDS,
    Command,
    Frame,
    MissionItem,
    Refusal,
    xy_of_int,
)
from auv_core.mission.path import DEFAULT_ACCEPTANCE_M, Loop, MissionPath, MissionPathError
from auv_core.trajectories import ReferenceSample
from auv_core.vehicle import VehicleParams

DEFAULT_SPEED = 1.0  # m/s before any DO_CHANGE_SPEED: the AUV2000's cruising speed
#: The orbit radius (m) of a loiter that gives none (param3 0), of NAV_DELAY and of the
#: return's climb: the autopilot's hold orbit (controller_service/autopilot.py).
DEFAULT_HOLD_RADIUS_M = 30.0
#: The most items a mission may fly once its DO_JUMPs are taken (a jump's repeats times the
#: items it repeats): beyond it the jump is refused.
MAX_FLOWN_ITEMS = 10_000
_WGS84_A, _WGS84_F = 6378137.0, 1.0 / 298.257223563
_E2 = _WGS84_F * (2.0 - _WGS84_F)


@dataclass(frozen=True)
class MissionLimits:
    """What a mission may ask of the vehicle (module docstring). The defaults limit nothing."""

    max_speed_m_s: float = math.inf
    speed_source: str = "no limit"  # which limit max_speed_m_s is, for the messages
    min_depth_m: float = -math.inf
    max_depth_m: float = math.inf
    max_climb_rad: float = 0.5 * math.pi
    min_turn_radius_m: float = 0.0
    min_speed_m_s: float = 0.0
    max_range_m: float = math.inf  # horizontal distance from home


def mission_limits(vehicle: VehicleParams, u_max_m_s: float) -> MissionLimits:
    """The limits of ``vehicle`` (its [operating] table) with the guidance's surge cap."""
    op = vehicle.operating
    if u_max_m_s <= op.max_speed_m_s:
        speed, source = u_max_m_s, "GDN_UMAX"
    else:
        speed, source = op.max_speed_m_s, "operating.max_speed_m_s"
    return MissionLimits(max_speed_m_s=speed, speed_source=source, min_depth_m=op.min_depth_m,
                         max_depth_m=op.max_depth_m, max_climb_rad=op.max_climb_rad,
                         min_turn_radius_m=op.min_turn_radius_m, min_speed_m_s=op.min_speed_m_s,
                         max_range_m=op.max_range_m)  # fmt: skip


NO_LIMITS = MissionLimits()


@dataclass(frozen=True)
class Home:
    """The origin of the local NED frame: latitude, longitude (deg), altitude AMSL (m)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        if not (
            math.isfinite(self.lat_deg) and abs(self.lat_deg) < 89.0
            and math.isfinite(self.lon_deg) and abs(self.lon_deg) <= 180.0
            and math.isfinite(self.alt_m)
        ):  # fmt: skip
            raise ValueError(f"home must be a finite latitude within 89 deg of the equator and "
                             f"a longitude within 180 deg, got {self}")  # fmt: skip

    def _radii(self) -> tuple[float, float]:
        """Meridian and prime-vertical radii of curvature at home (m)."""
        s2 = math.sin(math.radians(self.lat_deg)) ** 2
        w = math.sqrt(1.0 - _E2 * s2)
        return _WGS84_A * (1.0 - _E2) / w**3, _WGS84_A / w

    def ned_of(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """North and east (m) of a latitude and longitude."""
        r_m, r_n = self._radii()
        d_lon = math.remainder(lon_deg - self.lon_deg, 360.0)
        north = math.radians(lat_deg - self.lat_deg) * r_m
        east = math.radians(d_lon) * r_n * math.cos(math.radians(self.lat_deg))
        return north, east

    def global_of(self, north: float, east: float) -> tuple[float, float]:
        """Latitude and longitude (deg) of a point north and east of home."""
        r_m, r_n = self._radii()
        lat = self.lat_deg + math.degrees(north / r_m)
        lon = self.lon_deg + math.degrees(east / (r_n * math.cos(math.radians(self.lat_deg))))
        return lat, math.remainder(lon, 360.0)


#: An arbitrary offshore origin (Gulf of Lion, 43.2 N 5.3 E) until the operator sets --home.
DEFAULT_HOME = Home(43.2, 5.3, 0.0)


def item_position(item: MissionItem, home: Home) -> tuple[float, float, float]:
    """North, east, down (m) of a positional item."""
    frame = item.frame
    if frame == Frame.LOCAL_NED:
        return xy_of_int(item.x, frame), xy_of_int(item.y, frame), item.z
    if frame in (Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT):
        depth = -item.z
    elif frame in (Frame.GLOBAL, Frame.GLOBAL_INT):
        depth = home.alt_m - item.z
    else:
        raise MissionError(f"item {item.seq}: frame {frame} is not supported")
    north, east = home.ned_of(xy_of_int(item.x, frame), xy_of_int(item.y, frame))
    return north, east, depth


@dataclass(frozen=True)
class MissionPlan:
    """The trajectory of a mission, and when its reference passes each waypoint item.

    ``lead``: an optional straight transit leg flown first (from where the vehicle was);
    mission time then runs through it and on along ``path``. ``points`` and the times are
    those of the waypoints only, with the lead's duration included; a waypoint's time is when
    the reference passes its station (the waypoint, or the middle of its corner's blend).
    ``acceptance_m``: each point's acceptance radius; ``warnings``: what the operator should
    know about the path (turns wider than their acceptance radius, or tighter than the
    vehicle's turn radius).
    """

    path: MissionPath
    seqs: tuple[int, ...]  # the item behind each path point
    n_items: int
    lead: MissionPath | None = None
    acceptance_m: tuple[float, ...] = ()
    warnings: tuple[str, ...] = ()
    stops_at: int | None = None  # the unlimited loiter or return the plan ends with

    def covers(self, seq: int) -> bool:
        """Whether item ``seq`` is flown by this plan: not after the unlimited loiter or the
        return it ends with (a start there needs a plan from that item, ``first=seq``)."""
        return self.stops_at is None or seq <= self.stops_at

    def point_of_item(self, seq: int) -> int:
        """The first path point at or after item ``seq`` (len(points) if none): the point a
        start from ``seq`` heads for (items repeat in the points when a DO_JUMP repeats them)."""
        return next((k for k, s in enumerate(self.seqs) if s >= seq), len(self.seqs))

    def reachable(self, k: int, tau: float) -> bool:
        """Whether point ``k`` can be reached at mission time ``tau``: not while the reference
        still orbits the point before it (the orbit may pass near it, or its plane)."""
        if k == 0 or self.path.loop_s[k - 1] == 0.0:
            return True
        return tau >= self.depart_s[k - 1]

    @property
    def lead_s(self) -> float:
        return self.lead.duration_s if self.lead is not None else 0.0

    @property
    def points(self) -> FloatArray:
        return self.path.points

    @cached_property
    def arrive_s(self) -> tuple[float, ...]:
        """Mission time at which the reference passes each point."""
        return tuple(self.lead_s + float(t) for t in self.path.arrive_s)

    @cached_property
    def depart_s(self) -> tuple[float, ...]:
        """Mission time at which it leaves each point (after any loiter)."""
        return tuple(self.lead_s + float(t) for t in self.path.depart_s)

    @property
    def duration_s(self) -> float:
        return self.lead_s + self.path.duration_s

    def sample(self, tau: float) -> ReferenceSample:
        if self.lead is not None and tau < self.lead_s:
            return self.lead.sample(tau)
        return self.path.sample(tau - self.lead_s)

    def time_of_item(self, seq: int) -> float:
        """Mission time of the first path point at or after item ``seq`` (start from there)."""
        k = self.point_of_item(seq)
        return self.arrive_s[k] if k < len(self.seqs) else self.duration_s

    def passed(self, k: int, position: FloatArray) -> bool:
        """Whether ``position`` is past point ``k``'s plane: the plane through the waypoint
        normal to the bisector of its two legs (of its one leg at the ends; the first point
        after a transit bisects the transit and the first leg).

        The bisector, not the outgoing leg: at a turn of more than 90 deg a vehicle still on
        the incoming leg is already past the plane normal to the outgoing one.
        """
        normal = self.path.plane_normals[k]
        if k == 0 and self.lead is not None:
            b = self.lead.tangents[0] + self.path.tangents[0]
            if float(np.linalg.norm(b)) > 1e-9:
                normal = b / np.linalg.norm(b)
        return float(np.dot(np.asarray(position, dtype=np.float64) - self.points[k], normal)) >= 0.0


def _m(value: float) -> str:
    """A length for a message: to the decimetre, or three digits when it is absurd (1e30)."""
    return f"{value:.1f}" if abs(value) < 1e6 else f"{value:.3g}"


def _refuse(seq: int, field: str, text: str) -> MissionRefused:
    return MissionRefused(Refusal(seq, field, f"item {seq}: {text}"))


def _seq_list(seqs: Sequence[int]) -> str:
    return ("item " if len(seqs) == 1 else "items ") + ", ".join(str(s) for s in seqs)


def plan_mission(
    items: Sequence[MissionItem],
    home: Home,
    *,
    limits: MissionLimits = NO_LIMITS,
    first: int = 0,
    start: Sequence[float] | None = None,
    hold_radius_m: float = DEFAULT_HOLD_RADIUS_M,
) -> MissionPlan:
    """The trajectory of ``items`` from item ``first`` (module docstring); MissionError if none,
    MissionRefused if it asks more than ``limits`` allow.

    ``start`` (north, east, down): begin with a straight transit leg from there to the first
    waypoint, at the first leg's speed. Straight, not part of the path: it is no leg of the
    mission, and one long chord among short ones would turn a sampled curve into corners.
    ``hold_radius_m``: the orbit of a loiter that gives no radius, of a delay, of a return.
    """
    _check_items(items, home, limits)
    points: list[tuple[float, float, float]] = []
    seqs: list[int] = []
    speeds: list[float] = []
    loops: list[Loop | None] = []
    accept: list[float] = []
    pending: Loop | None = None  # a delay before any waypoint: flown at the first one
    stops_at: int | None = None
    speed = DEFAULT_SPEED
    started = False
    for item in _flown(items):
        command = item.command
        if command == Command.DO_CHANGE_SPEED:
            if item.param2 > 0.0:
                speed = item.param2
            continue
        started = started or item.seq >= first
        if not started or command == Command.DO_JUMP:
            continue  # before the first item (its speed items still count); a jump is done
        if command == Command.NAV_DELAY:
            delay = Loop(hold_radius_m, time_s=max(item.param1, 0.0))
            if points:
                loops[-1] = _joined(loops[-1], delay)
            else:
                pending = _joined(pending, delay)
            continue
        if command == Command.NAV_RETURN_TO_LAUNCH:
            depth = points[-1][2] if points else float(start[2]) if start is not None else 0.0
            surface = max(limits.min_depth_m, 0.0)
            up = Loop(hold_radius_m, rise_m=surface - depth) if depth > surface else None
            p = (0.0, 0.0, depth)
            stops_at = item.seq
        else:
            p = item_position(item, home)
            up = _loop_of(item, hold_radius_m)
            if command == Command.NAV_LOITER_UNLIM:
                stops_at = item.seq
        if points and math.dist(points[-1], p) < 0.01:
            if up is None:
                raise MissionError(f"item {item.seq}: the same point as the waypoint before it")
            loops[-1] = _joined(loops[-1], up)  # loiter at the waypoint just reached
        else:
            radius = item.param2 if command == Command.NAV_WAYPOINT else 0.0
            radius = radius if math.isfinite(radius) and radius > 0.0 else DEFAULT_ACCEPTANCE_M
            if points:
                speeds.append(speed)
            points.append(p)
            seqs.append(item.seq)
            loops.append(_joined(pending, up))
            accept.append(radius)
            pending = None
        if stops_at is not None:
            break  # an unlimited loiter, or the return: nothing after it is flown
    if len(points) < 2:
        raise MissionError("a mission needs at least two waypoints to make a trajectory")
    lead = None
    try:
        path = MissionPath(points, speeds, acceptance_m=accept,
                           min_turn_radius_m=limits.min_turn_radius_m,
                           max_climb_rad=limits.max_climb_rad, loops=loops)  # fmt: skip
        if start is not None and math.dist(points[0], start) >= 0.01:
            here = (float(start[0]), float(start[1]), float(start[2]))
            lead = MissionPath([here, points[0]], [speeds[0]])  # two points: a straight line
    except MissionPathError as exc:
        if exc.point is not None:
            raise MissionError(f"item {seqs[exc.point]}: {exc.reason}") from exc
        raise MissionError(str(exc)) from exc
    warnings = _check_path(path, seqs, accept, limits)
    if lead is not None:
        climb = math.asin(min(abs(float(lead.tangents[0][2])), 1.0))
        if climb > limits.max_climb_rad + 1e-9:
            way = "descends" if lead.tangents[0][2] > 0 else "climbs"
            warnings.append(f"the transit to item {seqs[0]} {way} at {math.degrees(climb):.0f} "
                            f"deg, steeper than the vehicle's "
                            f"{math.degrees(limits.max_climb_rad):.0f} deg")  # fmt: skip
    return MissionPlan(path, tuple(seqs), len(items), lead, tuple(accept), tuple(warnings),
                       stops_at)  # fmt: skip


def _loop_of(item: MissionItem, hold_radius_m: float) -> Loop | None:
    """The orbit a loiter item asks for (None for a waypoint)."""
    if item.command not in LOITER_COMMANDS:
        return None
    radius = item.param3 if math.isfinite(item.param3) and item.param3 != 0.0 else hold_radius_m
    if item.command == Command.NAV_LOITER_TIME:
        return Loop(radius, time_s=max(item.param1, 0.0))
    if item.command == Command.NAV_LOITER_TURNS:
        return Loop(radius, circle_m=item.param1 * 2.0 * math.pi * abs(radius))
    return Loop(radius, circle_m=math.inf)


def _joined(before: Loop | None, after: Loop | None) -> Loop | None:
    """Two loiters at one point: one orbit (the first one's radius) as long as both."""
    if before is None or after is None:
        return after if before is None else before
    return Loop(before.radius_m, before.circle_m + after.circle_m,
                before.rise_m + after.rise_m, before.time_s + after.time_s)  # fmt: skip


def _check_items(items: Sequence[MissionItem], home: Home, limits: MissionLimits) -> None:
    """Refuse (MissionRefused, naming the item and field) what the vehicle cannot fly, item
    by item in mission order: every item, flown or not (after an unlimited loiter, before
    ``first``)."""
    seqs = {it.seq for it in items}
    for item in items:
        if item.command == Command.DO_CHANGE_SPEED:
            if item.param2 > 0.0:
                if item.param2 > limits.max_speed_m_s + 1e-9:
                    raise _refuse(item.seq, "param2", f"speed {item.param2:.1f} m/s above the "
                                  f"vehicle's {limits.max_speed_m_s:.1f} m/s "
                                  f"({limits.speed_source})")  # fmt: skip
                if item.param2 < limits.min_speed_m_s - 1e-9:
                    raise _refuse(item.seq, "param2", f"speed {item.param2:.2g} m/s below the "
                                  f"vehicle's {limits.min_speed_m_s:.1f} m/s "
                                  "minimum")  # fmt: skip
            continue
        if item.command == Command.DO_JUMP:
            if int(item.param1) not in seqs:
                raise _refuse(item.seq, "param1", f"jumps to item {int(item.param1)}: the "
                              f"mission has none")  # fmt: skip
            continue
        if item.command not in POSITIONAL_COMMANDS:
            if item.command not in (Command.NAV_DELAY, Command.NAV_RETURN_TO_LAUNCH):
                raise MissionError(f"item {item.seq}: command {item.command} cannot be followed")
            continue
        p = item_position(item, home)
        if math.hypot(p[0], p[1]) > limits.max_range_m:
            raise _refuse(item.seq, "x" if abs(p[0]) >= abs(p[1]) else "y",
                          f"{_m(math.hypot(p[0], p[1]))} m from home, beyond the vehicle's "
                          f"{limits.max_range_m:.0f} m range")  # fmt: skip
        if p[2] > limits.max_depth_m:
            raise _refuse(item.seq, "z", f"depth {_m(p[2])} m below the vehicle's "
                          f"{limits.max_depth_m:.1f} m maximum")  # fmt: skip
        if p[2] < limits.min_depth_m:
            raise _refuse(item.seq, "z", f"depth {_m(p[2])} m above the vehicle's "
                          f"{limits.min_depth_m:.1f} m minimum")  # fmt: skip
        radius = abs(item.param3) if math.isfinite(item.param3) else 0.0
        tightest = 2.0 * limits.min_turn_radius_m  # the way in and out turns on half of it
        if item.command in LOITER_COMMANDS and 0.0 < radius < tightest - 1e-9:
            raise _refuse(item.seq, "param3", f"orbit radius {radius:g} m below "
                          f"{tightest:g} m, twice the vehicle's turn radius (the way in and "
                          "out of the orbit turns on half its radius)")  # fmt: skip


def _flown(items: Sequence[MissionItem]) -> list[MissionItem]:
    """The items in the order they are flown: each DO_JUMP taken param2 times (its counter
    starting afresh with the mission), then passed. MissionRefused (naming the jump) if that
    makes more than MAX_FLOWN_ITEMS."""
    index = {it.seq: k for k, it in enumerate(items)}
    left: dict[int, int] = {}
    out: list[MissionItem] = []
    k = 0
    while k < len(items):
        item = items[k]
        out.append(item)
        k += 1
        if item.command != Command.DO_JUMP:
            continue
        count = left.setdefault(item.seq, int(item.param2))
        if count == 0:
            continue  # done: on past it
        left[item.seq] = count - 1
        k = index[int(item.param1)]
        if len(out) > MAX_FLOWN_ITEMS:
            raise _refuse(item.seq, "param2", f"its {int(item.param2)} repeats make the mission "
                          f"longer than {MAX_FLOWN_ITEMS} items flown")  # fmt: skip
    return out


def _check_path(path: MissionPath, seqs: Sequence[int], accept: Sequence[float],
                limits: MissionLimits) -> list[str]:  # fmt: skip
    """Refuse a path steeper than the vehicle can climb; the warnings about its turns."""
    most = limits.max_climb_rad + 1e-9
    limit_deg = math.degrees(limits.max_climb_rad)
    for k, t in enumerate(path.tangents):
        climb = math.asin(min(abs(float(t[2])), 1.0))
        if climb > most:
            way = "descends" if t[2] > 0 else "climbs"
            raise _refuse(seqs[k + 1], "z", f"the leg to it {way} at {math.degrees(climb):.1f} "
                          f"deg, steeper than the vehicle's {limit_deg:.1f} deg")  # fmt: skip
    for c in path.corners:  # a sampled curve may be a little steeper than its chords
        if c.kind == "curve" and c.climb_rad > most + math.radians(1.0):
            raise _refuse(seqs[c.point], "z", f"the curve through it climbs or descends at "
                          f"{math.degrees(c.climb_rad):.1f} deg, steeper than the vehicle's "
                          f"{limit_deg:.1f} deg")  # fmt: skip
    warnings = []
    for c in path.corners:
        if c.kind == "turn":
            turn_deg = math.degrees(c.turn_rad)
            warnings.append(f"item {seqs[c.point]}: no blend can turn {turn_deg:.0f} deg there "
                            f"within the vehicle's {limit_deg:.0f} deg climb: the "
                            f"reference stops on it and turns round in "
                            f"{path.spin_s[c.point]:.0f} s")  # fmt: skip
    r_min = limits.min_turn_radius_m
    wide = [seqs[c.point] for c in path.corners
            if c.kind == "blend" and c.tangent_m > accept[c.point] + 1e-9]  # fmt: skip
    if wide:
        warnings.append(
            f"{_seq_list(wide)}: the turn starts outside the acceptance radius "
            f"(the vehicle's {r_min:g} m turn radius); reached when passed"
        )
    tight = [c for c in path.corners
             if c.kind in ("blend", "curve") and c.radius_m < r_min * (1 - 1e-6)]  # fmt: skip
    if tight:
        radii = ", ".join(f"{c.radius_m:.1f}" for c in tight)
        warnings.append(f"{_seq_list([seqs[c.point] for c in tight])}: legs too short for the "
                        f"vehicle's {r_min:g} m turn radius: turning on {radii} m")  # fmt: skip
    return warnings
