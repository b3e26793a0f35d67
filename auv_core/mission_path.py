"""A time-parameterized reference through waypoints: what a mission becomes (DESIGN.md §4).

The geometry is a C2 curve: a cubic spline (scipy's, not-a-knot ends) through the waypoints
(NED positions), parameterized by cumulative chord length. The time law runs along it at the
commanded speed of each leg (DO_CHANGE_SPEED), using the curve's arc length (tabulated finely
and inverted), so a mission sampled from a constant-speed curve such as the paper's helix
reproduces its time law. The attitude is the path tangent (phi_d = 0), with exact rates, as for
the analytic references. Before t = 0 the reference waits at the first waypoint; after the
last one it holds the last position and attitude.

Work toward issue 5: the controller does not yet follow a mission with it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.interpolate import CubicSpline

from auv_core.kinematics import FloatArray
from auv_core.trajectories import ReferenceSample, tangent_attitude

_SAMPLES_PER_SEGMENT = 64


class MissionPathError(ValueError):
    """The waypoints or speeds cannot make a path."""


class SplinePath:
    """eta_d(t) through ``points`` (n, 3) with ``speeds`` (n - 1,) m/s on the legs."""

    def __init__(self, points: Sequence[Sequence[float]], speeds: Sequence[float]) -> None:
        p = np.asarray(points, dtype=np.float64)
        v = np.asarray(speeds, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
            raise MissionPathError("a path needs at least two waypoints of (north, east, down)")
        if v.shape != (len(p) - 1,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise MissionPathError("every leg needs a positive, finite speed")
        if not np.all(np.isfinite(p)):
            raise MissionPathError("waypoints must be finite")
        chord = np.linalg.norm(np.diff(p, axis=0), axis=1)
        if np.any(chord < 1e-6):
            raise MissionPathError("consecutive waypoints must differ")
        self.knots = np.concatenate([[0.0], np.cumsum(chord)])
        # Not-a-knot ends: a natural spline's zero end curvature bends a curved path at its
        # ends (4.9 cm and 0.029 rad off the sampled helix); not-a-knot follows it there too.
        self._spline = CubicSpline(self.knots, p, bc_type="not-a-knot" if len(p) > 3 else "natural")
        self.points, self.speeds = p, v
        # Arc length along the curve, tabulated finely (Simpson on each small interval).
        u = np.concatenate([np.linspace(self.knots[i], self.knots[i + 1], _SAMPLES_PER_SEGMENT,
                                        endpoint=False) for i in range(len(chord))]
                           + [self.knots[-1:]])  # fmt: skip
        mid = 0.5 * (u[1:] + u[:-1])
        speed = lambda x: np.linalg.norm(self._eval(x, 1), axis=1)  # noqa: E731
        ds = (u[1:] - u[:-1]) / 6.0 * (speed(u[:-1]) + 4.0 * speed(mid) + speed(u[1:]))
        self._u = u
        self._s = np.concatenate([[0.0], np.cumsum(ds)])
        leg_s = np.interp(self.knots, self._u, self._s)  # arc length at each waypoint
        self._leg_s = leg_s
        self._leg_t = np.concatenate([[0.0], np.cumsum(np.diff(leg_s) / v)])

    @property
    def duration_s(self) -> float:
        return float(self._leg_t[-1])

    def _eval(self, u: FloatArray, order: int) -> FloatArray:
        """d^order p / du^order at parameters ``u`` (m,), shape (m, 3)."""
        out: FloatArray = self._spline(np.atleast_1d(np.asarray(u, dtype=np.float64)), order)
        return out

    def sample(self, t: float) -> ReferenceSample:
        t_c = min(max(t, 0.0), self.duration_s)
        found = int(np.searchsorted(self._leg_t, t_c, side="right")) - 1
        leg = min(found, len(self.speeds) - 1)
        v = float(self.speeds[leg]) if 0.0 <= t <= self.duration_s else 0.0
        s = self._leg_s[leg] + float(self.speeds[leg]) * (t_c - self._leg_t[leg])
        u = float(np.interp(s, self._s, self._u))
        p, d1, d2 = (self._eval(np.array([u]), n)[0] for n in (0, 1, 2))
        g = float(np.linalg.norm(d1))
        u_dot = v / g
        u_ddot = -(v * v) * float(d1 @ d2) / g**4
        vel = d1 * u_dot
        acc = d2 * u_dot * u_dot + d1 * u_ddot
        # Attitude along the tangent (also when holding: the tangent of the path there).
        tangent = d1 * (u_dot if v > 0 else 1.0 / g)
        theta, psi, theta_dot, psi_dot = tangent_attitude(tangent, acc if v > 0 else np.zeros(3))
        eta_d = np.array([p[0], p[1], p[2], 0.0, theta, psi])
        eta_d_dot = np.array([vel[0], vel[1], vel[2], 0.0, theta_dot, psi_dot])
        return ReferenceSample(eta_d=eta_d, eta_d_dot=eta_d_dot, p_ddot=acc)
