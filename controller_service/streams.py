"""Telemetry to the ground: the messages the controller builds, and its streams at their rates.

Every message is built when it is sent, from the autopilot (mode, mission), the home, the
vehicle link's watchdog and the latest state with its reference; one that needs a state not yet
received is not built (None). The streams run on wall-clock rates (DEFAULT_RATES), each settable
with SET_MESSAGE_INTERVAL; REQUEST_MESSAGE sends any of ONE_SHOT once
(controller_service/commands.py). The mode (controller_service/modes.py) goes in HEARTBEAT
(PX4's custom_mode layout) and in CURRENT_MODE, streamed and sent at once when it changes;
AVAILABLE_MODES lists the modes an operator may select, on request.

What a submarine's ground station shows: attitude wrapped into (-pi, pi] (ATTITUDE,
ATTITUDE_QUATERNION), EXTENDED_SYS_STATE (codec.landed_state), VFR_HUD, ALTITUDE, and the
simulator's depth sensor and battery (SCALED_PRESSURE, BATTERY_STATUS: relayed from the vehicle
link, the latest reading rebuilt with the controller's ids at the ground's rate). SYS_STATUS
tells the truth (:func:`health`): what the vehicle has is present; the estimates are healthy
while states flow, the depth sensor and the battery while they report, and the pre-arm check
exactly when arming would be accepted.
"""

from __future__ import annotations

import importlib.metadata
import math
import socket
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.link.codec import (
    CHARGE_CRITICAL,
    BatterySample,
    PressureSample,
    StateSample,
    altitude,
    attitude,
    attitude_quaternion,
    autopilot_version,
    available_modes,
    current_mode,
    encode_battery,
    encode_pressure,
    encode_state,
    extended_sys_state,
    global_position_int,
    heartbeat,
    home_position,
    landed_state,
    mission_current,
    nav_controller_output,
    sys_status,
    system_time,
    vfr_hud,
)
from auv_core.link.endpoint import Watchdog
from auv_core.mission.planner import Home
from controller_service import modes
from controller_service.autopilot import Autopilot

MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
HEARTBEAT_ID, SYS_STATUS_ID, ATTITUDE_ID, LOCAL_POSITION_NED_ID = 0, 1, 30, 32
GLOBAL_POSITION_INT_ID, MISSION_CURRENT_ID, NAV_CONTROLLER_OUTPUT_ID = 33, 42, 62
AUTOPILOT_VERSION_ID, HOME_POSITION_ID = 148, 242
AVAILABLE_MODES_ID, CURRENT_MODE_ID = 435, 436
SCALED_PRESSURE_ID, ATTITUDE_QUATERNION_ID, VFR_HUD_ID, ALTITUDE_ID = 29, 31, 74, 141
BATTERY_STATUS_ID, EXTENDED_SYS_STATE_ID = 147, 245
SYSTEM_TIME_ID = 2
BOOT_S = time.monotonic()  # the controller's boot, for SYSTEM_TIME.time_boot_ms
#: Telemetry streams and their default rates (Hz of wall time).
DEFAULT_RATES = {
    ATTITUDE_ID: 10.0,
    LOCAL_POSITION_NED_ID: 10.0,
    GLOBAL_POSITION_INT_ID: 5.0,
    SYS_STATUS_ID: 1.0,
    MISSION_CURRENT_ID: 1.0,
    NAV_CONTROLLER_OUTPUT_ID: 2.0,
    HOME_POSITION_ID: 0.2,
    CURRENT_MODE_ID: 0.5,  # the spec's nominal rate; and at once on a change (Streams.due)
    # Fewer than the state's: each ground peer's socket takes them all, and a station that
    # wants more asks with SET_MESSAGE_INTERVAL.
    ATTITUDE_QUATERNION_ID: 5.0,
    EXTENDED_SYS_STATE_ID: 1.0,
    VFR_HUD_ID: 2.0,
    ALTITUDE_ID: 1.0,
    SCALED_PRESSURE_ID: 1.0,
    BATTERY_STATUS_ID: 1.0,
    SYSTEM_TIME_ID: 1.0,
}
#: Sent as soon as their content changes, besides their rate.
ON_CHANGE = (CURRENT_MODE_ID,)
#: What REQUEST_MESSAGE may ask for.
ONE_SHOT = frozenset({HEARTBEAT_ID, AUTOPILOT_VERSION_ID, AVAILABLE_MODES_ID, *DEFAULT_RATES})


def _package_version() -> tuple[int, int, int]:
    """The installed package's version (major, minor, patch), 0.0.0 when not installed."""
    try:
        text = importlib.metadata.version("auv-stack")
    except importlib.metadata.PackageNotFoundError:
        return (0, 0, 0)
    parts = [int("".join(c for c in p if c.isdigit()) or 0) for p in text.split(".")[:3]]
    major, minor, patch = [*parts, 0, 0, 0][:3]
    return major, minor, patch


VERSION = _package_version()
#: AUTOPILOT_VERSION.uid: nonzero, the same for every run on this host (a simulated vehicle
#: has no serial number; two vehicles on one host share it, their system ids differ).
UID = (1 << 32) | zlib.crc32(socket.gethostname().encode())


@dataclass
class Instruments:
    """What the simulator's instruments said last, and the thrust command sent last (-1..1).

    The battery carries the charge state the controller judged (controller_service/failsafe.py).
    """

    pressure: PressureSample | None = None
    battery: BatterySample | None = None
    throttle: float = 0.0


#: What the vehicle always has (codec.SENSORS); the global position once a home is set, which
#: the controller's is from the start (--home or the default).
PRESENT = frozenset(
    {"gyro", "accel", "heading", "depth", "estimate", "control", "battery", "global_position",
     "prearm"}
)  # fmt: skip


def health(*, autopilot: Autopilot, flowing: bool, instruments: Instruments) -> frozenset[str]:
    """The healthy parts of PRESENT: the IMU, the estimate, the loops and the global position
    while states flow; the depth sensor and the battery too once they have reported (a
    battery at a critical charge is not healthy); the pre-arm check when arming would be
    accepted."""
    ok = {"prearm"} if autopilot.armable else set()
    if flowing:
        ok |= {"gyro", "accel", "heading", "estimate", "control", "global_position"}
        if instruments.pressure is not None:
            ok.add("depth")
        b = instruments.battery
        if b is not None and b.charge_state < CHARGE_CRITICAL:
            ok.add("battery")
    return frozenset(ok)


def heartbeat_of(autopilot: Autopilot) -> Any:
    """HEARTBEAT with the real mode (PX4's custom_mode layout) and state."""
    ap = autopilot
    state = MAV_STATE_ACTIVE if ap.armed else MAV_STATE_STANDBY
    spec = modes.spec(ap.mode)
    return heartbeat(armed=ap.armed, state=state, custom_mode=spec.custom_mode,
                     mode_flags=spec.flags)  # fmt: skip


def current_mode_of(autopilot: Autopilot) -> Any:
    """CURRENT_MODE: the standard mode, the custom mode and the one last commanded."""
    spec = modes.spec(autopilot.mode)
    return current_mode(spec.standard, spec.custom_mode,
                        modes.spec(autopilot.intended).custom_mode)  # fmt: skip


def available_modes_of(index: int) -> list[Any]:
    """AVAILABLE_MODES for mode ``index`` (from 1), or for every mode (``index`` 0)."""
    table = modes.SELECTABLE
    picked = range(1, len(table) + 1) if index == 0 else [index]
    return [available_modes(len(table), k, table[k - 1].standard, table[k - 1].custom_mode,
                            table[k - 1].label) for k in picked]  # fmt: skip


def requested(msg_id: int, index: int, build: Callable[[int], Any]) -> list[Any]:
    """What REQUEST_MESSAGE of ``msg_id`` (param2 ``index``) sends: AVAILABLE_MODES one per
    mode, anything else the one message ``build`` makes (none if it cannot yet)."""
    if msg_id == AVAILABLE_MODES_ID:
        return available_modes_of(index)
    out = build(msg_id)
    return [] if out is None else [out]


def build_message(
    msg_id: int,
    *,
    autopilot: Autopilot,
    home: Home,
    watchdog: Watchdog,
    latest: StateSample | None,
    eta_d: FloatArray | None,
    instruments: Instruments | None = None,
) -> Any:
    """A telemetry message built now (None when it needs a state not yet received).

    ``latest`` is the latest finite state, ``eta_d`` (6,) its reference if it was followed,
    ``instruments`` what the simulator's instruments said last.
    """
    inst = instruments if instruments is not None else Instruments()
    ap = autopilot
    if msg_id == HEARTBEAT_ID:
        return heartbeat_of(ap)
    if msg_id == AUTOPILOT_VERSION_ID:
        return autopilot_version(VERSION, UID)
    if msg_id == CURRENT_MODE_ID:
        return current_mode_of(ap)
        return autopilot_version()
    if msg_id == SYSTEM_TIME_ID:
        boot_ms = int((time.monotonic() - BOOT_S) * 1000.0)
        return system_time(unix_us=time.time_ns() // 1000, boot_ms=boot_ms)
    if msg_id == HOME_POSITION_ID:
        return home_position(home.lat_deg, home.lon_deg, home.alt_m)
    if msg_id == MISSION_CURRENT_ID:
        # total: UINT16_MAX says "no mission" (0 would mean "not supported").
        return mission_current(ap.current, ap.n_items or 65535, ap.mission_state)
    if msg_id == SYS_STATUS_ID:
        flowing = watchdog.last_heard is not None and not watchdog.lost
        ok = health(autopilot=ap, flowing=flowing, instruments=inst)
        return sys_status(healthy=ok, present=PRESENT, battery=inst.battery)
    if msg_id == EXTENDED_SYS_STATE_ID:
        depth = None if latest is None else float(latest.eta[2])
        return extended_sys_state(landed_state(depth, armed=ap.armed))
    if msg_id == SCALED_PRESSURE_ID:
        return None if inst.pressure is None else encode_pressure(inst.pressure)
    if msg_id == BATTERY_STATUS_ID:
        return None if inst.battery is None else encode_battery(inst.battery)
    s = latest
    if s is None:
        return None
    if msg_id == ATTITUDE_ID:
        return attitude(s)
    if msg_id == ATTITUDE_QUATERNION_ID:
        return attitude_quaternion(s)
    if msg_id == VFR_HUD_ID:
        return vfr_hud(s, throttle=inst.throttle, home_alt_m=home.alt_m)
    if msg_id == ALTITUDE_ID:
        return altitude(s, home_alt_m=home.alt_m)
    if msg_id == NAV_CONTROLLER_OUTPUT_ID:
        if eta_d is None:
            return None
        target = ap.next_point()
        d = (target - s.eta[:3]) if target is not None else np.zeros(3)
        return nav_controller_output(s.eta, eta_d, float(np.hypot(d[0], d[1])),
                                     float(np.arctan2(d[1], d[0])))  # fmt: skip
    if msg_id == GLOBAL_POSITION_INT_ID:
        lat, lon = home.global_of(float(s.eta[0]), float(s.eta[1]))
        return global_position_int(s, lat, lon, home.alt_m)
    return encode_state(s)[1]  # LOCAL_POSITION_NED


class Streams:
    """The telemetry streams: each message's rate (Hz of wall time, 0 off) and when it last went."""

    def __init__(self) -> None:
        self.rates = dict(DEFAULT_RATES)
        self._last_sent: dict[int, float] = {}
        self._shown: dict[int, tuple[Any, ...]] = {}  # what went last of each ON_CHANGE one

    def set_interval(self, msg_id: int, interval_us: float) -> None:
        """SET_MESSAGE_INTERVAL for one of DEFAULT_RATES: 0 its default, negative off."""
        if interval_us == 0.0:
            self.rates[msg_id] = DEFAULT_RATES[msg_id]
        elif interval_us < 0.0:
            self.rates[msg_id] = 0.0
        else:
            self.rates[msg_id] = 1e6 / interval_us

    def due(self, now: float, build: Callable[[int], Any]) -> list[Any]:
        """The messages due at wall time ``now``, made by ``build``; one it cannot make yet
        (None) stays due."""
        out = []
        for msg_id, hz in self.rates.items():
            msg = None
            if msg_id in ON_CHANGE and hz > 0.0:
                msg = build(msg_id)
                if msg is not None and _content(msg) == self._shown.get(msg_id):
                    msg = None  # unchanged: it goes at its rate
            if msg is None:
                if hz <= 0.0 or now - self._last_sent.get(msg_id, -math.inf) < 1.0 / hz:
                    continue
                msg = build(msg_id)
            if msg is not None:
                self._last_sent[msg_id] = now
                if msg_id in ON_CHANGE:
                    self._shown[msg_id] = _content(msg)
                out.append(msg)
        return out


def _content(msg: Any) -> tuple[Any, ...]:
    return tuple(getattr(msg, name) for name in msg.fieldnames)
