"""The compiled study loop: plant, reference, law and metrics many steps per call.

:func:`run_study_loop` is what ``reproduce``, ``sweep`` and ``tune`` run. It advances one
simulated second per compiled call (:func:`_advance`), calling the very kernels the
step-by-step loop (:func:`ground_tools.closed_loop.run_closed_loop`, the reference) calls
through its Python wrappers: the helix (``trajectories.helix_sample_into``), the controller
(``controller.controller_step``), the plant (``kernels.plant_step``) and the metrics' sums
(``metrics.accumulate``); so the two give the same numbers for the same inputs, bit for bit
(tests/test_study_loop.py). Between calls, Python reports progress, feeds the tap and checks.

What it keeps is bounded: the metrics' sums, the steady window's position and pitch errors
(what the settle verdict needs), and one row a simulated second (``StudyResult.record``,
decimated); every row only when asked (``record=True``: ``--out`` and a rerun recording).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from auv_core import kernels
from auv_core.kinematics import PITCH_SINGULARITY_MARGIN_RAD, FloatArray, check_pitch
from auv_core.trajectories import Helix, helix_sample_into
from auv_core.vehicle import VehicleParams
from controller_service.controller import N_OUT, OUTPUT, Controller, controller_step
from controller_service.telemetry import BlockClock, Tap
from ground_tools.closed_loop import RunRecord, _send
from ground_tools.metrics import MetricSums, accumulate
from vehicle_sim import plant
from vehicle_sim.disturbances import Disturbance

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

#: How a call of :func:`_advance` ended.
DONE, PITCH, NON_FINITE = 0, 1, 2
_PITCH_LIMIT = 0.5 * math.pi - PITCH_SINGULARITY_MARGIN_RAD
_O_COMMAND, _O_SLIDING, _O_ACTUATORS = OUTPUT["command"], OUTPUT["sliding"], OUTPUT["actuators"]


@dataclass(frozen=True)
class StudyResult:
    """One run of the study loop: the metrics' sums and the series kept.

    ``record`` holds every control period when the run was asked to record, else one row a
    simulated second (``full`` says which); ``wall_s`` is the loop's wall time.
    """

    sums: MetricSums
    record: RunRecord
    full: bool
    wall_s: float


@_jit
def wrap_angle(x: float) -> float:
    """:func:`auv_core.kinematics.ssa` compiled, bit for bit: np.mod's rounding, then -pi for
    what rounds up to pi (the test holds the two together)."""
    two_pi = 2.0 * math.pi
    m = np.fmod(x + math.pi, two_pi)
    if m != 0.0:
        if m < 0.0:
            m += two_pi
    else:
        m = 0.0
    y = m - math.pi
    return -math.pi if y >= math.pi else y


@_jit
def _advance(
    k0: int,
    k1: int,
    base: int,
    every: int,
    dt: float,
    helix: FloatArray,
    code: int,
    ctl: tuple[Any, ...],
    x: FloatArray,
    applied: FloatArray,
    n_sub: int,
    p: FloatArray,
    dcoef: FloatArray,
    dhold: float,
    dseed: np.int64,
    current_n: FloatArray,
    xs: FloatArray,
    rows: FloatArray,
    eta_d: FloatArray,
    acc: FloatArray,
    window_s: float,
    pos_w: FloatArray,
    theta_w: FloatArray,
) -> tuple[int, int]:
    """Steps k0 .. k1-1 (rows at k - base of ``xs``, ``rows``, ``eta_d``), as
    :func:`run_closed_loop` takes them: the reference at t = k dt, the law on the state, the
    plant from it; the state ``x`` (16,) and the last applied command (4,) in place.

    Returns (DONE, k1), or (PITCH, k) when the pitch nears +-90 deg after step k (the caller
    asks :func:`check_pitch`), or (NON_FINITE, k) when the state is not finite after a step k
    that is a multiple of ``every`` (where the reference loop looks).
    """
    eta_d_dot, p_ddot, err = np.empty(6), np.empty(3), np.empty(6)
    for k in range(k0, k1):
        j = k - base
        t = dt * float(k)
        xs[j] = x
        row = rows[j]
        helix_sample_into(helix, t, eta_d[j], eta_d_dot, p_ddot)
        # mypy's view of a numba Dispatcher counts no star-argument
        controller_step(code, x[0:6], x[6:12], eta_d[j], eta_d_dot, p_ddot, *ctl, row)  # type: ignore[call-arg]
        for i in range(6):
            err[i] = x[i] - eta_d[j, i]
        for i in range(3, 6):
            err[i] = wrap_angle(err[i])
        accumulate(acc, t, err, row[_O_SLIDING], row[_O_ACTUATORS], row[_O_COMMAND], window_s,
                   pos_w, theta_w)  # fmt: skip
        x_next, used, _ = kernels.plant_step(x, row[_O_COMMAND], applied, t, dt, n_sub, p, dcoef,
                                             dhold, dseed, current_n)  # fmt: skip
        x[:] = x_next
        applied[:] = used
        if abs(x[4]) > _PITCH_LIMIT:
            return PITCH, k
        if k % every == 0:
            for i in range(x.shape[0]):
                if not math.isfinite(x[i]):
                    return NON_FINITE, k
    return DONE, k1


def window_start(n: int, dt: float, window_s: float) -> int:
    """The first step k < n with k dt >= window_s (n when none): where the steady window opens."""
    k = min(n, max(0, math.ceil(window_s / dt) - 2))
    while k < n and dt * k < window_s:
        k += 1
    return k


def run_study_loop(
    *,
    plant_params: VehicleParams,
    controller: Controller,
    reference: Helix,
    duration: float,
    dt: float,
    initial_state: plant.PlantState,
    disturbance: Disturbance,
    window_s: float,
    record: bool = False,
    progress: Callable[[float], None] | None = None,
    tap: Tap | None = None,
    run: str = "",
) -> StudyResult:
    """:func:`run_closed_loop` compiled, with the metrics' sums kept as it goes.

    Same arguments, plus ``window_s`` (the steady window of the sums) and ``record`` (keep
    every row; a tap that records implies it). ``progress`` is called with the fraction done
    once per simulated second.
    """
    n = round(duration / dt)
    if n < 1:
        raise ValueError("duration must be at least one control period")
    if not math.isfinite(window_s):
        raise ValueError(f"window_s must be finite, got {window_s!r}")
    every = max(1, round(1.0 / dt))
    tapping = tap is not None and tap.enabled
    full = record or tapping
    k_w = window_start(n, dt, window_s)
    sums = MetricSums.empty(n - k_w, window_s, first=k_w, dt=dt)
    size = n if full else every
    xs, rows, eta_d = (
        np.empty((size, kernels.N_STATE)),
        np.empty((size, N_OUT)),
        np.empty((size, 6)),
    )
    x, applied = np.array(initial_state.x, dtype=np.float64), np.array(initial_state.command)
    helix, ctl = reference.params(), controller.kernel_state()
    p = kernels.pack_params(plant_params)
    n_sub = plant.substeps(dt, plant.DEFAULT_MAX_SUBSTEP_S)
    dseed = np.int64(disturbance.seed)
    t_all = dt * np.arange(n if full else 0, dtype=np.float64)  # every row's time, if kept
    tau_d = disturbance.tau_d_series(t_all) if tapping else None
    if tap is not None and tapping:
        tap.path(run, np.array([reference.sample(float(t)).eta_d[0:3] for t in t_all[::every]]))
    clock, sent = BlockClock(), 0
    kept: list[tuple[FloatArray, FloatArray, FloatArray]] = []
    wall0 = time.perf_counter()
    k = 0
    while k < n:
        if k % every == 0:
            if progress is not None:
                progress(k / n)
            if tap is not None and tapping and clock.due(dt * k):
                _send(tap, run, t_all, xs, eta_d, rows, tau_d, sent, k)
                sent = k
        k1 = min(n, (k // every + 1) * every)
        base = 0 if full else k1 - size
        status, at = _advance(
            k, k1, base, every, dt, helix, controller.code, ctl, x, applied, n_sub, p,
            disturbance.coef, disturbance.hold_s, dseed, disturbance.current_n, xs, rows, eta_d,
            sums.acc, float(window_s), sums.pos_w, sums.theta_w,
        )  # fmt: skip
        if status == NON_FINITE:
            raise FloatingPointError(f"the plant state became non-finite at t = {dt * at:.2f} s")
        if status == PITCH:  # as plant.step asks; the reference loop's check follows it
            check_pitch(float(x[4]))
            if at % every == 0 and not np.all(np.isfinite(x)):
                raise FloatingPointError(
                    f"the plant state became non-finite at t = {dt * at:.2f} s"
                )
        if not full and k % every == 0:
            j = k - base
            kept.append((xs[j].copy(), rows[j].copy(), eta_d[j].copy()))
        k = at + 1 if status == PITCH else k1
    if tap is not None and tapping:
        _send(tap, run, t_all, xs, eta_d, rows, tau_d, sent, n)
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(1.0)
    if full:
        t_rec = t_all
    else:
        xs = np.array([r[0] for r in kept])
        rows = np.array([r[1] for r in kept])
        eta_d = np.array([r[2] for r in kept])
        t_rec = dt * (every * np.arange(len(kept), dtype=np.float64))
    out = {name: rows[:, OUTPUT[name]] for name in ("nu_c", "tau", "command", "actuators",
                                                     "sliding", "lam")}  # fmt: skip
    rec = RunRecord(
        t=t_rec, eta=xs[:, kernels.ETA], nu=xs[:, kernels.NU], eta_d=eta_d,
        tau_d=tau_d if tau_d is not None else disturbance.tau_d_series(t_rec), wall_s=wall,
        **out,
    )  # fmt: skip
    return StudyResult(sums=sums, record=rec, full=full, wall_s=wall)
