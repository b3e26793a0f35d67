"""A practitioner's baseline: a REMUS-class autopilot of PID loops (docs/paper_notes.md, 9).

Not a law of the paper. It replaces both the outer loop and the inner law of the other methods
and hands its tau (6,) to the same allocation, speed floor, servo model and anti-windup mask.
Given the reference sample (eta_d, eta_d_dot, p_ddot), eta and nu, with the path frame at
eta_d turned by the path-tangent course chi_p = atan2(v_E, v_N) of eta_d_dot:

* along-track x_e and cross-track y_e: [x_e, y_e] = R(chi_p)^T (p_NE - p_d,NE);
* surge: u_c = clip(|p_d_dot| + clip(-(k_x x_e + k_ix int x_e), +-along_max), u_min, u_max),
  tau_u = M_uu (k_u (u_c - u) + k_iu int (u_c - u)) + the nominal model's drag at u;
* heading, integral line of sight (Fossen 2021, ch. 12; Borhaug, Pavlov & Pettersen 2008):
  psi_d = chi_p - atan((y_e + kappa y_int) / Delta),
  y_int_dot = Delta y_e / (Delta^2 + (y_e + kappa y_int)^2);
  r_c = clip(k_psi / k_r ssa(psi_d - psi), +-rate_max),
  tau_r = M_rr (k_r (r_c - r) + k_ipsi int ssa(psi_d - psi)), i.e. the PID
  M_rr (k_psi ssa(psi_d - psi) - k_r r + k_ipsi int) while r_c is inside its bound;
* depth -> pitch -> moving mass: theta_path = -atan2(v_D, |v_NE|),
  theta_d = clip(theta_path + atan(k_z (z - z_d) + k_iz int (z - z_d)), +-theta_max)
  (z down, nose up positive: too deep pitches up), q_c = clip(k_theta / k_q (theta_d - theta),
  +-q_max), tau_q = M_qq (k_q (q_c - q) + k_itheta int (theta_d - theta));
* roll: tau_p = M_pp (-k_phi phi - k_p p); sway and heave have no actuator (tau_v = tau_w = 0).

theta_max, q_max and rate_max are the other methods' (guidance.Authority and
guidance.rate_max_rad_s), so every method flies inside the same envelope. Each integral is
clamped so that its term stays within its ``*_int_max``, and it stops (keeps its value) in a
period where the actuator of its channel is frozen by the anti-windup (thrust: x_e and the
surge; rudder: y_int and the heading; shifter: the depth and the pitch), where the rate
command it feeds is at its bound (heading, pitch), and, for the depth, while theta_d is at the
glide slope. Integrals are forward Euler on the control period.

The output row has sliding = lam = 0 (no sliding variable) and nu_c = [u_c, 0, 0, 0, q_c, r_c];
eta_tilde = [p - p_d, phi, theta - theta_d, ssa(psi - psi_d)], against what the loops command.
:func:`controller_service.controller._remus` is the compiled controller this is the numpy oracle
of.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auv_core import kernels
from auv_core.kinematics import FloatArray, ssa
from auv_core.trajectories import ReferenceSample
from auv_core.vehicle import VehicleParams
from controller_service.controller import REMUS_INTEGRALS, integral_bound
from controller_service.gains import Remus

#: The integrals, in the order of the compiled controller's state row.
INTEGRALS = REMUS_INTEGRALS.names
#: The anti-windup row (DOF of the allocation's frozen mask) that stops each integral.
FROZEN_ROW = {"along": 0, "surge": 0, "cross": 5, "heading": 5, "depth": 4, "pitch": 4}


@dataclass(frozen=True)
class LineOfSight:
    """The path frame at eta_d and the ILOS heading of one period."""

    chi_p: float  # path-tangent course, rad
    x_e: float  # along-track error, m (positive: ahead of the reference point)
    y_e: float  # cross-track error, m (positive: to starboard of the path)
    psi_d: float  # the ILOS heading, rad
    y_int_dot: float  # the ILOS integral's rate


def path_course(eta_d: FloatArray, eta_d_dot: FloatArray) -> float:
    """chi_p = atan2(v_E, v_N); the reference heading where the path has no horizontal speed."""
    vn, ve = float(eta_d_dot[0]), float(eta_d_dot[1])
    if vn * vn + ve * ve <= 1e-18:
        return float(eta_d[5])
    return math.atan2(ve, vn)


def line_of_sight(
    eta: FloatArray, ref: ReferenceSample, y_int: float, lookahead_m: float, kappa: float
) -> LineOfSight:
    """Fossen 2021 ch. 12 ILOS: psi_d = chi_p - atan((y_e + kappa y_int) / Delta)."""
    chi = path_course(ref.eta_d, ref.eta_d_dot)
    c, s = math.cos(chi), math.sin(chi)
    dx, dy = float(eta[0] - ref.eta_d[0]), float(eta[1] - ref.eta_d[1])
    x_e, y_e = dx * c + dy * s, -dx * s + dy * c
    arg = y_e + kappa * y_int
    psi_d = chi - math.atan(arg / lookahead_m)
    y_int_dot = lookahead_m * y_e / (lookahead_m * lookahead_m + arg * arg)
    return LineOfSight(chi, x_e, y_e, psi_d, y_int_dot)


def path_pitch(eta_d_dot: FloatArray) -> float:
    """theta_path = -atan2(v_D, |v_NE|): nose up positive, z down."""
    vn, ve, vd = float(eta_d_dot[0]), float(eta_d_dot[1]), float(eta_d_dot[2])
    return -math.atan2(vd, math.sqrt(vn * vn + ve * ve))


@dataclass(frozen=True)
class RemusOutput:
    tau: FloatArray  # (6,)
    nu_c: FloatArray  # (6,) [u_c, 0, 0, 0, q_c, r_c]
    eta_tilde: FloatArray  # (6,)
    los: LineOfSight
    theta_d: float


class RemusAutopilot:
    """The loops of the module docstring, with their six integrals (:data:`INTEGRALS`)."""

    name = "remus"

    def __init__(
        self,
        gains: Remus,
        *,
        model: VehicleParams,
        dt: float,
        u_min_m_s: float,
        u_max_m_s: float,
        rate_max_rad_s: float,
        pitch_rate_rad_s: float,
        theta_max_rad: float,
    ) -> None:
        """``pitch_rate_rad_s`` 0 means ``rate_max_rad_s`` (as guidance.Authority)."""
        self.g, self.dt = gains, dt
        self.u_min, self.u_max = u_min_m_s, u_max_m_s
        self.r_max = rate_max_rad_s
        self.q_max = pitch_rate_rad_s if pitch_rate_rad_s > 0.0 else rate_max_rad_s
        self.theta_max = theta_max_rad
        m = np.array(model.mass_matrix)
        self.m_uu, self.m_pp, self.m_qq, self.m_rr = m[0, 0], m[3, 3], m[4, 4], m[5, 5]
        self._packed = kernels.pack_params(model)
        self.reset()

    def reset(self) -> None:
        self.integrals = dict.fromkeys(INTEGRALS, 0.0)  # its whole state

    @property
    def state(self) -> dict[str, float]:
        return self.integrals

    @state.setter
    def state(self, value: dict[str, float]) -> None:
        self.integrals = value

    def _integrate(self, name: str, rate: float, gain: float, term_max: float, live: bool) -> float:
        value = self.integrals[name]
        if live:
            lim = integral_bound(term_max, gain)
            value = min(max(value + rate * self.dt, -lim), lim)
            self.integrals[name] = value
        return value

    def drag(self, nu: FloatArray) -> float:
        """The nominal model's surge damping at nu, D(nu) nu row u (N)."""
        out = np.empty(6)
        kernels.damping_force(np.asarray(nu, dtype=np.float64), self._packed, out)
        return float(out[0])

    def step(
        self, ref: ReferenceSample, eta: FloatArray, nu: FloatArray, frozen: FloatArray
    ) -> RemusOutput:
        """One period; ``frozen`` (6,) is the anti-windup mask of the previous period."""
        g = self.g
        live = {name: frozen[row] == 0.0 for name, row in FROZEN_ROW.items()}

        # Surge: the path speed, an along-track PI, and a PI on the speed with drag feed-forward.
        chi = path_course(ref.eta_d, ref.eta_d_dot)
        dx, dy = float(eta[0] - ref.eta_d[0]), float(eta[1] - ref.eta_d[1])
        x_e = dx * math.cos(chi) + dy * math.sin(chi)
        i_x = self._integrate("along", x_e, g.k_ix, g.along_int_max_m_s, live["along"])
        corr = min(max(-(g.k_x * x_e + g.k_ix * i_x), -g.along_max_m_s), g.along_max_m_s)
        v = ref.eta_d_dot
        speed = math.sqrt(float(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
        u_c = min(max(speed + corr, self.u_min), self.u_max)
        e_u = u_c - float(nu[0])
        i_u = self._integrate("surge", e_u, g.k_iu, g.surge_int_max_m_s2, live["surge"])
        tau_u = self.m_uu * (g.k_u * e_u + g.k_iu * i_u) + self.drag(nu)

        # Heading: ILOS (its integral from the last period's value), then the yaw PID.
        los = line_of_sight(eta, ref, self.integrals["cross"], g.lookahead_m, g.k_y)
        self._integrate("cross", los.y_int_dot, g.k_y, g.cross_int_max_m, live["cross"])
        e_psi = float(ssa(los.psi_d - float(eta[5])))
        r_raw = g.k_psi / g.k_r * e_psi
        r_c = min(max(r_raw, -self.r_max), self.r_max)
        i_psi = self._integrate("heading", e_psi, g.k_ipsi, g.heading_int_max_rad_s2,
                                live["heading"] and r_c == r_raw)  # fmt: skip
        tau_r = self.m_rr * (g.k_r * (r_c - float(nu[5])) + g.k_ipsi * i_psi)

        # Depth -> pitch -> moving mass.
        e_z = float(eta[2] - ref.eta_d[2])
        previous = self.integrals["depth"]
        i_z = self._integrate("depth", e_z, g.k_iz, g.depth_int_max, live["depth"])
        theta_raw = path_pitch(ref.eta_d_dot) + math.atan(g.k_z * e_z + g.k_iz * i_z)
        theta_d = min(max(theta_raw, -self.theta_max), self.theta_max)
        if theta_d != theta_raw:  # the glide slope: the depth error is not integrated there
            self.integrals["depth"] = previous
        e_th = theta_d - float(eta[4])
        q_raw = g.k_theta / g.k_q * e_th
        q_c = min(max(q_raw, -self.q_max), self.q_max)
        i_th = self._integrate("pitch", e_th, g.k_itheta, g.pitch_int_max_rad_s2,
                               live["pitch"] and q_c == q_raw)  # fmt: skip
        tau_q = self.m_qq * (g.k_q * (q_c - float(nu[4])) + g.k_itheta * i_th)

        tau_p = self.m_pp * (-g.k_phi * float(eta[3]) - g.k_p * float(nu[3]))
        tau = np.array([tau_u, 0.0, 0.0, tau_p, tau_q, tau_r])
        nu_c = np.array([u_c, 0.0, 0.0, 0.0, q_c, r_c])
        eta_tilde = np.array([dx, dy, e_z, float(eta[3]), float(eta[4]) - theta_d, -e_psi])
        return RemusOutput(tau, nu_c, eta_tilde, los, theta_d)
