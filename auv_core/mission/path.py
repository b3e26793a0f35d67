"""A time-parameterized reference through waypoints: what a mission becomes (DESIGN.md §4).

Geometry. Straight legs between the waypoints, as autopilots fly them. Each corner is blended
by a curve tangent to both legs, in their plane, that starts and ends on the legs at the same
distance d from the waypoint (the blend's *tangent distance*) and turns the tangent at a
rate that rises from zero over the first quarter of the blend (a cubic smoothstep), holds
and falls back to zero over the last quarter: curvature is continuous (zero where the blend
meets the legs), so the commanded heading and pitch rates never jump. The blend lies inside
the triangle of the waypoint and its two ends, so it never leaves the depth band of the
waypoints around it, and a level leg is exactly level outside its blends. For a turn by
Delta at peak curvature 1/R the blend needs d = R * dhat(Delta) (1.27 R at 90 deg, 0.55 R at
45 deg; :func:`blend_tangent_per_radius`). The caller gives each waypoint an acceptance
radius and the path a minimum turn radius: d = max(acceptance radius, tangent distance at
the minimum turn radius), so the blend stays inside the acceptance radius whenever that
radius leaves room for the turn, and is otherwise the tightest turn allowed; d never exceeds
a leg (half a leg when the leg has a blend at both ends), and a corner whose legs are too
short for its turn is blended tighter than the minimum turn radius. Either case is recorded
in :attr:`MissionPath.corners` for the caller to report. A corner no blend can fly, because
the path turns (nearly) back on itself or because the plane of its legs is so steep that the
blend would climb faster than ``max_climb_rad`` (an out-and-back that changes depth would
loop in the vertical plane), is a *turn on the spot*: the path goes through the waypoint,
and the reference stops there while its heading and pitch turn round at the vehicle's turn
rate (speed / minimum turn radius, or acceptance radius if larger), as at a dwell.

Densely sampled curves. A run of at least three consecutive corners that each turn by 30
deg or less, all the same way, on legs within a factor of three of each other (a helix
sampled every 10 s, a circle clicked every 20 deg) is the sampling of a curve, not a series
of corners: such a run keeps the cubic spline through its waypoints (scipy's, by chord
length; not-a-knot at a free end of the path, tangent to the straight leg where it meets
one), as smooth as a C2 curve through the samples. Its depth is the spline's too when that
is monotone between every two waypoints (a helix: exactly linear); otherwise a monotone
cubic (Fritsch-Carlson), which is only C1 but never overshoots a waypoint's depth and keeps
level stretches level; if neither can (a tangent end against the run's first depth step),
the run is blended corner by corner instead.

Time law. Along the path at each leg's speed by arc length (spline runs: tabulated finely
and inverted), so a mission sampled from a constant-speed curve such as the paper's helix
reproduces its time law. Each waypoint has a *station* on the path: the waypoint itself, or
the middle of its blend (where the blend passes closest to it). The speed of a leg holds
from one station to the next; where two legs have different speeds the reference speed
steps at the station, as an autopilot's speed setpoint does. The attitude is the path
tangent (phi_d = 0) with exact rates. Before t = 0 the reference waits at the first
waypoint; after the last one it holds the last position and attitude.

A waypoint may carry a dwell: the path then goes through the waypoint itself (no blend,
since the reference must wait there), the speed steps to zero and back, and during the dwell
the attitude turns from the incoming leg's to the outgoing leg's by a smoothstep in their
plane (what a turn on the spot is made of).

A waypoint may instead carry a :class:`Loop` (a loiter: NAV_LOITER_*, NAV_DELAY), an orbit of
radius R round it, flown at the speed of the leg that arrives there. An underactuated vehicle
cannot stop on a point, so the reference keeps moving: from the waypoint, heading along the
incoming leg, a half circle of radius R/2 takes it out to the orbit (the two circles touch
there, and the half circle goes through the centre); it then circles, at least ``circle_m``,
until it reaches the point from which a second half circle of radius R/2 brings it back
through the waypoint heading along the outgoing leg. So the loop leaves as it arrived, tangent
to the path: the heading is continuous, the curvature steps between 2/R and 1/R, and the loop
is a stretch of the time law like any leg (it takes (pi R + arc) / v). R > 0 turns to
starboard, R < 0 to port. The last waypoint's loop may never end (``circle_m`` infinite: the
path's duration is then infinite), or change depth on the orbit (``rise_m``, at most the
steepest climb; the path then ends at the waypoint's north and east, ``rise_m`` deeper).

Sampling is compiled (numba) and allocation-free apart from its output: the pieces (lines,
blends, spline runs) are precomputed into flat tables with named slots.

The planner builds one from a mission (auv_core/mission/planner.py, ``plan_mission``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline, PchipInterpolator

from auv_core.kinematics import FloatArray
from auv_core.layout import Layout
from auv_core.trajectories import ReferenceSample, tangent_angles

IntArray = np.ndarray[tuple[int, ...], np.dtype[np.int64]]

_SAMPLES_PER_SEGMENT = 64

#: Acceptance radius of a waypoint that sets none (param2 0 or unset): ArduSub's WPNAV_RADIUS
#: default.
DEFAULT_ACCEPTANCE_M = 2.0

#: Fraction of a blend's length over which its curvature ramps up (and, at the end, down).
BLEND_RAMP = 0.25
#: A corner turning by at most this much may belong to a sampled curve.
DENSE_TURN_MAX_RAD = math.radians(30.0)
#: Fewest consecutive such corners that make a sampled curve.
DENSE_MIN_CORNERS = 3
#: Neighbouring legs of a sampled curve are within this ratio of each other.
DENSE_LEG_RATIO = 3.0
_NO_TURN_RAD = 1e-9  # below this a corner is straight through: nothing to blend
_REVERSAL = 1e-6  # 1 + cos(turn) below this: the path turns back on itself
_DEPTH_TOL_M = 1e-9

# Piece kinds and the slots of a piece's row in the flat table (one (name, width) list).
LINE, BLEND, SPLINE = 0, 1, 2
_PIECE_SLOTS = (("kind", 1), ("origin", 3), ("e1", 3), ("e2", 3), ("length", 1), ("turn", 1),
                ("kappa", 1), ("ramp_xy", 2), ("plateau_xy", 2), ("run", 1))  # fmt: skip
PIECE_LAYOUT = Layout(_PIECE_SLOTS)
N_PIECE = PIECE_LAYOUT.size
Q_KIND, Q_ORIGIN, Q_E1, Q_E2, Q_LENGTH, Q_TURN, Q_KAPPA, Q_RAMP, Q_PLATEAU, Q_RUN = (
    PIECE_LAYOUT.starts(*PIECE_LAYOUT.names)
)
# Slots of a spline run's row: first knot, knot count, first segment, first table row, rows.
R_KNOT, R_NKNOT, R_SEG, R_TAB, R_NTAB = range(5)
# Slots of a station's row: its arc length, arrival time, the speed of the leg leaving it, and
# its turn on the spot (a flag, psi at arrival and its change, theta likewise).
S_S, S_ARRIVE, S_SPEED, S_ON, S_PSI, S_DPSI, S_THETA, S_DTHETA = range(8)
N_STATION = 8
# Slots of a station's loop row (module docstring): a flag, the centre, the radius and its
# sense (+1 starboard), the headings in and out, the arc on the circle, the depth change on
# it, and the speed.
_LOOP_SLOTS = (("on", 1), ("centre", 3), ("radius", 1), ("sense", 1), ("h_in", 1),
               ("h_out", 1), ("circle", 1), ("rise", 1), ("speed", 1))  # fmt: skip
LOOP_LAYOUT = Layout(_LOOP_SLOTS)
N_LOOP = LOOP_LAYOUT.size
L_ON, L_CENTRE, L_RADIUS, L_SENSE, L_HIN, L_HOUT, L_CIRCLE, L_RISE, L_SPEED = LOOP_LAYOUT.starts(
    *LOOP_LAYOUT.names
)

_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)  # Gauss-Legendre on [-1, 1]


class MissionPathError(ValueError):
    """The waypoints or speeds cannot make a path; ``point`` is the waypoint at fault, if one."""

    def __init__(self, message: str, point: int | None = None) -> None:
        super().__init__(message if point is None else f"waypoint {point}: {message}")
        self.reason, self.point = message, point


@dataclass(frozen=True)
class Loop:
    """An orbit flown at a waypoint (module docstring): ``radius_m`` (> 0 starboard, < 0
    port), at least ``circle_m`` of arc on the circle (inf: for ever) and at least
    ``time_s`` in all, ``rise_m`` deeper at its end (last waypoint only)."""

    radius_m: float
    circle_m: float = 0.0
    rise_m: float = 0.0
    time_s: float = 0.0


@dataclass(frozen=True)
class Corner:
    """How the path turns at interior waypoint ``point``.

    ``kind``: "straight" (no turn), "blend", "curve" (inside a sampled-curve run), "stop"
    (a dwell: the path goes through the waypoint), "turn" (a turn on the spot: a stop no
    longer than the turn takes) or "loop" (a :class:`Loop`: the path goes through the
    waypoint). ``tangent_m``: a blend's tangent distance;
    ``needed_m``: the tangent distance its turn needs at the minimum turn radius; ``radius_m``:
    the smallest radius of curvature there (inf when straight, 0 at a stop); ``climb_rad``: the
    steepest climb or descent of the curve there; ``closest_m``: how far the station is from
    the waypoint.
    """

    point: int
    kind: str
    turn_rad: float
    tangent_m: float = 0.0
    needed_m: float = 0.0
    radius_m: float = math.inf
    climb_rad: float = 0.0
    closest_m: float = 0.0


# -- the blend's shape ------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _gl(lo: float, hi: float, th0: float, c: float, s_ramp: float, down: bool,
        length: float) -> tuple[float, float]:  # fmt: skip
    """(int cos theta, int sin theta) over [lo, hi] of a ramp where theta = th0 +- c W(y)."""
    half, mid = 0.5 * (hi - lo), 0.5 * (hi + lo)
    x_acc = y_acc = 0.0
    for k in range(len(_GL_X)):
        s = mid + half * _GL_X[k]
        y = (length - s) / s_ramp if down else s / s_ramp
        w = y * y * y - 0.5 * y * y * y * y
        th = th0 - c * w if down else th0 + c * w
        x_acc += _GL_W[k] * math.cos(th)
        y_acc += _GL_W[k] * math.sin(th)
    return half * x_acc, half * y_acc


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _blend_at(s: float, length: float, turn: float, kappa: float, rx: float, ry: float,
              px: float, py: float) -> tuple[float, float, float, float]:  # fmt: skip
    """(X, Y, theta, curvature) at arc length ``s`` of a blend, in its plane (e1, e2).

    theta is the tangent's angle from e1; X, Y the position from the blend's start. The ramps
    are integrated by 8-point Gauss-Legendre (exact to rounding for these smooth integrands),
    the plateau in closed form; ``rx, ry`` and ``px, py`` are X, Y at its two ends.
    """
    s = min(max(s, 0.0), length)
    s_ramp = BLEND_RAMP * length
    c = kappa * s_ramp  # theta gained over a ramp is c / 2
    if s <= s_ramp:
        y = s / s_ramp
        th = c * (y * y * y - 0.5 * y * y * y * y)
        x, yy = _gl(0.0, s, 0.0, c, s_ramp, False, length)
        return x, yy, th, kappa * y * y * (3.0 - 2.0 * y)
    s_plat = length - s_ramp
    if s <= s_plat:
        th1 = 0.5 * c
        ds = s - s_ramp
        th = th1 + kappa * ds
        h = 0.5 * kappa * ds
        sinc = 1.0 - h * h / 6.0 if abs(h) < 1e-4 else math.sin(h) / h
        chord = ds * sinc
        mid = 0.5 * (th1 + th)
        return rx + chord * math.cos(mid), ry + chord * math.sin(mid), th, kappa
    y = (length - s) / s_ramp
    th = turn - c * (y * y * y - 0.5 * y * y * y * y)
    x, yy = _gl(s_plat, s, turn, c, s_ramp, True, length)
    return px + x, py + yy, th, kappa * y * y * (3.0 - 2.0 * y)


def _blend_shape(turn: float, length: float) -> tuple[float, float, float, float, float]:
    """(kappa_max, ramp X, ramp Y, plateau X, plateau Y) of a blend of ``length`` by ``turn``."""
    kappa = turn / ((1.0 - BLEND_RAMP) * length)
    s_ramp = BLEND_RAMP * length
    rx, ry, _, _ = _blend_at(s_ramp, length, turn, kappa, 0.0, 0.0, 0.0, 0.0)
    px, py, _, _ = _blend_at(length - s_ramp, length, turn, kappa, rx, ry, 0.0, 0.0)
    return kappa, rx, ry, px, py


def _blend_end(turn: float, length: float) -> tuple[float, float]:
    kappa, rx, ry, px, py = _blend_shape(turn, length)
    x, y, _, _ = _blend_at(length, length, turn, kappa, rx, ry, px, py)
    return x, y


def blend_tangent_per_radius(turn: float) -> float:
    """Tangent distance of a blend turning by ``turn`` (rad) at peak curvature 1, per unit radius.

    The blend's length at peak curvature 1/R is turn R / (1 - BLEND_RAMP); it ends on the
    second leg at d = |end| / (2 cos(turn / 2)) from the corner, by symmetry.
    """
    if turn <= _NO_TURN_RAD:
        return 0.0
    length = turn / (1.0 - BLEND_RAMP)
    x, y = _blend_end(turn, length)
    return math.hypot(x, y) / (2.0 * math.cos(0.5 * turn))


def _blend_length(turn: float, tangent_m: float) -> float:
    """Length of the blend by ``turn`` whose ends are ``tangent_m`` from the corner."""
    x, y = _blend_end(turn, 1.0)  # the shape scales with its length
    return 2.0 * tangent_m * math.cos(0.5 * turn) / math.hypot(x, y)


def _plane(t_in: FloatArray, t_out: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """e1 = t_in, e2 the unit vector in the plane of the two legs toward t_out, the turn."""
    c = float(np.clip(np.dot(t_in, t_out), -1.0, 1.0))
    e2 = t_out - c * t_in
    n = float(np.linalg.norm(e2))
    if n < 1e-12:  # straight on, or straight back: turn about the vertical (to starboard)
        e2 = np.array([-t_in[1], t_in[0], 0.0])
        n = float(np.linalg.norm(e2))
        e2 = e2 / n if n > 1e-12 else np.array([0.0, 1.0, 0.0])
    else:
        e2 = e2 / n
    return t_in, e2, math.acos(c)


def _max_climb(e1: FloatArray, e2: FloatArray, turn: float) -> float:
    """Steepest |climb angle| of a tangent cos(a) e1 + sin(a) e2 for a in [0, turn]."""
    a, b = float(e1[2]), float(e2[2])
    best = max(abs(a), abs(a * math.cos(turn) + b * math.sin(turn)))
    peak = math.atan2(b, a)
    for cand in (peak, peak + math.pi, peak - math.pi):
        if 0.0 <= cand <= turn:
            best = max(best, math.hypot(a, b))
    return math.asin(min(best, 1.0))


# -- sampled-curve runs -----------------------------------------------------------------------
@dataclass
class _Run:
    first: int  # first and last waypoint of the spline
    last: int
    free_start: bool  # a free end of the path (not-a-knot), else tangent to the leg before
    free_end: bool


def _dense_runs(
    t: FloatArray, chord: FloatArray, turns: FloatArray, dwell: FloatArray
) -> list[_Run]:
    """The sampled-curve runs among the corners (module docstring)."""
    n = len(chord)  # legs; corners are 1..n-1
    ok = [False] * (n + 1)
    binormal = np.zeros((n + 1, 3))
    for i in range(1, n):
        ok[i] = _NO_TURN_RAD < turns[i] <= DENSE_TURN_MAX_RAD and dwell[i] == 0.0
        if ok[i]:
            b = np.cross(t[i - 1], t[i])
            binormal[i] = b / np.linalg.norm(b)

    def similar(a: float, b: float) -> bool:
        return max(a, b) <= DENSE_LEG_RATIO * min(a, b)

    runs: list[_Run] = []
    i = 1
    while i < n:
        if not ok[i]:
            i += 1
            continue
        j = i
        # Only the legs inside the spline need be alike: a long leg may run into the curve.
        while (j + 1 < n and ok[j + 1] and float(np.dot(binormal[j], binormal[j + 1])) > 0.5
               and (j == i or similar(chord[j - 1], chord[j]))):  # fmt: skip
            j += 1
        if j - i + 1 >= DENSE_MIN_CORNERS:
            free_start = i == 1 and dwell[0] == 0.0 and similar(chord[0], chord[1])
            free_end = j == n - 1 and dwell[n] == 0.0 and similar(chord[n - 1], chord[n - 2])
            runs.append(_Run(0 if free_start else i, n if free_end else j, free_start, free_end))
        i = j + 1
    return runs


def _monotone_segments(coef_z: FloatArray, knots: FloatArray, z: FloatArray) -> bool:
    """True if each cubic piece of z stays between its two waypoints' depths."""
    for k in range(len(knots) - 1):
        c3, c2, c1, c0 = coef_z[:, k]
        h = knots[k + 1] - knots[k]
        cand = [0.0, h]
        if abs(c3) > 0.0:
            disc = c2 * c2 - 3.0 * c3 * c1
            if disc >= 0.0:
                r = math.sqrt(disc)
                cand += [(-c2 + r) / (3.0 * c3), (-c2 - r) / (3.0 * c3)]
        elif abs(c2) > 0.0:
            cand.append(-c1 / (2.0 * c2))
        vals = [((c3 * x + c2) * x + c1) * x + c0 for x in cand if 0.0 <= x <= h]
        lo, hi = min(z[k], z[k + 1]), max(z[k], z[k + 1])
        if min(vals) < lo - _DEPTH_TOL_M or max(vals) > hi + _DEPTH_TOL_M:
            return False
    return True


def _run_spline(p: FloatArray, t: FloatArray, run: _Run) -> tuple[FloatArray, FloatArray] | None:
    """(knots (m,), coefficients (4, m - 1, 3)) of a run, or None if its depth would overshoot."""
    pts = p[run.first : run.last + 1]
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    free = "not-a-knot" if len(pts) > 3 else "natural"
    start = free if run.free_start else (1, t[run.first - 1])
    end = free if run.free_end else (1, t[run.last])
    spline = CubicSpline(knots, pts, bc_type=(start, end))
    coef = np.array(spline.c)
    z = pts[:, 2]
    if not _monotone_segments(coef[:, :, 2], knots, z):
        slopes = PchipInterpolator(knots, z).derivative()(knots)
        if not run.free_start:
            slopes[0] = t[run.first - 1][2]
        if not run.free_end:
            slopes[-1] = t[run.last][2]
        coef[:, :, 2] = CubicHermiteSpline(knots, z, slopes).c
        if not _monotone_segments(coef[:, :, 2], knots, z):
            return None
    return knots, coef


def _eval_pp(coef: FloatArray, knots: FloatArray, u: FloatArray, order: int) -> FloatArray:
    """d^order p / du^order of piecewise cubics at ``u`` (m,), shape (m, 3)."""
    i = np.clip(np.searchsorted(knots, u, side="right") - 1, 0, len(knots) - 2)
    h = (u - knots[i])[:, None]
    c0, c1, c2, c3 = coef[0, i], coef[1, i], coef[2, i], coef[3, i]
    if order == 0:
        out: FloatArray = ((c0 * h + c1) * h + c2) * h + c3
    elif order == 1:
        out = (3.0 * c0 * h + 2.0 * c1) * h + c2
    else:
        out = 6.0 * c0 * h + 2.0 * c1
    return out


# -- the path ---------------------------------------------------------------------------------
class MissionPath:
    """eta_d(t) through ``points`` (n, 3) with ``speeds`` (n - 1,) m/s on the legs.

    ``dwell_s`` (n,), optional: seconds the reference waits at each waypoint.
    ``loops`` (n,), optional: the :class:`Loop` flown at each waypoint (None: none).
    ``acceptance_m``: the acceptance radius of each waypoint (one number for all, or (n,)).
    ``min_turn_radius_m``: the tightest turn a blend may make (0: blends as large as the
    acceptance radii and legs allow); ``max_climb_rad``: the steepest a blend may climb (a
    corner whose blend would be steeper is a turn on the spot). Module docstring for the
    geometry and the time law.
    """

    def __init__(
        self,
        points: Sequence[Sequence[float]],
        speeds: Sequence[float],
        dwell_s: Sequence[float] | None = None,
        *,
        acceptance_m: float | Sequence[float] = DEFAULT_ACCEPTANCE_M,
        min_turn_radius_m: float = 0.0,
        max_climb_rad: float = 0.5 * math.pi,
        loops: Sequence[Loop | None] | None = None,
    ) -> None:
        p = np.asarray(points, dtype=np.float64)
        v = np.asarray(speeds, dtype=np.float64)
        w = np.zeros(len(p)) if dwell_s is None else np.asarray(dwell_s, dtype=np.float64)
        acc = np.broadcast_to(np.asarray(acceptance_m, dtype=np.float64), (len(p),)).copy()
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
            raise MissionPathError("a path needs at least two waypoints of (north, east, down)")
        if v.shape != (len(p) - 1,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise MissionPathError("every leg needs a positive, finite speed")
        if not np.all(np.isfinite(p)):
            raise MissionPathError("waypoints must be finite")
        if w.shape != (len(p),) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise MissionPathError("every dwell must be a finite, non-negative time")
        if not np.all(np.isfinite(acc)) or np.any(acc < 0):
            raise MissionPathError("every acceptance radius must be finite and non-negative")
        if not (math.isfinite(min_turn_radius_m) and min_turn_radius_m >= 0.0):
            raise MissionPathError("the minimum turn radius must be finite and non-negative")
        if not 0.0 < max_climb_rad <= 0.5 * math.pi:
            raise MissionPathError("the steepest climb must be in (0, pi/2] rad")
        diff = np.diff(p, axis=0)
        chord = np.linalg.norm(diff, axis=1)
        if np.any(chord < 1e-6):
            bad = int(np.argmax(chord < 1e-6)) + 1
            raise MissionPathError("consecutive waypoints must differ", bad)
        n = len(chord)
        self.points, self.speeds, self.dwell_s, self.acceptance_m = p, v, w, acc
        self.min_turn_radius_m = float(min_turn_radius_m)
        t = diff / chord[:, None]
        self.tangents = t  # (n - 1 legs, 3) unit directions
        turns = np.zeros(n + 1)
        for i in range(1, n):
            turns[i] = math.acos(float(np.clip(np.dot(t[i - 1], t[i]), -1.0, 1.0)))
        self._loops = _loop_rows(p, t, v, [None] * len(p) if loops is None else loops,
                                 max_climb_rad)  # fmt: skip
        self.loop_s = np.zeros(len(p))  # each loop's duration (s)
        for i in range(n + 1):
            row = self._loops[i]
            if row[L_ON] > 0.0:
                if w[i] > 0.0:
                    raise MissionPathError("a waypoint may have a dwell or a loop, not both", i)
                self.loop_s[i] = (math.pi * row[L_RADIUS] + row[L_CIRCLE]) / row[L_SPEED]
        w = w + self.loop_s
        splines: list[tuple[_Run, FloatArray, FloatArray]] = []
        for run in _dense_runs(t, chord, turns, w):
            made = _run_spline(p, t, run)
            if made is not None:
                splines.append((run, *made))
        in_run = np.zeros(n + 1, dtype=bool)  # corners a spline takes care of
        for run, _, _ in splines:
            in_run[run.first : run.last + 1] = True
        blended = np.zeros(n + 1, dtype=bool)
        spin = np.zeros(n + 1)  # seconds of turning on the spot, where no blend can be flown
        for i in range(1, n):
            blended[i] = not in_run[i] and w[i] == 0.0 and turns[i] > _NO_TURN_RAD
            if not blended[i]:
                continue
            e1, e2, turn = _plane(t[i - 1], t[i])
            legs = max(abs(math.asin(t[i - 1][2])), abs(math.asin(t[i][2])))
            if (1.0 + math.cos(turn) < _REVERSAL
                    or _max_climb(e1, e2, turn) > max(max_climb_rad, legs) + 1e-9):  # fmt: skip
                blended[i] = False
                radius = max(self.min_turn_radius_m, float(acc[i]))
                if radius <= 0.0:
                    raise MissionPathError(
                        "a turn needs an acceptance radius or a minimum turn radius", i
                    )
                spin[i] = turn * radius / float(v[i - 1])  # at the vehicle's turn rate
        self.spin_s = spin
        w = w + spin
        # Tangent distance of each blend (module docstring).
        tangent = np.zeros(n + 1)
        needed = np.zeros(n + 1)
        for i in range(1, n):
            if not blended[i]:
                continue
            needed[i] = self.min_turn_radius_m * blend_tangent_per_radius(float(turns[i]))
            room = min(chord[i - 1] * (0.5 if blended[i - 1] else 1.0),
                       chord[i] * (0.5 if blended[i + 1] else 1.0))  # fmt: skip
            tangent[i] = min(max(acc[i], needed[i]), room)
            if tangent[i] <= 1e-9:
                raise MissionPathError(
                    "a turn needs an acceptance radius or a minimum turn radius", i
                )
        self._build(p, t, chord, turns, w, splines, blended, tangent, needed, spin)

    # -- construction -----------------------------------------------------------------------
    def _build(self, p: FloatArray, t: FloatArray, chord: FloatArray, turns: FloatArray,
               w: FloatArray, splines: list[tuple[_Run, FloatArray, FloatArray]],
               blended: FloatArray, tangent: FloatArray, needed: FloatArray,
               spin: FloatArray) -> None:  # fmt: skip
        n = len(chord)
        rows: list[FloatArray] = []
        kinds: list[int] = []
        starts: list[float] = []
        station = np.zeros(n + 1)
        corners: dict[int, Corner] = {}
        knots_all: list[FloatArray] = []
        coef_all: list[FloatArray] = []
        s_all: list[FloatArray] = []
        u_all: list[FloatArray] = []
        run_rows: list[list[int]] = []
        counts = [0, 0, 0]  # knots, segments, table rows so far
        by_first = {run.first: (run, knots, coef) for run, knots, coef in splines}
        s = 0.0

        def add(kind: int, row: FloatArray, length: float) -> None:
            nonlocal s
            row[Q_KIND] = kind
            kinds.append(kind)
            rows.append(row)
            starts.append(s)
            s += length

        k = 0
        while k < n:
            if k in by_first:
                run, knots, coef = by_first[k]
                u_tab, s_tab = _arc_table(coef, knots)
                r = len(run_rows)
                run_rows.append([counts[0], len(knots), counts[1], counts[2], len(u_tab)])
                counts[0] += len(knots)
                counts[1] += len(knots) - 1
                counts[2] += len(u_tab)
                knots_all.append(knots)
                coef_all.append(coef)
                s_all.append(s_tab)
                u_all.append(u_tab)
                row = np.zeros(N_PIECE)
                row[Q_LENGTH], row[Q_RUN] = s_tab[-1], r
                s0 = s
                add(SPLINE, row, float(s_tab[-1]))
                knot_s = np.interp(knots, u_tab, s_tab)
                station[run.first : run.last + 1] = s0 + knot_s
                curv, climb = _run_shape(coef, knots)
                for j in range(run.first, run.last + 1):
                    if 0 < j < n:
                        lo, hi = max(j - 1 - run.first, 0), min(j - run.first, len(knots) - 2)
                        corners[j] = Corner(j, "curve", float(turns[j]),
                                            radius_m=float(1.0 / max(curv[lo:hi + 1].max(), 1e-12)),
                                            climb_rad=float(climb[lo:hi + 1].max()))  # fmt: skip
                k = run.last
                continue
            # A straight leg from P_k (after its blend) to P_k+1 (before its blend).
            a, b = tangent[k], tangent[k + 1]
            length = chord[k] - a - b
            if length > 1e-9:
                row = np.zeros(N_PIECE)
                row[Q_ORIGIN : Q_ORIGIN + 3] = p[k] + a * t[k]
                row[Q_E1 : Q_E1 + 3] = t[k]
                row[Q_LENGTH] = length
                add(LINE, row, length)
            if k + 1 < n and blended[k + 1]:
                i = k + 1
                e1, e2, turn = _plane(t[i - 1], t[i])
                length = _blend_length(turn, float(tangent[i]))
                kappa, rx, ry, px, py = _blend_shape(turn, length)
                row = np.zeros(N_PIECE)
                row[Q_ORIGIN : Q_ORIGIN + 3] = p[i] - tangent[i] * t[i - 1]
                row[Q_E1 : Q_E1 + 3], row[Q_E2 : Q_E2 + 3] = e1, e2
                row[Q_LENGTH], row[Q_TURN], row[Q_KAPPA] = length, turn, kappa
                row[Q_RAMP : Q_RAMP + 2], row[Q_PLATEAU : Q_PLATEAU + 2] = (rx, ry), (px, py)
                mx, my, _, _ = _blend_at(0.5 * length, length, turn, kappa, rx, ry, px, py)
                mid = row[Q_ORIGIN : Q_ORIGIN + 3] + mx * e1 + my * e2
                station[i] = s + 0.5 * length
                corners[i] = Corner(i, "blend", turn, float(tangent[i]), float(needed[i]),
                                    1.0 / kappa, _max_climb(e1, e2, turn),
                                    float(np.linalg.norm(mid - p[i])))  # fmt: skip
                add(BLEND, row, length)
            elif k + 1 <= n:
                station[k + 1] = s
            k += 1
        for i in range(1, n):
            if i not in corners:
                kind = "straight"
                if self._loops[i, L_ON] > 0.0:
                    kind = "loop"
                elif w[i] > 0.0 and turns[i] > _NO_TURN_RAD:
                    kind = "turn" if spin[i] > 0.0 else "stop"
                steep = max(abs(math.asin(float(t[i - 1][2]))), abs(math.asin(float(t[i][2]))))
                corners[i] = Corner(i, kind, float(turns[i]),
                                    radius_m=math.inf if kind == "straight" else 0.0,
                                    climb_rad=steep)  # fmt: skip
        self.corners = tuple(corners[i] for i in range(1, n))
        self.length_m = s
        self.station_s = station
        starts.append(s)
        self._piece_s0 = np.array(starts)
        self._kind = np.array(kinds, dtype=np.int64)  # also in the table: for the Python side
        self._data = np.array(rows).reshape(len(rows), N_PIECE)
        self._knots = np.concatenate(knots_all) if knots_all else np.zeros(2)
        self._coef = (np.concatenate(coef_all, axis=1) if coef_all
                      else np.zeros((4, 1, 3)))  # fmt: skip
        self._tab = (np.array([np.concatenate(s_all), np.concatenate(u_all)]) if s_all
                     else np.zeros((2, 2)))  # fmt: skip
        self._runs = np.array(run_rows, dtype=np.int64).reshape(len(run_rows), 5)
        # At a stop the attitude turns from the incoming leg's to the outgoing one's: heading
        # and pitch each by a smoothstep (through starboard if straight back).
        rot = np.zeros((n + 1, 5))
        for i in range(1, n):
            if w[i] > 0.0 and turns[i] > _NO_TURN_RAD and self._loops[i, L_ON] == 0.0:
                psi = [math.atan2(x[1], x[0]) for x in (t[i - 1], t[i])]
                theta = [-math.atan2(x[2], math.hypot(x[0], x[1])) for x in (t[i - 1], t[i])]
                d_psi = math.remainder(psi[1] - psi[0], 2.0 * math.pi)
                if abs(abs(d_psi) - math.pi) < 1e-9:
                    d_psi = math.pi
                rot[i] = (1.0, psi[0], d_psi, theta[0], theta[1] - theta[0])
        # Arrival and departure time at each station; a leg runs from departure to arrival.
        self.arrive_s = np.zeros(n + 1)
        self.depart_s = np.zeros(n + 1)
        self.depart_s[0] = w[0]
        for i in range(1, n + 1):
            leg_s = (station[i] - station[i - 1]) / self.speeds[i - 1]
            self.arrive_s[i] = self.depart_s[i - 1] + leg_s
            self.depart_s[i] = self.arrive_s[i] + w[i]
        # The plane through each waypoint that a vehicle passing it crosses: normal to the
        # bisector of its legs (to the only leg at the ends).
        normals = np.zeros((n + 1, 3))
        normals[0], normals[n] = t[0], t[n - 1]
        for i in range(1, n):
            b = t[i - 1] + t[i]
            nb = float(np.linalg.norm(b))
            normals[i] = b / nb if nb > 1e-9 else t[i - 1]
        self.plane_normals = normals
        self._stations = np.zeros((n + 1, N_STATION))
        self._stations[:, S_S], self._stations[:, S_ARRIVE] = station, self.arrive_s
        self._stations[:n, S_SPEED] = self.speeds
        self._stations[:, S_ON:] = rot

    @property
    def duration_s(self) -> float:
        return float(self.depart_s[-1])

    @property
    def junction_s(self) -> FloatArray:
        """Arc length (m) of every junction between two pieces (line, blend, spline run)."""
        return self._piece_s0[1:-1].copy()

    def pieces(self) -> list[tuple[str, float, float]]:
        """(kind, start s, end s) of each piece along the path: "line", "blend" or "spline"."""
        names = {LINE: "line", BLEND: "blend", SPLINE: "spline"}
        return [(names[int(k)], float(a), float(b))
                for k, a, b in zip(self._kind, self._piece_s0[:-1], self._piece_s0[1:],
                                   strict=True)]  # fmt: skip

    def time_at(self, s: float) -> float:
        """When the reference is (first) at arc length ``s`` (m) along the path."""
        k = min(max(int(np.searchsorted(self.station_s, s, side="right")) - 1, 0),
                len(self.speeds) - 1)  # fmt: skip
        return float(self.depart_s[k] + (s - self.station_s[k]) / self.speeds[k])

    def sample(self, t: float) -> ReferenceSample:
        out = np.empty(15)
        _sample(
            t,
            self.depart_s,
            self._stations,
            self._piece_s0,
            self._data,
            self._knots,
            self._coef,
            self._tab,
            self._runs,
            self._loops,
            out,
        )
        return ReferenceSample(eta_d=out[0:6], eta_d_dot=out[6:12], p_ddot=out[12:15])


def _arc_table(coef: FloatArray, knots: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(u, s): the spline parameter and the arc length along it, finely tabulated (Simpson)."""
    u = np.concatenate([np.linspace(knots[i], knots[i + 1], _SAMPLES_PER_SEGMENT, endpoint=False)
                        for i in range(len(knots) - 1)] + [knots[-1:]])  # fmt: skip
    mid = 0.5 * (u[1:] + u[:-1])
    speed = lambda x: np.linalg.norm(_eval_pp(coef, knots, x, 1), axis=1)  # noqa: E731
    ds = (u[1:] - u[:-1]) / 6.0 * (speed(u[:-1]) + 4.0 * speed(mid) + speed(u[1:]))
    return u, np.concatenate([[0.0], np.cumsum(ds)])


def _run_shape(coef: FloatArray, knots: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per segment of a spline run: its largest curvature (1/m) and steepest |climb| (rad)."""
    m = len(knots) - 1
    curv, climb = np.zeros(m), np.zeros(m)
    for k in range(m):
        u = np.linspace(knots[k], knots[k + 1], 17)
        d1, d2 = _eval_pp(coef, knots, u, 1), _eval_pp(coef, knots, u, 2)
        g = np.linalg.norm(d1, axis=1)
        curv[k] = float(np.max(np.linalg.norm(np.cross(d1, d2), axis=1) / g**3))
        climb[k] = float(np.max(np.abs(np.arcsin(np.clip(d1[:, 2] / g, -1.0, 1.0)))))
    return curv, climb


# -- loops ------------------------------------------------------------------------------------
def _heading(t: FloatArray, fallback: float) -> float:
    """Heading (rad) of a direction; ``fallback`` when it is vertical."""
    return math.atan2(t[1], t[0]) if math.hypot(t[0], t[1]) > 1e-9 else fallback


def _loop_rows(p: FloatArray, t: FloatArray, v: FloatArray, loops: Sequence[Loop | None],
               max_climb_rad: float) -> FloatArray:  # fmt: skip
    """The loop table (one LOOP_LAYOUT row per waypoint) of ``loops`` (module docstring)."""
    n = len(p) - 1
    if len(loops) != len(p):
        raise MissionPathError("give one loop (or None) per waypoint")
    rows = np.zeros((len(p), N_LOOP))
    for i, lp in enumerate(loops):
        if lp is None:
            continue
        if not (math.isfinite(lp.radius_m) and lp.radius_m != 0.0):
            raise MissionPathError("a loop needs a finite, non-zero radius", i)
        if not (lp.circle_m >= 0.0 and (math.isfinite(lp.circle_m) or i == n)):
            raise MissionPathError("a loop's arc must be non-negative, and finite but at the "
                                   "last waypoint", i)  # fmt: skip
        if not (math.isfinite(lp.rise_m) and (lp.rise_m == 0.0 or i == n)):
            raise MissionPathError("only the last waypoint's loop may change depth", i)
        if not (math.isfinite(lp.time_s) and lp.time_s >= 0.0):
            raise MissionPathError("a loop's time must be finite and non-negative", i)
        h_in = _heading(t[i - 1] if i > 0 else t[0], 0.0)
        h_out = _heading(t[i], h_in) if i < n else h_in
        sense, rho = math.copysign(1.0, lp.radius_m), abs(lp.radius_m)
        speed = v[i - 1] if i > 0 else v[0]
        least = max(lp.circle_m, lp.time_s * speed - math.pi * rho)
        if lp.rise_m != 0.0:  # a climb takes a lap at least, and no steeper than allowed
            least = max(least, 2.0 * math.pi * rho, abs(lp.rise_m) / math.tan(max_climb_rad))
        arc = math.remainder(sense * (h_out - h_in), 2.0 * math.pi) % (2.0 * math.pi)
        if math.isinf(least):
            circle = math.inf
        else:
            laps = max(math.ceil((least / rho - arc) / (2.0 * math.pi) - 1e-12), 0)
            circle = rho * (arc + 2.0 * math.pi * laps)
        rows[i, L_ON], rows[i, L_CENTRE : L_CENTRE + 3] = 1.0, p[i]
        rows[i, L_RADIUS], rows[i, L_SENSE] = rho, sense
        rows[i, L_HIN], rows[i, L_HOUT] = h_in, h_out
        rows[i, L_CIRCLE], rows[i, L_RISE] = circle, lp.rise_m
        rows[i, L_SPEED] = speed
    return rows


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _loop_at(tau: float, row: FloatArray, moving: bool, out: FloatArray) -> None:
    """Position, velocity and acceleration ``tau`` seconds into a loop (module docstring) into
    out[0:9]; not ``moving``: out[3:6] is the unit tangent, the acceleration zero.

    Each of its three arcs is a circle of radius r about a centre c, turning with sense sigma:
    at heading h the point is c - r n(h), with n(h) = sigma (-sin h, cos h) the unit normal
    towards the centre.
    """
    rho, sig, v = row[L_RADIUS], row[L_SENSE], row[L_SPEED]
    circle, rise = row[L_CIRCLE], row[L_RISE]
    half = 0.5 * math.pi * rho  # a half circle of radius rho / 2
    s = min(v * max(tau, 0.0), 2.0 * half + circle)
    cn, ce, z = row[L_CENTRE], row[L_CENTRE + 1], row[L_CENTRE + 2]
    vz = 0.0
    if s < half:  # out to the orbit
        r = 0.5 * rho
        cn, ce = cn - r * sig * math.sin(row[L_HIN]), ce + r * sig * math.cos(row[L_HIN])
        h = row[L_HIN] + sig * s / r
    elif s < half + circle:  # on it
        r = rho
        h = row[L_HIN] + math.pi + sig * (s - half) / r
        if rise != 0.0:
            z += rise * (s - half) / circle
            vz = v * rise / circle
    else:  # back through the centre
        r = 0.5 * rho
        cn, ce = cn - r * sig * math.sin(row[L_HOUT]), ce + r * sig * math.cos(row[L_HOUT])
        h = row[L_HOUT] + math.pi + sig * (s - half - circle) / r
        z += rise
    c, sn = math.cos(h), math.sin(h)
    out[0], out[1], out[2] = cn + r * sig * sn, ce - r * sig * c, z
    if moving:
        a = v * v / r
        out[3], out[4], out[5] = v * c, v * sn, vz
        out[6], out[7], out[8] = -a * sig * sn, a * sig * c, 0.0
    else:
        out[3], out[4], out[5] = c, sn, 0.0
        out[6] = out[7] = out[8] = 0.0


# -- the compiled sample --------------------------------------------------------------------
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _piece_at(s: float, piece_s0: FloatArray, data: FloatArray, knots: FloatArray,
              coef: FloatArray, tab: FloatArray, runs: IntArray, v: float,
              out: FloatArray) -> None:  # fmt: skip
    """Position, velocity and acceleration at arc length ``s`` moving at ``v`` into out[0:9]
    (out[0:3] p, out[3:6] v, out[6:9] a); with v = 0, out[3:6] is the unit tangent."""
    j = min(max(int(np.searchsorted(piece_s0, s, side="right")) - 1, 0), len(data) - 1)
    row = data[j]
    kind = int(row[Q_KIND])
    local = min(max(s - piece_s0[j], 0.0), row[Q_LENGTH])
    speed = v if v > 0.0 else 1.0  # at rest: report the unit tangent
    if kind == LINE:
        for k in range(3):
            e = row[Q_E1 + k]
            out[k] = row[Q_ORIGIN + k] + local * e
            out[3 + k] = speed * e
            out[6 + k] = 0.0
    elif kind == BLEND:
        x, y, th, kap = _blend_at(local, row[Q_LENGTH], row[Q_TURN], row[Q_KAPPA],
                                  row[Q_RAMP], row[Q_RAMP + 1], row[Q_PLATEAU],
                                  row[Q_PLATEAU + 1])  # fmt: skip
        c, sn = math.cos(th), math.sin(th)
        a = v * v * kap
        for k in range(3):
            e1, e2 = row[Q_E1 + k], row[Q_E2 + k]
            out[k] = row[Q_ORIGIN + k] + x * e1 + y * e2
            out[3 + k] = speed * (c * e1 + sn * e2)
            out[6 + k] = a * (c * e2 - sn * e1)
    else:
        r = int(row[Q_RUN])
        k0, nk, seg0 = runs[r, R_KNOT], runs[r, R_NKNOT], runs[r, R_SEG]
        t0, nt = runs[r, R_TAB], runs[r, R_NTAB]
        kn = knots[k0 : k0 + nk]
        u = np.interp(local, tab[0, t0 : t0 + nt], tab[1, t0 : t0 + nt])
        i = min(max(int(np.searchsorted(kn, u, side="right")) - 1, 0), nk - 2)
        h = u - kn[i]
        d1x = d1y = d1z = d2x = d2y = d2z = 0.0
        for k in range(3):
            c0, c1 = coef[0, seg0 + i, k], coef[1, seg0 + i, k]
            c2, c3 = coef[2, seg0 + i, k], coef[3, seg0 + i, k]
            out[k] = ((c0 * h + c1) * h + c2) * h + c3
            d1 = (3.0 * c0 * h + 2.0 * c1) * h + c2
            d2 = 6.0 * c0 * h + 2.0 * c1
            if k == 0:
                d1x, d2x = d1, d2
            elif k == 1:
                d1y, d2y = d1, d2
            else:
                d1z, d2z = d1, d2
        g = math.sqrt(d1x * d1x + d1y * d1y + d1z * d1z)
        u_dot = speed / g
        u_ddot = -(v * v) * (d1x * d2x + d1y * d2y + d1z * d2z) / g**4
        out[3], out[4], out[5] = d1x * u_dot, d1y * u_dot, d1z * u_dot
        if v > 0.0:
            out[6] = d2x * u_dot * u_dot + d1x * u_ddot
            out[7] = d2y * u_dot * u_dot + d1y * u_ddot
            out[8] = d2z * u_dot * u_dot + d1z * u_ddot
        else:
            out[6] = out[7] = out[8] = 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sample(
    t: float,
    depart: FloatArray,
    stations: FloatArray,
    piece_s0: FloatArray,
    data: FloatArray,
    knots: FloatArray,
    coef: FloatArray,
    tab: FloatArray,
    runs: IntArray,
    loops: FloatArray,
    out: FloatArray,
) -> None:
    """eta_d, eta_d_dot, p_ddot at ``t`` into ``out`` (15,): once per control period, compiled.

    The time law gives the arc length s and the speed; the piece at s (or the loop being
    flown) gives the position and its derivatives; the attitude is the tangent's, with exact
    rates.
    """
    duration = depart[-1]
    t_c = min(max(t, 0.0), duration)
    found = int(np.searchsorted(depart, t_c, side="right")) - 1
    leg = min(max(found, 0), len(depart) - 2)
    moving = found >= 0 and t_c < stations[leg + 1, S_ARRIVE] and 0.0 <= t <= duration
    s = stations[0, S_S]  # still waiting at the first waypoint
    if found >= 0:
        s = min(stations[leg, S_S] + stations[leg, S_SPEED] * (t_c - depart[leg]),
                stations[leg + 1, S_S])  # fmt: skip
    v = stations[leg, S_SPEED] if moving else 0.0
    at = leg + 1 if found >= 0 else 0  # the station it waits at, when not moving
    if (not moving and loops[at, L_ON] > 0.0
            and stations[at, S_ARRIVE] <= t_c <= depart[at]):  # fmt: skip
        v = loops[at, L_SPEED] if 0.0 <= t <= duration else 0.0
        _loop_at(t_c - stations[at, S_ARRIVE], loops[at], v > 0.0, out)
    else:
        _piece_at(s, piece_s0, data, knots, coef, tab, runs, v, out)
    px, py, pz = out[0], out[1], out[2]
    vx, vy, vz, ax, ay, az = out[3], out[4], out[5], out[6], out[7], out[8]
    if v > 0.0:
        theta, psi, theta_dot, psi_dot = tangent_angles(vx, vy, vz, ax, ay, az)
    else:
        dwell = at
        row = stations[dwell]
        if row[S_ON] > 0.0 and row[S_ARRIVE] <= t_c < depart[dwell]:
            # Turning on the spot from the incoming leg's attitude to the outgoing one's.
            span = depart[dwell] - row[S_ARRIVE]
            sig = (t_c - row[S_ARRIVE]) / span
            shape, rate = sig * sig * (3.0 - 2.0 * sig), 6.0 * sig * (1.0 - sig) / span
            psi = row[S_PSI] + row[S_DPSI] * shape
            theta = row[S_THETA] + row[S_DTHETA] * shape
            psi_dot, theta_dot = row[S_DPSI] * rate, row[S_DTHETA] * rate
            psi = math.atan2(math.sin(psi), math.cos(psi))
        else:
            g = math.sqrt(vx * vx + vy * vy + vz * vz)
            theta, psi, theta_dot, psi_dot = tangent_angles(vx / g, vy / g, vz / g, 0.0, 0.0, 0.0)
        vx = vy = vz = ax = ay = az = 0.0
    out[0], out[1], out[2], out[3], out[4], out[5] = px, py, pz, 0.0, theta, psi
    out[6], out[7], out[8] = vx, vy, vz
    out[9], out[10], out[11] = 0.0, theta_dot, psi_dot
    out[12], out[13], out[14] = ax, ay, az
