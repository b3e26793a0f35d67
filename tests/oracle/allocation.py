"""Allocation: generalized forces in surge, roll, pitch and yaw to the four actuators.

The AUV2000 has no actuator in sway or heave (paper Remark 2). The maps inverted here are the
plant's own (docs/model.md), with the controller's nominal parameters:

* surge   X = T + X_uudd u|u| delta^2                       -> propeller thrust T
* roll    K = W dy_G cos(theta) cos(phi) + K_T T            -> roll-mass CG offset dy_G
* pitch   M = -W dx_G cos(theta) cos(phi)                   -> pitch-shifter CG offset dx_G
* yaw     N = -l_r Y_uud u|u| delta + W (dx_G cos(theta) sin(phi) + dy_G sin(theta))
                                                            -> rudder angle delta

dx_G, dy_G are offsets from the CG with the actuators centred, which the nominal g(eta) already
contains. Order: pitch and roll first (they need no speed), then the rudder (its yaw moment net
of the moving masses' yaw coupling), then thrust (net of the rudder's drag). The rudder's
authority goes with u^2; it is computed with u >= speed_floor so that at rest the demand stays
finite and simply saturates. Every channel is clipped to its limit; ``saturated`` says which.

:class:`ServoModel` follows the three servos (rudder, pitch shifter, roll masses) as the plant
drives them, a first-order position loop whose speed is limited (docs/model.md), from the
commands alone: it tells the anti-windup when a servo runs at its rate limit, where the
commanded position has not been reached although the command did not clip.

The numpy oracle of :func:`controller_service.controller._allocate` and of the servo model in
:func:`controller_service.controller.controller_step`; :func:`forces_from_actuators` is the
forward map the tests check the inversion with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.vehicle import VehicleParams
from controller_service.authority import servo_constants

_SWEEPS = 20


@dataclass(frozen=True)
class Allocated:
    """Normalized command (4,) [thrust, rudder, x_G, y_G], the physical values, saturation."""

    command: FloatArray
    thrust_N: float
    rudder_rad: float
    dx_g_m: float
    dy_g_m: float
    saturated: tuple[bool, bool, bool, bool]  # per channel, in command order


def allocate(
    tau: FloatArray, eta: FloatArray, nu: FloatArray, p: VehicleParams, speed_floor_m_s: float
) -> Allocated:
    """Invert the actuator maps for tau = [X, ., ., K, M, N] (6,); rows 1, 2 are ignored."""
    w = p.rigid_body.weight_N
    phi, theta = float(eta[3]), float(eta[4])
    tilt = w * math.cos(theta) * math.cos(phi)
    dx_max, dy_max = p.x_g_max_m, p.y_g_max_m

    dx_raw = -float(tau[4]) / tilt
    dx = min(max(dx_raw, -dx_max), dx_max)

    u = float(nu[0])
    u_eff = max(u, speed_floor_m_s)
    rd = p.rudder
    n_per_rad = -rd.lever_m * rd.Y_uudelta * u_eff * u_eff
    # Roll needs the thrust (its reaction torque), thrust the rudder (its drag), the rudder the
    # roll masses (their yaw coupling): a fixed point whose couplings are small, so a few sweeps
    # converge to rounding (within 1e-12, or 20 sweeps).
    prop = p.propeller
    thrust = min(max(float(tau[0]), -prop.thrust_reverse_max_N), prop.thrust_forward_max_N)
    dy_raw = delta_raw = thrust_raw = 0.0
    dy = delta = 0.0
    yaw_dx, yaw_dy = w * math.cos(theta) * math.sin(phi), w * math.sin(theta)
    for _ in range(_SWEEPS):
        previous = thrust
        dy_raw = (float(tau[3]) - prop.roll_torque_per_thrust_m * thrust) / tilt
        dy = min(max(dy_raw, -dy_max), dy_max)
        n_masses = dx * yaw_dx + dy * yaw_dy
        delta_raw = (float(tau[5]) - n_masses) / n_per_rad
        delta = min(max(delta_raw, -rd.angle_max_rad), rd.angle_max_rad)
        thrust_raw = float(tau[0]) - rd.X_uudeltadelta * u * abs(u) * delta * delta
        thrust = min(max(thrust_raw, -prop.thrust_reverse_max_N), prop.thrust_forward_max_N)
        if abs(thrust - previous) <= 1e-12 * (1.0 + abs(thrust)):
            break

    t_limit = prop.thrust_forward_max_N if thrust >= 0 else prop.thrust_reverse_max_N
    command = np.array(
        [
            thrust / t_limit if t_limit > 0 else 0.0,
            delta / rd.angle_max_rad,
            dx / dx_max,
            dy / dy_max,
        ]
    )
    saturated = (thrust != thrust_raw, delta != delta_raw, dx != dx_raw, dy != dy_raw)
    return Allocated(command, thrust, delta, dx, dy, saturated)


def forces_from_actuators(
    thrust_N: float,
    rudder_rad: float,
    dx_g_m: float,
    dy_g_m: float,
    eta: FloatArray,
    nu: FloatArray,
    p: VehicleParams,
) -> FloatArray:
    """The forward maps: generalized force (6,) that the actuators produce (module docstring)."""
    w = p.rigid_body.weight_N
    phi, theta = float(eta[3]), float(eta[4])
    u = float(nu[0])
    rd = p.rudder
    y_rudder = rd.Y_uudelta * u * abs(u) * rudder_rad
    return np.array(
        [
            thrust_N + rd.X_uudeltadelta * u * abs(u) * rudder_rad**2,
            y_rudder,
            0.0,
            w * dy_g_m * math.cos(theta) * math.cos(phi)
            + p.propeller.roll_torque_per_thrust_m * thrust_N,
            -w * dx_g_m * math.cos(theta) * math.cos(phi),
            -rd.lever_m * y_rudder
            + w * (dx_g_m * math.cos(theta) * math.sin(phi) + dy_g_m * math.sin(theta)),
        ]
    )


#: The servo channels of :class:`ServoModel`, in order, by their index in the command (4,).
SERVO_CHANNELS = (1, 2, 3)


class ServoModel:
    """The controller's estimate of the servo positions, to tell when one is rate-limited.

    The plant moves each servo at bandwidth * (set-point - position), at most rate_max
    (docs/model.md); here, over one period, position += clip((set-point - position)
    (1 - exp(-bandwidth dt)), -rate_max dt, rate_max dt), and the servo counts as rate-limited
    in the period when the clip acts. Set-points from the normalized command as the plant maps
    them: rudder c delta_max, shifter c stroke, roll masses asin(c sin(angle_max)).
    """

    def __init__(self, p: VehicleParams, dt: float) -> None:
        self.constants = servo_constants(p, dt)
        self.reset()

    def reset(self) -> None:
        self.position = np.zeros(3)  # rudder rad, shifter m, roll masses rad: centred at rest

    def step(self, command: FloatArray) -> tuple[bool, bool, bool]:
        """Advance by one period under ``command`` (4,); which servos are rate-limited in it."""
        scale, gain, reach = self.constants
        limited = []
        for k, channel in enumerate(SERVO_CHANNELS):
            c = float(command[channel])
            target = math.asin(c * scale[k]) if k == 2 else c * scale[k]
            move = (target - self.position[k]) * gain[k]
            limited.append(abs(move) > reach[k])
            self.position[k] += min(max(move, -reach[k]), reach[k])
        return limited[0], limited[1], limited[2]
