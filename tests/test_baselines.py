"""The baselines' boundary layer: sat(S / phi) for sign(S), and phi = 0 the paper's sign."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from auv_core.layout import Layout
from auv_core.trajectories import ReferenceSample, scenario_initial_eta, scenario_reference
from auv_core.vehicle import load_vehicle_params
from controller_service.controller import OUTPUT, Controller
from controller_service.gains import Gains, load_gains
from controller_service.nominal import load_nominal_model
from controller_service.parameters import ParamError, ParamTable
from ground_tools.closed_loop import run_closed_loop
from oracle.controller import OracleController
from oracle.laws import Method1Law, Method2Law, Method3Law, sig, switching
from vehicle_sim import plant
from vehicle_sim.disturbances import make_disturbance

P = load_vehicle_params()
GAINS = load_gains()
NOMINAL = load_nominal_model()
DT = 0.01
BASELINES = ("method1", "method2", "method3")
PHI = 0.05
EPS, L_S = 1.0, 1.2
ROWS = ("command", "tau", "sliding", "saturated")  # what _rows keeps of the output row
TAU, SLIDING = (Layout(tuple((n, OUTPUT.width(n)) for n in ROWS))[n] for n in ("tau", "sliding"))


def _with_layer(gains: Gains, phi: float, *, scale_by_mass: bool | None = None) -> Gains:
    """The gains with boundary_layer = phi for every baseline, set through the parameters."""
    table = ParamTable(gains)
    for prefix in ("M1", "M2", "M3"):
        table = ParamTable(table.set(f"{prefix}_BLAYER", phi))
        if scale_by_mass is not None:
            table = ParamTable(table.set(f"{prefix}_MSCALE", float(scale_by_mass)))
    return table.gains


# --- the switching term --------------------------------------------------------------------


def test_zero_layer_is_the_sign_function() -> None:
    s = np.array([-3.0, -1e-300, -0.0, 0.0, 1e-300, 0.04, 2.5])
    np.testing.assert_array_equal(switching(s, EPS, L_S, 0.0), EPS * np.sign(s) + L_S * s)


def test_layer_equals_sign_outside_and_is_linear_inside() -> None:
    s = np.linspace(-4 * PHI, 4 * PHI, 4001)
    out = switching(s, EPS, L_S, PHI)
    outside = np.abs(s) >= PHI
    assert 0 < outside.sum() < len(s)
    np.testing.assert_array_equal(out[outside], switching(s[outside], EPS, L_S, 0.0))
    np.testing.assert_allclose(out[~outside], (EPS / PHI + L_S) * s[~outside], rtol=1e-12,
                               atol=1e-15)  # fmt: skip
    edge = np.array([-PHI, PHI])
    np.testing.assert_array_equal(switching(edge, EPS, L_S, PHI), EPS * np.sign(edge) + L_S * edge)


def test_layer_is_continuous_where_sign_jumps() -> None:
    s = np.linspace(-4 * PHI, 4 * PHI, 40001)
    h = s[1] - s[0]
    lipschitz = EPS / PHI + L_S
    assert np.max(np.abs(np.diff(switching(s, EPS, L_S, PHI)))) <= lipschitz * h * (1 + 1e-9)
    tiny = np.array([-1e-12, 1e-12])
    assert np.ptp(switching(tiny, EPS, L_S, PHI)) < 1e-9  # no jump across S = 0
    assert np.ptp(switching(tiny, EPS, L_S, 0.0)) > 2 * EPS - 1e-9  # the sign's jump of 2 eps


# --- the laws -------------------------------------------------------------------------------


def _law_inputs(seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    e = rng.uniform(-0.3, 0.3, 6)
    nu = rng.uniform(-1.0, 1.0, 6)
    base = rng.uniform(-50.0, 50.0, 6)
    m = np.array(NOMINAL.mass_matrix)
    return e, nu, base, m, np.linalg.inv(m), np.zeros(6)


@pytest.mark.parametrize("scale_by_mass", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_zero_layer_gives_the_printed_torque_exactly(seed: int, scale_by_mass: bool) -> None:
    """phi = 0: one step of each law is bit for bit the formula of Section 4.2 with sign(S)."""
    g = _with_layer(GAINS, 0.0, scale_by_mass=scale_by_mass)
    e, nu, base, m, m_inv, frozen = _law_inputs(seed)

    def scaled(x: np.ndarray) -> np.ndarray:
        return m @ x if scale_by_mass else x

    g1 = g.method1
    l4, l5, l6 = np.array(g1.l4), np.array(g1.l5), np.array(g1.l6)
    rates = np.array([sig(e, 2 * g1.z1 - 1), sig(e, 2 * g1.z2 - 1), e])
    ints = np.zeros((3, 6)) + rates * (1.0 - frozen) * DT
    s = e + l4 * ints[0] + l5 * ints[1] + l6 * ints[2]
    shaping = l4 * rates[0] + l5 * rates[1] + l6 * rates[2]
    want = base - scaled(shaping + (g1.eps_s * np.sign(s) + g1.l_s * s))
    got = Method1Law(g1, DT).step(e, nu, base, m, m_inv, frozen)
    np.testing.assert_array_equal(got.tau, want)
    np.testing.assert_array_equal(got.sliding, s)

    g2 = g.method2
    l2, l3 = np.array(g2.l2), np.array(g2.l3)
    x = (np.zeros((1, 6)) + e[None, :] * (1.0 - frozen) * DT)[0]
    s = x + l2 * sig(x, g2.gamma1) + l3 * sig(e, g2.q1)
    shaping = (sig(e, 2.0 - g2.q1) / (g2.q1 * l3)) * (
        1.0 + l2 * g2.gamma1 * np.abs(x) ** (g2.gamma1 - 1.0)
    )
    want = base - m @ shaping - scaled(g2.eps_s * np.sign(s) + g2.l_s * s)
    got = Method2Law(g2, DT).step(e, nu, base, m, m_inv, frozen)
    np.testing.assert_array_equal(got.tau, want)

    g3 = g.method3
    l1 = np.array(g3.l1)
    s = e + l1 * (np.zeros((1, 6)) + e[None, :] * (1.0 - frozen) * DT)[0]
    want = base - scaled(l1 * e + (g3.eps_s * np.sign(s) + g3.l_s * s))
    got = Method3Law(g3, DT).step(e, nu, base, m, m_inv, frozen)
    np.testing.assert_array_equal(got.tau, want)


def test_layer_changes_the_torque_only_inside_it() -> None:
    """Method 3 with its integral frozen has S = e: only the rows with |e| < phi move."""
    g = _with_layer(GAINS, PHI)
    e = np.array([0.2, -0.01, 0.03, -0.3, 0.0, PHI])
    _, nu, base, m, m_inv, _ = _law_inputs(0)
    frozen = np.ones(6)
    sharp = Method3Law(GAINS.method3, DT).step(e, nu, base, m, m_inv, frozen)
    smooth = Method3Law(g.method3, DT).step(e, nu, base, m, m_inv, frozen)
    np.testing.assert_array_equal(smooth.sliding, e)
    inside = np.abs(e) < PHI
    np.testing.assert_array_equal(smooth.tau[~inside], sharp.tau[~inside])
    moved = np.where(inside, EPS * (np.sign(e) - e / PHI), 0.0)  # -eps sat(e/phi) + eps sign(e)
    np.testing.assert_allclose(smooth.tau - sharp.tau, moved, rtol=0, atol=1e-12)


# --- compiled against the oracle ------------------------------------------------------------


def _random_inputs(
    rng: np.random.Generator, k: int
) -> tuple[ReferenceSample, np.ndarray, np.ndarray]:
    """A Scenario 2 reference sample at step k and a random state near it."""
    ref = scenario_reference(2).sample(5.0 + k * DT)
    eta = ref.eta_d + rng.normal(0.0, [0.3, 0.3, 0.2, 0.03, 0.03, 0.05])
    nu = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]) + rng.normal(0.0, [0.03, 0.02, 0.02, 0.01,
                                                                      0.01, 0.01])  # fmt: skip
    return ref, eta, nu


def _rows(ctl: Controller | OracleController, seed: int, n: int) -> np.ndarray:
    """The ROWS of the output of n steps on random states."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        out = ctl.step(*_random_inputs(rng, k))
        rows.append(np.concatenate([getattr(out, name) for name in ROWS]))
    return np.array(rows)


@pytest.mark.parametrize("scale_by_mass", [False, True])
@pytest.mark.parametrize("method", BASELINES)
def test_compiled_equals_the_oracle_with_a_layer(method: str, scale_by_mass: bool) -> None:
    g = _with_layer(GAINS, PHI, scale_by_mass=scale_by_mass)
    for seed in (3, 4):
        ref, fast = (_rows(cls(method=method, gains=g, model=NOMINAL, dt=DT), seed, 200)
                     for cls in (OracleController, Controller))  # fmt: skip
        np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-9)
        s = ref[:, SLIDING][:, [0, 3, 4, 5]]  # the actuated rows u, p, q, r
        assert np.mean(np.abs(s) < PHI) > 0.1  # the layer was entered
        sharp = _rows(Controller(method=method, gains=_with_layer(g, 0.0), model=NOMINAL,
                                 dt=DT), seed, 200)  # fmt: skip
        assert np.max(np.abs(fast[:, TAU] - sharp[:, TAU])) > 1e-3  # and it mattered


@pytest.mark.parametrize("cls", [OracleController, Controller])
@pytest.mark.parametrize("method", BASELINES)
def test_tiny_layer_is_bit_identical_to_sign(
    method: str, cls: type[OracleController] | type[Controller]
) -> None:
    """|S| >= phi everywhere but at S = 0, where sat and sign are both 0."""
    tiny = _with_layer(GAINS, 1e-300)
    assert tiny.method1.boundary_layer == 1e-300 and GAINS.method1.boundary_layer == 0.0
    sharp, smooth = (_rows(cls(method=method, gains=g, model=NOMINAL, dt=DT), 5, 100)
                     for g in (GAINS, tiny))  # fmt: skip
    np.testing.assert_array_equal(smooth, sharp)


# --- parameters ----------------------------------------------------------------------------


@pytest.mark.parametrize("prefix", ["M1", "M2", "M3"])
def test_boundary_layer_parameters(prefix: str) -> None:
    table = ParamTable(GAINS)
    pid = f"{prefix}_BLAYER"
    section = {"M1": "method1", "M2": "method2", "M3": "method3"}[prefix]
    spec = table.spec(pid)
    assert (spec.section, spec.field, spec.index) == (section, "boundary_layer", None)
    assert spec.lo == 0.0 and not spec.lo_open and spec.hi == 100.0
    assert table.value(pid) == 0.0
    new = table.set(pid, PHI)
    assert getattr(new, section).boundary_layer == PHI
    assert ParamTable(new).value(pid) == PHI
    assert replace(table.set(pid, 0.0), source=GAINS.source) == GAINS  # 0 is the default
    for bad in (-0.01, 101.0, float("nan")):
        with pytest.raises(ParamError, match=pid):
            table.set(pid, bad)


# --- closed loop ----------------------------------------------------------------------------


@pytest.mark.parametrize("method", BASELINES)
def test_layer_removes_the_chattering_in_closed_loop(method: str) -> None:
    """Scaled by M, sign(S) is a ~100 N bang-bang at 100 Hz (paper notes, section 6); the layer
    cuts the thrust's total variation and the vehicle still tracks."""
    tv, err = {}, {}
    for phi in (0.0, PHI):
        g = _with_layer(GAINS, phi, scale_by_mass=True)
        rec = run_closed_loop(
            plant_params=P, controller=Controller(method=method, gains=g, model=NOMINAL, dt=DT),
            reference=scenario_reference(2), duration=60.0, dt=DT,
            initial_state=plant.initial_state(eta=scenario_initial_eta(2, 1)),
            disturbance=make_disturbance("scenario2", seed=1),
        )  # fmt: skip
        assert np.all(np.isfinite(rec.eta))
        tv[phi] = float(np.sum(np.abs(np.diff(rec.actuators[:, 0]))))  # thrust, N
        err[phi] = float(np.mean(np.linalg.norm(rec.error[-2000:, :3], axis=1)))
    assert tv[PHI] < 0.6 * tv[0.0]  # Method 1's sig^(0.27)(e) shaping term still chatters
    assert max(err.values()) < 2.0  # both still track (from 5.4 m), neither drifts off
