"""The compiled controller against its numpy oracle (tests/oracle) on randomised states.

For every method, ``N_DRAWS`` draws of the gains (every parameter of the method's own sections
and of the shared outer loop, guidance and allocation, drawn within its range around the
shipped value, the flags at random; fontsm.alpha too) and of the control period, and for each
draw a run of ``N_STEPS`` control periods in which every period gets an independent random
eta, nu and reference sample: on the reference, near it and tens of metres off, at rest and at
speed, any heading, climbing and diving, now and then a path with no horizontal speed. Both
controllers carry their state through the run, so the integrals, the nu_c filter, the
rate-limited theta_c, the fractional memories, the adaptive estimates, the servo model and the
anti-windup mask are compared as they evolve, every period, over the whole output row.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from auv_core.trajectories import ReferenceSample
from controller_service.controller import OUTPUT, Controller
from controller_service.gains import METHODS, PAPER_METHODS, Gains, load_gains
from controller_service.nominal import load_nominal_model
from controller_service.parameters import INT32, PARAMS, ParamError, ParamTable
from oracle.controller import OracleController

GAINS = load_gains()
NOMINAL = load_nominal_model()
PERIODS = (0.005, 0.01, 0.02, 0.05)  # control periods, s: one drawn with each set of gains
N_DRAWS, N_STEPS = 40, 50
# Both sides compute the same expressions in float64; they differ by the order of a few
# operations (numpy's matrix products and norms, np.mod in ssa), so by rounding only.
RTOL, ATOL = 1e-10, 1e-10

_SHARED = ("kinematic", "guidance", "allocation")
_OWN = {
    "aftfontsmc": ("fontsm", "reaching", "adaptive"),
    "method1": ("method1",),
    "method2": ("method2",),
    "method3": ("method3",),
    "remus": ("remus",),
}
# Exponents stay near the printed ones: Method 2's sig^(2 - q1) needs q1 < 2, and the laws'
# fractional powers are what the paper prints.
_EXPONENTS = {("fontsm", f) for f in ("m1", "m2", "p1", "p2")} | {
    ("reaching", f) for f in ("z1", "z2", "h1", "h2")
} | {("method1", "z1"), ("method1", "z2"), ("method2", "gamma1"), ("method2", "q1")}  # fmt: skip


def random_gains(rng: np.random.Generator, method: str, mode: str = "velocity") -> Gains:
    """Gains for ``method`` with every parameter it reads drawn within its range."""
    gains = replace(GAINS, guidance=replace(GAINS.guidance, mode=mode))
    for spec in PARAMS:
        if spec.section not in _SHARED + _OWN[method] or spec.id == "GDN_MODE":
            continue
        table = ParamTable(gains)
        default = table.value(spec.id)
        if spec.type == INT32:
            value = float(rng.integers(0, 2))
        elif (spec.section, spec.field) == ("fontsm", "alpha"):
            value = rng.uniform(0.3, 0.9)
        elif (spec.section, spec.field) in _EXPONENTS:
            value = default * rng.uniform(0.92, 1.08)
        elif spec.field.endswith("_fraction"):
            value = rng.uniform(0.0, 0.5)
        elif spec.field == "boundary_layer":
            value = rng.uniform(0.0, 0.2) if rng.random() < 0.5 else 0.0
        elif default == 0.0:
            value = rng.uniform(0.0, 2.0)
        else:
            value = default * rng.uniform(0.5, 1.5)
        value = min(value, spec.hi)
        try:
            gains = table.set(spec.id, value)
        except ParamError:  # a cross-check between fields (u_min <= u_max, shares <= 1)
            continue
    return gains


def random_sample(
    rng: np.random.Generator, calm: bool
) -> tuple[ReferenceSample, np.ndarray, np.ndarray]:
    """A reference sample anywhere and a measured state near it (``calm``: within centimetres
    and degrees, at the path's speed, where no actuator need saturate) or anywhere around it."""
    chi, gamma = rng.uniform(-math.pi, math.pi), rng.uniform(-0.3, 0.3)
    speed = 0.0 if rng.random() < 0.05 else rng.uniform(0.2, 1.5)
    v = speed * np.array([math.cos(gamma) * math.cos(chi), math.cos(gamma) * math.sin(chi),
                          -math.sin(gamma)])  # fmt: skip
    if rng.random() < 0.05:
        v[:2] = 0.0  # straight down or up: no course
    eta_d = np.array([rng.normal(0, 50), rng.normal(0, 50), rng.uniform(0, 50), 0.0, gamma, chi])
    eta_d_dot = np.concatenate([v, [0.0, rng.normal(0, 0.02), rng.normal(0, 0.05)]])
    p_ddot = rng.normal(0.0, 0.05, 3)
    ref = ReferenceSample(eta_d, eta_d_dot, p_ddot)
    if calm:
        eta = eta_d + rng.normal(0.0, [0.05, 0.05, 0.05, 0.01, 0.01, 0.01])
        nu = np.array([speed, 0, 0, 0, 0, 0]) + rng.normal(0.0, [0.02, 0.01, 0.01, 0.002, 0.002,
                                                                   0.002])  # fmt: skip
        return ref, eta, nu
    scale = rng.choice([0.0, 0.1, 1.0, 10.0])
    eta = eta_d.copy()
    eta[:3] += rng.normal(0.0, scale, 3) if scale > 0 else 0.0
    eta[3] = rng.uniform(-0.4, 0.4)
    eta[4] = rng.uniform(-0.8, 0.8)
    eta[5] = chi + rng.normal(0.0, 0.3) if rng.random() < 0.5 else rng.uniform(-4.0, 4.0)
    nu = np.concatenate([[rng.uniform(-0.3, 2.0)], rng.normal(0.0, [0.1, 0.1, 0.1, 0.1, 0.2])])
    return ref, eta, nu


def run_pair(
    method: str, gains: Gains, dt: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Output rows (N_STEPS, N_OUT) of the oracle and of the controller on the same states."""
    oracle = OracleController(method=method, gains=gains, model=NOMINAL, dt=dt)
    compiled = Controller(method=method, gains=gains, model=NOMINAL, dt=dt)
    want, got = np.empty((N_STEPS, OUTPUT.size)), np.empty((N_STEPS, OUTPUT.size))
    calm = rng.random() < 0.4  # a run near the reference, or one all over the place
    for k in range(N_STEPS):
        ref, eta, nu = random_sample(rng, calm)
        oracle.step_into(ref, eta, nu, want[k])
        compiled.step_into(ref, eta, nu, got[k])
    return want, got


def _compare(method: str, mode: str, seed: int, draws: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = []
    for draw in range(draws):
        gains = random_gains(rng, method, mode)
        want, got = run_pair(method, gains, float(rng.choice(PERIODS)), rng)
        np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL,
                                   err_msg=f"{method} {mode}, draw {draw}")  # fmt: skip
        rows.append(want)
    return np.concatenate(rows)


@pytest.mark.parametrize("method", METHODS)
def test_the_controller_equals_the_oracle_on_random_states(method: str) -> None:
    rows = _compare(method, "velocity", seed=METHODS.index(method), draws=N_DRAWS)
    out = OUTPUT.split(rows)
    # Not vacuous: each channel saturates on some states and not on others (REMUS's surge PI
    # never asks for full thrust here), and the law's outputs move.
    share = out["saturated"].mean(axis=0)
    assert np.all(share < 0.99)
    assert np.all(share[1:] > 0.01) and (method == "remus" or share[0] > 0.01)
    assert np.all(np.ptp(out["tau"][:, [0, 3, 4, 5]], axis=0) > 0.1)
    assert np.all(np.ptp(out["nu_c"][:, [0, 4, 5]], axis=0) > 0.1)
    if method == "aftfontsmc":
        assert np.ptp(out["lam"]) > 0.0  # the adaptive estimates moved off lam0
    if method != "remus":
        assert np.all(np.ptp(out["sliding"][:, [0, 3, 4, 5]], axis=0) > 0.01)


@pytest.mark.parametrize("method", PAPER_METHODS)
def test_the_literal_guidance_equals_the_oracle_on_random_states(method: str) -> None:
    rows = _compare(method, "literal", seed=10 + PAPER_METHODS.index(method), draws=N_DRAWS // 2)
    nu_c = OUTPUT.split(rows)["nu_c"]
    assert np.all(np.ptp(nu_c, axis=0) > 0.1)  # eq. 28 commands every row, v and w too


def test_the_draws_span_the_gains() -> None:
    """The gains drawn differ from the shipped ones in every parameter a method reads."""
    rng = np.random.default_rng(0)
    draws = [ParamTable(random_gains(rng, "aftfontsmc")) for _ in range(10)]
    shipped = ParamTable(GAINS)
    for spec in PARAMS:
        if spec.section in _SHARED + _OWN["aftfontsmc"] and spec.id != "GDN_MODE":
            values = {t.value(spec.id) for t in draws}
            assert values != {shipped.value(spec.id)}, spec.id
