"""Reference trajectories eta_d(t) with their derivatives: the paper's spiral and helix.

Both scenarios of Xu et al. (2026) follow a circular helix,

    x_d = R sin(w t),  y_d = R cos(w t) - c,  z_d = v_z t                (paper Section 4)

Scenario 1: R = 30 m, w = 0.04 rad/s, c = 25 m, v_z = 0.1 m/s; Scenario 2: R = 100 m,
w = 0.01 rad/s, c = 95 m, v_z = 0.1 m/s. The paper gives positions only; the reference attitude
is the path tangent (phi_d = 0, theta_d the flight-path angle, psi_d the course), which is what
an underactuated torpedo can hold and what the attitude errors of Table 3 are measured against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numba
import numpy as np

from auv_core.kinematics import FloatArray


@dataclass(frozen=True)
class ReferenceSample:
    """eta_d (6,) and eta_d_dot (6,) at one time, plus the position acceleration (3,)."""

    eta_d: FloatArray
    eta_d_dot: FloatArray
    p_ddot: FloatArray


class Reference(Protocol):
    """Anything that gives eta_d(t) and its derivatives."""

    def sample(self, t: float) -> ReferenceSample: ...


def sample_series(ref: Reference, times: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """eta_d (n, 6), eta_d_dot (n, 6), p_ddot (n, 3) at each time: for studies, sampled once."""
    n = len(times)
    eta_d, eta_d_dot, p_ddot = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 3))
    for k, t in enumerate(times):
        s = ref.sample(float(t))
        eta_d[k], eta_d_dot[k], p_ddot[k] = s.eta_d, s.eta_d_dot, s.p_ddot
    return eta_d, eta_d_dot, p_ddot


@numba.njit(cache=True, nogil=True, error_model="numpy")
def tangent_angles(
    vn: float, ve: float, vd: float, an: float, ae: float, ad: float
) -> tuple[float, float, float, float]:
    """(theta, psi, theta_dot, psi_dot) of the tangent to a path with NED velocity and accel.

    theta = -atan2(v_D, |v_NE|) (nose up positive, z down), psi = atan2(v_E, v_N); the rates are
    the exact derivatives, so no angle is ever differenced (and psi never wraps in a rate).
    Compiled, so the compiled controller calls the very same function.
    """
    h2 = vn * vn + ve * ve
    h = math.sqrt(h2)
    psi = math.atan2(ve, vn)
    theta = -math.atan2(vd, h)
    psi_dot = (vn * ae - ve * an) / h2 if h2 > 1e-12 else 0.0
    h_dot = (vn * an + ve * ae) / h if h > 1e-9 else 0.0
    denom = h2 + vd * vd
    theta_dot = -(h * ad - vd * h_dot) / denom if denom > 1e-12 else 0.0
    return theta, psi, theta_dot, psi_dot


def tangent_attitude(v_n: FloatArray, a_n: FloatArray) -> tuple[float, float, float, float]:
    """:func:`tangent_angles` for velocity and acceleration vectors (3,)."""
    out: tuple[float, float, float, float] = tangent_angles(
        float(v_n[0]), float(v_n[1]), float(v_n[2]), float(a_n[0]), float(a_n[1]), float(a_n[2])
    )
    return out


@dataclass(frozen=True)
class Helix:
    """x = R sin(w t) + x0, y = R cos(w t) - c, z = v_z t + z0, attitude along the tangent."""

    radius_m: float
    omega_rad_s: float
    y_offset_m: float
    descent_m_s: float
    x0_m: float = 0.0
    z0_m: float = 0.0

    def params(self) -> FloatArray:
        """The helix as the flat array :func:`helix_sample_into` reads (HELIX slots), (6,)."""
        return np.array([self.radius_m, self.omega_rad_s, self.y_offset_m, self.descent_m_s,
                         self.x0_m, self.z0_m])  # fmt: skip

    def sample(self, t: float) -> ReferenceSample:
        eta_d, eta_d_dot, p_ddot = np.empty(6), np.empty(6), np.empty(3)
        helix_sample_into(self.params(), float(t), eta_d, eta_d_dot, p_ddot)
        return ReferenceSample(eta_d=eta_d, eta_d_dot=eta_d_dot, p_ddot=p_ddot)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def helix_sample_into(
    hp: FloatArray, t: float, eta_d: FloatArray, eta_d_dot: FloatArray, p_ddot: FloatArray
) -> None:
    """:meth:`Helix.sample` at ``t`` into eta_d (6,), eta_d_dot (6,), p_ddot (3,); ``hp`` is
    :meth:`Helix.params` (radius, omega, y offset, descent, x0, z0). Compiled, so the study
    loop (ground_tools/study_loop.py) calls the very same function as the step-by-step one."""
    r, w, y_off, v_z, x0, z0 = hp[0], hp[1], hp[2], hp[3], hp[4], hp[5]
    s, c = math.sin(w * t), math.cos(w * t)
    vn, ve = r * w * c, -r * w * s
    an, ae = -r * w * w * s, -r * w * w * c
    theta, psi, theta_dot, psi_dot = tangent_angles(vn, ve, v_z, an, ae, 0.0)
    eta_d[0], eta_d[1], eta_d[2] = r * s + x0, r * c - y_off, v_z * t + z0
    eta_d[3], eta_d[4], eta_d[5] = 0.0, theta, psi
    eta_d_dot[0], eta_d_dot[1], eta_d_dot[2] = vn, ve, v_z
    eta_d_dot[3], eta_d_dot[4], eta_d_dot[5] = 0.0, theta_dot, psi_dot
    p_ddot[0], p_ddot[1], p_ddot[2] = an, ae, 0.0


#: Scenario 1: the spiral (paper Section 4.1).
SCENARIO1_REFERENCE = Helix(radius_m=30.0, omega_rad_s=0.04, y_offset_m=25.0, descent_m_s=0.1)
#: Scenario 2: the helix (paper Section 4.2).
SCENARIO2_REFERENCE = Helix(radius_m=100.0, omega_rad_s=0.01, y_offset_m=95.0, descent_m_s=0.1)

#: Initial eta of the four subcases of Scenario 1 (paper Section 4.1); the vehicle starts at rest.
SCENARIO1_INITIAL_ETA = (
    (0.0, 1.0, 1.0, 0.0, 0.0, 0.0),
    (0.0, 7.0, 2.0, 0.0, 0.0, 0.0),
    (0.0, 3.0, 2.0, 0.0, 0.0, 0.0),
    (0.0, 9.0, 1.0, 0.0, 0.0, 0.0),
)
#: Initial eta of Scenario 2 (paper Section 4.2), nu = 0.
SCENARIO2_INITIAL_ETA = (0.0, 0.0, 2.0, 0.0, 0.0, 0.0)


def scenario_reference(scenario: int) -> Helix:
    """The analytic reference of scenario 1 or 2."""
    if scenario == 1:
        return SCENARIO1_REFERENCE
    if scenario == 2:
        return SCENARIO2_REFERENCE
    raise ValueError(f"scenario must be 1 or 2, got {scenario!r}")


def scenario_initial_eta(scenario: int, subcase: int = 1) -> tuple[float, ...]:
    """Initial eta of a scenario (Scenario 1 has subcases 1-4)."""
    if scenario == 1:
        if subcase not in (1, 2, 3, 4):
            raise ValueError(f"Scenario 1 has subcases 1-4, got {subcase!r}")
        return SCENARIO1_INITIAL_ETA[subcase - 1]
    if scenario == 2:
        if subcase != 1:
            raise ValueError("Scenario 2 has a single case")
        return SCENARIO2_INITIAL_ETA
    raise ValueError(f"scenario must be 1 or 2, got {scenario!r}")
