"""Pure codecs between MAVLink messages and the project's dataclasses (DESIGN.md §4).

Vehicle state <-> ATTITUDE + LOCAL_POSITION_NED: attitude and body rates p, q, r travel in
ATTITUDE, NED position and NED velocity in LOCAL_POSITION_NED (the body velocity is rotated
into NED on the way out and back on the way in), both stamped ``time_boot_ms`` = simulation
time. Command <-> HIL_ACTUATOR_CONTROLS: ``controls[0..3]`` = thrust, rudder, x_G, y_G
normalized to [-1, 1], ``time_usec`` echoing the state's time, ``mode`` with SAFETY_ARMED when
armed, ``flags`` bit 0 in lockstep. Every float on the wire is float32; decoding returns the
float32-rounded values as float64.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.kinematics import FloatArray, rotation_nb

LOCKSTEP_FLAG = 1


@dataclass(frozen=True)
class StateSample:
    """The vehicle state at ``t_ms`` (integer milliseconds of simulation time)."""

    t_ms: int
    eta: FloatArray  # (6,) NED position (m), roll, pitch, yaw (rad)
    nu: FloatArray  # (6,) body velocity (m/s), body rates (rad/s)


@dataclass(frozen=True)
class CommandSample:
    """A normalized actuator command for the state at ``t_us``."""

    t_us: int
    command: FloatArray  # (4,) thrust, rudder, x_G, y_G in [-1, 1]
    armed: bool
    lockstep: bool


def encode_state(s: StateSample) -> tuple[mavlink.MAVLink_message, mavlink.MAVLink_message]:
    """(ATTITUDE, LOCAL_POSITION_NED) for a state."""
    eta, nu = s.eta, s.nu
    v_n = rotation_nb(float(eta[3]), float(eta[4]), float(eta[5])) @ nu[:3]
    att = mavlink.MAVLink_attitude_message(
        s.t_ms, float(eta[3]), float(eta[4]), float(eta[5]), float(nu[3]), float(nu[4]),
        float(nu[5]),
    )  # fmt: skip
    pos = mavlink.MAVLink_local_position_ned_message(
        s.t_ms, float(eta[0]), float(eta[1]), float(eta[2]), float(v_n[0]), float(v_n[1]),
        float(v_n[2]),
    )  # fmt: skip
    return att, pos


def decode_state(att: mavlink.MAVLink_message, pos: mavlink.MAVLink_message) -> StateSample:
    """The state from a matching ATTITUDE and LOCAL_POSITION_NED pair (same time_boot_ms)."""
    if att.time_boot_ms != pos.time_boot_ms:
        raise ValueError(
            f"ATTITUDE at {att.time_boot_ms} ms and LOCAL_POSITION_NED at {pos.time_boot_ms} ms "
            "are not the same state"
        )
    eta = np.array([pos.x, pos.y, pos.z, att.roll, att.pitch, att.yaw], dtype=np.float64)
    v_n = np.array([pos.vx, pos.vy, pos.vz], dtype=np.float64)
    v_b = rotation_nb(float(eta[3]), float(eta[4]), float(eta[5])).T @ v_n
    nu = np.array(
        [v_b[0], v_b[1], v_b[2], att.rollspeed, att.pitchspeed, att.yawspeed], dtype=np.float64
    )
    return StateSample(t_ms=int(att.time_boot_ms), eta=eta, nu=nu)


def encode_command(c: CommandSample) -> mavlink.MAVLink_message:
    """HIL_ACTUATOR_CONTROLS for a command."""
    controls = [0.0] * 16
    controls[:4] = [float(v) for v in c.command]
    mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if c.armed else 0
    flags = LOCKSTEP_FLAG if c.lockstep else 0
    return mavlink.MAVLink_hil_actuator_controls_message(c.t_us, controls, mode, flags)


def decode_command(msg: mavlink.MAVLink_message) -> CommandSample:
    """The command carried by a HIL_ACTUATOR_CONTROLS message (values as sent, unchecked)."""
    return CommandSample(
        t_us=int(msg.time_usec),
        command=np.array(msg.controls[:4], dtype=np.float64),
        armed=bool(msg.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
        lockstep=bool(msg.flags & LOCKSTEP_FLAG),
    )


def heartbeat(*, armed: bool, state: int, custom_mode: int = 0) -> mavlink.MAVLink_message:
    """HEARTBEAT of this project's vehicle: SUBMARINE, GENERIC autopilot, MAV_STATE ``state``."""
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, base, custom_mode, state, 3
    )


def statustext(text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> mavlink.MAVLink_message:
    """STATUSTEXT, cut to the 50 bytes the message holds."""
    return mavlink.MAVLink_statustext_message(severity, text.encode("utf-8")[:50], 0, 0)


def mission_current(seq: int, total: int) -> mavlink.MAVLink_message:
    """MISSION_CURRENT: the active item and the mission's length."""
    return mavlink.MAVLink_mission_current_message(seq, total)


def ms_of(t_s: float) -> int:
    """Simulation time (s) as the integer milliseconds of time_boot_ms."""
    return round(t_s * 1000.0)


def us_of_ms(t_ms: int) -> int:
    """time_usec that echoes a state stamped ``t_ms``."""
    return t_ms * 1000
