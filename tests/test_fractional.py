"""Tests of the streaming fractional-order operators (auv_core.fractional).

Reference values come from closed forms (Gamma functions, Pochhammer symbols, exactly summed
logarithms), from direct convolution with the GL weights, and from the asymptotic error expansion
of the Grunwald-Letnikov (GL) sum. For f(t) = t^b the GL sum has the expansion (Lubich)

    GL_h f(t) - D^q f(t) = -(q h / 2) D^(q+1) f(t) + Z(b) h^(b+1) t^(-q-1) / Gamma(-q) + ...,

with Z(b) = zeta(-b) for b > 0 and Z(0) = zeta(0) + 1 = 1/2 (the sample at t = 0 is 0^0 = 1).
The first term is the smooth first-order error, the second the start-up error of the
singularity at t = 0; the next terms are smaller by another factor of about h / t.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import special
from scipy.integrate import quad
from scipy.signal import fftconvolve

from auv_core.fractional import (
    FastFractional,
    GrunwaldLetnikov,
    gl_weights,
    soe_modes,
    soe_step,
)

EPS = float(np.finfo(np.float64).eps)
OPERATORS = [GrunwaldLetnikov, FastFractional]
ORDERS = [0.5, -0.5]
SIGNAL_NAMES = ["sin+cos", "noise", "constant", "t", "t^2/100", "sqrt(t)"]
ACCEPTANCE = 1e-6  # the bound: max|fast - GL| <= 1e-6 max|GL|


def run(op: GrunwaldLetnikov | FastFractional, samples: np.ndarray) -> np.ndarray:
    """Feed the rows of ``samples`` (steps, channels) one at a time; stack the outputs."""
    out = np.empty((samples.shape[0], op.channels))
    for n in range(samples.shape[0]):
        out[n] = op.step(samples[n])
    return out


def six_signals(steps: int, h: float, seed: int = 0) -> np.ndarray:
    """Three bounded and three growing signals, shape (steps, 6), in SIGNAL_NAMES order."""
    t = np.arange(steps) * h
    noise = np.random.default_rng(seed).uniform(-1.0, 1.0, steps)
    return np.stack(
        [
            np.sin(0.7 * t) + 0.3 * np.cos(3.1 * t),
            noise,
            np.full(steps, 1.7),
            t,
            t**2 / 100.0,
            np.sqrt(t),
        ],
        axis=1,
    )


def gl_by_convolution(x: np.ndarray, q: float, h: float, *, fft: bool) -> np.ndarray:
    """Exact GL of every column of ``x`` by convolution with the weights (direct or FFT)."""
    w = gl_weights(q, x.shape[0] - 1)
    conv = fftconvolve if fft else np.convolve
    cols = [conv(x[:, k], w)[: x.shape[0]] for k in range(x.shape[1])]
    return h**-q * np.stack(cols, axis=1)


def rel_err_per_channel(out: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.abs(out - ref).max(axis=0) / np.abs(ref).max(axis=0)


def gamma_ratio_expansion(a: float, b: float) -> tuple[float, float]:
    """C1, C2 of Gamma(n+a)/Gamma(n+b) = n^(a-b) (1 + C1/n + C2/n^2 + ...) (Tricomi-Erdelyi)."""
    r = a - b
    c1 = r * (a + b - 1.0) / 2.0
    c2 = r * (r - 1.0) / 2.0 * (a * a - (r + 1.0) * a + (r + 1.0) * (3.0 * r + 2.0) / 12.0)
    return c1, c2


# --------------------------------------------------------------------------------------------
# 1. GL weights
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("q", [0.5, -0.5, 0.9, -0.9, 0.3, -0.1])
def test_gl_weights_match_closed_form_for_small_j(q: float) -> None:
    j = np.arange(151)
    w = gl_weights(q, 150)
    assert w.shape == (151,)
    assert w[0] == 1.0
    assert w[1] == pytest.approx(-q, rel=2 * EPS)  # 1 - (q + 1) rounds once
    gamma_form = special.gamma(j - q) / (special.gamma(-q) * special.gamma(j + 1.0))
    binom_form = (-1.0) ** j * special.binom(q, j)
    # The recursion rounds twice per step (<= 2 * 150 * eps = 7e-14 relative); scipy's gamma and
    # binom are accurate to ~1e-14 here, so 1e-12 is a few hundred ulps of slack.
    np.testing.assert_allclose(w, gamma_form, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(w, binom_form, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize("q", [0.5, -0.5, 0.9, -0.9])
def test_gl_weights_stay_finite_and_accurate_up_to_a_million(q: float) -> None:
    n = 10**6
    w = gl_weights(q, n)
    assert np.all(np.isfinite(w))
    assert np.all(w[1:] != 0.0)
    # Sign: q > 0 gives w_j < 0 for all j >= 1, q < 0 gives w_j > 0.
    assert np.all(np.sign(w[1:]) == (-1.0 if q > 0 else 1.0))

    j = np.unique(np.geomspace(151, n, 60).astype(np.int64))
    jf = j.astype(np.float64)
    # Gamma(j-q)/Gamma(j+1) = 1 / poch(j-q, q+1): no overflow at any j.
    poch_form = 1.0 / (special.gamma(-q) * special.poch(jf - q, q + 1.0))
    np.testing.assert_allclose(w[j], poch_form, rtol=1e-10, atol=0.0)

    # The gammaln form loses |gammaln(j)| * eps to cancellation (~1e-9 relative at j = 1e6), so it
    # is compared with its own error bound added.
    big = special.gammaln(jf - q) - special.gammaln(jf + 1.0)
    gammaln_form = np.exp(big) / special.gamma(-q)
    own_err = 4.0 * EPS * (np.abs(special.gammaln(jf - q)) + np.abs(special.gammaln(jf + 1.0)))
    assert np.all(np.abs(w[j] / gammaln_form - 1.0) <= 1e-10 + own_err)

    # An independent, essentially exact reference: log|w_J| = sum_k log|1 - (q+1)/k|, summed
    # exactly by math.fsum.
    sign = -1.0 if q > 0 else 1.0
    for big_j in (1000, 10**5, 10**6):
        log_abs = math.fsum(math.log(abs(1.0 - (q + 1.0) / k)) for k in range(1, big_j + 1))
        assert w[big_j] == pytest.approx(sign * math.exp(log_abs), rel=1e-10, abs=0.0)


@pytest.mark.parametrize("q", [0.5, -0.5, 0.9, -0.9])
def test_gl_weight_partial_sums_are_the_weights_of_order_q_minus_one(q: float) -> None:
    n = 10**4
    w = gl_weights(q, n)
    partial = np.cumsum(w)
    identity = gl_weights(q - 1.0, n)
    # Worst-case rounding: the running sum (n eps sum|w|) plus the recursions (2 j eps each).
    k = np.arange(n + 1)
    bound = 3.0 * k * EPS * np.cumsum(np.abs(w)) + 2.0 * k * EPS * np.abs(identity) + EPS
    assert np.all(np.abs(partial - identity) <= bound)


@pytest.mark.parametrize(
    ("q", "a"),
    [(0.5, 0.5), (-0.5, 1.5)],  # sum_{j<=n} w_j(q) = Gamma(n+a) / (Gamma(a) Gamma(n+1)), a = 1-q
)
def test_gl_weight_partial_sums_asymptotics(q: float, a: float) -> None:
    # q = 0.5: partial sums fall to 0 like n^-0.5 / Gamma(0.5); q = -0.5: grow like
    # n^0.5 / Gamma(1.5). With the 1/n term included the remainder is C2/n^2 (+ O(n^-3)).
    c1, c2 = gamma_ratio_expansion(a, 1.0)
    sums = gl_weights(q - 1.0, 1000)  # exact partial sums (previous test), ~n eps accurate
    if q > 0:
        assert np.all(np.diff(sums) < 0.0) and np.all(sums > 0.0)
    else:
        assert np.all(np.diff(sums) > 0.0)
    for n in (100, 300, 1000):
        lead = n ** (a - 1.0) / special.gamma(a)
        remainder = sums[n] / (lead * (1.0 + c1 / n)) - 1.0
        assert abs(remainder) <= 1.5 * abs(c2) / n**2
        assert abs(sums[n] / lead - 1.0) <= 1.5 * abs(c1) / n


# --------------------------------------------------------------------------------------------
# 2. The streaming oracle is the GL convolution
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("q", ORDERS)
def test_streaming_oracle_equals_direct_convolution(q: float) -> None:
    h = 0.01
    x = np.random.default_rng(42).normal(size=(2000, 3)) + np.array([0.0, 5.0, -2.0])
    out = run(GrunwaldLetnikov(q, 3, h), x)
    ref = gl_by_convolution(x, q, h, fft=False)
    assert np.all(rel_err_per_channel(out, ref) <= 1e-12)


# --------------------------------------------------------------------------------------------
# 3. FastFractional against the exact GL sum
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("q", ORDERS)
def test_fftconvolve_is_a_legitimate_oracle(q: float) -> None:
    h = 0.01
    x = six_signals(5000, h, seed=1)
    streamed = run(GrunwaldLetnikov(q, 6, h), x)
    fft = gl_by_convolution(x, q, h, fft=True)
    assert np.all(rel_err_per_channel(fft, streamed) <= 1e-10)


def fast_vs_gl(q: float, steps: int) -> np.ndarray:
    """Per-signal max|fast - GL| / max|GL| over ``steps`` steps of the six signals at h = 0.01."""
    h = 0.01
    x = six_signals(steps, h)
    out = run(FastFractional(q, 6, h), x)
    ref = gl_by_convolution(x, q, h, fft=True)
    w = gl_weights(q, steps - 1)
    # Spot-check the FFT reference against the exact sum at a few late steps.
    for n in (steps // 3, steps - 2, steps - 1):
        exact = h**-q * (w[: n + 1] @ x[n::-1])
        np.testing.assert_allclose(ref[n], exact, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
    return rel_err_per_channel(out, ref)


@pytest.mark.parametrize("q", ORDERS)
def test_fast_matches_gl_over_100k_steps(q: float) -> None:
    errors = fast_vs_gl(q, 100_000)
    assert np.all(errors <= ACCEPTANCE), dict(zip(SIGNAL_NAMES, errors, strict=True))


@pytest.mark.slow
@pytest.mark.parametrize("q", ORDERS)
def test_fast_matches_gl_over_a_million_steps(q: float) -> None:
    errors = fast_vs_gl(q, 10**6)
    assert np.all(errors <= ACCEPTANCE), dict(zip(SIGNAL_NAMES, errors, strict=True))


@pytest.mark.parametrize("q", ORDERS)
def test_fast_impulse_response_is_the_gl_kernel(q: float) -> None:
    h = 0.01
    steps = 20_000
    op = FastFractional(q, 1, h)
    impulse = np.zeros((steps, 1))
    impulse[0, 0] = 1.0
    response = run(op, impulse)[:, 0]
    kernel = h**-q * gl_weights(q, steps - 1)
    n_exact = 16
    # The first n_exact + 1 taps are exact: h^-q * (w_j * 1 + 0 + ... + 0), bit for bit.
    np.testing.assert_array_equal(response[: n_exact + 1], kernel[: n_exact + 1])
    tail = np.abs(response[n_exact + 1 :] / kernel[n_exact + 1 :] - 1.0)
    assert tail.max() <= ACCEPTANCE


@pytest.mark.parametrize("q", [-0.95, -0.9, -0.8, 0.9])
def test_fast_meets_the_acceptance_bound_near_plus_minus_one(q: float) -> None:
    h = 0.01
    x = six_signals(5000, h)
    out = run(FastFractional(q, 6, h), x)
    ref = gl_by_convolution(x, q, h, fft=True)
    assert np.all(rel_err_per_channel(out, ref) <= ACCEPTANCE)


# --------------------------------------------------------------------------------------------
# 4. Closed forms and first-order convergence
# --------------------------------------------------------------------------------------------

# Channels: t, t^2, sqrt(t), 1 (powers b = 1, 2, 0.5, 0).
POWERS = (1.0, 2.0, 0.5, 0.0)


def power_signals(h: float, t_end: float) -> np.ndarray:
    t = np.arange(round(t_end / h) + 1) * h
    return np.stack([t, t**2, np.sqrt(t), np.ones_like(t)], axis=1)


def exact_power(q: float, b: float, t: float) -> float:
    return special.gamma(b + 1.0) / special.gamma(b + 1.0 - q) * t ** (b - q)


def error_model(q: float, b: float, t: float, h: float) -> tuple[float, float]:
    """(model error, sum of |terms|) of the two-term GL error expansion (module docstring)."""
    smooth = -(q * h / 2.0) * special.gamma(b + 1.0) * special.rgamma(b - q) * t ** (b - q - 1)
    z = 0.5 if b == 0.0 else float(special.zeta(-b))
    startup = z * h ** (b + 1.0) * t ** (-q - 1.0) / special.gamma(-q)
    return smooth + startup, abs(smooth) + abs(startup)


CLOSED_FORM_CASES = [
    # (q, power b, times)
    (0.5, 1.0, (1.0, 2.0)),
    (-0.5, 1.0, (1.0, 2.0)),
    (0.5, 2.0, (1.0, 2.0)),
    (-0.5, 2.0, (1.0, 2.0)),
    (0.5, 0.5, (1.0, 2.0)),  # D^0.5 sqrt(t) = sqrt(pi)/2
    (-0.5, 0.5, (1.0, 2.0)),
    (-0.5, 0.0, (1.0, 2.0)),  # D^-0.5 1 = t^0.5 / Gamma(1.5)
    (0.5, 0.0, (1.0, 2.0)),  # D^0.5 1 = t^-0.5 / Gamma(0.5)
]


@pytest.fixture(scope="module")
def power_outputs() -> dict[tuple[str, float, float], np.ndarray]:
    """Outputs of both operators for both orders and steps on the power signals up to t = 2."""
    outputs = {}
    for cls in OPERATORS:
        for q in ORDERS:
            for h in (0.01, 0.001):
                outputs[cls.__name__, q, h] = run(cls(q, 4, h), power_signals(h, 2.0))
    return outputs


def test_closed_form_exact_values() -> None:
    assert exact_power(0.5, 0.5, 1.0) == pytest.approx(math.sqrt(math.pi) / 2.0, rel=1e-15)
    assert exact_power(-0.5, 0.0, 2.0) == pytest.approx(2.0**0.5 / special.gamma(1.5), rel=1e-15)


@pytest.mark.parametrize("cls", OPERATORS)
@pytest.mark.parametrize(("q", "b", "times"), CLOSED_FORM_CASES)
def test_closed_forms_converge_at_the_gl_rate(
    power_outputs: dict[tuple[str, float, float], np.ndarray],
    cls: type,
    q: float,
    b: float,
    times: tuple[float, ...],
) -> None:
    channel = POWERS.index(b)
    for t in times:
        exact = exact_power(q, b, t)
        err = {}
        for h in (0.01, 0.001):
            value = power_outputs[cls.__name__, q, h][round(t / h), channel]
            err[h] = value - exact
            model, scale = error_model(q, b, t, h)
            # The neglected terms are smaller by a factor ~h/t; 5% covers h/t <= 0.01 with a
            # constant of 5.
            assert abs(err[h] - model) <= 0.05 * scale, (t, h, err[h], model)
            assert abs(err[h]) <= 1.05 * scale  # |error| <= C h (C h^1.5 for D^0.5 sqrt t)
        ratio = err[0.01] / err[0.001]
        if q == 0.5 and b == 0.5:
            # D^1.5 sqrt(t) = 0: no O(h) term, the error is the O(h^1.5) start-up term.
            assert 20.0 <= ratio <= 50.0, ratio
        else:
            assert 5.0 <= ratio <= 20.0, ratio  # first order
        assert abs(err[0.001]) < 1e-2 * abs(exact)


@pytest.mark.parametrize("cls", OPERATORS)
def test_order_minus_one_is_rejected(cls: type) -> None:
    with pytest.raises(ValueError):
        cls(-1.0, 1, 0.01)


# --------------------------------------------------------------------------------------------
# 5. Caputo
# --------------------------------------------------------------------------------------------

CONSTANTS = np.array([3.7, -1e3, 1e-5])


@pytest.mark.parametrize("cls", OPERATORS)
@pytest.mark.parametrize("q", ORDERS)
def test_caputo_derivative_of_a_constant_is_zero(cls: type, q: float) -> None:
    x = np.tile(CONSTANTS, (2000, 1))
    out = run(cls(q, 3, 0.01, caputo=True), x)
    assert np.all(np.abs(out) <= 1e-12 * np.abs(CONSTANTS))


@pytest.mark.parametrize("cls", OPERATORS)
@pytest.mark.parametrize("q", ORDERS)
def test_riemann_liouville_derivative_of_a_constant(cls: type, q: float) -> None:
    h = 0.01
    steps = 2001
    out = run(cls(q, 3, h), np.tile(CONSTANTS, (steps, 1)))
    # Exactly: h^-q c sum_{j<=n} w_j = h^-q c w_n(q-1), about c t^-q / Gamma(1-q) with relative
    # error C1/n + C2/n^2 from Gamma(n+1-q)/Gamma(n+1).
    identity = h**-q * np.outer(gl_weights(q - 1.0, steps - 1), CONSTANTS)
    # The oracle is the identity up to rounding; the fast operator up to its kernel error.
    rtol = 1e-12 if cls is GrunwaldLetnikov else ACCEPTANCE
    np.testing.assert_allclose(out, identity, rtol=rtol, atol=0.0)
    c1, c2 = gamma_ratio_expansion(1.0 - q, 1.0)
    for n in (100, 1000, 2000):
        closed = CONSTANTS * (n * h) ** -q / special.gamma(1.0 - q)
        assert np.all(np.abs(identity[n] / closed - 1.0 - c1 / n) <= 1.5 * abs(c2) / n**2)
        assert np.all(np.abs(out[n] / closed - 1.0) <= 1.5 * abs(c1) / n)


@pytest.mark.parametrize("cls", OPERATORS)
@pytest.mark.parametrize("q", ORDERS)
def test_caputo_of_shifted_ramp_is_riemann_liouville_of_ramp(cls: type, q: float) -> None:
    h = 0.01
    t = np.arange(2000) * h
    ramp = np.stack([t, t, t], axis=1)
    caputo = run(cls(q, 3, h, caputo=True), ramp + CONSTANTS)
    rl = run(cls(q, 3, h), ramp)
    # (c + t) - c differs from t by at most eps (|c| + |t|) per sample; the operator amplifies that
    # by at most h^-q sum|w_j| (< 2 h^-q for q = 0.5, < 2 sqrt(n) h^-q for q = -0.5).
    gain = h**-q * 2.0 * math.sqrt(t.size)
    bound = gain * EPS * (np.abs(CONSTANTS) + t[-1]) + 1e-12 * np.abs(rl).max()
    assert np.all(np.abs(caputo - rl) <= bound)


# --------------------------------------------------------------------------------------------
# 6. reset
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", OPERATORS)
@pytest.mark.parametrize("q", ORDERS)
@pytest.mark.parametrize("caputo", [False, True])
def test_reset_is_a_fresh_start(cls: type, q: float, caputo: bool) -> None:
    h = 0.01
    rng = np.random.default_rng(7)
    before = rng.normal(size=(500, 2)) + 3.0
    after = rng.normal(size=(300, 2)) - 1.0
    used = cls(q, 2, h, caputo=caputo)
    run(used, before)
    used.reset()
    np.testing.assert_array_equal(run(used, after), run(cls(q, 2, h, caputo=caputo), after))


# --------------------------------------------------------------------------------------------
# 7. Memory
# --------------------------------------------------------------------------------------------


def array_bytes(op: object) -> int:
    return sum(v.nbytes for v in vars(op).values() if isinstance(v, np.ndarray))


@pytest.mark.parametrize("q", ORDERS)
def test_fast_memory_is_bounded(q: float) -> None:
    op = FastFractional(q, 6, 0.01)
    x = six_signals(50_000, 0.01)
    run(op, x[:10])
    shapes = {k: v.shape for k, v in vars(op).items() if isinstance(v, np.ndarray)}
    after_10 = array_bytes(op)
    assert after_10 > 0
    run(op, x[10:])
    assert array_bytes(op) == after_10
    assert {k: v.shape for k, v in vars(op).items() if isinstance(v, np.ndarray)} == shapes
    assert not any(isinstance(v, list) for v in vars(op).values())


def test_oracle_memory_grows_with_the_step_count() -> None:
    op = GrunwaldLetnikov(0.5, 2, 0.01)
    x = np.ones((1500, 2))
    run(op, x[:10])
    assert len(op._history) == 10
    small = sum(a.nbytes for a in op._history)
    run(op, x[10:])
    assert len(op._history) == 1500
    assert sum(a.nbytes for a in op._history) == 150 * small
    assert len(op._weights) >= 1500


# --------------------------------------------------------------------------------------------
# 8. Linearity
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("q", ORDERS)
def test_fast_is_linear(q: float) -> None:
    h = 0.01
    steps = 20_000
    a, b = 2.5, -0.75
    x = six_signals(steps, h, seed=3)
    y = np.random.default_rng(4).normal(size=(steps, 6)) + np.linspace(0.0, 50.0, steps)[:, None]
    combined = run(FastFractional(q, 6, h), a * x + b * y)
    separate = a * run(FastFractional(q, 6, h), x) + b * run(FastFractional(q, 6, h), y)
    assert np.all(rel_err_per_channel(combined, separate) <= 1e-10)


# --------------------------------------------------------------------------------------------
# 9. Invalid arguments
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", OPERATORS)
@pytest.mark.parametrize(
    ("q", "channels", "h"),
    [
        (1.0, 1, 0.01),
        (-1.0, 1, 0.01),
        (1.5, 1, 0.01),
        (-2.0, 1, 0.01),
        (math.nan, 1, 0.01),
        (math.inf, 1, 0.01),
        (0.5, 0, 0.01),
        (0.5, -3, 0.01),
        (0.5, 1, 0.0),
        (0.5, 1, -0.01),
        (0.5, 1, math.nan),
        (0.5, 1, math.inf),
    ],
)
def test_invalid_arguments_raise(cls: type, q: float, channels: int, h: float) -> None:
    with pytest.raises(ValueError):
        cls(q, channels, h)


@pytest.mark.parametrize("q", [1.0, -1.0, 1.5, 0.0])
def test_soe_modes_rejects_invalid_orders(q: float) -> None:
    with pytest.raises(ValueError):
        soe_modes(q)


@pytest.mark.parametrize("cls", OPERATORS)
@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros(7), np.zeros(0), [1.0, 2.0]])
def test_sample_of_wrong_size_raises(cls: type, bad: object) -> None:
    op = cls(0.5, 6, 0.01)
    op.step(np.zeros(6))
    with pytest.raises(ValueError):
        op.step(bad)


@pytest.mark.parametrize("cls", OPERATORS)
def test_sample_of_wrong_shape_but_right_size_raises(cls: type) -> None:
    op = cls(0.5, 6, 0.01)
    with pytest.raises(ValueError):
        op.step(np.zeros((2, 3)))


# --------------------------------------------------------------------------------------------
# 10. q -> +-1
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("q", [0.999, -0.999])
def test_near_integer_order_approaches_derivative_and_integral(q: float) -> None:
    # Expansion in eps = 1 - |q| and h (sin(0) = 0, so RL = Caputo):
    #   D^(1-eps) sin(t) = cos(t) + eps (gamma cos t + ln t - int_0^t ln(u) sin(t-u) du)
    #   D^-(1-eps) sin(t) = 1 - cos(t) - eps (gamma (1 - cos t) + int_0^t ln(u) sin(t-u) du)
    # plus the GL term -(q h / 2) D^(q+1) sin(t), D^(q+1) sin -> -sin (q > 0) or sin (q < 0).
    # The remainder is O(eps^2 + eps h + h^2) ~ 1e-6.
    h, t_end = 0.001, 2.0
    eps = 1.0 - abs(q)
    t = np.arange(round(t_end / h) + 1) * h
    out = run(FastFractional(q, 1, h), np.sin(t)[:, None])[-1, 0]
    log_sin = quad(lambda u: math.log(u) * math.sin(t_end - u), 0.0, t_end, limit=200)[0]
    gamma_e = float(np.euler_gamma)
    if q > 0:
        target = math.cos(t_end)
        first = gamma_e * math.cos(t_end) + math.log(t_end) - log_sin
        gl_term = -(q * h / 2.0) * -math.sin(t_end)
    else:
        target = 1.0 - math.cos(t_end)
        first = -(gamma_e * (1.0 - math.cos(t_end)) + log_sin)
        gl_term = -(q * h / 2.0) * math.sin(t_end)
    assert abs(out - target) <= 1e-2
    assert abs(out - (target + eps * first + gl_term)) <= 1e-5


# --------------------------------------------------------------------------------------------
# The compiled kernel
# --------------------------------------------------------------------------------------------


def test_soe_step_is_the_kernel_of_fast_fractional() -> None:
    op = FastFractional(0.5, 2, 0.01)
    ref = FastFractional(0.5, 2, 0.01)
    x = np.random.default_rng(5).normal(size=(200, 2))
    expected = run(ref, x)
    for n in range(x.shape[0]):
        soe_step(
            x[n],
            op._ring,
            op._hist,
            op._meta,
            op._x0,
            op.caputo,
            op._w_exact,
            op._decay,
            op._entry,
            op._c,
            op._scale,
            op._out,
        )
        np.testing.assert_array_equal(op._out, expected[n])
    assert op._meta[1] == x.shape[0]
