"""The plant: a pure ``step(state, command, t, dt, params, disturbance)``.

The state is immutable; ``step`` returns a new one. Integration is classical fixed-step RK4
with ``ceil(dt / max_substep)`` sub-steps, compiled (auv_core.kernels); the actuators are part
of the integrated state, so a rudder that is still moving is integrated as accurately as the
hull. :mod:`vehicle_sim.matrix_plant` is the same plant in plain numpy, the tests' oracle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auv_core import kernels
from auv_core.kinematics import PITCH_SINGULARITY_MARGIN_RAD, FloatArray, check_pitch
from auv_core.vehicle import VehicleParams
from vehicle_sim.actuators import N_COMMANDS
from vehicle_sim.disturbances import Disturbance

DEFAULT_MAX_SUBSTEP_S = 0.01


def _frozen(a: Any, shape: tuple[int, ...]) -> FloatArray:
    out = np.array(a, dtype=np.float64).reshape(shape)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class PlantState:
    """Vehicle state: eta, nu, the actuator positions, and the command bookkeeping.

    ``x`` is the integrated vector (16,) of :mod:`auv_core.kernels`; ``command`` the last
    accepted normalized command (4,); the counters say how many commands were clipped or
    rejected so far.
    """

    x: FloatArray
    command: FloatArray = field(default_factory=lambda: _frozen(np.zeros(N_COMMANDS), (4,)))
    clipped_commands: int = 0
    rejected_commands: int = 0

    @property
    def eta(self) -> FloatArray:
        """[x, y, z, phi, theta, psi] (m, rad), NED. Read-only view, shape (6,)."""
        return self.x[kernels.ETA]

    @property
    def nu(self) -> FloatArray:
        """[u, v, w, p, q, r] (m/s, rad/s), body FRD. Read-only view, shape (6,)."""
        return self.x[kernels.NU]

    @property
    def actuators(self) -> FloatArray:
        """[thrust_N, rudder_rad, shifter_m, roll_mass_rad]: the actuator positions. View, (4,)."""
        return self.x[kernels.ACTUATORS]

    @property
    def thrust_N(self) -> float:
        return float(self.x[kernels.X_THRUST])

    @property
    def rudder_rad(self) -> float:
        return float(self.x[kernels.X_RUDDER])

    @property
    def shifter_m(self) -> float:
        return float(self.x[kernels.X_SHIFTER])

    @property
    def roll_mass_rad(self) -> float:
        return float(self.x[kernels.X_ROLLMASS])


def initial_state(
    eta: Any = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), nu: Any = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
) -> PlantState:
    """A state at ``eta``, ``nu`` with every actuator centred and no thrust."""
    eta_a = np.asarray(eta, dtype=np.float64).reshape(6)
    nu_a = np.asarray(nu, dtype=np.float64).reshape(6)
    if not (np.all(np.isfinite(eta_a)) and np.all(np.isfinite(nu_a))):
        raise ValueError("initial eta and nu must be finite")
    check_pitch(float(eta_a[4]))
    x = np.zeros(kernels.N_STATE)
    x[kernels.ETA], x[kernels.NU] = eta_a, nu_a
    return PlantState(x=_frozen(x, (kernels.N_STATE,)))


_PACKED: dict[int, tuple[VehicleParams, FloatArray]] = {}


def _packed(params: VehicleParams) -> FloatArray:
    # Keyed by identity: hashing the nested dataclass every step would cost more than the step.
    hit = _PACKED.get(id(params))
    if hit is None or hit[0] is not params:
        hit = (params, kernels.pack_params(params))
        _PACKED[id(params)] = hit
    return hit[1]


def substeps(dt: float, max_substep: float) -> int:
    """Number of RK4 sub-steps for one step of ``dt``."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    if not (math.isfinite(max_substep) and max_substep > 0.0):
        raise ValueError(f"max_substep must be positive, got {max_substep!r}")
    return max(1, math.ceil(dt / max_substep - 1e-9))


def step(
    state: PlantState,
    command: Any,
    t: float,
    dt: float,
    params: VehicleParams,
    disturbance: Disturbance,
    *,
    max_substep: float = DEFAULT_MAX_SUBSTEP_S,
) -> PlantState:
    """Advance ``state`` from ``t`` to ``t + dt`` under a normalized ``command`` (4,).

    Out-of-range commands are clipped, NaN/inf commands rejected (the previous one is held);
    both are counted in the returned state. Raises :class:`SingularAttitudeError` if the
    vehicle pitches to +-90 deg, where the Euler-angle state is undefined.
    """
    cmd = _as_command(command)
    x_next, applied, status = kernels.plant_step(
        state.x,
        cmd,
        state.command,
        float(t),
        float(dt),
        substeps(dt, max_substep),
        _packed(params),
        disturbance.coef,
        disturbance.hold_s,
        np.int64(disturbance.seed),
        disturbance.current_n,
    )
    if abs(x_next[4]) > _PITCH_LIMIT:
        check_pitch(float(x_next[4]))
    x_next.setflags(write=False)
    applied.setflags(write=False)
    return PlantState(
        x=x_next,
        command=applied,
        clipped_commands=state.clipped_commands + (status == kernels.CMD_CLIPPED),
        rejected_commands=state.rejected_commands + (status == kernels.CMD_REJECTED),
    )


_PITCH_LIMIT = 0.5 * math.pi - PITCH_SINGULARITY_MARGIN_RAD
_NAN_COMMAND = np.full(N_COMMANDS, np.nan)


def _as_command(command: Any) -> FloatArray:
    """The command as a float64 array of 4; anything malformed becomes NaNs (then rejected)."""
    if isinstance(command, np.ndarray) and command.dtype == np.float64 and command.shape == (4,):
        return command
    try:
        raw = np.asarray(command)
        if raw.dtype.kind not in "biuf":  # strings, objects: not a command
            return _NAN_COMMAND
        out = raw.astype(np.float64)
    except (TypeError, ValueError):
        return _NAN_COMMAND
    return out if out.shape == (N_COMMANDS,) else _NAN_COMMAND


def simulate(
    state: PlantState,
    command: Any,
    *,
    t0: float,
    duration: float,
    dt: float,
    params: VehicleParams,
    disturbance: Disturbance,
    max_substep: float = DEFAULT_MAX_SUBSTEP_S,
) -> tuple[FloatArray, FloatArray, PlantState]:
    """Open-loop run under a constant command. Returns (t (n+1,), x (n+1, 16), final state)."""
    n = round(duration / dt)
    if n < 1 or abs(n * dt - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"duration {duration} s must be a positive multiple of dt {dt} s")
    times = t0 + dt * np.arange(n + 1, dtype=np.float64)
    xs = np.empty((n + 1, kernels.N_STATE))
    xs[0] = state.x
    for k in range(n):
        state = step(state, command, times[k], dt, params, disturbance, max_substep=max_substep)
        xs[k + 1] = state.x
    return times, xs, state
