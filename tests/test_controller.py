"""The control law and its allocation against closed forms, and the controller in closed loop
against the numpy oracle (tests/oracle; random states: tests/test_oracle.py)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from auv_core.trajectories import ReferenceSample, scenario_initial_eta, scenario_reference
from auv_core.vehicle import load_vehicle_params
from controller_service import controller as compiled
from controller_service.controller import Controller, make_controller
from controller_service.gains import Gains, GainsError, load_gains
from controller_service.nominal import load_nominal_model
from ground_tools.closed_loop import run_closed_loop
from ground_tools.metrics import run_metrics
from oracle.allocation import Allocated, allocate, forces_from_actuators
from oracle.controller import OracleController
from oracle.laws import AFtFoNTSMC, sig
from vehicle_sim import plant
from vehicle_sim.disturbances import make_disturbance

P = load_vehicle_params()
GAINS = load_gains()
NOMINAL = load_nominal_model()
DATA = Path(__file__).resolve().parents[1] / "controller_service" / "data"


def test_sig_is_exact_odd_and_finite_at_zero() -> None:
    x = np.array([-8.0, -1e-300, 0.0, 1e-300, 8.0])
    for k in (5 / 3, 11 / 3, 0.6, 0.2727):
        y = sig(x, k)
        assert np.all(np.isfinite(y))
        assert y[2] == 0.0
        np.testing.assert_array_equal(y[::-1], -y)
    assert sig(np.array([-8.0]), 1 / 3)[0] == pytest.approx(-2.0, rel=1e-15)
    assert sig(np.array([8.0]), 5 / 3)[0] == pytest.approx(32.0, rel=1e-14)


def test_alpha_to_one_gives_the_integer_order_manifold() -> None:
    """sigma -> e_dot + X1 sig^(m1/m2)(e) + X2 sig^(p1/p2)(e) as alpha -> 1 (eq. 31)."""
    dt = 0.001
    t = dt * np.arange(3001)
    e_u = 0.4 * np.sin(1.3 * t) + 0.1 * t
    e_dot = 0.4 * 1.3 * np.cos(1.3 * t) + 0.1
    errs = []
    for alpha in (0.99, 0.999):
        law = AFtFoNTSMC(replace(GAINS.fontsm, alpha=alpha), GAINS.reaching, GAINS.adaptive, dt)
        sigma = np.empty(len(t))
        for k, tk in enumerate(t):
            e = np.array([e_u[k], 0, 0, 0, 0, 0])
            out = law.step(
                e, np.zeros(6), np.zeros(6), P.mass_matrix, P.mass_matrix_inv, np.zeros(6)
            )
            sigma[k] = out.sliding[0]
            del tk
        f = GAINS.fontsm
        # The integer-order manifold with Caputo's D^1 (e - e(0)) = e_dot and D^0 = identity.
        terms = np.array([e_dot, f.X1[0] * sig(e_u, f.m1 / f.m2), f.X2[0] * sig(e_u, f.p1 / f.p2)])
        expected = terms.sum(axis=0)
        k = int(2.0 / dt)  # compare at t = 2 s, away from the start-up transient
        # Relative to the size of the terms: their sum nearly cancels at t = 2 s.
        errs.append(abs(sigma[k] - expected[k]) / np.abs(terms[:, k]).sum())
    assert errs[1] < 0.005
    assert errs[1] < errs[0]  # the error shrinks as alpha -> 1


def _law_run(dead_zone: float, n_active: int, n_total: int) -> tuple[np.ndarray, np.ndarray]:
    adaptive = replace(GAINS.adaptive, dead_zone=dead_zone)
    law = AFtFoNTSMC(GAINS.fontsm, GAINS.reaching, adaptive, 0.01)
    rng = np.random.default_rng(3)
    lam, norm = np.empty((n_total, 3)), np.empty(n_total)
    nu = np.array([1.2, 0.1, 0.0, 0.05, 0.02, 0.1])
    for k in range(n_total):
        e = np.zeros(6)
        if 0 < k < n_active:  # e(0) = 0: Caputo's D^alpha then needs no offset
            e[[0, 3, 4, 5]] = rng.uniform(-0.5, 0.5, 4)
        out = law.step(e, nu, np.zeros(6), P.mass_matrix, P.mass_matrix_inv, np.zeros(6))
        lam[k], norm[k] = out.lam, np.linalg.norm(out.sliding)
    return lam, norm


def test_adaptive_estimates_stay_bounded_and_stop_in_the_dead_zone() -> None:
    lam, norm = _law_run(dead_zone=0.1, n_active=2000, n_total=6000)
    assert np.all(np.isfinite(lam)) and np.all(lam >= 0.0)
    assert lam.max() < 1.0  # phi = 0.03 times bounded inputs: far from blowing up
    assert lam[1999].min() > 0.0  # it did adapt while sigma was large
    inside = np.flatnonzero(norm[1:] <= 0.1) + 1
    assert len(inside) > 1000  # the run does reach the dead zone
    # Inside the dead zone the input is zero: a fractional integral of a non-negative input
    # that stops can only decay, never grow.
    assert np.all(lam[inside] <= lam[inside - 1] + 1e-15)
    frozen, _ = _law_run(dead_zone=1e9, n_active=2000, n_total=2500)
    np.testing.assert_array_equal(frozen, 0.0)  # never outside the dead zone: never adapts


def _allocate_compiled(tau: np.ndarray, eta: np.ndarray, nu: np.ndarray, floor: float) -> Allocated:
    """The controller's compiled allocation, in the oracle's record."""
    gains = replace(GAINS, allocation=replace(GAINS.allocation, speed_floor_m_s=floor))
    cfg = compiled.pack_config("aftfontsmc", gains, P, 0.01)
    command, act, sat = np.empty(4), np.empty(4), np.empty(4)
    compiled._allocate(tau, eta, nu, compiled.kernels.pack_params(P), cfg, command, act, sat)
    return Allocated(command, *(float(a) for a in act), tuple(bool(x) for x in sat))  # type: ignore[arg-type]


ALLOCATIONS = [allocate, lambda tau, eta, nu, p, speed_floor_m_s: _allocate_compiled(
    tau, eta, nu, speed_floor_m_s)]  # fmt: skip


@pytest.mark.parametrize("alloc", ALLOCATIONS, ids=["oracle", "compiled"])
@pytest.mark.parametrize("seed", range(5))
def test_allocation_then_physical_maps_returns_the_forces(seed: int, alloc) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    for _ in range(50):
        eta = np.concatenate([rng.normal(size=3), rng.uniform(-0.4, 0.4, 3)])
        nu = np.concatenate([[rng.uniform(0.6, 2.0)], rng.normal(scale=0.1, size=5)])
        # within every limit, the roll demand including the propeller torque to cancel
        tau = np.array([rng.uniform(0, 50), 0, 0, rng.uniform(-1, 1), rng.uniform(-8, 8), 0])
        tau[5] = rng.uniform(-1, 1) * 0.5 * 15.88 * nu[0] ** 2
        out = alloc(tau, eta, nu, P, speed_floor_m_s=0.5)
        assert not any(out.saturated)
        got = forces_from_actuators(
            out.thrust_N, out.rudder_rad, out.dx_g_m, out.dy_g_m, eta, nu, P
        )
        np.testing.assert_allclose(got[[0, 3, 4, 5]], tau[[0, 3, 4, 5]], rtol=1e-9, atol=1e-9)
        assert np.all(np.abs(out.command) <= 1.0)


@pytest.mark.parametrize("alloc", ALLOCATIONS, ids=["oracle", "compiled"])
def test_allocation_saturates_cleanly_and_is_finite_at_rest(alloc) -> None:  # type: ignore[no-untyped-def]
    eta, nu = np.zeros(6), np.zeros(6)
    out = alloc(np.array([500.0, 0, 0, 50.0, -50.0, 30.0]), eta, nu, P, speed_floor_m_s=0.5)
    np.testing.assert_array_equal(out.command, [1.0, 1.0, 1.0, 1.0])
    assert out.saturated == (True, True, True, True)
    small = alloc(np.array([0.0, 0, 0, 0, 0, 0.5]), eta, nu, P, speed_floor_m_s=0.5)
    assert np.all(np.isfinite(small.command))
    # At rest the rudder is sized as if u = speed floor: 0.5 N m needs 0.5/(15.88*0.25) rad.
    expected = 0.5 / (-P.rudder.lever_m * P.rudder.Y_uudelta * 0.25) / P.rudder.angle_max_rad
    assert small.command[1] == pytest.approx(expected, rel=1e-9)


def _closed_loop(
    controller,
    scenario: int,
    duration: float,
    *,
    subcase: int = 1,
    dist_name: str | None = None,
    params=P,
):  # type: ignore[no-untyped-def]
    dist = make_disturbance(dist_name or f"scenario{scenario}", seed=1)
    return run_closed_loop(
        plant_params=params,
        controller=controller,
        reference=scenario_reference(scenario),
        duration=duration,
        dt=0.01,
        initial_state=plant.initial_state(eta=scenario_initial_eta(scenario, subcase)),
        disturbance=dist,
    )  # fmt: skip


SCALED = load_gains(DATA / "gains_baselines_scaled.toml")
NO_WINDUP = replace(GAINS, guidance=replace(GAINS.guidance, anti_windup=False))
SMOOTH = replace(SCALED, method1=replace(SCALED.method1, boundary_layer=0.05),
                 method2=replace(SCALED.method2, boundary_layer=0.05),
                 method3=replace(SCALED.method3, boundary_layer=0.05))  # fmt: skip


@pytest.mark.parametrize(
    ("method", "gains", "scenario"),
    [
        ("aftfontsmc", GAINS, 2), ("method1", GAINS, 2), ("method2", GAINS, 2),
        ("method3", GAINS, 2), ("method1", SCALED, 2), ("method2", SCALED, 2),
        ("method3", SCALED, 2), ("aftfontsmc", NO_WINDUP, 2), ("aftfontsmc", GAINS, 1),
        ("method1", SMOOTH, 2), ("method2", SMOOTH, 2), ("method3", SMOOTH, 2),
    ],
)  # fmt: skip
def test_compiled_controller_equals_the_oracle(method: str, gains: Gains, scenario: int) -> None:
    recs = [
        _closed_loop(cls(method=method, gains=gains, model=NOMINAL, dt=0.01), scenario, 30.0)
        for cls in (OracleController, Controller)
    ]
    ref, fast = recs
    np.testing.assert_allclose(fast.eta, ref.eta, rtol=0, atol=1e-8)
    np.testing.assert_allclose(fast.sliding, ref.sliding, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.lam, ref.lam, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.command, ref.command, rtol=0, atol=1e-5)
    assert np.max(np.abs(ref.command - ref.command[0])) > 0.1  # the run really manoeuvred


def test_true_model_without_disturbance_converges_to_the_path() -> None:
    ctrl = make_controller(method="aftfontsmc", gains=GAINS, model=P, dt=0.01)
    rec = _closed_loop(ctrl, 2, 200.0, dist_name="none")
    pos = np.linalg.norm(rec.error[:, :3], axis=1)
    assert pos[0] > 5.0
    assert pos[-1] < 0.01
    assert np.max(pos[-5000:]) < 0.02  # the last 50 s
    assert np.max(np.abs(rec.error[-5000:, 3:])) < 0.02  # attitude follows the tangent


@pytest.mark.parametrize("subcase", [1, 2, 3, 4])
def test_scenario1_converges_from_every_initial_state(subcase: int) -> None:
    ctrl = make_controller(method="aftfontsmc", gains=GAINS, model=NOMINAL, dt=0.01)
    rec = _closed_loop(ctrl, 1, 200.0, subcase=subcase)
    m = run_metrics(rec)
    pos = np.linalg.norm(rec.error[:, :3], axis=1)
    assert pos[0] > 2.0
    assert m["settling_time_s"] < 60.0
    assert np.max(pos[-10000:]) < 0.3  # within 0.3 m for the last 100 s, under eq. 57


LITERAL = load_gains(DATA / "gains_literal.toml")


def test_literal_reading_does_not_converge() -> None:
    """Eq. 28 applied literally (no guidance bounds) leaves a large error (paper notes, 3)."""
    ctrl = make_controller(method="aftfontsmc", gains=LITERAL, model=NOMINAL, dt=0.01)
    rec = _closed_loop(ctrl, 2, 60.0)
    pos = np.linalg.norm(rec.error[:, :3], axis=1)
    assert np.mean(pos[-2000:]) > 1.0


@pytest.mark.parametrize("method", ["aftfontsmc", "method2"])
def test_the_literal_guidance_equals_the_oracle_in_a_closed_loop(method: str) -> None:
    """6 s: the literal loop diverges, and with Method 2 it amplifies the two implementations'
    rounding (1e-16 at 4 s) about a hundredfold a second after that; its command goes with
    sig^(2 - q1)(e) = sig^0.3(e), whose slope at small e magnifies that again."""
    ref, fast = (_closed_loop(cls(method=method, gains=LITERAL, model=NOMINAL, dt=0.01), 2, 6.0)
                 for cls in (OracleController, Controller))  # fmt: skip
    np.testing.assert_allclose(fast.eta, ref.eta, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.nu_c, ref.nu_c, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.command, ref.command, rtol=0, atol=1e-8)
    assert np.max(np.abs(ref.nu_c[:, 1:3])) > 0.1  # eq. 28's own v_c, w_c: the literal loop ran


def test_gains_files_are_validated(tmp_path: Path) -> None:
    text = (DATA / "gains.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("alpha = 0.5", "alpha = 1.5"))
    with pytest.raises(GainsError, match=r"fontsm\.alpha"):
        load_gains(bad)
    bad.write_text(text.replace("phi = [0.03, 0.03, 0.03]", "phi = [0.03, 0.03]"))
    with pytest.raises(GainsError, match=r"adaptive\.phi"):
        load_gains(bad)
    bad.write_text('extends = "default"\n[fontsm]\nm3 = 1.0\n')
    with pytest.raises(GainsError, match=r"fontsm\.m3"):
        load_gains(bad)
    bad.write_text(text.replace('mode = "velocity"', 'mode = "fast"'))
    with pytest.raises(GainsError, match=r"guidance\.mode"):
        load_gains(bad)
    overlay = load_gains(DATA / "gains_fixed_time.toml")
    assert (overlay.fontsm.m1, overlay.fontsm.m2) == (3.0, 5.0)
    assert overlay.fontsm.X1 == GAINS.fontsm.X1


def test_reference_helix_derivatives_are_consistent() -> None:
    ref = scenario_reference(2)
    h = 1e-4
    for t in (0.0, 37.0, 512.3):
        s0: ReferenceSample = ref.sample(t)
        sp, sm = ref.sample(t + h), ref.sample(t - h)
        num = (sp.eta_d - sm.eta_d) / (2 * h)
        num[5] = math.remainder(sp.eta_d[5] - sm.eta_d[5], 2 * math.pi) / (2 * h)
        np.testing.assert_allclose(s0.eta_d_dot, num, rtol=0, atol=1e-6)
        np.testing.assert_allclose(s0.p_ddot, (sp.eta_d_dot[:3] - sm.eta_d_dot[:3]) / (2 * h),
                                   atol=1e-7)  # fmt: skip
    assert ref.sample(0.0).eta_d[1] == pytest.approx(5.0)  # 100 cos 0 - 95
