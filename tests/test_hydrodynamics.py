"""The 6-DOF model (auv_core.hydrodynamics, auv_core.kernels): M, C, D properties; compiled
kernels against the matrix plant (vehicle_sim.matrix_plant)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auv_core import hydrodynamics as hd
from auv_core import kernels
from auv_core.vehicle import load_vehicle_params
from vehicle_sim import matrix_plant, plant
from vehicle_sim.actuators import check_command, targets_from_command
from vehicle_sim.disturbances import make_disturbance, uniform

P = load_vehicle_params()
PACKED = kernels.pack_params(P)


def _random_nu(rng: np.random.Generator, n: int) -> np.ndarray:
    """Velocities over the vehicle's envelope and beyond, both signs of u included."""
    scale = np.array([3.0, 1.0, 1.0, 2.0, 1.0, 1.0])
    return rng.uniform(-1.0, 1.0, (n, 6)) * scale


def test_mass_matrix_symmetric_positive_definite() -> None:
    m = P.mass_matrix
    np.testing.assert_array_equal(m, m.T)
    assert np.all(np.linalg.eigvalsh(m) > 0.0)
    # Rigid-body part alone is SPD as well and M_A is symmetric.
    assert np.all(np.linalg.eigvalsh(hd.rigid_body_mass_matrix(P)) > 0.0)
    ma = hd.added_mass_matrix(P)
    np.testing.assert_array_equal(ma, ma.T)
    np.testing.assert_allclose(m, hd.rigid_body_mass_matrix(P) + ma, rtol=0, atol=0)


def test_mass_matrix_entries() -> None:
    """Spot checks of M against the published numbers (Fossen eq. 3.44 and 6.56)."""
    m, rb, am = P.mass_matrix, P.rigid_body, P.added_mass
    assert m[0, 0] == pytest.approx(rb.mass_kg - am.X_udot, rel=1e-15)
    assert m[3, 3] == pytest.approx(rb.Ixx_kg_m2 - am.K_pdot, rel=1e-15)
    assert m[4, 4] == pytest.approx(rb.Iyy_kg_m2 - am.M_qdot, rel=1e-15)
    assert m[2, 4] == pytest.approx(-am.Z_qdot, rel=1e-15)
    assert m[1, 5] == pytest.approx(-am.Y_rdot, rel=1e-15)
    # m S(r_g) coupling: z_G couples surge-pitch and sway-roll.
    assert m[0, 4] == pytest.approx(rb.mass_kg * rb.r_g_m[2], rel=1e-15)
    assert m[1, 3] == pytest.approx(-rb.mass_kg * rb.r_g_m[2], rel=1e-15)


@pytest.mark.parametrize(
    "coriolis", [hd.coriolis, hd.coriolis_rigid_body, hd.coriolis_added], ids=lambda f: f.__name__
)
def test_coriolis_does_no_work(coriolis) -> None:
    rng = np.random.default_rng(11)
    scale_m = float(np.max(np.abs(P.mass_matrix)))
    for nu in _random_nu(rng, 200):
        c = coriolis(P, nu)
        power = float(nu @ c @ nu)
        assert abs(power) <= 1e-9 * float(nu @ nu) * scale_m


@pytest.mark.parametrize(
    "coriolis", [hd.coriolis_added, hd.coriolis_rigid_body], ids=lambda f: f.__name__
)
def test_coriolis_skew_symmetric(coriolis) -> None:
    rng = np.random.default_rng(12)
    for nu in _random_nu(rng, 50):
        c = coriolis(P, nu)
        np.testing.assert_allclose(c, -c.T, rtol=0, atol=1e-12 * np.max(np.abs(c)))


def test_damping_is_dissipative() -> None:
    rng = np.random.default_rng(13)
    nus = _random_nu(rng, 2000)
    nus[:1000, 0] = -np.abs(nus[:1000, 0])  # half of them backing up
    for nu in nus:
        assert float(nu @ hd.damping(P, nu) @ nu) >= 0.0


def test_damping_is_dissipative_on_lift_null_directions() -> None:
    """The lift forms are only semidefinite; probe along their null directions, where the
    quadratic cross-flow terms decide the sign of the power."""
    z_uq_b = hd.body_lift_rate_terms(P)[2]
    # Horizontal body lift: zero power when v = (N_uv / Y_uv) r (lift point flow is zero).
    x_cp = P.body_lift.N_uv / P.body_lift.Y_uv
    for u in (-2.0, -0.5, 0.5, 2.0):
        for r in np.linspace(-1.0, 1.0, 41):
            nu = np.array([u, -x_cp * r, 0.0, 0.0, 0.0, r])
            assert float(nu @ hd.damping(P, nu) @ nu) >= 0.0
            # Also in the vertical plane, along the near-null direction of body + wing lift.
            z_uw = P.body_lift.Z_uw + P.wing_lift.Z_uw
            z_uq = z_uq_b + P.wing_lift.Z_uq
            nu = np.array([u, 0.0, -z_uq / z_uw * r, 0.0, r, 0.0])
            assert float(nu @ hd.damping(P, nu) @ nu) >= 0.0


def test_damping_kernel_matches_matrix() -> None:
    rng = np.random.default_rng(14)
    out = np.empty(6)
    for nu in _random_nu(rng, 300):
        kernels.damping_force(nu, PACKED, out)
        ref = hd.damping(P, nu) @ nu
        np.testing.assert_allclose(out, ref, rtol=1e-10, atol=1e-10 * np.max(np.abs(ref)))


def test_coriolis_kernels_match_matrices() -> None:
    rng = np.random.default_rng(15)
    out = np.empty(6)
    for nu in _random_nu(rng, 300):
        kernels.coriolis_rigid_body_force(nu, PACKED, out)
        ref = hd.coriolis_rigid_body(P, nu) @ nu
        np.testing.assert_allclose(out, ref, rtol=1e-10, atol=1e-10 * max(np.max(np.abs(ref)), 1))
        kernels.coriolis_added_force(nu, PACKED, out)
        ref = hd.coriolis_added(P, nu) @ nu
        np.testing.assert_allclose(out, ref, rtol=1e-10, atol=1e-10 * max(np.max(np.abs(ref)), 1))


def test_coriolis_kernels_with_off_centre_cg() -> None:
    """x_G, y_G are zero in the shipped file, which hides half of the C_RB terms."""
    from dataclasses import replace

    q = replace(P, rigid_body=replace(P.rigid_body, r_g_m=(0.03, -0.02, 0.005)))
    packed = kernels.pack_params(q)
    rng = np.random.default_rng(16)
    out = np.empty(6)
    for nu in _random_nu(rng, 200):
        kernels.coriolis_rigid_body_force(nu, packed, out)
        ref = hd.coriolis_rigid_body(q, nu) @ nu
        np.testing.assert_allclose(out, ref, rtol=1e-10, atol=1e-10 * max(np.max(np.abs(ref)), 1))
        power = float(nu @ hd.coriolis_rigid_body(q, nu) @ nu)
        assert abs(power) <= 1e-9 * float(nu @ nu) * float(np.max(np.abs(q.mass_matrix)))


def test_restoring_and_cg_kernels_match() -> None:
    rng = np.random.default_rng(17)
    out3 = np.empty(3)
    out6 = np.empty(6)
    for _ in range(300):
        shifter = rng.uniform(-P.pitch_shifter.stroke_m, P.pitch_shifter.stroke_m)
        roll = rng.uniform(-P.roll_masses.angle_max_rad, P.roll_masses.angle_max_rad)
        kernels.centre_of_gravity(shifter, roll, PACKED, out3)
        r_g = hd.centre_of_gravity(P, shifter, roll)
        np.testing.assert_allclose(out3, r_g, rtol=1e-12, atol=1e-15)
        eta = np.concatenate(
            [rng.uniform(-10, 10, 3), rng.uniform(-1.0, 1.0, 3) * [math.pi, 1.4, math.pi]]
        )
        kernels.restoring(eta, r_g, PACKED, out6)
        ref = hd.restoring(P, eta, r_g)
        np.testing.assert_allclose(out6, ref, rtol=1e-10, atol=1e-10 * np.max(np.abs(ref)))


def test_restoring_is_gradient_of_potential() -> None:
    """d/dt V(eta) = g(eta)^T nu along eta_dot = J(eta) nu (central difference)."""
    from auv_core.kinematics import eta_dot

    rng = np.random.default_rng(18)
    h = 1e-6
    for _ in range(50):
        eta = np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-1.2, 1.2, 3)])
        nu = rng.uniform(-1, 1, 6)
        r_g = hd.centre_of_gravity(P, rng.uniform(-0.2, 0.2), rng.uniform(-0.5, 0.5))
        d = eta_dot(eta, nu)
        dv = (
            hd.potential_energy(P, eta + h * d, r_g) - hd.potential_energy(P, eta - h * d, r_g)
        ) / (2 * h)
        assert dv == pytest.approx(float(hd.restoring(P, eta, r_g) @ nu), abs=1e-6)


def _random_state(rng: np.random.Generator) -> np.ndarray:
    eta = np.concatenate([rng.uniform(-20, 20, 3), rng.uniform(-1.0, 1.0, 2),
                          [rng.uniform(-math.pi, math.pi)]])  # fmt: skip
    nu = np.concatenate([[rng.uniform(-0.5, 2.0)], rng.uniform(-0.4, 0.4, 2),
                         rng.uniform(-0.5, 0.5, 3)])  # fmt: skip
    return kernels.STATE.pack(
        {"eta": eta, "nu": nu, "thrust": rng.uniform(-100, 100), "rudder": rng.uniform(-0.7, 0.7),
         "shifter": rng.uniform(-0.2, 0.2), "roll_mass": rng.uniform(-0.53, 0.53)}
    )  # fmt: skip


@pytest.mark.parametrize("n_sub", [1, 3])
def test_plant_step_matches_numpy_reference(n_sub: int) -> None:
    dist = make_disturbance("scenario2", seed=42, current_n=(0.3, -0.2, 0.05))
    rng = np.random.default_rng(19 + n_sub)
    dt = 0.02 * n_sub
    assert plant.substeps(dt, 0.02) == n_sub
    previous = np.array([0.1, -0.2, 0.3, -0.4])
    previous.setflags(write=False)
    n_clipped = 0
    for i in range(60):
        x = _random_state(rng)
        x.setflags(write=False)
        # A third of the commands are out of range, and the y_G limits are hit exactly.
        cmd = rng.uniform(-1.5, 1.5, 4) if i % 3 == 0 else rng.uniform(-1, 1, 4)
        if i % 5 == 0:
            cmd[3] = 1.0 if i % 2 else -1.0
        t = rng.uniform(0, 100)
        state = plant.PlantState(x=x, command=previous)
        new = plant.step(state, cmd, t, dt, P, dist, max_substep=0.02)
        check = check_command(cmd, previous)
        n_clipped += check.clipped
        assert new.clipped_commands == int(check.clipped)
        assert new.rejected_commands == 0
        np.testing.assert_array_equal(new.command, check.command)
        ref = matrix_plant.rk4(x, targets_from_command(check.command, P), t, dt, n_sub, P, dist)
        scale = np.maximum(np.abs(ref), 1.0)
        assert np.all(np.abs(new.x - ref) <= 1e-10 * scale), np.max(np.abs(new.x - ref) / scale)
        # The step moved the state (the comparison is not between two unchanged vectors).
        assert np.max(np.abs(ref - x)) > 1e-4
    assert n_clipped >= 10


def test_plant_step_substep_count() -> None:
    assert plant.substeps(0.01, 0.01) == 1
    assert plant.substeps(0.03, 0.01) == 3
    assert plant.substeps(0.031, 0.01) == 4
    assert plant.substeps(0.001, 0.01) == 1
    with pytest.raises(ValueError):
        plant.substeps(0.0, 0.01)
    with pytest.raises(ValueError):
        plant.substeps(0.01, math.nan)


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_disturbance_kernel_matches_python(name: str) -> None:
    out = np.empty(6)
    for seed in (0, 7, 2**63 - 1):
        dist = make_disturbance(name, seed=seed)
        for t in np.concatenate([np.linspace(0, 200, 1001), np.arange(0, 5, 0.1)]):
            kernels.disturbance(float(t), dist.coef, dist.hold_s, np.int64(seed), out)
            ref = dist.tau_d(float(t))
            np.testing.assert_allclose(out, ref, rtol=1e-14, atol=1e-14)


def test_uniform_kernel_equals_python_oracle() -> None:
    for seed in (0, 1, 7, 123456789, 2**63 - 1):
        for k in (-5, -1, 0, 1, 2, 1000, 10**9, 2**40):
            for ch in range(6):
                a = kernels._uniform(np.int64(seed), np.int64(k), np.int64(ch))
                assert a == uniform(seed, k, ch), (seed, k, ch)


def test_uniform_distribution() -> None:
    n = 20000
    draws = np.array([uniform(2024, k // 6, k % 6) for k in range(n)])
    kern = np.array(
        [kernels._uniform(np.int64(2024), np.int64(k // 6), np.int64(k % 6)) for k in range(n)]
    )
    np.testing.assert_array_equal(draws, kern)
    assert np.all(draws >= -1.0)
    assert np.all(draws < 1.0)
    # U(-1, 1): mean 0, variance 1/3; standard errors sqrt(1/3 / n) and sqrt(4/45 / n).
    assert abs(draws.mean()) < 5 * math.sqrt(1 / 3 / n)
    assert abs(draws.var() - 1 / 3) < 5 * math.sqrt(4 / 45 / n)
    # No serial correlation between consecutive draws (standard error 1/sqrt(n) for iid).
    corr = np.corrcoef(draws[:-1], draws[1:])[0, 1]
    assert abs(corr) < 5 / math.sqrt(n)
    # Distinct seeds give distinct streams.
    other = np.array([uniform(2025, k // 6, k % 6) for k in range(100)])
    assert not np.array_equal(other, draws[:100])
