"""Telemetry to the ground: the messages the controller builds, and its streams at their rates.

Every message is built when it is sent, from the autopilot (mode, mission), the home, the
vehicle link's watchdog and the latest state with its reference; one that needs a state not yet
received is not built (None). The streams run on wall-clock rates (DEFAULT_RATES), each settable
with SET_MESSAGE_INTERVAL; REQUEST_MESSAGE sends any of ONE_SHOT once
(controller_service/commands.py).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.link.codec import (
    StateSample,
    autopilot_version,
    encode_state,
    global_position_int,
    heartbeat,
    home_position,
    mission_current,
    nav_controller_output,
    sys_status,
    system_time,
)
from auv_core.link.endpoint import Watchdog
from auv_core.mission.planner import Home
from controller_service.autopilot import Autopilot

MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
HEARTBEAT_ID, SYS_STATUS_ID, ATTITUDE_ID, LOCAL_POSITION_NED_ID = 0, 1, 30, 32
GLOBAL_POSITION_INT_ID, MISSION_CURRENT_ID, NAV_CONTROLLER_OUTPUT_ID = 33, 42, 62
AUTOPILOT_VERSION_ID, HOME_POSITION_ID = 148, 242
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
    SYSTEM_TIME_ID: 1.0,
}
#: What REQUEST_MESSAGE may ask for.
ONE_SHOT = frozenset({HEARTBEAT_ID, AUTOPILOT_VERSION_ID, *DEFAULT_RATES})


def heartbeat_of(autopilot: Autopilot) -> Any:
    """HEARTBEAT with the real mode and state."""
    ap = autopilot
    state = MAV_STATE_ACTIVE if ap.armed else MAV_STATE_STANDBY
    return heartbeat(armed=ap.armed, state=state, custom_mode=int(ap.mode))


def build_message(
    msg_id: int,
    *,
    autopilot: Autopilot,
    home: Home,
    watchdog: Watchdog,
    latest: StateSample | None,
    eta_d: FloatArray | None,
) -> Any:
    """A telemetry message built now (None when it needs a state not yet received).

    ``latest`` is the latest finite state, ``eta_d`` (6,) its reference if it was followed.
    """
    ap = autopilot
    if msg_id == HEARTBEAT_ID:
        return heartbeat_of(ap)
    if msg_id == AUTOPILOT_VERSION_ID:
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
        return sys_status(healthy=watchdog.last_heard is not None
                          and not watchdog.lost)  # fmt: skip
    s = latest
    if s is None:
        return None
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
    att, pos = encode_state(s)
    return att if msg_id == ATTITUDE_ID else pos


class Streams:
    """The telemetry streams: each message's rate (Hz of wall time, 0 off) and when it last went."""

    def __init__(self) -> None:
        self.rates = dict(DEFAULT_RATES)
        self._last_sent: dict[int, float] = {}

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
            if hz <= 0.0 or now - self._last_sent.get(msg_id, -math.inf) < 1.0 / hz:
                continue
            msg = build(msg_id)
            if msg is not None:
                self._last_sent[msg_id] = now
                out.append(msg)
        return out
