"""Rigid-body kinematics in Fossen's notation (paper eq. 15-17).

``eta = [x, y, z, phi, theta, psi]`` is position in NED and the zyx Euler angles,
``nu = [u, v, w, p, q, r]`` the body-fixed (FRD) linear and angular velocity.
All angles are radians.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Pitch angles closer than this to +-90 deg make J_2(eta) singular (Assumption 1 of the paper).
PITCH_SINGULARITY_MARGIN_RAD = math.radians(0.1)


class SingularAttitudeError(ValueError):
    """The Euler-angle representation is singular: |theta| is too close to 90 degrees."""


def check_pitch(theta: float) -> None:
    """Raise :class:`SingularAttitudeError` when ``theta`` is within the margin of +-pi/2."""
    if not math.isfinite(theta):
        raise SingularAttitudeError(f"pitch angle is not finite: {theta!r}")
    if abs(math.cos(theta)) < math.sin(PITCH_SINGULARITY_MARGIN_RAD):
        raise SingularAttitudeError(
            f"pitch angle {math.degrees(theta):.3f} deg is within "
            f"{math.degrees(PITCH_SINGULARITY_MARGIN_RAD):g} deg of +-90 deg: "
            "the Euler-angle kinematics J_2(eta) are singular there"
        )


def ssa(angle: float | FloatArray) -> float | FloatArray:
    """Smallest signed angle: wrap ``angle`` (rad) into [-pi, pi)."""
    wrapped = np.mod(np.asarray(angle, dtype=np.float64) + math.pi, 2.0 * math.pi) - math.pi
    # np.mod rounds a tiny negative argument up to 2 pi, which would give +pi.
    wrapped = np.where(wrapped >= math.pi, -math.pi, wrapped)
    if np.ndim(wrapped) == 0:
        return float(wrapped)
    return wrapped


def quaternions(angles: FloatArray) -> FloatArray:
    """(n, 4) unit quaternions x, y, z, w of ZYX Euler angles ``angles`` (n, 3): phi, theta,
    psi (rad) (Fossen eq. 2.69; the rotation R_nb from body to NED)."""
    h = 0.5 * np.asarray(angles, dtype=np.float64).reshape(-1, 3)
    cr, sr = np.cos(h[:, 0]), np.sin(h[:, 0])
    cp, sp = np.cos(h[:, 1]), np.sin(h[:, 1])
    cy, sy = np.cos(h[:, 2]), np.sin(h[:, 2])
    return np.column_stack([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ])  # fmt: skip


@numba.njit(cache=True, nogil=True, error_model="numpy")
def rotation_nb_into(phi: float, theta: float, psi: float, out: FloatArray) -> None:
    """J_1(eta) = R_nb into ``out`` (3, 3): body to NED (paper eq. 16, Fossen eq. 2.18).

    The one implementation: the plant's and the controller's compiled kernels call it, and
    :func:`rotation_nb` wraps it for numpy code.
    """
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    out[0, 0] = cpsi * cth
    out[0, 1] = -spsi * cphi + cpsi * sth * sphi
    out[0, 2] = spsi * sphi + cpsi * cphi * sth
    out[1, 0] = spsi * cth
    out[1, 1] = cpsi * cphi + sphi * sth * spsi
    out[1, 2] = -cpsi * sphi + sth * spsi * cphi
    out[2, 0] = -sth
    out[2, 1] = cth * sphi
    out[2, 2] = cth * cphi


def rotation_nb(phi: float, theta: float, psi: float) -> FloatArray:
    """J_1(eta) = R_nb, body-to-NED rotation (:func:`rotation_nb_into`). Shape (3, 3)."""
    out = np.empty((3, 3))
    rotation_nb_into(float(phi), float(theta), float(psi), out)
    return out


def euler_rate_matrix(phi: float, theta: float) -> FloatArray:
    """J_2(eta) = T_theta, body rates to Euler-angle rates (paper eq. 17). Shape (3, 3)."""
    check_pitch(theta)
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, tth = math.cos(theta), math.tan(theta)
    return np.array(
        [
            [1.0, sphi * tth, cphi * tth],
            [0.0, cphi, -sphi],
            [0.0, sphi / cth, cphi / cth],
        ]
    )


def euler_rate_matrix_inv(phi: float, theta: float) -> FloatArray:
    """Closed-form inverse of J_2: Euler-angle rates to body rates. Shape (3, 3).

    Regular for every attitude, but callers near theta = +-90 deg get the same clear error as
    the forward map so that a singular attitude never passes silently.
    """
    check_pitch(theta)
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    return np.array(
        [
            [1.0, 0.0, -sth],
            [0.0, cphi, cth * sphi],
            [0.0, -sphi, cth * cphi],
        ]
    )


def jacobian(eta: FloatArray) -> FloatArray:
    """J(eta) = blockdiag(J_1, J_2) of paper eq. 15-17, with eta_dot = J(eta) nu. Shape (6, 6)."""
    phi, theta, psi = float(eta[3]), float(eta[4]), float(eta[5])
    out = np.zeros((6, 6))
    out[:3, :3] = rotation_nb(phi, theta, psi)
    out[3:, 3:] = euler_rate_matrix(phi, theta)
    return out


def jacobian_inv(eta: FloatArray) -> FloatArray:
    """J(eta)^-1 = blockdiag(J_1^T, J_2^-1), without a generic matrix inverse. Shape (6, 6)."""
    phi, theta, psi = float(eta[3]), float(eta[4]), float(eta[5])
    out = np.zeros((6, 6))
    out[:3, :3] = rotation_nb(phi, theta, psi).T
    out[3:, 3:] = euler_rate_matrix_inv(phi, theta)
    return out


def euler_rates(eta: FloatArray, nu: FloatArray) -> FloatArray:
    """[phi_dot, theta_dot, psi_dot] = J_2(eta) [p, q, r]. Shape (3,)."""
    return euler_rate_matrix(float(eta[3]), float(eta[4])) @ np.asarray(nu, dtype=np.float64)[3:]


def eta_dot(eta: FloatArray, nu: FloatArray) -> FloatArray:
    """eta_dot = J(eta) nu (paper eq. 15). Shape (6,)."""
    return jacobian(eta) @ np.asarray(nu, dtype=np.float64)
