"""Ocean disturbances: the paper's eq. 57 and 58 and a constant current, selectable by name.

tau_d enters the model as in the paper's eq. 19, on the left-hand side:
``M nu_dot + C nu + D nu + g + tau_d = tau``. Each DOF follows

    D_i(t) = gain (a_sin sin(w_sin t + ph_sin) + a_cos cos(w_cos t + ph_cos) + offset
                   + rand_amp U_i(k)),   k = floor(t / hold_s),

with U_i(k) uniform on [-1, 1) drawn from a counter-based generator keyed by (seed, k, i):
the same seed gives the same signal, at any time, in any order of evaluation. The paper's
"uniformly distributed random signals with an amplitude range of two" is read as U on [-1, 1];
how often Simulink redrew it is not stated, and ``hold_s`` (default 0.1 s) makes that choice
explicit. A constant current is a velocity in NED that the hydrodynamic terms see as relative
flow; it can be added to any named disturbance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from auv_core.kernels import D_RAND, N_DCOEF, disturbance_series
from auv_core.kinematics import FloatArray

DEFAULT_HOLD_S = 0.1

_MASK64 = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15


def _row(
    gain: float,
    a_sin: float = 0.0,
    w_sin: float = 0.0,
    a_cos: float = 0.0,
    w_cos: float = 0.0,
    ph_cos: float = 0.0,
    offset: float = 0.0,
    rand: float = 0.0,
) -> list[float]:
    return [gain, a_sin, w_sin, 0.0, a_cos, w_cos, ph_cos, offset, rand]


# Paper eq. 57 (Scenario 1): D = 2 (1.5 sin(w t) + 0.6) N for u, v, w (w = 0.3, 0.2, 0.1 rad/s)
# and 2 (1.2 sin(0.2 t) + 0.6) N m for p, q, r.
_EQ57 = [
    _row(2.0, a_sin=1.5, w_sin=0.3, offset=0.6),
    _row(2.0, a_sin=1.5, w_sin=0.2, offset=0.6),
    _row(2.0, a_sin=1.5, w_sin=0.1, offset=0.6),
    _row(2.0, a_sin=1.2, w_sin=0.2, offset=0.6),
    _row(2.0, a_sin=1.2, w_sin=0.2, offset=0.6),
    _row(2.0, a_sin=1.2, w_sin=0.2, offset=0.6),
]
# Paper eq. 58 (Scenario 2): 2.8 (0.3 sin(0.2 t) + 0.4 cos(0.2 t + 1) + rand) N for u, v, w
# and 2.8 (0.2 sin(0.1 t) + 0.2 cos(0.2 t + 1) + rand) N m for p, q, r.
_EQ58 = [_row(2.8, a_sin=0.3, w_sin=0.2, a_cos=0.4, w_cos=0.2, ph_cos=1.0, rand=1.0)] * 3 + [
    _row(2.8, a_sin=0.2, w_sin=0.1, a_cos=0.2, w_cos=0.2, ph_cos=1.0, rand=1.0)
] * 3

NAMES = {
    "none": None,
    "scenario1": _EQ57,
    "eq57": _EQ57,
    "scenario2": _EQ58,
    "eq58": _EQ58,
}


@dataclass(frozen=True)
class Disturbance:
    """A deterministic disturbance signal; build it with :func:`make_disturbance`."""

    name: str
    coef: FloatArray = field(repr=False)  # (6, N_DCOEF), columns as in auv_core.kernels
    seed: int = 0
    hold_s: float = DEFAULT_HOLD_S
    current_n: FloatArray = field(default_factory=lambda: np.zeros(3))  # (3,) m/s in NED

    def tau_d(self, t: float) -> FloatArray:
        """tau_d(t), the reference (pure numpy/Python) evaluation. Shape (6,)."""
        k = math.floor(t / self.hold_s + 1e-9) if self.hold_s > 0 else 0
        out = np.empty(6)
        for i, c in enumerate(self.coef):
            val = c[1] * math.sin(c[2] * t + c[3]) + c[4] * math.cos(c[5] * t + c[6]) + c[7]
            if c[D_RAND] != 0.0:
                val += c[D_RAND] * uniform(self.seed, k, i)
            out[i] = c[0] * val
        return out

    def tau_d_series(self, times: FloatArray) -> FloatArray:
        """tau_d at each time (n,), compiled; rows of an (n, 6) array."""
        t = np.ascontiguousarray(times, dtype=np.float64)
        out: FloatArray = disturbance_series(t, self.coef, self.hold_s, np.int64(self.seed))
        return out


def uniform(seed: int, k: int, channel: int) -> float:
    """The counter-based draw of kernels._uniform, in plain Python (the test oracle)."""
    z = (seed * _GOLDEN + k * 6 + channel) & _MASK64
    z = (z + _GOLDEN) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    z ^= z >> 31
    return (z >> 11) * (2.0 / 9007199254740992.0) - 1.0


def make_disturbance(
    name: str = "none",
    *,
    seed: int = 0,
    current_n: Sequence[float] = (0.0, 0.0, 0.0),
    hold_s: float = DEFAULT_HOLD_S,
) -> Disturbance:
    """Disturbance by name: ``none``, ``scenario1`` (= ``eq57``), ``scenario2`` (= ``eq58``).

    ``current_n`` adds a constant current (m/s, NED); ``seed`` keys the random term of eq. 58.
    """
    key = name.strip().lower()
    if key not in NAMES:
        raise ValueError(f"unknown disturbance {name!r}; choose one of {', '.join(NAMES)}")
    if not (isinstance(seed, int) and 0 <= seed < 2**63):
        raise ValueError(f"seed must be an integer in [0, 2^63), got {seed!r}")
    if not (math.isfinite(hold_s) and hold_s > 0.0):
        raise ValueError(f"hold_s must be a positive number of seconds, got {hold_s!r}")
    current = np.asarray(current_n, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(current)):
        raise ValueError(f"current must be three finite numbers (m/s, NED), got {current_n!r}")
    rows = NAMES[key]
    coef = np.zeros((6, N_DCOEF)) if rows is None else np.array(rows, dtype=np.float64)
    coef.setflags(write=False)
    current.setflags(write=False)
    return Disturbance(name=key, coef=coef, seed=seed, hold_s=hold_s, current_n=current)
