"""The outer loop's actuator envelope and the rate-aware anti-windup (paper notes, section 8)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from auv_core.kernels import ACTUATORS
from auv_core.trajectories import scenario_reference
from auv_core.vehicle import VehicleParams, load_vehicle_params
from controller_service.authority import authority
from controller_service.controller import OUTER, Controller, rate_bound, stopping_rate
from controller_service.gains import Gains, load_gains
from controller_service.nominal import load_nominal_model
from controller_service.parameters import ParamTable
from oracle import guidance
from oracle.allocation import SERVO_CHANNELS, ServoModel
from oracle.controller import OracleController
from oracle.guidance import OuterLoop
from vehicle_sim import plant
from vehicle_sim.disturbances import make_disturbance

P = load_vehicle_params()
GAINS = load_gains()
NOMINAL = load_nominal_model()
DT = 0.01
TOL = 1e-12


def _auth(model: VehicleParams = NOMINAL, gains: Gains = GAINS):  # type: ignore[no-untyped-def]
    return authority(model, gains.guidance, gains.allocation.speed_floor_m_s)


def _shifter(model: VehicleParams, **values: float) -> VehicleParams:
    return replace(model, pitch_shifter=replace(model.pitch_shifter, **values))


# --- the limits, from the vehicle ---------------------------------------------------------


def test_authority_is_the_vehicles_in_closed_form() -> None:
    g, rb, ps = GAINS.guidance, NOMINAL.rigid_body, NOMINAL.pitch_shifter
    auth = _auth()
    moment = ps.mass_kg * rb.gravity_m_s2 * ps.stroke_m  # m_s g stroke = W x_G,max
    assert moment == pytest.approx(rb.weight_N * NOMINAL.x_g_max_m, rel=1e-12)
    bg = rb.r_g_m[2] - rb.r_b_m[2]  # neutral (B = W): the restoring moment is W BG sin(theta)
    assert bg == pytest.approx(0.016)  # the nominal model's CG is 1 mm low
    share = g.pitch_hold_fraction * moment / (rb.weight_N * bg)
    assert auth.theta_max_rad == pytest.approx(min(g.theta_max_rad, math.asin(share)), rel=1e-12)
    assert auth.glide_slope
    m_qq = rb.Iyy_kg_m2 - NOMINAL.added_mass.M_qdot
    assert auth.pitch_accel_rad_s2 == pytest.approx(g.pitch_accel_fraction * moment / m_qq)
    follow = g.pitch_rate_fraction * (ps.mass_kg * ps.rate_max_m_s / rb.mass_kg) / bg
    assert auth.pitch_rate_rad_s == pytest.approx(min(g.rate_max_rad_s, follow), rel=1e-12)
    rd = NOMINAL.rudder
    m_rr = rb.Izz_kg_m2 - NOMINAL.added_mass.N_rdot
    yaw = g.yaw_accel_fraction * rd.lever_m * abs(rd.Y_uudelta) * rd.angle_max_rad / m_rr
    assert auth.yaw_accel_per_u2 == pytest.approx(yaw, rel=1e-12)
    assert auth.pitch_jerk_rad_s3 == pytest.approx(ps.mass_kg * 9.81 * ps.rate_max_m_s / m_qq)
    yaw_jerk = rd.lever_m * abs(rd.Y_uudelta) * rd.rate_max_rad_s / m_rr
    assert auth.yaw_jerk_per_u2 == pytest.approx(yaw_jerk, rel=1e-12)
    # The figures quoted in the paper notes, for the shipped gains.
    assert moment == pytest.approx(14.49, abs=0.01)
    assert math.degrees(auth.theta_max_rad) == pytest.approx(28.1, abs=0.05)
    assert auth.pitch_accel_rad_s2 == pytest.approx(0.0478, abs=5e-5)
    assert follow == pytest.approx(0.236, abs=5e-4) and auth.pitch_rate_rad_s == 0.2
    assert auth.yaw_accel_per_u2 * 1.1**2 == pytest.approx(0.0412, abs=5e-5)


def test_a_slower_or_shorter_shifter_shrinks_the_envelope() -> None:
    base = _auth()
    short = _auth(_shifter(NOMINAL, stroke_m=0.1))
    assert short.theta_max_rad == pytest.approx(math.asin(0.5 * 7.245 / (960.5952 * 0.016)),
                                                rel=1e-3)  # fmt: skip
    assert short.pitch_accel_rad_s2 == pytest.approx(0.5 * base.pitch_accel_rad_s2, rel=1e-12)
    slow = _auth(_shifter(NOMINAL, rate_max_m_s=0.025))
    assert slow.pitch_rate_rad_s == pytest.approx(0.5 * 7.388 * 0.025 / 97.92 / 0.016, rel=1e-12)
    assert slow.theta_max_rad == base.theta_max_rad  # the speed does not limit the pitch held


def test_zero_shares_turn_the_shaping_off() -> None:
    table = ParamTable(GAINS)
    for pid in ("GDN_PHOLD", "GDN_PACC", "GDN_PRATE", "GDN_YACC"):
        table = ParamTable(table.set(pid, 0.0))
    auth = _auth(gains=table.gains)
    assert auth.theta_max_rad == GAINS.guidance.theta_max_rad and not auth.glide_slope
    assert auth.pitch_rate_rad_s == auth.pitch_accel_rad_s2 == auth.yaw_accel_per_u2 == 0.0


def test_the_shares_of_one_moment_cannot_exceed_it() -> None:
    table = ParamTable(GAINS)
    with pytest.raises(ValueError, match="GDN_PHOLD \\+ GDN_PACC must not exceed 1"):
        table.set("GDN_PACC", 0.6)


@pytest.mark.parametrize(("alpha", "jerk", "error"), [(0.048, 0.08, 0.5), (0.048, 0.02, 0.2),
                                                     (0.04, 0.14, 1.5)])  # fmt: skip
def test_stopping_rate_is_the_rate_a_jerk_limited_stop_removes_within_the_error(
    alpha: float, jerk: float, error: float
) -> None:
    """Integrate the stop: the deceleration ramps to alpha at ``jerk``, holds, ramps back.

    The controller's compiled functions, and the oracle's numpy ones to the last bit."""
    q = stopping_rate(alpha, jerk, error)
    assert guidance.stopping_rate(alpha, jerk, error) == q
    for gain in (0.4, 1.6):
        assert guidance.rate_bound(alpha, jerk, gain, error) == rate_bound(alpha, jerk, gain, error)
    h, rate, accel, travelled = 1e-5, q, 0.0, 0.0
    while rate > 0.0:
        unwind = accel * accel / (2.0 * jerk)  # the rate lost while the deceleration unwinds
        accel = max(accel - jerk * h, 0.0) if rate <= unwind else min(accel + jerk * h, alpha)
        rate -= accel * h
        travelled += max(rate, 0.0) * h
    if q >= alpha * alpha / jerk:  # the deceleration reaches alpha: the formula is exact
        assert travelled == pytest.approx(error, rel=2e-3)
    else:  # a jerk-only stop is shorter: the bound errs on the safe side, by little
        assert 0.99 * error < travelled < error
    # The bound on the feedback: the small-signal floor alpha / k, then the stopping rate.
    assert rate_bound(alpha, jerk, 1.6, 0.0) == pytest.approx(alpha / 1.6, rel=1e-12)
    assert q < rate_bound(alpha, jerk, 1.6, error) < q + alpha / 1.6


# --- the commands stay inside it ------------------------------------------------------------


def _random_state(rng: np.random.Generator, t: float) -> tuple[object, np.ndarray, np.ndarray]:
    """A Scenario 2 reference sample at t and a state anywhere near it (jumps included)."""
    ref = scenario_reference(2).sample(t)
    eta = np.array(ref.eta_d, dtype=np.float64)
    eta[:3] += rng.normal(0.0, 4.0, 3)
    eta[3] = rng.uniform(-0.2, 0.2)
    eta[4] = rng.uniform(-0.7, 0.7)
    eta[5] = rng.uniform(-math.pi, math.pi)
    nu = np.concatenate([[rng.uniform(0.0, 1.6)], rng.normal(0.0, 0.1, 2),
                         rng.normal(0.0, 0.15, 3)])  # fmt: skip
    return ref, eta, nu


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_theta_c_and_its_rate_stay_inside_the_derived_limits(seed: int) -> None:
    auth = _auth()
    loop = OuterLoop(GAINS.kinematic, GAINS.guidance, DT, auth)
    k = np.array(GAINS.kinematic.kappa_eta) + GAINS.kinematic.kappa_s
    k = k + np.array(GAINS.kinematic.rho_s) / np.array(GAINS.kinematic.omega_s)
    rng = np.random.default_rng(seed)
    theta_c, bound_hit = [], [0, 0]
    for step in range(3000):
        ref, eta, nu = _random_state(rng, 5.0 + step * DT)
        out = loop.step(ref, eta, nu)  # type: ignore[arg-type]
        assert out.attitude_c_dot is not None and out.attitude_rate_c is not None
        theta_c.append(out.attitude_c[1])
        assert abs(out.attitude_c[1]) <= auth.theta_max_rad + TOL
        assert abs(out.attitude_c_dot[1]) <= auth.pitch_rate_rad_s + TOL
        assert abs(out.nu_c[4]) <= auth.pitch_rate_rad_s + TOL  # q_c
        # The attitude rows: what the feedback asks beyond the feed-forward can be stopped.
        u_eff = max(float(nu[0]), GAINS.allocation.speed_floor_m_s)
        alphas = (auth.pitch_accel_rad_s2, auth.yaw_accel_per_u2 * u_eff**2)
        jerks = (auth.pitch_jerk_rad_s3, auth.yaw_jerk_per_u2 * u_eff**2)
        for j, alpha, jerk in zip((1, 2), alphas, jerks, strict=True):
            fb = out.attitude_rate_c[j] - out.attitude_c_dot[j]
            bound = guidance.rate_bound(alpha, jerk, float(k[3 + j]), float(out.eta_tilde[3 + j]))
            assert abs(fb) <= bound * (1 + 1e-12)
            bound_hit[j - 1] += abs(fb) >= bound * (1 - 1e-12)
    steps = np.abs(np.diff(theta_c))
    assert np.max(steps) <= auth.pitch_rate_rad_s * DT + TOL
    # Not vacuous: random states ask for jumps in theta_c and for rates beyond the bounds.
    assert np.mean(steps >= auth.pitch_rate_rad_s * DT * (1 - 1e-9)) > 0.5
    assert min(bound_hit) > 100


def test_the_compiled_loop_shapes_theta_c_as_the_oracle_does() -> None:
    ctls = [cls(method="aftfontsmc", gains=GAINS, model=NOMINAL, dt=DT)
            for cls in (OracleController, Controller)]  # fmt: skip
    rng = np.random.default_rng(7)
    theta_c = np.empty((2, 500))
    for step in range(500):
        ref, eta, nu = _random_state(rng, 5.0 + step * DT)
        for i, ctl in enumerate(ctls):
            out = ctl.step(ref, eta, nu)  # type: ignore[arg-type]
            theta_c[i, step] = eta[4] - out.eta_tilde[4]
    np.testing.assert_allclose(theta_c[1], theta_c[0], rtol=0, atol=1e-12)
    assert np.max(np.abs(np.diff(theta_c[1]))) <= _auth().pitch_rate_rad_s * DT + TOL


def test_the_glide_slope_stops_the_depth_integral() -> None:
    """20 m above the reference the depth loop asks for a dive steeper than theta_max."""
    ref = scenario_reference(2).sample(0.0)
    eta = np.array(ref.eta_d) + np.array([1.0, 0.0, -20.0, 0.0, 0.0, 0.0])
    nu = np.array([1.0, 0, 0, 0, 0, 0])
    off = ParamTable(GAINS).set("GDN_PHOLD", 0.0)
    for gains, moves in ((GAINS, False), (off, True)):
        loop = OuterLoop(gains.kinematic, gains.guidance, DT, _auth(gains=gains))
        for _ in range(100):
            out = loop.step(ref, eta, nu)
        assert out.attitude_c[1] == pytest.approx(-_auth(gains=gains).theta_max_rad)
        assert bool(loop.integral[2] != 0.0) is moves  # integrated only without the glide slope
        assert loop.integral[0] == pytest.approx(100 * DT)  # x integrates as before


# --- the rate-aware anti-windup ------------------------------------------------------------


def test_the_servo_model_follows_the_plants_servos() -> None:
    rng = np.random.default_rng(11)
    servos = ServoModel(P, DT)
    state = plant.initial_state(eta=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), nu=(1.0, 0, 0, 0, 0, 0))
    dist = make_disturbance("none", seed=1)
    command = np.zeros(4)
    flags, gaps = [], []
    for step in range(2000):
        if step % 50 == 0:
            command = np.concatenate([[0.2], rng.uniform(-1.0, 1.0, 3)])
        flags.append(servos.step(command))
        state = plant.step(state, command, step * DT, DT, P, dist)
        servo_x = state.x[ACTUATORS][list(SERVO_CHANNELS)]  # rudder, shifter, roll masses
        gaps.append(np.abs(servos.position - servo_x))
    gap = np.max(gaps, axis=0)
    assert gap[0] < 1e-3 and gap[1] < 1e-5 and gap[2] < 1e-3  # rad, m, rad
    flags_a = np.array(flags)
    assert np.all(flags_a.mean(axis=0) > 0.05)  # each servo hit its rate limit after a step
    assert np.all(flags_a.mean(axis=0) < 0.95)  # and reached its set-point in between


def _frozen(ctl: OracleController | Controller) -> np.ndarray:
    mask = ctl._frozen if isinstance(ctl, OracleController) else ctl.state.frozen
    return np.array(mask, dtype=np.float64)


@pytest.mark.parametrize("cls", [OracleController, Controller])
@pytest.mark.parametrize("aware", [True, False])
def test_rate_aware_anti_windup_freezes_while_the_shifter_rate_limits(
    cls: type[OracleController] | type[Controller], aware: bool
) -> None:
    gains = ParamTable(GAINS).set("GDN_AWRATE", float(aware))
    ctl = cls(method="aftfontsmc", gains=gains, model=NOMINAL, dt=DT)
    servos = ServoModel(NOMINAL, DT)  # an independent model fed the controller's commands
    rng = np.random.default_rng(5)
    ref = scenario_reference(2).sample(5.0)
    only_rate = 0
    for step in range(400):
        eta = np.array(ref.eta_d, dtype=np.float64)
        # A pitch error that swings every 2 s: the shifter is asked to cross its stroke.
        eta[4] += 0.15 * (1.0 if (step // 200) % 2 == 0 else -1.0) + rng.normal(0.0, 0.005)
        nu = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        out = ctl.step(ref, eta, nu)
        limited = servos.step(out.command)[1]
        clipped = bool(out.saturated[2])
        expected = clipped or (limited and aware)
        assert _frozen(ctl)[4] == float(expected), step
        if isinstance(ctl, Controller):  # the compiled servo model is the oracle's
            np.testing.assert_array_equal(ctl.state.outer[OUTER["servo"]], servos.position)
        only_rate += limited and not clipped
    assert only_rate > 20  # the shifter rate-limited without its position clipping
