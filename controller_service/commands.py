"""COMMAND_LONG (and COMMAND_INT) carried out: each command's MAV_RESULT, for its COMMAND_ACK.

Modes, arming and the mission's start and current item go to the autopilot
(controller_service/autopilot.py), stream rates to the streams (controller_service/streams.py).
What follows an accepted command on the wire (the requested message, MISSION_CURRENT) is the
node's to send.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from auv_core.link.commands import (
    ACCEPTED,
    ARM_DISARM,
    CUSTOM_MODE_ENABLED,
    DENIED,
    DO_SET_MISSION_CURRENT,
    DO_SET_MODE,
    GET_HOME_POSITION,
    MISSION_START,
    REQUEST_MESSAGE,
    SET_MESSAGE_INTERVAL,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    CommandRequest,
)
from controller_service.autopilot import Autopilot
from controller_service.streams import DEFAULT_RATES, ONE_SHOT, Streams


def command_result(
    req: CommandRequest,
    *,
    autopilot: Autopilot,
    streams: Streams,
    message: Callable[[int], Any],
    say: Callable[[str, int], None],
) -> int:
    """Carry out a command; its MAV_RESULT. Anything not listed is UNSUPPORTED.

    ``message`` builds a telemetry message now (None if it cannot be yet); ``say`` reports a
    refusal (text, severity) as the node reports every event.
    """
    ap, p = autopilot, req.params
    if not (math.isfinite(p[0]) and math.isfinite(p[1])):
        say(f"command {req.command} refused: param1 and param2 must be numbers", 4)
        return DENIED
    if req.command == ARM_DISARM:
        if p[0] == 1.0:
            return ap.arm()
        return ap.disarm() if p[0] == 0.0 else DENIED
    if req.command == DO_SET_MODE:
        if not int(p[0]) & CUSTOM_MODE_ENABLED:
            say("DO_SET_MODE needs a custom mode: 0 manual, 1 hold, 2 mission", 4)
            return DENIED
        return ap.set_mode(int(p[1]))
    if req.command == MISSION_START:
        return ap.start_mission(int(p[0]), int(p[1]))
    if req.command == DO_SET_MISSION_CURRENT:
        return ap.set_current(int(p[0]))
    if req.command == SET_MESSAGE_INTERVAL:
        msg_id, interval_us = int(p[0]), p[1]
        if msg_id not in DEFAULT_RATES:
            return UNSUPPORTED
        streams.set_interval(msg_id, interval_us)
        return ACCEPTED
    if req.command == REQUEST_MESSAGE:
        if int(p[0]) not in ONE_SHOT:
            return UNSUPPORTED
        # A state message before the first state (or NAV_CONTROLLER_OUTPUT while nothing is
        # followed) cannot be sent yet.
        return ACCEPTED if message(int(p[0])) is not None else TEMPORARILY_REJECTED
    if req.command == GET_HOME_POSITION:
        return ACCEPTED
    return UNSUPPORTED
