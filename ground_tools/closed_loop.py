"""In-process closed loop: plant, controller and reference wired with no network.

``run_closed_loop`` is the one place where the simulator and the controller meet in a study
(STYLE.md item 1); the MAVLink processes wire the same two parts over UDP.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from auv_core.kernels import ETA, N_STATE, NU
from auv_core.kinematics import FloatArray, ssa
from auv_core.trajectories import Reference, ReferenceSample, sample_series
from auv_core.vehicle import VehicleParams
from controller_service.controller import N_OUT, OUTPUT
from controller_service.telemetry import BlockClock, Tap
from vehicle_sim import plant
from vehicle_sim.disturbances import Disturbance


class StepController(Protocol):
    """What the loop needs of a controller (the Controller, or a test's oracle of it)."""

    def step_into(
        self, ref: ReferenceSample, eta: FloatArray, nu: FloatArray, row: FloatArray
    ) -> None: ...


@dataclass(frozen=True)
class RunRecord:
    """Time series of one closed-loop run, sampled at every control period (n rows)."""

    t: FloatArray  # (n,)
    eta: FloatArray  # (n, 6)
    eta_d: FloatArray  # (n, 6) the reference
    nu: FloatArray  # (n, 6)
    nu_c: FloatArray  # (n, 6)
    tau: FloatArray  # (n, 6)
    command: FloatArray  # (n, 4) normalized
    actuators: FloatArray  # (n, 4) commanded thrust N, rudder rad, dx_G m, dy_G m
    sliding: FloatArray  # (n, 6)
    lam: FloatArray  # (n, 3)
    tau_d: FloatArray  # (n, 6) the disturbance the plant felt at t
    wall_s: float

    @property
    def error(self) -> FloatArray:
        """eta - eta_d with the angles wrapped, (n, 6): the errors of the paper's Table 3."""
        err = self.eta - self.eta_d
        err[:, 3:] = ssa(err[:, 3:])
        return err


def run_closed_loop(
    *,
    plant_params: VehicleParams,
    controller: StepController,
    reference: Reference,
    duration: float,
    dt: float,
    initial_state: plant.PlantState,
    disturbance: Disturbance,
    progress: Callable[[float], None] | None = None,
    tap: Tap | None = None,
    run: str = "",
) -> RunRecord:
    """Run plant and controller in lockstep at the control period ``dt`` for ``duration``.

    ``progress`` is called with the fraction done about once per simulated second. ``tap``
    (controller_service/telemetry.py) gets the run as subtree ``run`` in blocks as it goes.
    """
    n = round(duration / dt)
    if n < 1:
        raise ValueError("duration must be at least one control period")
    t = dt * np.arange(n, dtype=np.float64)
    eta_d, eta_d_dot, p_ddot = sample_series(reference, t)
    xs = np.empty((n, N_STATE))
    rows = np.empty((n, N_OUT))
    command = OUTPUT["command"]
    state = initial_state
    every = max(1, round(1.0 / dt))
    tapping = tap is not None and tap.enabled
    tau_d = disturbance.tau_d_series(t) if tapping else None
    clock, sent = BlockClock(), 0
    if tap is not None and tapping:
        tap.path(run, eta_d[::every, 0:3])
    wall0 = time.perf_counter()
    for k in range(n):
        tk = float(t[k])
        xs[k] = state.x
        row = rows[k]
        controller.step_into(ReferenceSample(eta_d[k], eta_d_dot[k], p_ddot[k]), state.eta,
                             state.nu, row)  # fmt: skip
        state = plant.step(state, row[command], tk, dt, plant_params, disturbance)
        if k % every == 0:
            if progress is not None:
                progress(k / n)
            if tap is not None and tapping and clock.due(tk):
                _send(tap, run, t, xs, eta_d, rows, tau_d, sent, k)
                sent = k
            if not np.all(np.isfinite(state.x)):
                raise FloatingPointError(f"the plant state became non-finite at t = {tk:.2f} s")
    if tap is not None and tapping:
        _send(tap, run, t, xs, eta_d, rows, tau_d, sent, n)
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(1.0)
    out = {name: rows[:, OUTPUT[name]] for name in _RECORDED}
    return RunRecord(
        t=t, eta=xs[:, ETA], nu=xs[:, NU], eta_d=eta_d,
        tau_d=tau_d if tau_d is not None else disturbance.tau_d_series(t),
        wall_s=wall, **out,
    )  # fmt: skip


def _send(
    tap: Tap,
    run: str,
    t: FloatArray,
    xs: FloatArray,
    eta_d: FloatArray,
    rows: FloatArray,
    tau_d: FloatArray | None,
    a: int,
    b: int,
) -> None:
    """Rows [a, b) to the tap as one block."""
    tap.rows(run, t[a:b], xs[a:b, ETA], eta_d[a:b], xs[a:b, NU], rows[a:b],
             None if tau_d is None else tau_d[a:b])  # fmt: skip


_RECORDED = ("nu_c", "tau", "command", "actuators", "sliding", "lam")
