"""Pure codecs between MAVLink messages and the project's dataclasses (DESIGN.md §4).

Vehicle state <-> ATTITUDE + LOCAL_POSITION_NED: attitude and body rates p, q, r travel in
ATTITUDE, NED position and NED velocity in LOCAL_POSITION_NED (the body velocity is rotated
into NED on the way out and back on the way in), both stamped ``time_boot_ms`` = simulation
time. Command <-> HIL_ACTUATOR_CONTROLS: ``controls[0..3]`` = thrust, rudder, x_G, y_G
normalized to [-1, 1], ``time_usec`` echoing the state's time, ``mode`` with SAFETY_ARMED when
armed, ``flags`` bit 0 in lockstep. Every float on the wire is float32; decoding returns the
float32-rounded values as float64.

Mission items (auv_core/mission/items.py) <-> MISSION_ITEM_INT, which holds x, y as the item
does (integers: degE7, or metres x 1e4 locally), and <-> the deprecated MISSION_ITEM, whose
float32 x, y are degrees or metres: the scales come from the mission package, the only place
they are written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.kinematics import FloatArray, rotation_nb
from auv_core.mission.items import DEG_E7, INT32_MAX, MissionItem, xy_scale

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


#: base_mode flags shown beside each custom mode (0 manual/stop, 1 hold, 2 mission).
MODE_FLAGS = {
    0: mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
    1: mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED,
    2: mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED,
}


def heartbeat(*, armed: bool, state: int, custom_mode: int = 0) -> mavlink.MAVLink_message:
    """HEARTBEAT of this project's vehicle: SUBMARINE, GENERIC autopilot, MAV_STATE ``state``."""
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MODE_FLAGS.get(custom_mode, 0)
    if armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, base, custom_mode, state, 3
    )


def statustext(text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> mavlink.MAVLink_message:
    """STATUSTEXT, cut to the 50 bytes the message holds."""
    return mavlink.MAVLink_statustext_message(severity, text.encode("utf-8")[:50], 0, 0)


def statustext_chunks(text: str, severity: int, text_id: int) -> list[mavlink.MAVLink_message]:
    """A text of any length as STATUSTEXT chunks of 50 bytes (MAVLink 2 ``id``/``chunk_seq``).

    A text that fits goes as one message with id 0. A longer one carries ``text_id`` (1-65535)
    in every chunk, and the last chunk is shorter than 50 bytes (an empty one follows a text of
    an exact multiple), so a receiver knows where it ends. The text goes as ASCII (others
    become '?'): a character cut by a chunk boundary would reach a receiver as garbage, and a
    middle chunk may not be shorter than 50 bytes.
    """
    raw = text.encode("ascii", "replace")
    if len(raw) <= 50:
        return [mavlink.MAVLink_statustext_message(severity, raw, 0, 0)]
    parts = [raw[i : i + 50] for i in range(0, len(raw), 50)]
    if len(parts[-1]) == 50:
        parts.append(b"")
    return [mavlink.MAVLink_statustext_message(severity, part, text_id, k)
            for k, part in enumerate(parts)]  # fmt: skip


class TextAssembler:
    """Joins chunked STATUSTEXT back into whole texts (see :func:`statustext_chunks`)."""

    def __init__(self) -> None:
        self._parts: dict[tuple[int, int], list[bytes]] = {}

    def add(self, msg: mavlink.MAVLink_message, source: int = 0) -> str | None:
        """The whole text once its last chunk has arrived, else None."""
        raw = msg.text if isinstance(msg.text, bytes) else str(msg.text).encode("utf-8")
        raw = raw.split(b"\0", 1)[0]
        text_id = int(getattr(msg, "id", 0))
        if text_id == 0:
            return raw.decode("utf-8", "replace")
        parts = self._parts.setdefault((source, text_id), [])
        if int(getattr(msg, "chunk_seq", 0)) != len(parts):
            del self._parts[(source, text_id)]  # a chunk was lost: drop the text, do not garble
            return None
        parts.append(raw)
        if len(raw) == 50:
            return None
        del self._parts[(source, text_id)]
        return b"".join(parts).decode("utf-8", "replace")


def mission_current(seq: int, total: int, state: int = 0) -> mavlink.MAVLink_message:
    """MISSION_CURRENT: the active item, the mission's length and its MISSION_STATE."""
    return mavlink.MAVLink_mission_current_message(seq, total, state)


def mission_item_reached(seq: int) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_mission_item_reached_message(seq)


def encode_mission_item(item: MissionItem, target: tuple[int, int]) -> mavlink.MAVLink_message:
    """MISSION_ITEM_INT of ``item`` for ``target`` (system, component)."""
    return mavlink.MAVLink_mission_item_int_message(
        target[0], target[1], item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x, item.y,
        item.z, mavlink.MAV_MISSION_TYPE_MISSION,
    )  # fmt: skip


def command_name(command: int) -> str | None:
    """MAVLink's name of a MAV_CMD number (common dialect), None if it has none."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return None if entry is None else str(entry.name)


def decode_mission_item(msg: mavlink.MAVLink_message) -> MissionItem:
    """The item a MISSION_ITEM_INT carries."""
    return MissionItem(
        seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
        current=int(msg.current), autocontinue=int(msg.autocontinue),
        param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
        param4=float(msg.param4), x=int(msg.x), y=int(msg.y), z=float(msg.z),
    )  # fmt: skip


def encode_mission_item_float(
    item: MissionItem, target: tuple[int, int]
) -> mavlink.MAVLink_message:
    """The deprecated MISSION_ITEM of ``item`` (float32 coordinates: about 1 m of latitude lost)."""
    scale = xy_scale(item.frame)
    return mavlink.MAVLink_mission_item_message(
        target[0], target[1], item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x / scale,
        item.y / scale, item.z, mavlink.MAV_MISSION_TYPE_MISSION,
    )  # fmt: skip


def decode_mission_item_float(msg: mavlink.MAVLink_message) -> MissionItem:
    """The item a deprecated MISSION_ITEM carries: x, y in degrees (global) or metres (local).

    A coordinate the int32 field cannot hold (out of range, infinite or NaN) becomes int32's
    edge, which validate() refuses.
    """
    scale = xy_scale(int(msg.frame))
    x, y = float(msg.x), float(msg.y)
    if not (math.isfinite(x) and math.isfinite(y)):
        x = y = math.inf
    return MissionItem(
        seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
        current=int(msg.current), autocontinue=int(msg.autocontinue),
        param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
        param4=float(msg.param4), x=_to_int32(x * scale), y=_to_int32(y * scale),
        z=float(msg.z),
    )  # fmt: skip


def _to_int32(v: float) -> int:
    """A coordinate for an int32 field; out of range (or infinite) becomes int32's edge."""
    if not math.isfinite(v) or abs(v) > INT32_MAX:
        return INT32_MAX if v > 0 or math.isnan(v) else -INT32_MAX
    return round(v)


def global_position_int(
    s: StateSample, lat_deg: float, lon_deg: float, home_alt_m: float
) -> mavlink.MAVLink_message:
    """GLOBAL_POSITION_INT of a state whose north, east are at ``lat_deg``, ``lon_deg``.

    Altitude is minus the depth: ``alt`` above mean sea level (home altitude - depth) and
    ``relative_alt`` above home, both in mm; NED velocity in cm/s; heading in cdeg [0, 36000).
    """
    eta, nu = s.eta, s.nu
    v_n = rotation_nb(float(eta[3]), float(eta[4]), float(eta[5])) @ nu[:3]
    depth = float(eta[2])
    hdg = round(float(np.degrees(eta[5])) * 100.0) % 36000
    return mavlink.MAVLink_global_position_int_message(
        s.t_ms, round(lat_deg * DEG_E7), round(lon_deg * DEG_E7), round((home_alt_m - depth) * 1e3),
        round(-depth * 1e3), *(int(np.clip(round(v * 100.0), -32768, 32767)) for v in v_n), hdg,
    )  # fmt: skip


def nav_controller_output(
    eta: FloatArray, eta_d: FloatArray, wp_dist_m: float, wp_bearing_rad: float
) -> mavlink.MAVLink_message:
    """NAV_CONTROLLER_OUTPUT: how far the vehicle is from its reference, as a GCS shows it.

    nav_pitch and nav_bearing are the reference pitch and heading (deg), target_bearing and
    wp_dist the bearing and distance to the next waypoint, alt_error the altitude error (m;
    desired minus actual altitude = depth minus desired depth) and xtrack_error the horizontal
    distance from the reference point (m).
    """
    return mavlink.MAVLink_nav_controller_output_message(
        float(np.degrees(eta_d[3])), float(np.degrees(eta_d[4])),
        round(float(np.degrees(eta_d[5]))), round(float(np.degrees(wp_bearing_rad))),
        int(min(max(round(wp_dist_m), 0), 65535)), float(eta[2] - eta_d[2]), 0.0,
        float(np.hypot(eta[0] - eta_d[0], eta[1] - eta_d[1])),
    )  # fmt: skip


def home_position(lat_deg: float, lon_deg: float, alt_m: float) -> mavlink.MAVLink_message:
    """HOME_POSITION: the origin of the local NED frame (x = y = z = 0 there)."""
    return mavlink.MAVLink_home_position_message(
        round(lat_deg * DEG_E7), round(lon_deg * DEG_E7), round(alt_m * 1e3), 0.0, 0.0, 0.0,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
    )  # fmt: skip


def sys_status(*, healthy: bool) -> mavlink.MAVLink_message:
    """SYS_STATUS: the attitude and position estimates are present (healthy when state flows)."""
    sensors = (
        mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
        | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    )
    return mavlink.MAVLink_sys_status_message(
        sensors, sensors, sensors if healthy else 0, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0
    )


def autopilot_version() -> mavlink.MAVLink_message:
    """AUTOPILOT_VERSION: what this vehicle's protocol can do (for MAVSDK and QGroundControl)."""
    caps = (
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    )
    return mavlink.MAVLink_autopilot_version_message(
        caps, 0x00010000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0
    )


def ms_of(t_s: float) -> int:
    """Simulation time (s) as the integer milliseconds of time_boot_ms."""
    return round(t_s * 1000.0)


def us_of_ms(t_ms: int) -> int:
    """time_usec that echoes a state stamped ``t_ms``."""
    return t_ms * 1000
