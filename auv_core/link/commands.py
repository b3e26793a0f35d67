"""MAVLink commands (COMMAND_LONG, COMMAND_INT, and SET_MODE as the DO_SET_MODE it stands for)
and their COMMAND_ACK: the codec half.

The controller decides what a command does; this module only turns the messages into a plain
:class:`CommandRequest` and builds the acknowledgement addressed to the sender's own ids, so
that every command gets an answer (MAV_RESULT_UNSUPPORTED rather than silence).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)

ACCEPTED = int(mavlink.MAV_RESULT_ACCEPTED)
DENIED = int(mavlink.MAV_RESULT_DENIED)
TEMPORARILY_REJECTED = int(mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
UNSUPPORTED = int(mavlink.MAV_RESULT_UNSUPPORTED)
FAILED = int(mavlink.MAV_RESULT_FAILED)

ARM_DISARM = int(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
SET_MESSAGE_INTERVAL = int(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)
MISSION_START = int(mavlink.MAV_CMD_MISSION_START)
DO_SET_MODE = int(mavlink.MAV_CMD_DO_SET_MODE)
DO_SET_MISSION_CURRENT = int(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT)
REQUEST_MESSAGE = int(mavlink.MAV_CMD_REQUEST_MESSAGE)
GET_HOME_POSITION = int(mavlink.MAV_CMD_GET_HOME_POSITION)
REQUEST_AUTOPILOT_CAPABILITIES = int(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES)
NAV_RETURN_TO_LAUNCH = int(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
DO_CHANGE_SPEED = int(mavlink.MAV_CMD_DO_CHANGE_SPEED)
DO_REPOSITION = int(mavlink.MAV_CMD_DO_REPOSITION)
DO_PAUSE_CONTINUE = int(mavlink.MAV_CMD_DO_PAUSE_CONTINUE)
DO_SET_STANDARD_MODE = int(mavlink.MAV_CMD_DO_SET_STANDARD_MODE)
CUSTOM_MODE_ENABLED = int(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: force (common.xml)
REPOSITION_CHANGE_MODE = int(mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
REPOSITION_FLAGS = REPOSITION_CHANGE_MODE | int(mavlink.MAV_DO_REPOSITION_FLAGS_RELATIVE_YAW)
#: The global frames a positional COMMAND_INT may use, and whether its z is relative to home.
GLOBAL_FRAMES = {
    int(mavlink.MAV_FRAME_GLOBAL): False,
    int(mavlink.MAV_FRAME_GLOBAL_INT): False,
    int(mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT): True,
    int(mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT): True,
}


@dataclass(frozen=True)
class CommandRequest:
    """A command as received. From a COMMAND_INT, params 5 and 6 are its integer x and y
    (degE7 in the global frames) and ``frame`` its MAV_FRAME; from a COMMAND_LONG they are
    floats (degrees for a position) and ``frame`` is None."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    source: tuple[int, int]  # the sender's system and component ids
    frame: int | None = None


def parse_command(msg: Any) -> CommandRequest | None:
    """The request carried by a COMMAND_LONG, COMMAND_INT or SET_MODE (None for any other
    message)."""
    kind = msg.get_type()
    frame = None
    if kind == "COMMAND_LONG":
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
    elif kind == "COMMAND_INT":
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
        frame = int(msg.frame)
    elif kind == "SET_MODE":
        # The deprecated message QGroundControl sets a generic autopilot's mode with: the
        # DO_SET_MODE it stands for, custom_mode split as PX4 lays it out (main mode in bits
        # 16-23, sub mode in 24-31), and answered as that command.
        cm = int(msg.custom_mode)
        nan = float("nan")
        p = (msg.base_mode, (cm >> 16) & 0xFF, (cm >> 24) & 0xFF, nan, nan, nan, nan)
        params = tuple(float(v) for v in p)
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        return CommandRequest(DO_SET_MODE, params, source)  # type: ignore[arg-type]
    else:
        return None
    params = tuple(float(v) for v in p)
    source = (msg.get_srcSystem(), msg.get_srcComponent())
    return CommandRequest(int(msg.command), params, source, frame)  # type: ignore[arg-type]


#: MAV_RESULT names, for people reading an acknowledgement.
RESULT_NAMES = {
    int(v): k[len("MAV_RESULT_") :]
    for k, v in vars(mavlink).items()
    if k.startswith("MAV_RESULT_") and isinstance(v, int) and k != "MAV_RESULT_ENUM_END"
}


def command_name(command: int) -> str:
    """A MAV_CMD's name without its prefix (``MISSION_START``), or its number if unknown."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name[len("MAV_CMD_") :] if entry is not None else f"command {command}"


def command_ack(req: CommandRequest, result: int) -> Any:
    return mavlink.MAVLink_command_ack_message(
        req.command, result, 0, 0, req.source[0], req.source[1]
    )


def command_long(command: int, *params: float, target: tuple[int, int] = (0, 0)) -> Any:
    """A COMMAND_LONG for the vehicle (ground side; broadcast ids unless ``target``)."""
    p = [*params, *([0.0] * (7 - len(params)))]
    return mavlink.MAVLink_command_long_message(target[0], target[1], command, 0, *p)


def command_int(
    command: int,
    frame: int,
    *params: float,
    x: int = 0,
    y: int = 0,
    z: float = 0.0,
    target: tuple[int, int] = (0, 0),
) -> Any:
    """A COMMAND_INT for the vehicle: params 1-4, integer x, y (degE7 in a global frame), z."""
    p = [*params, *([0.0] * (4 - len(params)))]
    return mavlink.MAVLink_command_int_message(target[0], target[1], frame, command, 0, 0, *p,
                                               x, y, z)  # fmt: skip
