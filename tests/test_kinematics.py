"""Kinematics: J(eta), R_nb, J_2 and its inverse, the Euler-rate map, ssa, the singularity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from auv_core import kinematics as kin
from auv_core.kinematics import SingularAttitudeError


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _euler_from_rotation(r: np.ndarray) -> np.ndarray:
    """zyx Euler angles of a body-to-NED rotation matrix (valid away from theta = +-90 deg)."""
    return np.array(
        [math.atan2(r[2, 1], r[2, 2]), -math.asin(r[2, 0]), math.atan2(r[1, 0], r[0, 0])]
    )


def _random_attitudes(n: int, seed: int, theta_max_deg: float = 80.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    phi = rng.uniform(-math.pi, math.pi, n)
    theta = rng.uniform(-math.radians(theta_max_deg), math.radians(theta_max_deg), n)
    psi = rng.uniform(-math.pi, math.pi, n)
    return np.column_stack([phi, theta, psi])


def _eta(phi: float, theta: float, psi: float, pos=(1.0, -2.0, 3.0)) -> np.ndarray:
    return np.array([*pos, phi, theta, psi])


def test_jacobian_block_structure() -> None:
    for phi, theta, psi in _random_attitudes(50, seed=1):
        eta = _eta(phi, theta, psi)
        j = kin.jacobian(eta)
        assert j.shape == (6, 6)
        np.testing.assert_array_equal(j[:3, 3:], np.zeros((3, 3)))
        np.testing.assert_array_equal(j[3:, :3], np.zeros((3, 3)))
        np.testing.assert_array_equal(j[:3, :3], kin.rotation_nb(phi, theta, psi))
        np.testing.assert_array_equal(j[3:, 3:], kin.euler_rate_matrix(phi, theta))
        # Position does not enter J.
        np.testing.assert_array_equal(j, kin.jacobian(_eta(phi, theta, psi, pos=(0, 0, 0))))
        # eta_dot = J nu.
        nu = np.arange(1.0, 7.0)
        np.testing.assert_allclose(kin.eta_dot(eta, nu), j @ nu, rtol=0, atol=1e-13)


def test_rotation_nb_equals_zyx_product() -> None:
    """R_nb = Rz(psi) Ry(theta) Rx(phi), built independently from elementary rotations."""
    for phi, theta, psi in _random_attitudes(100, seed=2, theta_max_deg=89.0):
        expected = _rz(psi) @ _ry(theta) @ _rx(phi)
        np.testing.assert_allclose(kin.rotation_nb(phi, theta, psi), expected, atol=1e-14)


def test_rotation_nb_orthonormal_det_one() -> None:
    rng = np.random.default_rng(3)
    for phi, theta, psi in rng.uniform(-2 * math.pi, 2 * math.pi, (200, 3)):
        r = kin.rotation_nb(phi, theta, psi)
        np.testing.assert_allclose(r.T @ r, np.eye(3), rtol=0, atol=1e-14)
        np.testing.assert_allclose(r @ r.T, np.eye(3), rtol=0, atol=1e-14)
        assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)


def test_jacobian_inv_is_inverse() -> None:
    for phi, theta, psi in _random_attitudes(200, seed=4, theta_max_deg=80.0):
        eta = _eta(phi, theta, psi)
        np.testing.assert_allclose(
            kin.jacobian_inv(eta) @ kin.jacobian(eta), np.eye(6), rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            kin.jacobian(eta) @ kin.jacobian_inv(eta), np.eye(6), rtol=0, atol=1e-12
        )


def test_euler_rates_match_integrated_rotation() -> None:
    """Rotate with a constant body rate for +-h (R(h) = R0 expm(S(w) h)), read back the Euler
    angles, and compare the central difference with euler_rates(eta, nu)."""
    rng = np.random.default_rng(5)
    h = 1e-5
    for phi, theta, psi in _random_attitudes(40, seed=6, theta_max_deg=75.0):
        omega = rng.uniform(-1.0, 1.0, 3)
        r0 = kin.rotation_nb(phi, theta, psi)
        e_plus = _euler_from_rotation(r0 @ expm(_skew(omega) * h))
        e_minus = _euler_from_rotation(r0 @ expm(-_skew(omega) * h))
        diff = e_plus - e_minus
        diff = (diff + math.pi) % (2 * math.pi) - math.pi  # phi/psi may straddle +-pi
        fd = diff / (2 * h)
        nu = np.concatenate([rng.uniform(-1, 1, 3), omega])
        rates = kin.euler_rates(_eta(phi, theta, psi), nu)
        assert rates.shape == (3,)
        np.testing.assert_allclose(rates, fd, rtol=0, atol=1e-7)


def test_euler_rate_matrix_inv_maps_rates_back() -> None:
    rng = np.random.default_rng(7)
    for phi, theta, _ in _random_attitudes(100, seed=8):
        w = rng.uniform(-1, 1, 3)
        back = kin.euler_rate_matrix_inv(phi, theta) @ (kin.euler_rate_matrix(phi, theta) @ w)
        np.testing.assert_allclose(back, w, rtol=0, atol=1e-12)


def test_ssa_scalars() -> None:
    assert kin.ssa(3 * math.pi / 2) == pytest.approx(-math.pi / 2, abs=1e-15)
    assert kin.ssa(-math.pi) == -math.pi
    assert kin.ssa(math.pi) == -math.pi
    assert kin.ssa(0.0) == 0.0
    assert kin.ssa(2 * math.pi) == pytest.approx(0.0, abs=1e-15)
    assert kin.ssa(-3 * math.pi / 2) == pytest.approx(math.pi / 2, abs=1e-15)
    assert kin.ssa(0.3 + 4 * math.pi) == pytest.approx(0.3, abs=1e-14)
    assert isinstance(kin.ssa(1.0), float)


def test_ssa_arrays() -> None:
    rng = np.random.default_rng(9)
    angles = np.concatenate(
        [rng.uniform(-50, 50, 5000), [math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 0.0]]
    )
    wrapped = kin.ssa(angles)
    assert isinstance(wrapped, np.ndarray)
    assert wrapped.shape == angles.shape
    assert np.all(wrapped >= -math.pi)
    assert np.all(wrapped < math.pi)
    turns = (angles - wrapped) / (2 * math.pi)
    np.testing.assert_allclose(turns, np.round(turns), rtol=0, atol=1e-12)
    # Values already inside stay put.
    inside = rng.uniform(-3.1, 3.1, 100)
    np.testing.assert_allclose(kin.ssa(inside), inside, rtol=0, atol=1e-15)


def test_ssa_half_open_interval_at_float_edge() -> None:
    """The documented interval [-pi, pi) must hold for the float just below -pi too."""
    just_below = float(np.nextafter(-math.pi, -math.inf))
    for value in (kin.ssa(just_below), float(kin.ssa(np.array([just_below]))[0])):
        assert -math.pi <= value < math.pi, value


@pytest.mark.parametrize("theta", [math.pi / 2, math.pi / 2 - 1e-5, -math.pi / 2])
def test_singular_attitude_raises(theta: float) -> None:
    assert issubclass(SingularAttitudeError, ValueError)
    eta = _eta(0.1, theta, 0.2)
    with pytest.raises(SingularAttitudeError, match="90"):
        kin.jacobian(eta)
    with pytest.raises(SingularAttitudeError, match="90"):
        kin.jacobian_inv(eta)
    with pytest.raises(SingularAttitudeError):
        kin.euler_rates(eta, np.zeros(6))


def test_non_finite_pitch_raises() -> None:
    with pytest.raises(SingularAttitudeError):
        kin.jacobian(_eta(0.0, math.nan, 0.0))


@pytest.mark.parametrize("theta_deg", [89.0, -89.0])
def test_89_degrees_is_regular(theta_deg: float) -> None:
    eta = _eta(0.2, math.radians(theta_deg), -0.4)
    j = kin.jacobian(eta)
    ji = kin.jacobian_inv(eta)
    assert np.all(np.isfinite(j))
    np.testing.assert_allclose(ji @ j, np.eye(6), rtol=0, atol=1e-10)
