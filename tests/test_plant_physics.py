"""Physics the simulated plant must show: energy, equilibria, periods, trims, signs, order."""

from __future__ import annotations

import math
from dataclasses import fields, replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auv_core import hydrodynamics as hd
from auv_core.kernels import ACTUATORS, ETA, NU
from auv_core.kinematics import rotation_nb
from auv_core.vehicle import VehicleParams, load_vehicle_params
from vehicle_sim import plant
from vehicle_sim.actuators import targets_from_command
from vehicle_sim.disturbances import make_disturbance
from vehicle_sim.plant import PlantState

P = load_vehicle_params()
NONE = make_disturbance("none")
ZERO = np.zeros(4)


def _neutral(p: VehicleParams) -> VehicleParams:
    """B = W exactly (W = m g as computed by the model)."""
    return replace(p, rigid_body=replace(p.rigid_body, buoyancy_N=p.rigid_body.weight_N))


def _no_restoring(p: VehicleParams) -> VehicleParams:
    rb = p.rigid_body
    return replace(p, rigid_body=replace(rb, buoyancy_N=rb.weight_N, r_b_m=rb.r_g_m))


def _undamped(p: VehicleParams) -> VehicleParams:
    return replace(
        p,
        linear=replace(p.linear, **{f.name: 0.0 for f in fields(p.linear)}),
        quadratic=replace(p.quadratic, **{f.name: 0.0 for f in fields(p.quadratic)}),
    )


def _state_at_targets(eta, nu, cmd, p: VehicleParams) -> PlantState:
    """A state whose actuators already sit at the command's set-points."""
    x = np.zeros(16)
    x[ETA], x[NU] = eta, nu
    x[ACTUATORS] = targets_from_command(np.asarray(cmd, dtype=float), p)
    x.setflags(write=False)
    c = np.array(cmd, dtype=float)
    c.setflags(write=False)
    return PlantState(x=x, command=c)


NU0 = (1.2, 0.3, -0.2, 0.4, -0.1, 0.2)
ETA0 = (0.0, 0.0, 0.0, 0.3, -0.2, 1.0)


# a) energy ------------------------------------------------------------------------------------


def test_kinetic_energy_never_increases_without_restoring() -> None:
    p = _no_restoring(P)
    assert np.all(hd.restoring(p, np.array(ETA0)) == 0.0)
    _, xs, _ = plant.simulate(
        plant.initial_state(ETA0, NU0), ZERO, t0=0.0, duration=60.0, dt=0.01,
        params=p, disturbance=NONE,
    )  # fmt: skip
    energy = np.array([hd.kinetic_energy(p, x[NU]) for x in xs])
    e0 = energy[0]
    assert e0 > 10.0
    increase = np.diff(energy)
    assert np.max(increase) <= 1e-12 * e0, np.max(increase) / e0
    assert energy[-1] < 0.05 * e0


def test_mechanical_energy_never_increases_shipped() -> None:
    p = P
    _, xs, _ = plant.simulate(
        plant.initial_state(ETA0, NU0), ZERO, t0=0.0, duration=60.0, dt=0.01,
        params=p, disturbance=NONE,
    )  # fmt: skip
    kinetic = np.array([hd.kinetic_energy(p, x[NU]) for x in xs])
    potential = np.array([hd.potential_energy(p, x[ETA]) for x in xs])
    total = kinetic + potential
    e0 = abs(total[0])
    assert e0 > 10.0
    increase = np.diff(total)
    assert np.max(increase) <= 1e-9 * e0, np.max(increase) / e0
    # Dissipated: the vehicle ends near rest, upright.
    assert kinetic[-1] < 0.05 * kinetic[0]
    assert total[-1] < total[0] - 0.9 * kinetic[0]


# b) equilibrium -------------------------------------------------------------------------------


def test_shipped_vehicle_at_rest_stays_at_rest() -> None:
    _, xs, _ = plant.simulate(
        plant.initial_state(), ZERO, t0=0.0, duration=100.0, dt=0.01,
        params=P, disturbance=NONE,
    )  # fmt: skip
    assert np.max(np.abs(xs[:, ETA])) < 1e-12, np.max(np.abs(xs[:, ETA]), axis=0)
    assert np.max(np.abs(xs[:, NU])) < 1e-12, np.max(np.abs(xs[:, NU]), axis=0)


def test_neutral_vehicle_at_rest_stays_at_rest() -> None:
    """Same with B set to m g exactly: isolates the plant from the data file's rounding."""
    p = _neutral(P)
    _, xs, _ = plant.simulate(
        plant.initial_state(), ZERO, t0=0.0, duration=100.0, dt=0.01,
        params=p, disturbance=NONE,
    )  # fmt: skip
    assert np.max(np.abs(xs[:, ETA])) < 1e-12 and np.max(np.abs(xs[:, NU])) < 1e-12


def test_shipped_file_is_neutrally_buoyant() -> None:
    """The file says B = W ('trimmed to neutral'); W is m g of the same file."""
    rb = P.rigid_body
    assert rb.buoyancy_N == pytest.approx(rb.weight_N, rel=1e-9), rb.buoyancy_N - rb.weight_N


# c) small oscillation periods ----------------------------------------------------------------


def _upward_zero_crossing_periods(t: np.ndarray, s: np.ndarray) -> np.ndarray:
    i = np.where((s[:-1] < 0.0) & (s[1:] >= 0.0))[0]
    tc = t[i] - s[i] * (t[i + 1] - t[i]) / (s[i + 1] - s[i])
    return np.diff(tc)


@pytest.mark.parametrize(
    ("dof", "inertia", "added"),
    [(3, "Ixx_kg_m2", "K_pdot"), (4, "Iyy_kg_m2", "M_qdot")],
    ids=["roll", "pitch"],
)
def test_small_oscillation_period(dof: int, inertia: str, added: str) -> None:
    p = _undamped(P)
    rb = p.rigid_body
    bg = rb.r_g_m[2] - rb.r_b_m[2]
    assert bg == pytest.approx(0.015, abs=1e-15)
    k = rb.weight_N * bg
    t_pred = 2 * math.pi * math.sqrt(1.0 / (k * p.mass_matrix_inv[dof, dof]))
    t_naive = 2 * math.pi * math.sqrt((getattr(rb, inertia) - getattr(p.added_mass, added)) / k)
    eta0 = np.zeros(6)
    eta0[dof] = math.radians(2.0)
    dt = 0.01
    duration = round(5.3 * t_pred / dt) * dt
    t, xs, _ = plant.simulate(
        plant.initial_state(eta0), ZERO, t0=0.0, duration=duration, dt=dt,
        params=p, disturbance=NONE,
    )  # fmt: skip
    periods = _upward_zero_crossing_periods(t, xs[:, dof])
    assert len(periods) >= 4
    measured = float(np.mean(periods))
    assert measured == pytest.approx(t_pred, rel=0.01)
    assert measured == pytest.approx(t_naive, rel=0.05)
    # Undamped: the amplitude is kept.
    assert np.max(xs[-round(t_pred / dt) :, dof]) == pytest.approx(math.radians(2.0), rel=0.01)


# d) moving-mass trims ------------------------------------------------------------------------


def test_pitch_shifter_trim() -> None:
    p = P
    rb = p.rigid_body
    w, b = rb.weight_N, rb.buoyancy_N
    _, _, final = plant.simulate(
        plant.initial_state(), [0.0, 0.0, 0.5, 0.0], t0=0.0, duration=300.0, dt=0.05,
        params=p, disturbance=NONE, max_substep=0.05,
    )  # fmt: skip
    assert final.shifter_m == pytest.approx(0.1, abs=1e-9)
    x_g = rb.r_g_m[0] + p.pitch_shifter.mass_kg * 0.1 / rb.mass_kg
    r_g = hd.centre_of_gravity(p, 0.1, 0.0)
    assert r_g[0] == pytest.approx(x_g, rel=1e-12)
    theta_pred = math.atan(-(x_g * w - rb.r_b_m[0] * b) / (r_g[2] * w - rb.r_b_m[2] * b))
    theta = final.eta[4]
    assert theta < 0.0  # CG forward: nose down
    assert theta == pytest.approx(theta_pred, rel=0.005)
    assert abs(final.nu[4]) < 1e-4 * abs(theta_pred)
    assert abs(final.eta[3]) < 1e-9  # no roll from a pitch command


def test_roll_mass_trim() -> None:
    p = P
    rb = p.rigid_body
    w, b = rb.weight_N, rb.buoyancy_N
    _, _, final = plant.simulate(
        plant.initial_state(), [0.0, 0.0, 0.0, 0.5], t0=0.0, duration=300.0, dt=0.05,
        params=p, disturbance=NONE, max_substep=0.05,
    )  # fmt: skip
    gamma = math.asin(0.5 * math.sin(p.roll_masses.angle_max_rad))
    assert final.roll_mass_rad == pytest.approx(gamma, abs=1e-9)
    r_g = hd.centre_of_gravity(p, 0.0, gamma)
    assert r_g[1] == pytest.approx(0.5 * p.y_g_max_m, rel=1e-12)
    rm = p.roll_masses
    dz = rm.count * rm.mass_kg * rm.eccentricity_m * (math.cos(gamma) - 1) / rb.mass_kg
    assert r_g[2] == pytest.approx(rb.r_g_m[2] + dz, rel=1e-12)
    phi_pred = math.atan((r_g[1] * w - rb.r_b_m[1] * b) / (r_g[2] * w - rb.r_b_m[2] * b))
    phi = final.eta[3]
    assert phi > 0.0  # CG to starboard: roll to starboard
    assert phi == pytest.approx(phi_pred, rel=0.005)
    assert abs(final.nu[3]) < 1e-4 * phi_pred


# e) rudder sign -------------------------------------------------------------------------------


@pytest.mark.parametrize("rudder", [0.5, -0.5])
def test_rudder_sign(rudder: float) -> None:
    _, xs, final = plant.simulate(
        plant.initial_state(nu=(1.5, 0, 0, 0, 0, 0)), [0.6, rudder, 0.0, 0.0], t0=0.0,
        duration=10.0, dt=0.01, params=P, disturbance=NONE,
    )  # fmt: skip
    sign = math.copysign(1.0, rudder)
    assert sign * final.nu[5] > 0.05  # clearly turning
    assert sign * (final.eta[5] - 0.0) > 0.5
    # Yaw rate keeps the sign of the rudder throughout the run (after the first step).
    assert np.all(sign * xs[1:, 11] > 0.0)
    assert sign * final.rudder_rad == pytest.approx(0.5 * P.rudder.angle_max_rad, rel=1e-9)


# f) RK4 order ---------------------------------------------------------------------------------


def test_rk4_fourth_order_convergence() -> None:
    """Error ratio ~16 per halving of dt on a smooth manoeuvre.

    The hull's quadratic damping X|x| is only C^1 at x = 0, where classical RK4 loses its
    formal order; the horizon is therefore the part of the manoeuvre in which no velocity
    changes sign (checked below). With the shipped model and cmd this lasts about 4.7 s.
    """
    cmd = [0.6, 0.2, 0.3, -0.4]
    dist = make_disturbance("scenario1")
    eta0 = (0.0, 0.0, 0.0, math.radians(5.0), math.radians(-3.0), 0.0)
    s0 = _state_at_targets(eta0, (1.0, 0, 0, 0, 0, 0), cmd, P)
    duration = 4.0
    finals = {}
    for dt in (0.2, 0.1, 0.05, 0.0025):
        _, xs, final = plant.simulate(
            s0, cmd, t0=0.0, duration=duration, dt=dt, params=P, disturbance=dist,
            max_substep=dt,
        )  # fmt: skip
        finals[dt] = np.concatenate([final.eta, final.nu])
        # Servos never move: the actuator states stay at their targets.
        np.testing.assert_array_equal(xs[:, ACTUATORS],
                                      np.broadcast_to(s0.x[ACTUATORS], (len(xs), 4)))  # fmt: skip
        if dt == 0.0025:
            nu = xs[1:, NU]
            assert np.all(np.sign(nu) == np.sign(nu[-1])), "a velocity changed sign"
            assert np.all(np.abs(nu[-1]) > 1e-3)
    ref = finals[0.0025]
    err = {dt: float(np.max(np.abs(finals[dt] - ref))) for dt in (0.2, 0.1, 0.05)}
    assert err[0.05] > 1e3 * 1e-15 * np.max(np.abs(ref))  # well above rounding
    assert 12.0 < err[0.2] / err[0.1] < 20.0, err
    assert 12.0 < err[0.1] / err[0.05] < 20.0, err


# g) determinism -------------------------------------------------------------------------------


def test_runs_are_bit_identical_for_a_seed() -> None:
    def run(seed: int) -> np.ndarray:
        dist = make_disturbance("scenario2", seed=seed)
        _, xs, _ = plant.simulate(
            plant.initial_state(nu=(1.0, 0, 0, 0, 0, 0)), [0.5, 0.1, 0.2, -0.1], t0=0.0,
            duration=30.0, dt=0.01, params=P, disturbance=dist,
        )  # fmt: skip
        return xs

    a, b, c = run(7), run(7), run(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.max(np.abs(a - c)) > 1e-6


# h) purity ------------------------------------------------------------------------------------


def test_step_does_not_mutate_inputs() -> None:
    state = plant.initial_state((1.0, 2.0, 3.0, 0.1, -0.1, 0.5), (1.0, 0.1, 0.0, 0.0, 0.0, 0.1))
    assert not state.x.flags.writeable
    x_before = state.x.copy()
    cmd = np.array([0.5, -0.3, 0.2, 0.1])
    cmd_before = cmd.copy()
    dist = make_disturbance("scenario2", seed=3, current_n=(0.1, 0.0, 0.0))
    new = plant.step(state, cmd, 0.0, 0.1, P, dist)
    np.testing.assert_array_equal(state.x, x_before)
    np.testing.assert_array_equal(cmd, cmd_before)
    assert cmd.flags.writeable  # the caller's array is left as it was
    assert not new.x.flags.writeable
    assert not new.command.flags.writeable
    assert not new.eta.flags.writeable
    assert not new.nu.flags.writeable
    assert not np.array_equal(new.x, state.x)
    with pytest.raises(ValueError):
        new.x[0] = 1.0
    cmd[0] = -1.0  # mutating the caller's array afterwards does not reach the new state
    assert new.command[0] == 0.5


# i) bad commands ------------------------------------------------------------------------------


def test_nan_command_rejected_and_previous_held() -> None:
    state = plant.initial_state(nu=(1.0, 0, 0, 0, 0, 0))
    state = plant.step(state, [0.5, 0.2, 0.0, 0.0], 0.0, 0.1, P, NONE)
    assert state.rejected_commands == 0
    held = state.command.copy()
    for k, bad in enumerate(([math.nan, 0, 0, 0], [0, 0, math.inf, 0], [0, 0, 0, -math.inf])):
        state = plant.step(state, bad, 0.1 * (k + 1), 0.1, P, NONE)
        assert state.rejected_commands == k + 1
        assert state.clipped_commands == 0
        np.testing.assert_array_equal(state.command, held)
        assert np.all(np.isfinite(state.x))


def test_rejected_command_gives_same_state_as_held_command() -> None:
    s0 = plant.step(plant.initial_state(), [0.5, 0.2, 0.1, 0.0], 0.0, 0.1, P, NONE)
    a = plant.step(s0, [math.nan] * 4, 0.1, 0.1, P, NONE)
    b = plant.step(s0, s0.command, 0.1, 0.1, P, NONE)
    np.testing.assert_array_equal(a.x, b.x)


def test_out_of_range_command_clipped() -> None:
    state = plant.step(plant.initial_state(), [2.0, -3.0, 0.0, 0.0], 0.0, 0.1, P, NONE)
    assert state.clipped_commands == 1
    assert state.rejected_commands == 0
    np.testing.assert_array_equal(state.command, [1.0, -1.0, 0.0, 0.0])
    ref = plant.step(plant.initial_state(), [1.0, -1.0, 0.0, 0.0], 0.0, 0.1, P, NONE)
    np.testing.assert_array_equal(state.x, ref.x)
    state = plant.step(state, [0.1, 0.0, 0.0, 0.0], 0.1, 0.1, P, NONE)
    assert state.clipped_commands == 1  # an in-range command is not counted


@pytest.mark.parametrize(
    "bad",
    [[0.1, 0.2, 0.3], [0.1] * 5, "abc", "0.1", None, {"thrust": 1.0}, object(), []],
    ids=["short", "long", "string", "numeric-string", "none", "dict", "object", "empty"],
)
def test_malformed_command_rejected_without_raising(bad) -> None:
    s0 = plant.step(plant.initial_state(), [0.3, 0.0, 0.0, 0.0], 0.0, 0.1, P, NONE)
    state = plant.step(s0, bad, 0.1, 0.1, P, NONE)
    assert state.rejected_commands == 1
    np.testing.assert_array_equal(state.command, s0.command)
    assert np.all(np.isfinite(state.x))


# j) disturbances ------------------------------------------------------------------------------


def test_unknown_disturbance_name() -> None:
    with pytest.raises(ValueError) as info:
        make_disturbance("hurricane")
    msg = str(info.value)
    for name in ("none", "scenario1", "eq57", "scenario2", "eq58"):
        assert name in msg


def test_none_disturbance_is_zero() -> None:
    d = make_disturbance("none")
    for t in np.linspace(0, 100, 51):
        np.testing.assert_array_equal(d.tau_d(float(t)), np.zeros(6))


@pytest.mark.parametrize("name", ["scenario1", "eq57", " Scenario1 "])
def test_scenario1_is_eq57(name: str) -> None:
    d = make_disturbance(name)
    for t in np.linspace(0.0, 120.0, 601):
        expected = np.array(
            [
                2 * (1.5 * math.sin(0.3 * t) + 0.6),
                2 * (1.5 * math.sin(0.2 * t) + 0.6),
                2 * (1.5 * math.sin(0.1 * t) + 0.6),
                2 * (1.2 * math.sin(0.2 * t) + 0.6),
                2 * (1.2 * math.sin(0.2 * t) + 0.6),
                2 * (1.2 * math.sin(0.2 * t) + 0.6),
            ]
        )
        np.testing.assert_allclose(d.tau_d(float(t)), expected, rtol=0, atol=1e-13)


@pytest.mark.parametrize("name", ["scenario2", "eq58"])
def test_scenario2_is_eq58(name: str) -> None:
    d = make_disturbance(name, seed=5)
    hold = 0.1
    assert d.hold_s == hold

    def deterministic(t: float) -> np.ndarray:
        lin = 2.8 * (0.3 * math.sin(0.2 * t) + 0.4 * math.cos(0.2 * t + 1))
        ang = 2.8 * (0.2 * math.sin(0.1 * t) + 0.2 * math.cos(0.2 * t + 1))
        return np.array([lin, lin, lin, ang, ang, ang])

    residuals = []
    for k in range(300):
        # Several instants inside the k-th hold interval [k hold, (k+1) hold).
        ts = k * hold + hold * np.array([0.01, 0.3, 0.6, 0.99])
        res = np.array([d.tau_d(float(t)) - deterministic(float(t)) for t in ts])
        assert np.all(res >= -2.8 - 1e-12)
        assert np.all(res < 2.8 + 1e-12)
        np.testing.assert_allclose(res, np.broadcast_to(res[0], res.shape), rtol=0, atol=1e-12)
        residuals.append(res[0])
    residuals = np.array(residuals)
    # It is random: it changes between intervals and differs between channels.
    assert np.all(np.std(residuals, axis=0) > 0.5)
    assert not np.allclose(residuals[:, 0], residuals[:, 1])
    # Uniform on 2.8 [-1, 1): mean 0 (300 draws, standard error 2.8 / sqrt(900)).
    assert np.all(np.abs(residuals.mean(axis=0)) < 5 * 2.8 / math.sqrt(3 * 300))


def test_scenario2_seed_changes_only_the_random_part() -> None:
    a, b = make_disturbance("scenario2", seed=1), make_disturbance("scenario2", seed=2)
    diffs = np.array([a.tau_d(t) - b.tau_d(t) for t in np.arange(0.05, 30, 0.1)])
    assert np.max(np.abs(diffs)) > 1.0
    assert np.max(np.abs(diffs)) <= 2 * 2.8


def test_bad_disturbance_arguments() -> None:
    with pytest.raises(ValueError):
        make_disturbance("scenario2", seed=-1)
    with pytest.raises(ValueError):
        make_disturbance("scenario2", hold_s=0.0)
    with pytest.raises(ValueError):
        make_disturbance("none", current_n=(math.nan, 0.0, 0.0))


def _surge_drift_prediction(p: VehicleParams, current: float, t_end: float) -> float:
    """u(t_end) of the vehicle released at rest in a current along x, surge alone:
    (m - X_udot) d(u_r)/dt = (X_u + X_u|u| |u_r|) u_r, u_r = u - current."""
    m = p.rigid_body.mass_kg - p.added_mass.X_udot
    lin, quad = p.linear.X_u, p.quadratic.X_uabsu

    def rhs(_t, y):
        return [(lin + quad * abs(y[0])) * y[0] / m]

    sol = solve_ivp(rhs, (0.0, t_end), [-current], rtol=1e-11, atol=1e-13)
    return current + float(sol.y[0, -1])


def test_vehicle_at_rest_drifts_with_current() -> None:
    current = 0.3
    dist = make_disturbance("none", current_n=(current, 0.0, 0.0))
    dt = 0.05
    _, xs, final = plant.simulate(
        plant.initial_state(), ZERO, t0=0.0, duration=300.0, dt=dt, params=P,
        disturbance=dist, max_substep=dt,
    )  # fmt: skip
    u = xs[:, 6]
    # Accelerates monotonically towards the current, never overshooting it.
    assert np.all(np.diff(u) >= 0.0)
    assert np.all(u <= current)
    for t_check in (60.0, 100.0, 300.0):
        pred = _surge_drift_prediction(P, current, t_check)
        assert u[round(t_check / dt)] == pytest.approx(pred, rel=0.01)
    v_ned = rotation_nb(*final.eta[3:6]) @ final.nu[0:3]
    assert v_ned[0] == pytest.approx(current, rel=0.01)
    assert abs(v_ned[1]) < 1e-9


def test_oblique_current_drift() -> None:
    current = np.array([0.2, -0.1, 0.0])
    dist = make_disturbance("none", current_n=current)
    _, _, final = plant.simulate(
        plant.initial_state(), ZERO, t0=0.0, duration=300.0, dt=0.05, params=_neutral(P),
        disturbance=dist, max_substep=0.05,
    )  # fmt: skip
    v_ned = rotation_nb(*final.eta[3:6]) @ final.nu[0:3]
    assert np.linalg.norm(v_ned - current) < 0.01 * np.linalg.norm(current)


def test_vehicle_moving_with_current_stays_with_it() -> None:
    """Zero relative velocity: no hydrodynamic force at all (Fossen Property 8.1)."""
    p = _neutral(P)
    current = np.array([0.4, -0.3, 0.1])
    eta0 = np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.7])
    nu0 = np.concatenate([rotation_nb(*eta0[3:6]).T @ current, np.zeros(3)])
    dist = make_disturbance("none", current_n=current)
    _, _, final = plant.simulate(
        plant.initial_state(eta0, nu0), ZERO, t0=0.0, duration=50.0, dt=0.05, params=p,
        disturbance=dist, max_substep=0.05,
    )  # fmt: skip
    np.testing.assert_allclose(final.nu, nu0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(final.eta[3:6], eta0[3:6], rtol=0, atol=1e-12)
    np.testing.assert_allclose(final.eta[0:3], eta0[0:3] + 50.0 * current, rtol=0, atol=1e-9)
