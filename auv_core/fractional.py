"""Streaming fractional-order operators D^q of vector signals, one sample at a time.

Grunwald-Letnikov (GL) definition on a uniform grid of step h (DESIGN.md §6):

    D^q x(t_n) ~= h^-q sum_{j=0}^{n} w_j x_{n-j},   w_0 = 1,  w_j = (1 - (q + 1) / j) w_{j-1}

q > 0 is a derivative, q < 0 an integral (q = alpha - 1 in the paper's manifold, eq. 31).
Samples before t = 0 are zero, so this is the Riemann-Liouville operator; for Caputo semantics
feed ``x - x(0)`` (see :class:`FractionalOperator`'s ``caputo`` flag).

Two implementations of one interface:

* :class:`GrunwaldLetnikov`, the full-memory sum: exact GL, O(n) per step and memory; the oracle.
* :class:`FastFractional`, the default: the last ``n_exact`` taps exactly, and the rest of the
  kernel as a sum of decaying exponentials, w_j ~= sum_m c_m exp(-s_m j) for j > n_exact, each
  mode's history updated recursively. O(1) cost and memory per step for runs of any length.

The exponential sum comes from the exact identity (Beta function, reflection formula)

    w_j = -(sin(pi q) / pi) Integral_0^inf exp(-s j) exp(s q) (1 - exp(-s))^q ds,   j > q, q > -1,

discretized by the trapezoid rule in ln s over [s_min, s_max]; the strip [0, s_min], where
exp(-s j) ~= 1 for every j << 1 / s_min, becomes one undecaying mode at s = 0. With the defaults
(16 exact taps, 60 modes) the output matches full-memory GL to about 1e-8 of the output's
scale over 10^5 steps for q = +-0.5 and -0.9, and within 1e-6 over 10^6 steps
(tests/test_fractional.py).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from auv_core.kinematics import FloatArray

DEFAULT_EXACT_TAPS = 16
DEFAULT_S_MIN = 1e-12
DEFAULT_S_MAX = 5.0
DEFAULT_DLN_S = 0.5

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


def gl_weights(q: float, n: int) -> FloatArray:
    """GL weights w_0..w_n by the recursion (never a Gamma ratio: it overflows past j = 171)."""
    w = np.empty(n + 1)
    w[0] = 1.0
    for j in range(1, n + 1):
        w[j] = w[j - 1] * (1.0 - (q + 1.0) / j)
    return w


def soe_modes(
    q: float,
    *,
    s_min: float = DEFAULT_S_MIN,
    s_max: float = DEFAULT_S_MAX,
    dln_s: float = DEFAULT_DLN_S,
) -> tuple[FloatArray, FloatArray]:
    """Nodes s_m and weights c_m with w_j ~= sum_m c_m exp(-s_m j) for large j. Shapes (M,)."""
    if not -1.0 < q < 1.0 or q == 0.0:
        raise ValueError(f"fractional order must be in (-1, 0) or (0, 1), got {q!r}")
    ln_s = np.arange(math.log(s_min), math.log(s_max) + 0.5 * dln_s, dln_s)
    s = np.exp(ln_s)
    scale = -math.sin(math.pi * q) / math.pi
    c = scale * dln_s * s * np.exp(s * q) * (-np.expm1(-s)) ** q
    c[0] *= 0.5
    c[-1] *= 0.5
    # The strip [0, s_min]: (1 - e^-s)^q ~= s^q there, integrated exactly, plus the
    # Euler-Maclaurin end correction of the trapezoid rule at ln s_min, where the integrand in
    # ln s still behaves like s^(1+q) (it matters for q near -1, where that decays slowly).
    tail = scale * s_min ** (1.0 + q)
    c0 = tail / (1.0 + q) + tail * (1.0 + q) * dln_s**2 / 12.0
    return np.concatenate([[0.0], s]), np.concatenate([[c0], c])


class GrunwaldLetnikov:
    """Full-memory GL operator of order ``q`` on ``channels`` signals with step ``h`` (oracle)."""

    def __init__(self, q: float, channels: int, h: float, *, caputo: bool = False) -> None:
        _check(q, channels, h)
        self.q, self.channels, self.h, self.caputo = q, channels, h, caputo
        self._scale = h**-q
        self.reset()

    def reset(self) -> None:
        """Forget the history: the next sample is t = 0."""
        self._history: list[FloatArray] = []
        self._weights = gl_weights(self.q, 1024)
        self._x0: FloatArray | None = None

    def step(self, x: FloatArray) -> FloatArray:
        """Push the sample at t_n and return D^q x(t_n). Shapes (channels,)."""
        xv = _sample(x, self.channels)
        if self.caputo:
            if self._x0 is None:
                self._x0 = xv.copy()
            xv = xv - self._x0
        self._history.append(xv)
        n = len(self._history)
        if n > len(self._weights):
            self._weights = gl_weights(self.q, 2 * n)
        hist = np.array(self._history[::-1])  # x_n, x_{n-1}, ..., x_0
        return np.asarray(self._scale * (self._weights[:n] @ hist), dtype=np.float64)


class FastFractional:
    """Bounded-memory GL operator (module docstring); same interface as GrunwaldLetnikov."""

    def __init__(
        self,
        q: float,
        channels: int,
        h: float,
        *,
        caputo: bool = False,
        n_exact: int = DEFAULT_EXACT_TAPS,
        s_min: float = DEFAULT_S_MIN,
        s_max: float = DEFAULT_S_MAX,
        dln_s: float = DEFAULT_DLN_S,
    ) -> None:
        _check(q, channels, h)
        if n_exact < 1:
            raise ValueError("n_exact must be at least 1")
        self.q, self.channels, self.h, self.caputo = q, channels, h, caputo
        s, c = soe_modes(q, s_min=s_min, s_max=s_max, dln_s=dln_s)
        self._w_exact = gl_weights(q, n_exact)
        self._decay = np.exp(-s)
        self._entry = np.exp(-s * (n_exact + 1))
        self._c = c
        self._scale = h**-q
        self._ring = np.zeros((channels, n_exact + 1))
        self._hist = np.zeros((channels, len(s)))
        self._x0 = np.zeros(channels)
        self._meta = np.zeros(2, dtype=np.int64)  # [ring position, samples seen]
        self._out = np.zeros(channels)

    @property
    def n_modes(self) -> int:
        return len(self._c)

    def reset(self) -> None:
        """Forget the history: the next sample is t = 0."""
        self._ring[:] = 0.0
        self._hist[:] = 0.0
        self._x0[:] = 0.0
        self._meta[:] = 0

    def step(self, x: FloatArray) -> FloatArray:
        """Push the sample at t_n and return D^q x(t_n) (a fresh array). Shapes (channels,)."""
        xv = _sample(x, self.channels)
        soe_step(
            xv,
            self._ring,
            self._hist,
            self._meta,
            self._x0,
            self.caputo,
            self._w_exact,
            self._decay,
            self._entry,
            self._c,
            self._scale,
            self._out,
        )
        return self._out.copy()


@_jit
def soe_step(
    x: FloatArray,
    ring: FloatArray,
    hist: FloatArray,
    meta: NDArray[np.int64],
    x0: FloatArray,
    caputo: bool,
    w_exact: FloatArray,
    decay: FloatArray,
    entry: FloatArray,
    c: FloatArray,
    scale: float,
    out: FloatArray,
) -> None:
    """One step of the bounded-memory operator, updating its buffers in place."""
    channels, ring_len = ring.shape
    n_modes = c.shape[0]
    pos = meta[0]
    if caputo and meta[1] == 0:
        for i in range(channels):
            x0[i] = x[i]
    for i in range(channels):
        xi = x[i] - x0[i] if caputo else x[i]
        leaving = ring[i, pos]  # x_{n - n_exact - 1}
        acc = 0.0
        for m in range(n_modes):
            hm = decay[m] * hist[i, m] + entry[m] * leaving
            hist[i, m] = hm
            acc += c[m] * hm
        ring[i, pos] = xi
        k = pos
        for j in range(ring_len):
            acc += w_exact[j] * ring[i, k]
            k = k - 1 if k > 0 else ring_len - 1
        out[i] = scale * acc
    meta[0] = pos + 1 if pos + 1 < ring_len else 0
    meta[1] += 1


def _sample(x: FloatArray, channels: int) -> FloatArray:
    xv = np.asarray(x, dtype=np.float64)
    if xv.shape != (channels,):
        raise ValueError(f"a sample must have shape ({channels},), got {xv.shape}")
    return xv


def _check(q: float, channels: int, h: float) -> None:
    if not (math.isfinite(q) and -1.0 < q < 1.0) or q == 0.0:
        raise ValueError(f"fractional order must be in (-1, 0) or (0, 1), got {q!r}")
    if channels < 1:
        raise ValueError(f"channels must be at least 1, got {channels!r}")
    if not (math.isfinite(h) and h > 0.0):
        raise ValueError(f"step h must be positive, got {h!r}")
