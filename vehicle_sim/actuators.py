"""Actuator commands: normalized inputs in, physical set-points out.

Commands arrive as four numbers in [-1, 1] (the MAVLink contract, DESIGN.md §4):
``[thrust, rudder, x_G, y_G]``, each scaled by its actuator's limit:

* thrust: +1 is full forward thrust, -1 full reverse (the two limits differ in general);
* rudder: +-1 is +-angle_max; positive rudder turns the vehicle to starboard (r > 0);
* x_G: +-1 moves the pitch shifter to +-stroke (CG forward: nose down);
* y_G: +-1 is +-y_G,max; the roll masses turn to the angle that gives that CG offset.

A finite value outside [-1, 1] is clipped to the limit and counted. A command with any NaN or
infinity is rejected whole and the previous accepted command is held, so no invalid number can
reach the plant state.

The plant applies these rules in its compiled step (``auv_core.kernels.plant_step``); the
functions here are the plain reference the tests hold it to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.vehicle import VehicleParams

N_COMMANDS = 4
THRUST, RUDDER, X_G, Y_G = range(N_COMMANDS)


@dataclass(frozen=True)
class CommandCheck:
    """Outcome of checking one normalized command."""

    command: FloatArray  # the command that will be applied, within [-1, 1], shape (4,)
    clipped: bool  # some channel was out of range and was clipped
    rejected: bool  # the command held NaN or inf and the previous one was kept


def check_command(command: object, previous: FloatArray) -> CommandCheck:
    """Clip or reject a normalized command (module docstring). Never raises on bad numbers."""
    try:
        raw = np.asarray(command, dtype=np.float64).reshape(N_COMMANDS)
    except (TypeError, ValueError):
        return CommandCheck(command=previous, clipped=False, rejected=True)
    if not np.all(np.isfinite(raw)):
        return CommandCheck(command=previous, clipped=False, rejected=True)
    clipped = np.clip(raw, -1.0, 1.0)
    out_of_range = bool(np.any(clipped != raw))
    clipped.setflags(write=False)
    return CommandCheck(command=clipped, clipped=out_of_range, rejected=False)


def targets_from_command(command: FloatArray, p: VehicleParams) -> FloatArray:
    """Physical set-points [thrust_N, rudder_rad, shifter_m, roll_mass_rad] for a command.

    ``command`` must already be within [-1, 1] (see :func:`check_command`). Shape (4,).
    """
    c = command
    prop = p.propeller
    thrust = c[THRUST] * (
        prop.thrust_forward_max_N if c[THRUST] >= 0 else prop.thrust_reverse_max_N
    )
    rudder = c[RUDDER] * p.rudder.angle_max_rad
    shifter = c[X_G] * p.pitch_shifter.stroke_m
    roll = math.asin(c[Y_G] * math.sin(p.roll_masses.angle_max_rad))
    return np.array([thrust, rudder, shifter, roll])
