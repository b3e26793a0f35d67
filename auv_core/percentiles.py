"""Percentiles of a stream of durations in constant memory, for runs of any length.

A simulator that kept every latency to take its percentiles at the end grew by a float per
cycle (3 kB per simulated second at 100 Hz). :class:`Percentiles` counts the values in
log-spaced bins instead: a fixed array, whatever the number of values.
"""

from __future__ import annotations

import math

import numpy as np

#: Bins from LO to HI seconds, each RATIO times the one before (0.1 % wide).
LO_S, HI_S, RATIO = 1e-7, 1e3, 1.001
_LOG_RATIO = math.log(RATIO)
_BINS = math.ceil(math.log(HI_S / LO_S) / _LOG_RATIO)


class Percentiles:
    """Durations (s, >= 0) appended one by one; percentiles as numpy's default ('linear')
    gives them, to within half a bin (0.05 %) between LO_S and HI_S.

    A value is counted in its bin and read back as the bin's geometric centre, clamped to the
    smallest and largest value seen (kept exactly); below LO_S it counts as LO_S, above HI_S as
    HI_S.
    """

    def __init__(self) -> None:
        self._counts = [0] * (_BINS + 1)
        self.n = 0
        self.min = math.inf
        self.max = -math.inf

    def append(self, value: float) -> None:
        if not math.isfinite(value) or value < 0.0:
            raise ValueError(f"a duration must be finite and >= 0 s, got {value!r}")
        i = 0 if value <= LO_S else min(_BINS, int(math.log(value / LO_S) / _LOG_RATIO) + 1)
        self._counts[i] += 1
        self.n += 1
        self.min = min(self.min, value)
        self.max = max(self.max, value)

    def _value(self, cum: np.ndarray, k: int) -> float:
        """The k-th smallest value (0-based), as its bin gives it."""
        i = int(np.searchsorted(cum, k, side="right"))
        centre = LO_S if i == 0 else LO_S * RATIO ** (i - 0.5)
        return min(self.max, max(self.min, centre))

    def percentile(self, q: float) -> float | None:
        """The ``q``-th percentile (0..100), s; None before any value."""
        if not 0.0 <= q <= 100.0:
            raise ValueError(f"a percentile is in [0, 100], got {q!r}")
        if self.n == 0:
            return None
        cum = np.cumsum(self._counts)
        rank = q / 100.0 * (self.n - 1)
        lo, hi = math.floor(rank), math.ceil(rank)
        a, b = self._value(cum, lo), self._value(cum, hi)
        return a + (b - a) * (rank - lo)

    def ms(self, q: float) -> float | None:
        """:meth:`percentile` in milliseconds (None before any value)."""
        p = self.percentile(q)
        return None if p is None else p * 1e3
