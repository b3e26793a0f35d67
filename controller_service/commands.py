"""COMMAND_LONG and COMMAND_INT carried out: each command's MAV_RESULT, for its COMMAND_ACK.

Modes, arming, the mission's start and current item, returns, goto and speed changes go to the
autopilot (controller_service/autopilot.py; the mode numbers are controller_service/modes.py's),
stream rates to the streams (controller_service/streams.py). What follows an accepted command
on the wire (the requested message, MISSION_CURRENT) is :func:`command_replies`, which the
node sends.

Each parameter is read as common.xml defines it for its command, the way PX4 and ArduSub read
them: NaN in a parameter the command does not use, or one where the spec gives NaN (or -1, 0)
a meaning of "default" or "keep", is that default (MAVSDK sends NaN in every unused one).
A value the command cannot take is MAV_RESULT_DENIED ("invalid parameters: retrying will not
work") with a STATUSTEXT naming it; TEMPORARILY_REJECTED is "not now" (disarmed, no state
yet); FAILED is what the spec names for a missing mission item or standard mode; a command
this vehicle does not know is UNSUPPORTED whatever its parameters. Every number is checked for
the range of the wire field it ends up in (a mission item is MISSION_CURRENT's uint16, a
message id 24 bits) before anything acts on it.

The parameters each command takes (``n``: param1..param7; positions as COMMAND_INT x, y):

* COMPONENT_ARM_DISARM (400): 1 arm / 0 disarm; 2 force: NaN or 0, or 21196. Forcing skips
  no check (the only one is that there is something to follow). MAVSDK 4.1's ``arm_force()``
  sends 0 with 21196, which is its ``kill()`` too: a forced disarm, and it disarms.
* DO_SET_MODE (176): 1 flags with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (others, e.g. the
  SAFETY_ARMED MAVSDK adds when armed, are ignored: arming is COMPONENT_ARM_DISARM's); 2, 3
  PX4's main and sub mode (3 NaN for manual).
* DO_SET_STANDARD_MODE (262): 1 a MAV_STANDARD_MODE; one this vehicle lacks is FAILED.
* NAV_RETURN_TO_LAUNCH (20): no parameters.
* DO_PAUSE_CONTINUE (193): 1 0 pause (hold) or 1 continue.
* DO_REPOSITION (192, goto): 1 speed m/s (< 0 or NaN: default); 2 flags (NaN: none): without
  MAV_DO_REPOSITION_FLAGS_CHANGE_MODE it is taken only while holding or on a goto; 3 orbit
  radius m (0 or NaN: the hold radius); 4 yaw (ignored: the orbit sets the heading); 5, 6
  latitude, longitude (COMMAND_INT: degE7 in a global frame; COMMAND_LONG: degrees, NaN keeps
  the present position); 7 altitude, minus the depth, AMSL or relative to home by the frame
  (COMMAND_LONG: AMSL, as PX4 reads it), NaN keeps the present depth.
* DO_CHANGE_SPEED (178): 1 speed type: NaN, 0 (airspeed) or 1 (ground speed) both mean the
  speed through the water; 2 speed m/s, -1 or NaN no change, -2 back to the default; 3
  throttle is ignored (this vehicle sets speeds, as ArduSub does).
* MISSION_START (300): 1 first item, 2 last item (0: the end), both required.
* DO_SET_MISSION_CURRENT (224): 1 item (-1: the present one), 2 reset 0/1 (NaN: 0; a reset
  makes a completed mission resumable from the item).
* SET_MESSAGE_INTERVAL (511): 1 message id, 2 interval us (-1 off, 0 default).
* REQUEST_MESSAGE (512): 1 message id, 2 AVAILABLE_MODES' mode index (0 or NaN: all).
* REQUEST_AUTOPILOT_CAPABILITIES (520): 1 1 (or NaN) send AUTOPILOT_VERSION, 0 nothing.
* GET_HOME_POSITION (410): none.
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
    DO_CHANGE_SPEED,
    DO_PAUSE_CONTINUE,
    DO_REPOSITION,
    DO_SET_MISSION_CURRENT,
    DO_SET_MODE,
    DO_SET_STANDARD_MODE,
    FAILED,
    FORCE_MAGIC,
    GET_HOME_POSITION,
    GLOBAL_FRAMES,
    MISSION_START,
    NAV_RETURN_TO_LAUNCH,
    REPOSITION_CHANGE_MODE,
    REPOSITION_FLAGS,
    REQUEST_AUTOPILOT_CAPABILITIES,
    REQUEST_MESSAGE,
    SET_MESSAGE_INTERVAL,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    CommandRequest,
    command_name,
)
from auv_core.mission.items import DEG_E7
from controller_service import modes
from controller_service.autopilot import Autopilot
from controller_service.modes import Mode
from controller_service.streams import (
    AUTOPILOT_VERSION_ID,
    AVAILABLE_MODES_ID,
    DEFAULT_RATES,
    HOME_POSITION_ID,
    MISSION_CURRENT_ID,
    ONE_SHOT,
    Streams,
    requested,
)

ITEM_MAX = 2**16 - 1  # MISSION_CURRENT.seq, MISSION_ITEM_INT.seq: uint16
MSG_ID_MAX = 2**24 - 1  # a MAVLink 2 message id
#: The shortest SET_MESSAGE_INTERVAL served (us): 100 Hz, the rate states arrive at. -1 turns
#: a stream off and 0 restores its default, as the spec says.
MIN_INTERVAL_US = 10_000.0
SPEED_NO_CHANGE, SPEED_DEFAULT = -1.0, -2.0


class Invalid(ValueError):
    """A parameter the command cannot take: DENIED, and the text says which and why."""


def whole(p: tuple[float, ...], n: int, lo: int, hi: int, default: int | None = None) -> int:
    """param ``n`` as a whole number in ``lo..hi`` (NaN: ``default``, if the spec gives one)."""
    v = p[n - 1]
    if math.isnan(v) and default is not None:
        return default
    if math.isfinite(v) and v == math.floor(v) and lo <= v <= hi:
        return int(v)
    raise Invalid(f"param{n} = {v:g} must be a whole number in {lo}..{hi}")


def _interval(p: tuple[float, ...]) -> float:
    v = p[1]
    if v in (-1.0, 0.0) or (math.isfinite(v) and v >= MIN_INTERVAL_US):
        return v
    raise Invalid(f"param2 = {v:g} must be -1 (off), 0 (default) or an interval of at "
                  f"least {MIN_INTERVAL_US:g} us")  # fmt: skip


@dataclass
class _Ctx:
    ap: Autopilot
    streams: Streams
    message: Callable[[int], Any]
    say: Callable[[str, int], None]


def _arm(req: CommandRequest, c: _Ctx) -> int:
    arm = whole(req.params, 1, 0, 1)
    if whole(req.params, 2, 0, FORCE_MAGIC, default=0) not in (0, FORCE_MAGIC):
        raise Invalid(f"param2 = {req.params[1]:g} must be 0 or {FORCE_MAGIC} (force)")
    return c.ap.arm() if arm else c.ap.disarm()


def _set_mode(req: CommandRequest, c: _Ctx) -> int:
    flags = whole(req.params, 1, 0, 255)
    if not flags & CUSTOM_MODE_ENABLED:
        raise Invalid(f"param1 = {flags} needs MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1): this "
                      "vehicle's modes are custom modes")  # fmt: skip
    main, sub = req.params[1], req.params[2]
    mode = modes.mode_of_px4(main, sub)
    if mode is None:
        raise Invalid(f"main mode {main:g}, sub mode {sub:g} is not one of this vehicle's "
                      f"(main.sub: {modes.px4_choices()})")  # fmt: skip
    return c.ap.set_mode(mode)


def _set_standard_mode(req: CommandRequest, c: _Ctx) -> int:
    standard = whole(req.params, 1, 0, 255)
    mode = modes.mode_of_standard(standard)
    if mode is None:
        names = ", ".join(f"{s.standard} {s.name}" for s in modes.SELECTABLE if s.standard)
        c.say(f"standard mode {standard} is not one of this vehicle's ({names})", 4)
        return FAILED  # as the spec asks
    return c.ap.set_mode(mode)


def _return(req: CommandRequest, c: _Ctx) -> int:
    return c.ap.set_mode(Mode.RTL)


def _pause_continue(req: CommandRequest, c: _Ctx) -> int:
    return c.ap.pause_continue(bool(whole(req.params, 1, 0, 1)))


def _reposition(req: CommandRequest, c: _Ctx) -> int:
    """DO_REPOSITION: goto (the conventions are in the module docstring)."""
    ap, p = c.ap, req.params
    flags = whole(p, 2, 0, REPOSITION_FLAGS, default=0)
    if not flags & REPOSITION_CHANGE_MODE and ap.mode not in (Mode.HOLD, Mode.GOTO):
        c.say("DO_REPOSITION without MAV_DO_REPOSITION_FLAGS_CHANGE_MODE is taken only while "
              "holding", 4)  # fmt: skip
        return TEMPORARILY_REJECTED
    speed = p[0] if math.isfinite(p[0]) and p[0] >= 0.0 else None
    if math.isinf(p[0]):
        raise Invalid(f"param1 = {p[0]:g} is not a speed")
    radius = None if math.isnan(p[2]) or p[2] == 0.0 else p[2]
    if radius is not None and not (math.isfinite(radius) and radius > 0.0):
        raise Invalid(f"param3 = {p[2]:g} must be an orbit radius > 0 (0 or NaN: default)")
    if req.frame is None:  # COMMAND_LONG: degrees, altitude AMSL, as PX4 reads it
        lat, lon, relative = p[4], p[5], False
    elif req.frame in GLOBAL_FRAMES:
        lat, lon, relative = p[4] / DEG_E7, p[5] / DEG_E7, GLOBAL_FRAMES[req.frame]
    else:
        raise Invalid(f"frame {req.frame}: a position must be in a global frame (0, 3, 5, 6)")
    here = ap.position()
    if math.isnan(lat) and math.isnan(lon) and req.frame is None:
        if here is None:
            c.say("goto refused: no state yet", 4)
            return TEMPORARILY_REJECTED
        north, east = here[0], here[1]
    elif math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90.0 and abs(lon) <= 180.0:
        north, east = ap.home.ned_of(lat, lon)
    else:
        raise Invalid(f"latitude {lat:g}, longitude {lon:g} is not a position")
    z = p[6]
    if math.isinf(z):
        raise Invalid(f"param7 = {z:g} is not an altitude")
    depth = None if math.isnan(z) else (-z if relative else ap.home.alt_m - z)
    return ap.goto(north, east, depth, speed_m_s=speed, radius_m=radius)


def _change_speed(req: CommandRequest, c: _Ctx) -> int:
    kind = whole(req.params, 1, 0, 3, default=1)
    if kind > 1:
        raise Invalid(f"param1 = {kind}: climb and descent speeds are not set separately "
                      "(0 or 1: the speed through the water)")  # fmt: skip
    speed = req.params[1]
    if math.isnan(speed) or speed == SPEED_NO_CHANGE:
        return ACCEPTED
    if speed == SPEED_DEFAULT:
        return c.ap.change_speed(None)
    if not (math.isfinite(speed) and speed > 0.0):
        raise Invalid(f"param2 = {speed:g} must be a speed > 0 m/s, -1 (no change) or -2 "
                      "(default)")  # fmt: skip
    return c.ap.change_speed(speed)


def _mission_start(req: CommandRequest, c: _Ctx) -> int:
    p = req.params  # no default: the spec gives none, and a start must say where
    return c.ap.start_mission(whole(p, 1, 0, ITEM_MAX), whole(p, 2, 0, ITEM_MAX))


def _set_current(req: CommandRequest, c: _Ctx) -> int:
    seq = whole(req.params, 1, -1, ITEM_MAX)
    whole(req.params, 2, 0, 1, default=0)  # a reset: setting the item clears "complete" anyway
    seq = c.ap.current if seq == -1 else seq
    if not 0 <= seq < c.ap.n_items:
        c.say(f"no mission item {seq}" + (f" (items 0..{c.ap.n_items - 1})" if c.ap.n_items
                                           else " (no mission)"), 4)  # fmt: skip
        return FAILED  # as the spec asks
    return c.ap.set_current(seq)


def _message_interval(req: CommandRequest, c: _Ctx) -> int:
    msg_id = whole(req.params, 1, 0, MSG_ID_MAX)
    interval = _interval(req.params)
    if msg_id not in DEFAULT_RATES:
        return UNSUPPORTED  # not a stream of this vehicle
    c.streams.set_interval(msg_id, interval)
    return ACCEPTED


def _request_message(req: CommandRequest, c: _Ctx) -> int:
    msg_id = whole(req.params, 1, 0, MSG_ID_MAX)
    if msg_id == AVAILABLE_MODES_ID:
        whole(req.params, 2, 0, len(modes.SELECTABLE), default=0)
        return ACCEPTED
    if msg_id not in ONE_SHOT:
        return UNSUPPORTED  # not a message this vehicle builds
    # A state message before the first state (or NAV_CONTROLLER_OUTPUT while nothing is
    # followed) cannot be sent yet.
    return ACCEPTED if c.message(msg_id) is not None else TEMPORARILY_REJECTED


def _capabilities(req: CommandRequest, c: _Ctx) -> int:
    whole(req.params, 1, 0, 1, default=1)
    return ACCEPTED


HANDLERS: dict[int, Callable[[CommandRequest, _Ctx], int]] = {
    ARM_DISARM: _arm,
    DO_SET_MODE: _set_mode,
    DO_SET_STANDARD_MODE: _set_standard_mode,
    NAV_RETURN_TO_LAUNCH: _return,
    DO_PAUSE_CONTINUE: _pause_continue,
    DO_REPOSITION: _reposition,
    DO_CHANGE_SPEED: _change_speed,
    MISSION_START: _mission_start,
    DO_SET_MISSION_CURRENT: _set_current,
    SET_MESSAGE_INTERVAL: _message_interval,
    REQUEST_MESSAGE: _request_message,
    REQUEST_AUTOPILOT_CAPABILITIES: _capabilities,
    GET_HOME_POSITION: lambda req, c: ACCEPTED,  # the node sends it (command_replies)
}


#: The commands whose param1 must be a number in its range, and is DENIED otherwise before
#: anything acts (tests/test_fuzz.py sends them hostile values). The others take NaN or
#: anything in param1 (a default, or an unused one), or -1 (DO_SET_MISSION_CURRENT).
PARAM1_CHECKED = frozenset({ARM_DISARM, DO_SET_MODE, DO_SET_STANDARD_MODE, DO_PAUSE_CONTINUE,
                            MISSION_START, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE})  # fmt: skip


def command_result(
    req: CommandRequest,
    *,
    autopilot: Autopilot,
    streams: Streams,
    message: Callable[[int], Any],
    say: Callable[[str, int], None],
) -> int:
    """Carry out a command; its MAV_RESULT. Anything not in :data:`HANDLERS` is UNSUPPORTED.

    ``message`` builds a telemetry message now (None if it cannot be yet); ``say`` reports a
    refusal (text, severity) as the node reports every event.
    """
    handler = HANDLERS.get(req.command)
    if handler is None:
        return UNSUPPORTED
    try:
        return handler(req, _Ctx(autopilot, streams, message, say))
    except Invalid as exc:
        say(f"{command_name(req.command)} refused: {exc}", 4)
        return DENIED


def command_replies(req: CommandRequest, build: Callable[[int], Any]) -> list[Any]:
    """What an accepted command sends besides its COMMAND_ACK, to its sender: the message
    requested (AVAILABLE_MODES: one per mode), AUTOPILOT_VERSION, HOME_POSITION, or
    MISSION_CURRENT after DO_SET_MISSION_CURRENT (as the spec asks)."""
    p = req.params
    if req.command == REQUEST_MESSAGE:
        index = 0 if math.isnan(p[1]) else int(p[1])
        return requested(int(p[0]), index, build)
    if req.command == REQUEST_AUTOPILOT_CAPABILITIES and (math.isnan(p[0]) or p[0] == 1.0):
        return requested(AUTOPILOT_VERSION_ID, 0, build)
    if req.command == GET_HOME_POSITION:
        return requested(HOME_POSITION_ID, 0, build)
    if req.command == DO_SET_MISSION_CURRENT:
        return requested(MISSION_CURRENT_ID, 0, build)
    return []
