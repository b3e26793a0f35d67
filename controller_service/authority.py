"""What the actuators can deliver, from the controller's nominal vehicle model.

:func:`authority` turns the pitch shifter's and the rudder's limits and a share of each (the
guidance gains) into bounds on the outer loop's commands (docs/paper_notes.md, section 8):

* |theta_c| <= theta_max = asin(f_hold m_s g stroke / (W BG)): a pitch the shifter can hold
  against the restoring moment (a glide slope; the depth integral stops while it binds);
* theta_c is rate-limited, and q_c bounded, to q_max = f_rate m_s s_dot_max / (m BG): the
  pitch rate along which the shifter's speed keeps up with the restoring moment;
* the attitude rows of eq. 28 (theta and psi) are bounded by the rate from which the
  actuator's share of its moment stops the vehicle at the commanded attitude, the moment built
  up at the actuator's speed (:func:`controller_service.controller.rate_bound`), with
  alpha = f_acc m_s g stroke / M_qq and jerk m_s g s_dot_max / M_qq for pitch,
  alpha = f_acc l_r |Y_uud| delta_max u^2 / M_rr and jerk l_r |Y_uud| delta_dot_max u^2 / M_rr
  for yaw at the current speed (u >= the allocation's speed floor).

:func:`servo_constants` are the constants of the controller's model of its three servos, which
tells the anti-windup when a servo runs at its rate limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.vehicle import VehicleParams
from controller_service.gains import Guidance


@dataclass(frozen=True)
class Authority:
    """What the pitch shifter and the rudder can deliver, as limits on the outer loop's commands.

    Derived by :func:`authority` from the controller's vehicle model and the guidance's shares
    (docs/paper_notes.md, section 8). A zero turns the corresponding shaping off.
    """

    theta_max_rad: float  # bound on |theta_c|
    glide_slope: bool  # theta_max_rad comes from the shifter: the depth integral stops there
    pitch_rate_rad_s: float  # bound on |theta_c_dot| and |q_c| (0: only rate_max_rad_s)
    pitch_accel_rad_s2: float  # alpha_theta, the planned pitch deceleration (0: no bound)
    pitch_jerk_rad_s3: float  # how fast the shifter's speed can change the pitch acceleration
    yaw_accel_per_u2: float  # alpha_psi / u^2 (rad/s^2 per (m/s)^2; 0: no bound)
    yaw_jerk_per_u2: float  # the same for the rudder's rate limit, / u^2
    speed_floor_m_s: float  # u in alpha_psi is at least this (the allocation's floor)


def authority(model: VehicleParams, guid: Guidance, speed_floor_m_s: float) -> Authority:
    """The limits of :class:`Authority` for ``model`` (the controller's nominal vehicle).

    m_s g stroke is the shifter's largest pitch moment (W x_G,max), W BG the restoring moment
    per unit sin(theta) (z_G W - z_B B), m_s s_dot_max / m the fastest shift of the CG, M_qq
    and M_rr the pitch and yaw entries of M (rigid body plus added inertia), and the rudder's
    yaw moment is l_r |Y_uud| delta_max u^2 (docs/model.md).
    """
    rb, ps, rd = model.rigid_body, model.pitch_shifter, model.rudder
    moment = rb.weight_N * model.x_g_max_m
    bg_moment = abs(rb.r_g_m[2] * rb.weight_N - rb.r_b_m[2] * rb.buoyancy_N)
    theta_max = guid.theta_max_rad
    share = guid.pitch_hold_fraction * moment / bg_moment if bg_moment > 0.0 else math.inf
    if guid.pitch_hold_fraction > 0.0 and share < 1.0:
        theta_max = min(theta_max, math.asin(share))
    pitch_rate = 0.0
    if guid.pitch_rate_fraction > 0.0:
        cg_rate = ps.mass_kg * ps.rate_max_m_s / rb.mass_kg
        bg = bg_moment / rb.weight_N
        follow = guid.pitch_rate_fraction * cg_rate / bg if bg > 0.0 else math.inf
        pitch_rate = min(guid.rate_max_rad_s, follow)
    m_qq, m_rr = float(model.mass_matrix[4, 4]), float(model.mass_matrix[5, 5])
    yaw_per_u2 = rd.lever_m * abs(rd.Y_uudelta)  # rudder yaw moment per rad and (m/s)^2
    return Authority(
        theta_max_rad=theta_max,
        glide_slope=guid.pitch_hold_fraction > 0.0,
        pitch_rate_rad_s=pitch_rate,
        pitch_accel_rad_s2=guid.pitch_accel_fraction * moment / m_qq,
        pitch_jerk_rad_s3=ps.mass_kg * rb.gravity_m_s2 * ps.rate_max_m_s / m_qq,
        yaw_accel_per_u2=guid.yaw_accel_fraction * yaw_per_u2 * rd.angle_max_rad / m_rr,
        yaw_jerk_per_u2=yaw_per_u2 * rd.rate_max_rad_s / m_rr,
        speed_floor_m_s=speed_floor_m_s,
    )


def servo_constants(p: VehicleParams, dt: float) -> FloatArray:
    """Per servo channel (rudder, shifter, roll masses) the constants of the servo model.

    The controller follows each servo as the plant drives it, a first-order position loop
    whose speed is limited (docs/model.md): over one period, position += clip((set-point -
    position) (1 - exp(-bandwidth dt)), -rate_max dt, rate_max dt), and the servo counts as
    rate-limited in the period when the clip acts (:func:`controller_service.controller.
    controller_step`).

    Rows: the set-point per unit command (rad, m, and the sine of the roll masses' largest
    angle), the step gain 1 - exp(-bandwidth dt) of the position loop, the largest move in one
    period rate_max dt. Shape (3, 3).
    """
    rd, ps, rm = p.rudder, p.pitch_shifter, p.roll_masses
    return np.array(
        [
            [rd.angle_max_rad, ps.stroke_m, math.sin(rm.angle_max_rad)],
            [1.0 - math.exp(-b * dt) for b in (rd.bandwidth_rad_s, ps.bandwidth_rad_s,
                                                rm.bandwidth_rad_s)],
            [rd.rate_max_rad_s * dt, ps.rate_max_m_s * dt, rm.rate_max_rad_s * dt],
        ]
    )  # fmt: skip
