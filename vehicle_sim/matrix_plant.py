"""The plant written plainly with the matrices of auv_core.hydrodynamics: the tests' oracle.

Slow (a linear solve and several 6x6 matrices per evaluation) but easy to check against the
book; :mod:`vehicle_sim.plant` must agree with it to rounding.
"""

from __future__ import annotations

import numpy as np

from auv_core import hydrodynamics as hd
from auv_core.kernels import ACTUATORS, ETA, N_STATE, NU, X_ROLLMASS, X_RUDDER, X_SHIFTER, X_THRUST
from auv_core.kinematics import FloatArray, jacobian, rotation_nb
from auv_core.vehicle import VehicleParams
from vehicle_sim.disturbances import Disturbance


def _servo(target: float, position: float, bandwidth: float, rate_max: float) -> float:
    return float(np.clip(bandwidth * (target - position), -rate_max, rate_max))


def derivative(
    x: FloatArray, targets: FloatArray, t: float, p: VehicleParams, dist: Disturbance
) -> FloatArray:
    """State derivative (16,) for state ``x`` (16,) and physical ``targets`` (4,)."""
    eta, nu = x[ETA], x[NU]
    thrust, delta, shifter, roll = x[ACTUATORS]
    r_nb = rotation_nb(eta[3], eta[4], eta[5])
    v_cb = r_nb.T @ dist.current_n
    nu_r = nu - np.concatenate([v_cb, np.zeros(3)])
    ur = nu_r[0]
    rd = p.rudder
    y_rudder = rd.Y_uudelta * ur * abs(ur) * delta
    tau = np.array(
        [
            thrust + rd.X_uudeltadelta * ur * abs(ur) * delta**2,
            y_rudder,
            0.0,
            p.propeller.roll_torque_per_thrust_m * thrust,
            0.0,
            -rd.lever_m * y_rudder,
        ]
    )
    r_g = hd.centre_of_gravity(p, shifter, roll)
    omega = nu[3:]
    nu_c_dot = np.concatenate([-np.cross(omega, v_cb), np.zeros(3)])  # d/dt [v_c,b; 0]
    rhs = (
        tau
        - dist.tau_d(t)
        - hd.coriolis_rigid_body(p, nu) @ nu
        - hd.coriolis_added(p, nu_r) @ nu_r
        - hd.damping(p, nu_r) @ nu_r
        - hd.restoring(p, eta, r_g)
        + hd.added_mass_matrix(p) @ nu_c_dot
    )
    dx = np.empty(N_STATE)
    dx[ETA] = jacobian(eta) @ nu
    dx[NU] = np.linalg.solve(hd.mass_matrix(p), rhs)
    dx[X_THRUST] = (targets[0] - thrust) / p.propeller.time_constant_s
    dx[X_RUDDER] = _servo(targets[1], delta, rd.bandwidth_rad_s, rd.rate_max_rad_s)
    ps, rm = p.pitch_shifter, p.roll_masses
    dx[X_SHIFTER] = _servo(targets[2], shifter, ps.bandwidth_rad_s, ps.rate_max_m_s)
    dx[X_ROLLMASS] = _servo(targets[3], roll, rm.bandwidth_rad_s, rm.rate_max_rad_s)
    return dx


def rk4(
    x: FloatArray,
    targets: FloatArray,
    t: float,
    dt: float,
    n_sub: int,
    p: VehicleParams,
    dist: Disturbance,
) -> FloatArray:
    """Classical RK4 over [t, t + dt] in ``n_sub`` sub-steps. Returns the new state (16,)."""
    h = dt / n_sub
    x = np.array(x, dtype=np.float64)
    for s in range(n_sub):
        ts = t + s * h
        k1 = derivative(x, targets, ts, p, dist)
        k2 = derivative(x + 0.5 * h * k1, targets, ts + 0.5 * h, p, dist)
        k3 = derivative(x + 0.5 * h * k2, targets, ts + 0.5 * h, p, dist)
        k4 = derivative(x + h * k3, targets, ts + h, p, dist)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x
