"""Pure codecs between MAVLink messages and the project's dataclasses (DESIGN.md §4).

Vehicle state <-> ATTITUDE + LOCAL_POSITION_NED: attitude and body rates p, q, r travel in
ATTITUDE, NED position and NED velocity in LOCAL_POSITION_NED (the body velocity is rotated
into NED on the way out and back on the way in), both stamped ``time_boot_ms`` = simulation
time. Command <-> HIL_ACTUATOR_CONTROLS: ``controls[0..3]`` = thrust, rudder, x_G, y_G
normalized to [-1, 1], ``time_usec`` echoing the state's time, ``mode`` with SAFETY_ARMED when
armed, ``flags`` bit 0 in lockstep. Every float on the wire is float32; decoding returns the
float32-rounded values as float64. The vehicle link's nodes pack and read these messages with
the precompiled codec (auv_core/link/fastcodec.py): :func:`state_fields`,
:func:`state_of_fields`, :func:`command_fields` and :func:`command_of_fields` are the
conversions on plain fields, and the pymavlink forms call them.

Mission items (auv_core/mission/items.py) <-> MISSION_ITEM_INT, which holds x, y as the item
does (integers: degE7, or metres x 1e4 locally), and <-> the deprecated MISSION_ITEM, whose
float32 x, y are degrees or metres: the scales come from the mission package, the only place
they are written.

Ground telemetry: attitude goes to the ground wrapped into (-pi, pi] (ATTITUDE, and
ATTITUDE_QUATERNION), while the vehicle link keeps the plant's continuous yaw. The simulator's
instruments travel in SCALED_PRESSURE (:class:`PressureSample`) and BATTERY_STATUS
(:class:`BatterySample`), decoded once here; the controller relays them with its own ids.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink
from pymavlink.dialects.v20 import development

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.kinematics import FloatArray, quaternions, rotation_nb, ssa
from auv_core.link.param_protocol import CAPABILITY as PARAM_ENCODING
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


def state_fields(eta: FloatArray, nu: FloatArray) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """ATTITUDE's (roll, pitch, yaw, p, q, r) and LOCAL_POSITION_NED's (x, y, z, vx, vy, vz)
    of a state, as floats: the one home of the body-to-NED rotation on the way out.

    The rotation stays numpy's ``R @ v``: its rounding (BLAS, fused multiply-adds on this
    machine) is what today's logs hold, and plain float sums differ in the last bit."""
    e0, e1, e2, phi, theta, psi = eta.tolist()
    v_n = (rotation_nb(phi, theta, psi) @ nu[:3]).tolist()
    return (phi, theta, psi, *nu[3:].tolist()), (e0, e1, e2, *v_n)


def encode_state(s: StateSample) -> tuple[mavlink.MAVLink_message, mavlink.MAVLink_message]:
    """(ATTITUDE, LOCAL_POSITION_NED) for a state (pymavlink's; the simulator packs the same
    fields with fastcodec)."""
    att, pos = state_fields(s.eta, s.nu)
    return (mavlink.MAVLink_attitude_message(s.t_ms, *att),
            mavlink.MAVLink_local_position_ned_message(s.t_ms, *pos))  # fmt: skip


def state_of_fields(att: tuple[Any, ...], pos: tuple[Any, ...]) -> StateSample:
    """The state from ATTITUDE's and LOCAL_POSITION_NED's fields in declared order
    (``time_boot_ms`` first, as fastcodec's Frame holds them), of the same time_boot_ms."""
    if att[0] != pos[0]:
        raise ValueError(f"ATTITUDE at {att[0]} ms and LOCAL_POSITION_NED at {pos[0]} ms "
                         "are not the same state")  # fmt: skip
    _, roll, pitch, yaw, p, q, r = att
    _, x, y, z, vx, vy, vz = pos
    v_b = (rotation_nb(roll, pitch, yaw).T @ np.array((vx, vy, vz))).tolist()
    return StateSample(t_ms=int(att[0]), eta=np.array((x, y, z, roll, pitch, yaw)),
                       nu=np.array((*v_b, p, q, r)))  # fmt: skip


_ATTITUDE_FIELDS = mavlink.MAVLink_attitude_message.fieldnames
_POSITION_FIELDS = mavlink.MAVLink_local_position_ned_message.fieldnames


def decode_state(att: mavlink.MAVLink_message, pos: mavlink.MAVLink_message) -> StateSample:
    """The state from a matching ATTITUDE and LOCAL_POSITION_NED pair (same time_boot_ms)."""
    return state_of_fields(tuple(getattr(att, f) for f in _ATTITUDE_FIELDS),
                           tuple(getattr(pos, f) for f in _POSITION_FIELDS))  # fmt: skip


def command_fields(c: CommandSample) -> tuple[int, list[float], int, int]:
    """HIL_ACTUATOR_CONTROLS' (time_usec, controls, mode, flags) for a command: its four
    controls (the other twelve are zeros on the wire)."""
    mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if c.armed else 0
    return c.t_us, [float(v) for v in c.command], mode, LOCKSTEP_FLAG if c.lockstep else 0


def encode_command(c: CommandSample) -> mavlink.MAVLink_message:
    """HIL_ACTUATOR_CONTROLS for a command."""
    t_us, four, mode, flags = command_fields(c)
    return mavlink.MAVLink_hil_actuator_controls_message(t_us, four + [0.0] * 12, mode, flags)


def command_of_fields(t_us: int, controls: Any, mode: int, flags: int) -> CommandSample:
    """The command of HIL_ACTUATOR_CONTROLS' fields in declared order (values as sent,
    unchecked)."""
    return CommandSample(
        t_us=int(t_us),
        command=np.array(controls[:4], dtype=np.float64),
        armed=bool(mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
        lockstep=bool(flags & LOCKSTEP_FLAG),
    )


def decode_command(msg: mavlink.MAVLink_message) -> CommandSample:
    """The command carried by a HIL_ACTUATOR_CONTROLS message (values as sent, unchecked)."""
    return command_of_fields(msg.time_usec, msg.controls, msg.mode, msg.flags)


def heartbeat(
    *, armed: bool, state: int, custom_mode: int = 0, mode_flags: int = 0
) -> mavlink.MAVLink_message:
    """HEARTBEAT of this project's vehicle: SUBMARINE, GENERIC autopilot, MAV_STATE ``state``.

    ``base_mode``: MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, the mode's ``mode_flags``
    (controller_service/modes.py) and SAFETY_ARMED when armed.
    """
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mode_flags
    if armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, base, custom_mode, state, 3
    )


def current_mode(standard: int, custom_mode: int, intended: int) -> mavlink.MAVLink_message:
    """CURRENT_MODE (development dialect): the standard mode, the custom mode, and the custom
    mode last commanded (they differ when the vehicle left it by itself, e.g. a failsafe)."""
    return development.MAVLink_current_mode_message(standard, custom_mode, intended)


def available_modes(
    count: int, index: int, standard: int, custom_mode: int, name: str, properties: int = 0
) -> mavlink.MAVLink_message:
    """AVAILABLE_MODES (development dialect): mode ``index`` (from 1) of ``count``; ``name``
    is sent for a non-standard mode only, as the spec asks."""
    label = b"" if standard else name.encode("ascii")[:34]
    return development.MAVLink_available_modes_message(count, index, standard, custom_mode,
                                                       properties, label)  # fmt: skip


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


def wrap_pi(angle: float) -> float:
    """``angle`` (rad) wrapped into (-pi, pi], as the ground link shows attitude."""
    return -float(ssa(-angle))


def attitude(s: StateSample) -> mavlink.MAVLink_message:
    """ATTITUDE for the ground: roll, pitch, yaw wrapped into (-pi, pi], body rates p, q, r.

    (The vehicle link's ATTITUDE, :func:`encode_state`, keeps the continuous yaw.)
    """
    eta, nu = s.eta, s.nu
    return mavlink.MAVLink_attitude_message(
        s.t_ms, *(wrap_pi(float(a)) for a in eta[3:6]), float(nu[3]), float(nu[4]), float(nu[5])
    )


def attitude_quaternion(s: StateSample) -> mavlink.MAVLink_message:
    """ATTITUDE_QUATERNION: q = (w, x, y, z) of R_nb, body rates p, q, r; no repr_offset_q."""
    x, y, z, w = (float(v) for v in quaternions(s.eta[3:6])[0])
    nu = s.nu
    return mavlink.MAVLink_attitude_quaternion_message(
        s.t_ms, w, x, y, z, float(nu[3]), float(nu[4]), float(nu[5]), [0.0, 0.0, 0.0, 0.0]
    )


#: EXTENDED_SYS_STATE's landed state of a submarine (codec.landed_state).
ON_GROUND, IN_AIR = mavlink.MAV_LANDED_STATE_ON_GROUND, mavlink.MAV_LANDED_STATE_IN_AIR
#: Shallower than this the hull (0.25 m across) is at the surface.
SURFACE_DEPTH_M = 0.25


def landed_state(depth_m: float | None, *, armed: bool) -> int:
    """MAV_LANDED_STATE of a submarine: IN_AIR ("in its medium") while armed (underway) or
    submerged, ON_GROUND ("landed") disarmed at the surface, UNDEFINED before any state."""
    if depth_m is None:
        return int(mavlink.MAV_LANDED_STATE_UNDEFINED)
    return int(IN_AIR if armed or depth_m > SURFACE_DEPTH_M else ON_GROUND)


def extended_sys_state(landed: int) -> mavlink.MAVLink_message:
    """EXTENDED_SYS_STATE: no VTOL; the landed state of :func:`landed_state`."""
    return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED, landed)


def vfr_hud(s: StateSample, *, throttle: float, home_alt_m: float) -> mavlink.MAVLink_message:
    """VFR_HUD: speed (the body velocity's magnitude: the controller knows no current, so
    this is the speed over ground, not through the water), horizontal groundspeed, heading
    (deg 0..359), throttle (|thrust command| in %), altitude AMSL (home altitude - depth) and
    climb rate (m/s up)."""
    eta, nu = s.eta, s.nu
    v_n = rotation_nb(float(eta[3]), float(eta[4]), float(eta[5])) @ nu[:3]
    heading = round(math.degrees(float(eta[5]))) % 360
    pct = round(min(abs(throttle), 1.0) * 100.0)
    return mavlink.MAVLink_vfr_hud_message(
        float(np.linalg.norm(nu[:3])), float(np.hypot(v_n[0], v_n[1])), heading, pct,
        home_alt_m - float(eta[2]), -float(v_n[2]),
    )  # fmt: skip


def altitude(s: StateSample, *, home_alt_m: float) -> mavlink.MAVLink_message:
    """ALTITUDE: minus the depth in each of its references (up positive).

    monotonic and amsl: home altitude - depth (the local frame's origin is the home, so local
    and relative are -depth); terrain NaN and bottom_clearance -1 (the spec's "no
    measurement"): the vehicle has no altimeter.
    """
    up = -float(s.eta[2])
    return mavlink.MAVLink_altitude_message(
        s.t_ms * 1000, home_alt_m + up, home_alt_m + up, up, up, math.nan, -1.0
    )


@dataclass(frozen=True)
class PressureSample:
    """The depth sensor's reading at ``t_ms`` (simulation time): absolute and gauge
    (above the surface's) pressure (Pa), water temperature (deg C)."""

    t_ms: int
    press_abs_Pa: float
    press_gauge_Pa: float
    temperature_C: float


def encode_pressure(p: PressureSample) -> mavlink.MAVLink_message:
    """SCALED_PRESSURE: press_abs, press_diff = the gauge pressure (hPa), temperature (cdegC)."""
    return mavlink.MAVLink_scaled_pressure_message(
        p.t_ms, p.press_abs_Pa / 100.0, p.press_gauge_Pa / 100.0,
        _clip16(p.temperature_C * 100.0), 0,
    )  # fmt: skip


def decode_pressure(msg: mavlink.MAVLink_message) -> PressureSample:
    return PressureSample(
        t_ms=int(msg.time_boot_ms), press_abs_Pa=float(msg.press_abs) * 100.0,
        press_gauge_Pa=float(msg.press_diff) * 100.0, temperature_C=msg.temperature / 100.0,
    )  # fmt: skip


@dataclass(frozen=True)
class BatterySample:
    """The battery now: pack voltage (V), current drawn (A), charge and energy drawn so far
    (C, J), the remaining share of its energy (0..1), its cells and their chemistry
    (MAV_BATTERY_TYPE) and, when the controller has judged it, its MAV_BATTERY_CHARGE_STATE."""

    voltage_V: float
    current_A: float
    consumed_C: float
    consumed_J: float
    remaining: float
    cells: int
    chemistry: int = mavlink.MAV_BATTERY_TYPE_LION
    charge_state: int = mavlink.MAV_BATTERY_CHARGE_STATE_UNDEFINED


UINT16_MAX = 65535
#: MAV_BATTERY_CHARGE_STATE values the controller judges (controller_service/failsafe.py).
CHARGE_OK = mavlink.MAV_BATTERY_CHARGE_STATE_OK
CHARGE_LOW = mavlink.MAV_BATTERY_CHARGE_STATE_LOW
CHARGE_CRITICAL = mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL


def encode_battery(b: BatterySample) -> mavlink.MAVLink_message:
    """BATTERY_STATUS (id 0, the whole vehicle's battery): the cell voltages (the pack's
    shared equally, mV; the spec's UINT16_MAX beyond the cells), current (cA), charge (mAh)
    and energy (hJ) drawn, remaining energy (%); temperature unknown, no time estimate."""
    cell_mv = min(round(b.voltage_V / b.cells * 1e3), UINT16_MAX - 1)
    cells = [cell_mv] * min(b.cells, 10) + [UINT16_MAX] * max(10 - b.cells, 0)
    ext = [cell_mv] * min(max(b.cells - 10, 0), 4) + [0] * (4 - min(max(b.cells - 10, 0), 4))
    return mavlink.MAVLink_battery_status_message(
        0, mavlink.MAV_BATTERY_FUNCTION_ALL, b.chemistry, 32767, cells,
        _clip16(b.current_A * 100.0), round(b.consumed_C / 3.6), round(b.consumed_J / 100.0),
        max(0, min(100, round(b.remaining * 100.0))), 0, b.charge_state, ext, 0, 0,
    )  # fmt: skip


def decode_battery(msg: mavlink.MAVLink_message) -> BatterySample:
    """The battery a BATTERY_STATUS describes (its pack voltage: the sum of its cells)."""
    cells = [v for v in msg.voltages if v != UINT16_MAX]
    cells += [v for v in getattr(msg, "voltages_ext", []) if v != 0]
    return BatterySample(
        voltage_V=sum(cells) / 1e3, current_A=msg.current_battery / 100.0,
        consumed_C=msg.current_consumed * 3.6, consumed_J=msg.energy_consumed * 100.0,
        remaining=msg.battery_remaining / 100.0, cells=len(cells), chemistry=int(msg.type),
        charge_state=int(getattr(msg, "charge_state", 0)),
    )  # fmt: skip


def _clip16(v: float) -> int:
    """A value for an int16 field, rounded and held within its range."""
    return int(min(max(round(v), -32768), 32767))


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


#: SYS_STATUS sensor bits of what this vehicle has (codec.sys_status): the IMU (gyro, accel,
#: the heading sensor as the magnetometer), the depth sensor (absolute pressure), the
#: attitude and position estimate (AHRS), the control loops, the battery monitor, and the
#: global position (the GPS bit, see sys_status) and the pre-arm check.
SENSORS = {
    "gyro": mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO,
    "accel": mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    "heading": mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG,
    "depth": mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
    "estimate": mavlink.MAV_SYS_STATUS_AHRS,
    "control": mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL,
    "battery": mavlink.MAV_SYS_STATUS_SENSOR_BATTERY,
    "global_position": mavlink.MAV_SYS_STATUS_SENSOR_GPS,
    "prearm": mavlink.MAV_SYS_STATUS_PREARM_CHECK,
}


def sys_status(
    *, healthy: frozenset[str], present: frozenset[str], battery: BatterySample | None = None
) -> mavlink.MAVLink_message:
    """SYS_STATUS: the ``present`` parts of :data:`SENSORS` (present and enabled), of which
    the ``healthy`` ones are healthy; the battery's voltage (mV), current (cA) and remaining
    charge (%), or the spec's "unknown" without one.

    There is no GPS fix under water: the global position is the navigation's NED position
    around the home. MAVSDK 4.1 reads ``is_global_position_ok`` and ``is_local_position_ok``
    from the GPS bit alone (checked with the package), so that bit stands for "a global
    position is known": present once a home is set, healthy while the state flows.
    """

    def bits(names: frozenset[str]) -> int:
        return sum(SENSORS[n] for n in names)

    on = bits(present)
    volt, amps, pct = (65535, -1, -1) if battery is None else (
        min(round(battery.voltage_V * 1e3), 65534), _clip16(battery.current_A * 100.0),
        round(battery.remaining * 100.0),
    )  # fmt: skip
    return mavlink.MAVLink_sys_status_message(
        on, on, bits(healthy & present), 0, volt, amps, pct, 0, 0, 0, 0, 0, 0
    )


#: What AUTOPILOT_VERSION claims, and only what the vehicle does: missions as MISSION_ITEM_INT
#: (and the deprecated MISSION_ITEM), COMMAND_INT, MAVLink 2, PARAM_SET/PARAM_VALUE with INT32
#: values in param_protocol's encoding (bytewise: the int's four bytes in the float field).
#: Not claimed: fences and rally points, offboard setpoints (SET_ATTITUDE_TARGET,
#: SET_POSITION_TARGET_*), FTP, terrain, C-cast parameters.
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | PARAM_ENCODING  # the parameter encoding the vehicle uses (param_protocol.py)
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
_RELEASE = 255  # FIRMWARE_VERSION_TYPE_OFFICIAL: the low byte of flight_sw_version


def autopilot_version(version: tuple[int, int, int], uid: int) -> mavlink.MAVLink_message:
    """AUTOPILOT_VERSION: :data:`CAPABILITIES`, the software ``version`` (major, minor, patch)
    packed as PX4 and MAVSDK read it (one byte each, then the release type), and ``uid``."""
    major, minor, patch = (min(max(int(v), 0), 255) for v in version)
    sw = (major << 24) | (minor << 16) | (patch << 8) | _RELEASE
    return mavlink.MAVLink_autopilot_version_message(
        CAPABILITIES, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid
    )


def ms_of(t_s: float) -> int:
    """Simulation time (s) as the integer milliseconds of time_boot_ms."""
    return round(t_s * 1000.0)


def us_of_ms(t_ms: int) -> int:
    """time_usec that echoes a state stamped ``t_ms``."""
    return t_ms * 1000


def link_answer(msg: mavlink.MAVLink_message, now_ns: int) -> mavlink.MAVLink_message | None:
    """The answer to a link-basics request (PING, TIMESYNC), or None when ``msg`` is none.

    PING (https://mavlink.io/en/services/ping.html): a request has target system and component
    0; the answer echoes its ``time_usec`` and ``seq`` and is addressed to the requester. A PING
    with a target is an answer to someone's request: it is not answered (two vehicles would
    ping-pong for ever). TIMESYNC: a request has ``tc1`` = 0; the answer carries our clock in
    ``tc1`` (``now_ns``, monotonic nanoseconds) and the request's ``ts1``.
    """
    kind = msg.get_type()
    if kind == "PING" and int(msg.target_system) == 0 and int(msg.target_component) == 0:
        return mavlink.MAVLink_ping_message(
            int(msg.time_usec), int(msg.seq), msg.get_srcSystem(), msg.get_srcComponent()
        )
    if kind == "TIMESYNC" and int(msg.tc1) == 0:
        return mavlink.MAVLink_timesync_message(int(now_ns), int(msg.ts1))
    return None


def system_time(*, unix_us: int, boot_ms: int) -> mavlink.MAVLink_message:
    """SYSTEM_TIME: the wall clock (UNIX epoch, microseconds) and the time since boot (ms)."""
    return mavlink.MAVLink_system_time_message(unix_us, boot_ms % (1 << 32))
