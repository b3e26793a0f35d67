"""Study metrics: Table 3 of the paper (MAE, MSE), convergence times, chattering.

Definitions (docs/paper_notes.md, section 5):

* MAE_i = mean |e_i|, MSE_i = mean e_i^2 over every control period of the run, for the six
  errors e = eta - eta_d (angles wrapped); "total" is the mean of the six, as in the paper.
* Sliding convergence time of S_u, S_p, S_q, S_r: the first time after its peak that |S_i|
  falls within 5% of that peak (the end of the reaching phase; the disturbance keeps S moving
  after that, so "stays within" would measure the noise, not the convergence). A relative band
  makes the laws comparable although their sliding variables differ in scale; a run that never
  gets there reports its duration.
* Settling time: the last time the position error exceeds 0.5 m.
* Chattering index: total variation sum |c_{k+1} - c_k| of each commanded actuator
  (T_prop in N, delta_R in rad, x_G and y_G in m).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from auv_core.kinematics import FloatArray
from ground_tools.closed_loop import RunRecord

DOF = ("x", "y", "z", "phi", "theta", "psi")
SLIDING = {"u": 0, "p": 3, "q": 4, "r": 5}
INPUTS = ("T_prop", "delta_R", "x_G", "y_G")
SLIDING_BAND = 0.05
SETTLING_BAND_M = 0.5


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


def run_metrics(rec: RunRecord) -> dict[str, Any]:
    """The JSON metrics of one run (SI units)."""
    err = rec.error
    sliding = {
        name: reaching_time(rec.t, rec.sliding[:, row], SLIDING_BAND)
        for name, row in SLIDING.items()
    }
    pos = np.linalg.norm(err[:, :3], axis=1)
    tv = np.sum(np.abs(np.diff(rec.actuators, axis=0)), axis=0)
    duration = float(rec.t[-1] + (rec.t[1] - rec.t[0]))
    return {
        "mae": _per_dof(np.mean(np.abs(err), axis=0)),
        "mse": _per_dof(np.mean(err**2, axis=0)),
        "sliding_convergence_s": sliding,
        "input_total_variation": {n: float(v) for n, v in zip(INPUTS, tv, strict=True)},
        "final_position_error_m": float(pos[-1]),
        "settling_time_s": last_exceedance(rec.t, pos, SETTLING_BAND_M),
        "wall_s": rec.wall_s,
        "realtime_factor": duration / rec.wall_s if rec.wall_s > 0 else float("inf"),
    }
