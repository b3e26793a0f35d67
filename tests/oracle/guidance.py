"""Outer kinematic loop: eta, eta_d -> the virtual velocity command nu_c (paper eq. 26-28).

Two modes (docs/paper_notes.md, section 3):

``literal``: eq. 28 as printed, S_eta = eta_tilde + kappa_eta int(eta_tilde) and
nu_c = J(eta)^-1 (eta_d_dot - kappa_eta eta_tilde - kappa_s S_eta - rho_s tanh(S_eta / Omega_s)),
with the reference attitude of the path tangent and no bounds. Sway and heave cannot be
actuated, so only the u, p, q, r rows of nu_c are tracked.

``velocity`` (default): the same integral sliding law, applied to the position, gives a
commanded NED velocity v_c = p_d_dot + (bounded correction); the vehicle is pointed along it
(psi_c = atan2(v_E, v_N), theta_c = -atan2(v_D, |v_NE|)) with surge u_c = |v_c|, and the same
law, applied to the attitude error against that commanded attitude, gives p_c, q_c, r_c. This
is how an underactuated torpedo removes sway and heave errors: by steering its velocity vector.
Guidance outputs are bounded (correction, surge, rates, pitch) and the outer integrals clamped.
psi_c_dot and theta_c_dot come from the exact derivative of v_c (measured velocity and the
reference's acceleration), never from differencing angles.

The ``velocity`` guidance keeps its commands inside what the actuators can deliver
(:class:`controller_service.authority.Authority`, docs/paper_notes.md section 8).

The numpy oracle of :func:`controller_service.controller._outer_velocity` and
``_outer_literal``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from auv_core.kinematics import FloatArray, euler_rate_matrix_inv, rotation_nb, ssa
from auv_core.trajectories import ReferenceSample, tangent_attitude
from controller_service.authority import Authority
from controller_service.gains import Guidance, Kinematic


def stopping_rate(alpha: float, jerk: float, error: float) -> float:
    """The rate (rad/s) from which a stop at deceleration ``alpha`` ends within ``error`` (rad).

    The actuator's speed builds the deceleration up at ``jerk`` (rad/s^3) from zero and lets
    it down again, so a stop from rate q covers q^2 / (2 alpha) + q alpha / (2 jerk); inverted,
    q = sqrt(c^2 + 2 alpha |e|) - c with c = alpha^2 / (2 jerk) (exact for q >= alpha^2 / jerk;
    below, the stop never reaches alpha and is shorter than the bound assumes).
    """
    c = alpha * alpha / (2.0 * jerk)
    return math.sqrt(c * c + 2.0 * alpha * abs(error)) - c


def rate_bound(alpha: float, jerk: float, gain: float, error: float) -> float:
    """The bound sqrt(q0^2 + q_stop^2) on what an attitude row's feedback asks (rad/s).

    q_stop is :func:`stopping_rate`; q0 = alpha / gain is the rate below which the row's
    small-signal law (gain k) never asks more than alpha: the bound leaves the linear loop and
    its integral alone near e = 0 and is the stopping rate for large errors.
    """
    q0 = alpha / gain
    q_stop = stopping_rate(alpha, jerk, error)
    return math.sqrt(q0 * q0 + q_stop * q_stop)


@dataclass(frozen=True)
class GuidanceOutput:
    """nu_c (6,), its time derivative (6,), the tracking error eta - eta_c (6,), S_eta (6,)."""

    nu_c: FloatArray
    nu_c_dot: FloatArray
    eta_tilde: FloatArray
    s_eta: FloatArray
    attitude_c: FloatArray  # [phi_c, theta_c, psi_c] the inner loop is steering to
    attitude_c_dot: FloatArray | None = None  # their rates (the feed-forward), velocity mode
    attitude_rate_c: FloatArray | None = None  # the Euler-angle rates commanded, velocity mode


@dataclass
class OuterState:
    """What the outer loop carries from one period to the next (all of it: set_gains keeps it)."""

    integral: FloatArray = field(default_factory=lambda: np.zeros(6))
    prev_nu_c: FloatArray | None = None
    nu_c_dot: FloatArray = field(default_factory=lambda: np.zeros(6))
    theta_c: float | None = None  # the rate-limited theta_c of the last period


class OuterLoop:
    """Stateful outer loop (:class:`OuterState`): the integral of eta_tilde, the filtered
    derivative of nu_c and the rate-limited theta_c."""

    def __init__(
        self, kin: Kinematic, guid: Guidance, dt: float, auth: Authority | None = None
    ) -> None:
        """``auth`` (controller_service.authority.authority) is needed by the velocity guidance."""
        if guid.mode == "velocity" and auth is None:
            raise ValueError("the velocity guidance needs the actuators' Authority")
        self.kin, self.guid, self.dt, self.auth = kin, guid, dt, auth
        self.kappa_eta = np.array(kin.kappa_eta)
        self.kappa_s = np.array(kin.kappa_s)
        self.rho_s = np.array(kin.rho_s)
        self.omega_s = np.array(kin.omega_s)
        if guid.mode == "velocity":
            scale = np.array([guid.position_gain_scale] * 3 + [1.0] * 3)
            self.kappa_eta = self.kappa_eta * scale
            self.kappa_s = self.kappa_s * scale
            self.rho_s = self.rho_s * scale
        self.limit = np.array(guid.integral_limit)
        self.reset()

    def reset(self) -> None:
        self.state = OuterState()

    @property
    def integral(self) -> FloatArray:
        return self.state.integral

    def step(self, ref: ReferenceSample, eta: FloatArray, nu: FloatArray) -> GuidanceOutput:
        """One control period: update the integrals and return the commands."""
        att_dot: FloatArray | None = None
        att_rate: FloatArray | None = None
        if self.guid.mode == "literal":
            nu_c, eta_tilde, s_eta, att_c = self._literal(ref, eta)
        else:
            nu_c, eta_tilde, s_eta, att_c, att_dot, att_rate = self._velocity(ref, eta, nu)
        # The derivative of nu_c for tau_eq: a first-order filtered difference of the actuated
        # rows (rates and speeds, which never wrap); zero on the first period.
        st = self.state
        raw = np.zeros(6) if st.prev_nu_c is None else (nu_c - st.prev_nu_c) / self.dt
        a = self.dt / (self.guid.nu_c_dot_filter_s + self.dt)
        st.nu_c_dot = st.nu_c_dot + a * (raw - st.nu_c_dot)
        st.prev_nu_c = nu_c
        nu_c_dot = st.nu_c_dot.copy()
        nu_c_dot[1:3] = 0.0
        return GuidanceOutput(nu_c, nu_c_dot, eta_tilde, s_eta, att_c, att_dot, att_rate)

    def _integrate(self, eta_tilde: FloatArray, clamp: bool) -> FloatArray:
        self.state.integral = self.state.integral + eta_tilde * self.dt
        if clamp:
            self.state.integral = np.clip(self.state.integral, -self.limit, self.limit)
        return self.state.integral

    def _literal(
        self, ref: ReferenceSample, eta: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        eta_tilde = eta - ref.eta_d
        eta_tilde[3:] = ssa(eta_tilde[3:])
        integral = self._integrate(eta_tilde, clamp=False)
        s_eta = eta_tilde + self.kappa_eta * integral
        rate = (
            ref.eta_d_dot
            - self.kappa_eta * eta_tilde
            - self.kappa_s * s_eta
            - self.rho_s * np.tanh(s_eta / self.omega_s)
        )
        r_nb = rotation_nb(float(eta[3]), float(eta[4]), float(eta[5]))
        nu_c = np.empty(6)
        nu_c[:3] = r_nb.T @ rate[:3]
        nu_c[3:] = euler_rate_matrix_inv(float(eta[3]), float(eta[4])) @ rate[3:]
        return nu_c, eta_tilde, s_eta, ref.eta_d[3:].copy()

    def _velocity(
        self, ref: ReferenceSample, eta: FloatArray, nu: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        g = self.guid
        k_eta, k_s, rho, om = self.kappa_eta, self.kappa_s, self.rho_s, self.omega_s
        r_nb = rotation_nb(float(eta[3]), float(eta[4]), float(eta[5]))
        p_dot = r_nb @ nu[:3]

        # Position: integral sliding variable and a bounded velocity correction.
        e_p = eta[:3] - ref.eta_d[:3]
        integral = self.integral.copy()
        integral[:3] = np.clip(integral[:3] + e_p * self.dt, -self.limit[:3], self.limit[:3])
        s_p = e_p + k_eta[:3] * integral[:3]
        corr = -k_eta[:3] * e_p - k_s[:3] * s_p - rho[:3] * np.tanh(s_p / om[:3])
        e_p_dot = p_dot - ref.eta_d_dot[:3]
        int_dot = np.where(np.abs(integral[:3]) < self.limit[:3], e_p, 0.0)
        s_p_dot = e_p_dot + k_eta[:3] * int_dot
        sech2 = 1.0 / np.cosh(s_p / om[:3]) ** 2
        corr_dot = -k_eta[:3] * e_p_dot - k_s[:3] * s_p_dot - rho[:3] * sech2 * s_p_dot / om[:3]
        norm = float(np.linalg.norm(corr))
        if norm > g.max_correction_m_s:
            corr_dot = (g.max_correction_m_s / norm) * (
                corr_dot - corr * (corr @ corr_dot) / norm**2
            )
            corr = corr * (g.max_correction_m_s / norm)
        v_c = ref.eta_d_dot[:3] + corr
        a_c = ref.p_ddot + corr_dot

        theta_c, psi_c, theta_c_dot, psi_c_dot = tangent_attitude(v_c, a_c)
        auth = self.auth
        if auth is None:
            raise ValueError("the velocity guidance needs the actuators' Authority")
        if abs(theta_c) > auth.theta_max_rad:
            # Glide slope: a climb steeper than the shifter can hold is not commanded, and the
            # depth error that asks for it is not integrated meanwhile.
            theta_c = math.copysign(auth.theta_max_rad, theta_c)
            theta_c_dot = 0.0
            if auth.glide_slope:
                integral[2] = self.integral[2]
        theta_c, theta_c_dot = self._rate_limited_pitch(theta_c, theta_c_dot)
        u_c = min(max(float(np.linalg.norm(v_c)), g.u_min_m_s), g.u_max_m_s)

        # Attitude: the same integral sliding law against the commanded attitude, each rate
        # bounded by what the actuator's authority can stop (module docstring).
        att_c = np.array([0.0, theta_c, psi_c])
        e_a = np.array([float(eta[3]), float(eta[4]) - theta_c, float(ssa(float(eta[5]) - psi_c))])
        previous = self.integral.copy()
        integral[3:] = np.clip(integral[3:] + e_a * self.dt, -self.limit[3:], self.limit[3:])
        s_a = e_a + k_eta[3:] * integral[3:]
        ref_rate = np.array([0.0, theta_c_dot, psi_c_dot])
        feedback = -k_eta[3:] * e_a - k_s[3:] * s_a - rho[3:] * np.tanh(s_a / om[3:])
        u_eff = max(float(nu[0]), auth.speed_floor_m_s)
        alphas = (0.0, auth.pitch_accel_rad_s2, auth.yaw_accel_per_u2 * u_eff * u_eff)
        jerks = (0.0, auth.pitch_jerk_rad_s3, auth.yaw_jerk_per_u2 * u_eff * u_eff)
        for j in (1, 2):
            if alphas[j] > 0.0:
                gain = k_eta[3 + j] + k_s[3 + j] + rho[3 + j] / om[3 + j]
                bound = rate_bound(alphas[j], jerks[j], float(gain), float(e_a[j]))
                if abs(feedback[j]) > bound:
                    feedback[j] = math.copysign(bound, feedback[j])
                    integral[3 + j] = previous[3 + j]
        self.state.integral = integral
        att_rate = ref_rate + feedback
        pqr = euler_rate_matrix_inv(float(eta[3]), float(eta[4])) @ att_rate
        rmax = g.rate_max_rad_s
        qmax = auth.pitch_rate_rad_s if auth.pitch_rate_rad_s > 0.0 else rmax
        pqr = np.clip(pqr, [-rmax, -qmax, -rmax], [rmax, qmax, rmax])

        nu_c = np.array([u_c, nu[1], nu[2], pqr[0], pqr[1], pqr[2]])
        eta_tilde = np.concatenate([e_p, e_a])
        s_eta = np.concatenate([s_p, s_a])
        return nu_c, eta_tilde, s_eta, att_c, ref_rate, att_rate

    def _rate_limited_pitch(self, theta: float, theta_dot: float) -> tuple[float, float]:
        """theta_c moving at most pitch_rate_rad_s from the last period's; its rate too."""
        q_max = self.auth.pitch_rate_rad_s if self.auth is not None else 0.0
        previous = self.state.theta_c
        if q_max > 0.0:
            theta_dot = min(max(theta_dot, -q_max), q_max)
            if previous is not None and abs(theta - previous) > q_max * self.dt:
                step = math.copysign(q_max * self.dt, theta - previous)
                theta, theta_dot = previous + step, math.copysign(q_max, step)
        self.state.theta_c = theta
        return theta, theta_dot
