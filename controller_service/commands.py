"""COMMAND_LONG (and COMMAND_INT) carried out: each command's MAV_RESULT, for its COMMAND_ACK.

Modes, arming and the mission's start and current item go to the autopilot
(controller_service/autopilot.py), stream rates to the streams (controller_service/streams.py).
What follows an accepted command on the wire (the requested message, MISSION_CURRENT) is the
node's to send.

Every parameter a command uses is checked here, before anything acts on it (:data:`USED`): a
whole number in the range of the wire field it ends up in (a mission item is MISSION_CURRENT's
uint16, a mode HEARTBEAT's uint8 and uint32, a message id 24 bits), so nothing accepted can fail
later. One out of range is MAV_RESULT_DENIED ("invalid parameters: retrying will not work")
with a STATUSTEXT naming it; a command this vehicle does not know is UNSUPPORTED whatever its
parameters. A parameter the command does not use is ignored, NaN or not (NaN there is the
spec's "unset").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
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
    command_name,
)
from controller_service.autopilot import Autopilot
from controller_service.streams import DEFAULT_RATES, ONE_SHOT, Streams

ITEM_MAX = 2**16 - 1  # MISSION_CURRENT.seq, MISSION_ITEM_INT.seq: uint16
MSG_ID_MAX = 2**24 - 1  # a MAVLink 2 message id
#: The shortest SET_MESSAGE_INTERVAL served (us): 100 Hz, the rate states arrive at. -1 turns
#: a stream off and 0 restores its default, as the spec says.
MIN_INTERVAL_US = 10_000.0


@dataclass(frozen=True)
class Whole:
    """A parameter that must be a whole number in ``lo..hi`` (``n``: param1..param7)."""

    n: int
    lo: int
    hi: int

    def check(self, params: tuple[float, ...]) -> str | None:
        """None if the parameter is valid, else why not."""
        v = params[self.n - 1]
        if math.isfinite(v) and v == math.floor(v) and self.lo <= v <= self.hi:
            return None
        return f"param{self.n} = {v:g} must be a whole number in {self.lo}..{self.hi}"


#: The parameters each command of this vehicle uses, checked before it is carried out.
USED: dict[int, tuple[Whole, ...]] = {
    ARM_DISARM: (Whole(1, 0, 1),),  # param2 (force) is not used
    DO_SET_MODE: (Whole(1, 0, 2**8 - 1), Whole(2, 0, 2**32 - 1)),
    MISSION_START: (Whole(1, 0, ITEM_MAX), Whole(2, 0, ITEM_MAX)),
    DO_SET_MISSION_CURRENT: (Whole(1, 0, ITEM_MAX),),
    SET_MESSAGE_INTERVAL: (Whole(1, 0, MSG_ID_MAX),),  # param2: _interval_refusal
    REQUEST_MESSAGE: (Whole(1, 0, MSG_ID_MAX),),
    GET_HOME_POSITION: (),
}


def _interval_refusal(interval_us: float) -> str | None:
    if interval_us in (-1.0, 0.0) or (math.isfinite(interval_us) and
                                      interval_us >= MIN_INTERVAL_US):  # fmt: skip
        return None
    return (f"param2 = {interval_us:g} must be -1 (off), 0 (default) or an interval of at "
            f"least {MIN_INTERVAL_US:g} us")  # fmt: skip


def command_result(
    req: CommandRequest,
    *,
    autopilot: Autopilot,
    streams: Streams,
    message: Callable[[int], Any],
    say: Callable[[str, int], None],
) -> int:
    """Carry out a command; its MAV_RESULT. Anything not in :data:`USED` is UNSUPPORTED.

    ``message`` builds a telemetry message now (None if it cannot be yet); ``say`` reports a
    refusal (text, severity) as the node reports every event.
    """
    used = USED.get(req.command)
    if used is None:
        return UNSUPPORTED
    ap, p = autopilot, req.params
    why = next((w for w in (u.check(p) for u in used) if w is not None), None)
    if why is None and req.command == SET_MESSAGE_INTERVAL:
        why = _interval_refusal(p[1])
    if why is not None:
        say(f"{command_name(req.command)} refused: {why}", 4)
        return DENIED
    if req.command == ARM_DISARM:
        return ap.arm() if p[0] == 1.0 else ap.disarm()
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
        if int(p[0]) not in DEFAULT_RATES:
            return UNSUPPORTED
        streams.set_interval(int(p[0]), p[1])
        return ACCEPTED
    if req.command == REQUEST_MESSAGE:
        if int(p[0]) not in ONE_SHOT:
            return UNSUPPORTED
        # A state message before the first state (or NAV_CONTROLLER_OUTPUT while nothing is
        # followed) cannot be sent yet.
        return ACCEPTED if message(int(p[0])) is not None else TEMPORARILY_REJECTED
    return ACCEPTED  # GET_HOME_POSITION: the node sends it
