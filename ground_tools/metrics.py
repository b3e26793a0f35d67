"""Study metrics: Table 3 of the paper (MAE, MSE), convergence times, chattering, and whether
the run settled.

Definitions (docs/paper_notes.md, section 5):

* MAE_i = mean |e_i|, MSE_i = mean e_i^2 over every control period of the run, for the six
  errors e = eta - eta_d (angles wrapped); "total" is the mean of the six, as in the paper.
  "mae_steady" and "mse_steady" are the same over the steady window only, the samples with
  t >= window_s (100 s by default); with no sample there, every value is None.
* Sliding convergence time of S_u, S_p, S_q, S_r: the first time after its peak that |S_i|
  falls within 5% of that peak (the end of the reaching phase; the disturbance keeps S moving
  after that, so "stays within" would measure the noise, not the convergence). A relative band
  makes the laws comparable although their sliding variables differ in scale; a run that never
  gets there reports its duration.
* Settling time: the last time the position error exceeds 0.5 m.
* Chattering index: total variation sum |c_{k+1} - c_k| of each commanded actuator
  (T_prop in N, delta_R in rad, x_G and y_G in m).
* Saturation fraction: the fraction of control periods in which an actuator's normalized
  command (limits at -1 and 1) has |c| >= 1 - 1e-9.

Settled or not (:func:`settle_verdict`), judged on the steady window W (samples with
t >= window_s), with the position error pos = sqrt(e_x^2 + e_y^2 + e_z^2) (m), the pitch error
theta_e (deg) and span = last t - first t of W (s). The first rule that applies gives the verdict:

1. ``too_short``: W spans less than MIN_WINDOW_S = 40 s.
2. ``drift``: a least-squares line fitted to pos over W rises by more than DRIFT_M = 0.3 m
   across the window (slope * span > 0.3 m; a falling error is not drift).
3. ``limit_cycle``: with each signal's own least-squares line removed, the amplitude
   A = (p99 - p1) / 2 (1st and 99th percentiles over W) exceeds THETA_AMPLITUDE_DEG = 2 deg for
   theta_e or POSITION_AMPLITUDE_M = 0.3 m for pos. The period reported is that of the largest
   non-DC peak of the spectrum of detrended theta_e if its amplitude triggered, else of pos.
4. ``offset``: the median of pos over W exceeds OFFSET_M = 0.5 m (converged, to the wrong place).
5. ``settled`` otherwise; only this verdict counts as settled.

pos is a norm: an oscillation of one axis about zero error shows in it folded, at half the
amplitude and twice the frequency (0.6 m about zero reads as A of about 0.3 m: no limit cycle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.layout import Layout

if TYPE_CHECKING:
    from ground_tools.closed_loop import RunRecord

DOF = ("x", "y", "z", "phi", "theta", "psi")
SLIDING = {"u": 0, "p": 3, "q": 4, "r": 5}
INPUTS = ("T_prop", "delta_R", "x_G", "y_G")
SLIDING_BAND = 0.05
SETTLING_BAND_M = 0.5
#: |c| at or above 1 - SATURATION_TOL counts as saturated: the allocation clips to exactly 1,
#: and the tolerance only absorbs the rounding of the normalization.
SATURATION_TOL = 1e-9
#: Start of the steady window (s) unless the caller gives one.
WINDOW_S = 100.0
#: The thresholds of the settle verdict (module docstring).
THETA_AMPLITUDE_DEG = 2.0
POSITION_AMPLITUDE_M = 0.3
DRIFT_M = 0.3
OFFSET_M = 0.5
MIN_WINDOW_S = 40.0
#: Zero-padding factor of the spectrum the limit-cycle period is read from.
PERIOD_PADDING = 4
VERDICTS = ("too_short", "drift", "limit_cycle", "offset", "settled")


def _per_dof(values: FloatArray) -> dict[str, float]:
    out = {name: float(v) for name, v in zip(DOF, values, strict=True)}
    out["total"] = float(np.mean(values))
    return out


def last_exceedance(t: FloatArray, signal: FloatArray, band: float) -> float:
    """The last time ``|signal| > band`` (0.0 if never)."""
    above = np.flatnonzero(np.abs(signal) > band)
    if len(above) == 0:
        return 0.0
    k = int(above[-1])
    return float(t[min(k + 1, len(t) - 1)])


def reaching_time(t: FloatArray, signal: FloatArray, fraction: float) -> float:
    """First time after the peak of |signal| that it is within ``fraction`` of the peak."""
    mag = np.abs(signal)
    k_peak = int(np.argmax(mag))
    peak = float(mag[k_peak])
    if peak == 0.0:
        return 0.0
    inside = np.flatnonzero(mag[k_peak:] <= fraction * peak)
    if len(inside) == 0:
        return float(t[-1] + (t[1] - t[0]))
    return float(t[k_peak + int(inside[0])])


def _line_residual(t: FloatArray, y: FloatArray) -> tuple[float, FloatArray]:
    """Least-squares line through (t, y): its slope (units of y per s) and y minus the line."""
    tc = t - np.mean(t)
    yc = y - np.mean(y)
    denom = float(np.dot(tc, tc))
    slope = float(np.dot(tc, yc)) / denom if denom > 0.0 else 0.0
    return slope, yc - slope * tc


def _amplitude(y: FloatArray) -> float:
    """Half the 1st-to-99th percentile range: the amplitude of an oscillation, robust to spikes."""
    p1, p99 = np.percentile(y, [1.0, 99.0])
    return float(p99 - p1) / 2.0


def dominant_period(y: FloatArray, dt: float) -> float | None:
    """Period (s) of the largest non-DC peak of the spectrum of ``y`` (n,), sampled every ``dt`` s.

    The raw FFT bins are 1 / (n dt) apart, which over a 40 s window would put a 16 s period at
    13.7 s or 20.5 s; zero-padding to 4 n and a parabola through the peak and its neighbours
    bring the error on a sinusoid under 4% from two cycles in the window on, under 1% from five.
    None when ``y`` has no non-DC content.
    """
    n_fft = PERIOD_PADDING * len(y)
    mag = np.abs(np.fft.rfft(y, n_fft))
    if len(mag) < 2:
        return None
    k = 1 + int(np.argmax(mag[1:]))
    if mag[k] == 0.0:
        return None
    shift = 0.0
    if k + 1 < len(mag):
        a, b, c = float(mag[k - 1]), float(mag[k]), float(mag[k + 1])
        curv = a - 2.0 * b + c
        if curv < 0.0:
            shift = 0.5 * (a - c) / curv
    return float(n_fft * dt / (k + shift))


def settle_verdict(t: FloatArray, err: FloatArray, *, window_s: float = WINDOW_S) -> dict[str, Any]:
    """Whether a run settled, judged on the samples with ``t >= window_s`` (module docstring).

    ``t`` is (n,) in s, uniformly sampled; ``err`` is (n, 6), eta - eta_d in m and rad with the
    angles wrapped (:attr:`RunRecord.error`). Returns "verdict" (one of :data:`VERDICTS`),
    "settled" (bool), and as floats: "theta_amplitude_deg", "position_amplitude_m",
    "position_drift_m" (slope * span of the line fitted to the position error, m),
    "position_median_m" and "period_s" (s). They are None with fewer than two samples in the
    window, and "period_s" is None unless the verdict is "limit_cycle". Costs O(n log n): about
    30 ms for 100 000 samples.
    """
    t = np.asarray(t, dtype=np.float64)
    err = np.asarray(err, dtype=np.float64)
    if t.ndim != 1 or err.shape != (len(t), 6):
        raise ValueError(f"t must be (n,) and err (n, 6), got {t.shape} and {err.shape}")
    if not math.isfinite(window_s):
        raise ValueError(f"window_s must be finite, got {window_s!r}")
    inside = t >= window_s
    tw, ew = t[inside], err[inside]
    if not (np.all(np.isfinite(tw)) and np.all(np.isfinite(ew))):
        raise ValueError("t and err must be finite in the window")
    return window_verdict(tw, np.linalg.norm(ew[:, 0:3], axis=1), ew[:, 4])


def window_verdict(tw: FloatArray, pos: FloatArray, theta_e: FloatArray) -> dict[str, Any]:
    """:func:`settle_verdict` from the window's samples: times ``tw`` (s), the position error
    norm ``pos`` (m) and the pitch error ``theta_e`` (rad), each (n_w,) and finite."""
    out: dict[str, Any] = {
        "verdict": "too_short", "settled": False, "theta_amplitude_deg": None,
        "position_amplitude_m": None, "position_drift_m": None, "position_median_m": None,
        "period_s": None,
    }  # fmt: skip
    if len(tw) < 2:
        return out
    span = float(tw[-1] - tw[0])
    theta_deg = np.degrees(theta_e)
    slope, pos_res = _line_residual(tw, pos)
    _, theta_res = _line_residual(tw, theta_deg)
    a_theta, a_pos = _amplitude(theta_res), _amplitude(pos_res)
    drift, median = slope * span, float(np.median(pos))
    out.update(
        theta_amplitude_deg=a_theta, position_amplitude_m=a_pos, position_drift_m=drift,
        position_median_m=median,
    )  # fmt: skip
    if span < MIN_WINDOW_S:
        verdict = "too_short"
    elif drift > DRIFT_M:
        verdict = "drift"
    elif a_theta > THETA_AMPLITUDE_DEG or a_pos > POSITION_AMPLITUDE_M:
        verdict = "limit_cycle"
        signal = theta_res if a_theta > THETA_AMPLITUDE_DEG else pos_res
        out["period_s"] = dominant_period(signal, span / (len(tw) - 1))
    elif median > OFFSET_M:
        verdict = "offset"
    else:
        verdict = "settled"
    out["verdict"], out["settled"] = verdict, verdict == "settled"
    return out


def _per_dof_or_none(values: FloatArray | None) -> dict[str, float | None]:
    if values is None:
        return {name: None for name in (*DOF, "total")}
    return dict(_per_dof(values))


#: The running sums behind :func:`metrics_of`, one flat row (STYLE.md 12): counts, the sums of
#: |e| and e^2 (all and steady), the commands' total variation and saturated counts, each
#: sliding variable's peak and the first time after it within the band, the settling time.
SUMS = Layout(
    (("n", 1), ("abs", 6), ("sq", 6), ("steady_n", 1), ("steady_abs", 6), ("steady_sq", 6),
     ("tv", 4), ("prev_act", 4), ("saturated", 4), ("peak", 6), ("reach_t", 6),
     ("reached", 6), ("pos", 1), ("settle_t", 1), ("exceeded", 1), ("t0", 1), ("t1", 1),
     ("t_last", 1), ("window_n", 1), ("window_finite", 1))
)  # fmt: skip
A_N, A_ABS, A_SQ, A_SN, A_SABS, A_SSQ, A_TV, A_PREV, A_SAT = SUMS.starts(
    "n", "abs", "sq", "steady_n", "steady_abs", "steady_sq", "tv", "prev_act", "saturated"
)
A_PEAK, A_REACH_T, A_REACHED, A_POS, A_SETTLE, A_EXCEEDED = SUMS.starts(
    "peak", "reach_t", "reached", "pos", "settle_t", "exceeded"
)
A_T0, A_T1, A_TLAST, A_WN, A_WFINITE = SUMS.starts("t0", "t1", "t_last", "window_n",
                                                   "window_finite")  # fmt: skip


@numba.njit(cache=True, nogil=True, error_model="numpy")
def accumulate(
    acc: FloatArray,
    t: float,
    err: FloatArray,
    sliding: FloatArray,
    actuators: FloatArray,
    command: FloatArray,
    window_s: float,
    pos_w: FloatArray,
    theta_w: FloatArray,
) -> None:
    """Add one control period to the sums ``acc`` (:data:`SUMS`), and to the steady window's
    position and pitch errors ``pos_w``, ``theta_w`` when ``t >= window_s``.

    The streaming form of the module docstring's definitions, summed in the order numpy sums
    a whole record along its time axis, so :func:`metrics_of` gives the very numbers the
    array forms (:func:`reaching_time`, :func:`last_exceedance`, means) give, bit for bit.
    ``err`` (6,) is eta - eta_d with the angles wrapped; ``sliding`` (6,), ``actuators`` (4,)
    and ``command`` (4,) are the row's.
    """
    k = int(acc[A_N])
    if k == 0:
        acc[A_T0] = t
        acc[A_WFINITE] = 1.0
    elif k == 1:
        acc[A_T1] = t
    acc[A_TLAST] = t
    steady = t >= window_s
    for i in range(6):
        e = err[i]
        acc[A_ABS + i] += abs(e)
        acc[A_SQ + i] += e * e
        if steady:
            acc[A_SABS + i] += abs(e)
            acc[A_SSQ + i] += e * e
            if not math.isfinite(e):
                acc[A_WFINITE] = 0.0
        mag = abs(sliding[i])
        if k == 0 or mag > acc[A_PEAK + i]:  # the first maximum, as argmax takes it
            acc[A_PEAK + i] = mag
            acc[A_REACHED + i] = 1.0 if mag <= SLIDING_BAND * mag else 0.0
            acc[A_REACH_T + i] = t
        elif acc[A_REACHED + i] == 0.0 and mag <= SLIDING_BAND * acc[A_PEAK + i]:
            acc[A_REACHED + i] = 1.0
            acc[A_REACH_T + i] = t
    for i in range(4):
        if k > 0:
            acc[A_TV + i] += abs(actuators[i] - acc[A_PREV + i])
        acc[A_PREV + i] = actuators[i]
        if abs(command[i]) >= 1.0 - SATURATION_TOL:
            acc[A_SAT + i] += 1.0
    pos = math.sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2])
    acc[A_POS] = pos
    if acc[A_EXCEEDED] > 0.0:  # the sample after the last one above the band
        acc[A_SETTLE] = t
    acc[A_EXCEEDED] = 1.0 if abs(pos) > SETTLING_BAND_M else 0.0
    if acc[A_EXCEEDED] > 0.0:
        acc[A_SETTLE] = t  # unless another sample follows
    if steady:
        w = int(acc[A_WN])
        pos_w[w] = pos
        theta_w[w] = err[4]
        acc[A_WN] = w + 1
        acc[A_SN] += 1.0
    acc[A_N] = k + 1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _accumulate_rows(
    acc: FloatArray,
    t: FloatArray,
    err: FloatArray,
    sliding: FloatArray,
    actuators: FloatArray,
    command: FloatArray,
    window_s: float,
    pos_w: FloatArray,
    theta_w: FloatArray,
) -> None:
    for k in range(t.shape[0]):
        accumulate(acc, t[k], err[k], sliding[k], actuators[k], command[k], window_s, pos_w,
                   theta_w)  # fmt: skip


@dataclass(frozen=True)
class MetricSums:
    """What the metrics of one run need: the sums (:data:`SUMS`) and the steady window's
    position and pitch errors (n_w,). The window's times are ``times`` when given, else the
    grid k dt from k = ``first`` on (a study's, not kept: 4 MB over 5000 s)."""

    acc: FloatArray
    window_s: float
    pos_w: FloatArray  # (n_w,) m
    theta_w: FloatArray  # (n_w,) rad
    times: FloatArray | None = None  # (n_w,) s
    first: int = 0
    dt: float = 0.0

    @property
    def window_t(self) -> FloatArray:
        """The times of the window's samples (n_w,), s."""
        if self.times is not None:
            return self.times
        return self.dt * np.arange(self.first, self.first + len(self.pos_w), dtype=np.float64)

    @classmethod
    def empty(cls, n_w: int, window_s: float, **times: Any) -> MetricSums:
        """Sums at zero for a run with ``n_w`` samples in its steady window; ``times`` as the
        fields of that name (``times=``, or ``first=`` and ``dt=``)."""
        return cls(np.zeros(SUMS.size), float(window_s), np.empty(n_w), np.empty(n_w), **times)


def summarize(rec: RunRecord, *, window_s: float = WINDOW_S) -> MetricSums:
    """The sums of a whole record (what the compiled study loop keeps as it goes)."""
    if not math.isfinite(window_s):
        raise ValueError(f"window_s must be finite, got {window_s!r}")
    t = np.ascontiguousarray(rec.t, dtype=np.float64)
    window_t = t[t >= window_s]
    if not np.all(np.isfinite(window_t)):
        raise ValueError("t and err must be finite in the window")
    sums = MetricSums.empty(len(window_t), window_s, times=window_t)
    _accumulate_rows(sums.acc, t, np.ascontiguousarray(rec.error),
                     np.ascontiguousarray(rec.sliding), np.ascontiguousarray(rec.actuators),
                     np.ascontiguousarray(rec.command), float(window_s), sums.pos_w,
                     sums.theta_w)  # fmt: skip
    return sums


def run_metrics(rec: RunRecord, *, window_s: float = WINDOW_S) -> dict[str, Any]:
    """The JSON metrics of one run (SI units); the steady ones over ``t >= window_s`` (s)."""
    return metrics_of(summarize(rec, window_s=window_s), wall_s=rec.wall_s)


def metrics_of(sums: MetricSums, *, wall_s: float) -> dict[str, Any]:
    """The JSON metrics of one run from its sums (SI units).

    Every value is a float, a bool, None or a dict of those: never NaN, so the document passes
    ``json.dumps(..., allow_nan=False)`` (only "realtime_factor" of a run with no wall time is
    infinite).
    """
    acc = sums.acc
    n = int(acc[A_N])
    if n < 2:
        raise ValueError("the metrics need a run of at least two control periods")
    if int(acc[A_WN]) != len(sums.pos_w):
        raise ValueError("the steady window's samples do not match its times")
    if not acc[A_WFINITE] > 0.0:
        raise ValueError("t and err must be finite in the window")
    duration = float(acc[A_TLAST] + (acc[A_T1] - acc[A_T0]))
    sliding = {}
    for name, row in SLIDING.items():
        if acc[A_PEAK + row] == 0.0:
            sliding[name] = 0.0
        elif acc[A_REACHED + row] > 0.0:
            sliding[name] = float(acc[A_REACH_T + row])
        else:
            sliding[name] = duration
    n_steady = int(acc[A_SN])
    steady_abs = acc[SUMS["steady_abs"]] / n_steady if n_steady else None
    steady_sq = acc[SUMS["steady_sq"]] / n_steady if n_steady else None
    window_t = sums.window_t
    verdict = window_verdict(window_t, sums.pos_w, sums.theta_w)
    return {
        "mae": _per_dof(acc[SUMS["abs"]] / n),
        "mse": _per_dof(acc[SUMS["sq"]] / n),
        "sliding_convergence_s": sliding,
        "input_total_variation": {
            k: float(v) for k, v in zip(INPUTS, acc[SUMS["tv"]], strict=True)
        },
        "final_position_error_m": float(acc[A_POS]),
        "settling_time_s": float(acc[A_SETTLE]),
        "wall_s": wall_s,
        "realtime_factor": duration / wall_s if wall_s > 0 else float("inf"),
        "window_s": float(sums.window_s),
        "mae_steady": _per_dof_or_none(steady_abs),
        "mse_steady": _per_dof_or_none(steady_sq),
        "saturation_fraction": {
            k: float(v) / n for k, v in zip(INPUTS, acc[SUMS["saturated"]], strict=True)
        },
        "verdict": verdict,
        "settled": bool(verdict["settled"]),
    }
