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
from typing import Any

import numpy as np

from auv_core.kinematics import FloatArray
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
    out: dict[str, Any] = {
        "verdict": "too_short", "settled": False, "theta_amplitude_deg": None,
        "position_amplitude_m": None, "position_drift_m": None, "position_median_m": None,
        "period_s": None,
    }  # fmt: skip
    if len(tw) < 2:
        return out
    span = float(tw[-1] - tw[0])
    pos = np.linalg.norm(ew[:, 0:3], axis=1)
    theta_e = np.degrees(ew[:, 4])
    slope, pos_res = _line_residual(tw, pos)
    _, theta_res = _line_residual(tw, theta_e)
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


def run_metrics(rec: RunRecord, *, window_s: float = WINDOW_S) -> dict[str, Any]:
    """The JSON metrics of one run (SI units); the steady ones over ``t >= window_s`` (s).

    Every value is a float, a bool, None or a dict of those: never NaN, so the document passes
    ``json.dumps(..., allow_nan=False)`` (only "realtime_factor" of a run with no wall time is
    infinite).
    """
    err = rec.error
    sliding = {
        name: reaching_time(rec.t, rec.sliding[:, row], SLIDING_BAND)
        for name, row in SLIDING.items()
    }
    pos = np.linalg.norm(err[:, :3], axis=1)
    tv = np.sum(np.abs(np.diff(rec.actuators, axis=0)), axis=0)
    duration = float(rec.t[-1] + (rec.t[1] - rec.t[0]))
    verdict = settle_verdict(rec.t, err, window_s=window_s)
    steady = err[rec.t >= window_s]
    saturated = np.mean(np.abs(rec.command) >= 1.0 - SATURATION_TOL, axis=0)
    return {
        "mae": _per_dof(np.mean(np.abs(err), axis=0)),
        "mse": _per_dof(np.mean(err**2, axis=0)),
        "sliding_convergence_s": sliding,
        "input_total_variation": {n: float(v) for n, v in zip(INPUTS, tv, strict=True)},
        "final_position_error_m": float(pos[-1]),
        "settling_time_s": last_exceedance(rec.t, pos, SETTLING_BAND_M),
        "wall_s": rec.wall_s,
        "realtime_factor": duration / rec.wall_s if rec.wall_s > 0 else float("inf"),
        "window_s": float(window_s),
        "mae_steady": _per_dof_or_none(np.mean(np.abs(steady), axis=0) if len(steady) else None),
        "mse_steady": _per_dof_or_none(np.mean(steady**2, axis=0) if len(steady) else None),
        "saturation_fraction": {n: float(v) for n, v in zip(INPUTS, saturated, strict=True)},
        "verdict": verdict,
        "settled": bool(verdict["settled"]),
    }
