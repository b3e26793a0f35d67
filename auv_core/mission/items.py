"""Mission items as the vehicle stores them, and the MAVLink numbers they use, written once.

An item is what MISSION_ITEM_INT carries: a frame, a command, four parameters and x, y, z.
x and y are integers, the two coordinate scales of DESIGN.md §4: in the global frames latitude
and longitude in degE7 (degrees x 1e7); in MAV_FRAME_LOCAL_NED north and east in metres x 1e4,
as the MISSION_ITEM_INT spec says. z is a float: metres down in the local frame, an altitude
(minus the depth) in the global ones. :func:`xy_scale`, :func:`xy_to_int` and :func:`xy_of_int`
are the one place the scales are written: the file formats and the wire codecs
(auv_core/link/codec.py) convert with them, and the planner reads positions through them
(auv_core/mission/planner.py, ``item_position``), so it never sees a scale itself.

The numbers are MAVLink's (common.xml): :class:`Frame` (MAV_FRAME), :class:`Command` (MAV_CMD)
and :class:`MissionResult` (MAV_MISSION_RESULT); tests/test_link.py checks each against
pymavlink's constant of the same name, so they cannot drift.

:func:`validate` is what the wire can carry and the vehicle can read, item by item (every
field the item's command uses: finite, in its range; :func:`refusal` says which and why); what
the vehicle can *fly* (speeds, depths, climbs) is the planner's check of the whole mission, which
names the item and field at fault with a :class:`Refusal`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum


class Frame(IntEnum):
    """MAV_FRAME values of the frames a mission may use."""

    GLOBAL = 0  # lat, lon; altitude above mean sea level
    LOCAL_NED = 1  # north, east, down from home
    MISSION = 2  # "not a coordinate frame": what QGroundControl gives DO_ commands
    GLOBAL_RELATIVE_ALT = 3  # lat, lon; altitude relative to home
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6


class Command(IntEnum):
    """MAV_CMD values of the commands a mission may hold."""

    NAV_WAYPOINT = 16  # param2: acceptance radius (m)
    NAV_LOITER_TIME = 19  # param1: seconds
    DO_CHANGE_SPEED = 178  # param1: speed type, param2: m/s (-1: no change), param3: throttle


class MissionResult(IntEnum):
    """MAV_MISSION_RESULT: the type of a MISSION_ACK."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


#: Integer x, y per metre in MAV_FRAME_LOCAL_NED (MISSION_ITEM_INT).
LOCAL_SCALE = 1e4
#: Integer x, y per degree in the global frames (degE7).
DEG_E7 = 1e7


def xy_scale(frame: int) -> float:
    """Integer units of x and y per metre (local NED) or per degree (any other frame)."""
    return LOCAL_SCALE if frame == Frame.LOCAL_NED else DEG_E7


def xy_to_int(value: float, frame: int) -> int:
    """A coordinate in metres or degrees as the item's integer x or y."""
    return round(value * xy_scale(frame))


def xy_of_int(value: int, frame: int) -> float:
    """An item's integer x or y in metres (local NED) or degrees."""
    return value / xy_scale(frame)


SUPPORTED_FRAMES = frozenset(
    {
        Frame.LOCAL_NED,
        # The float frames too: ground stations (MAVProxy, Mission Planner) put them in
        # MISSION_ITEM_INT as well; the integer coordinates mean the same in both.
        Frame.GLOBAL,
        Frame.GLOBAL_RELATIVE_ALT,
        Frame.GLOBAL_INT,
        Frame.GLOBAL_RELATIVE_ALT_INT,
    }
)
SUPPORTED_COMMANDS = frozenset(
    {Command.NAV_WAYPOINT, Command.DO_CHANGE_SPEED, Command.NAV_LOITER_TIME}
)
#: The fastest DO_CHANGE_SPEED an item may carry (m/s): 3x the AUV2000's 1.5 m/s. What the
#: vehicle may fly is lower (the planner's limits).
MAX_SPEED_M_S = 5.0
#: The longest NAV_LOITER_TIME (s): a day, beyond any dive of a battery-powered AUV this size.
MAX_LOITER_S = 86_400.0
#: The largest acceptance radius a NAV_WAYPOINT may ask (m): beyond it "reached" means little.
MAX_ACCEPTANCE_M = 1000.0
INT32_MAX = 2**31 - 1

#: The MAV_MISSION_RESULT for a refusal of each field of an item.
FIELD_ERRORS = {
    "frame": MissionResult.UNSUPPORTED_FRAME,
    "command": MissionResult.UNSUPPORTED,
    "param1": MissionResult.INVALID_PARAM1,
    "param2": MissionResult.INVALID_PARAM2,
    "param3": MissionResult.INVALID_PARAM3,
    "param4": MissionResult.INVALID_PARAM4,
    "x": MissionResult.INVALID_PARAM5_X,
    "y": MissionResult.INVALID_PARAM6_Y,
    "z": MissionResult.INVALID_PARAM7,
}


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT as stored: x, y are integers (degE7, or metres x 1e4 locally)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


@dataclass(frozen=True)
class Refusal:
    """Why a whole mission is refused: the item, its field at fault (a key of FIELD_ERRORS),
    and a sentence for the operator that names the item."""

    seq: int
    field: str
    text: str


def refusal(item: MissionItem) -> Refusal | None:
    """None if the wire can carry ``item`` and the vehicle can read it, else which field is
    wrong and why (``field``: a key of :data:`FIELD_ERRORS`).

    Only what the item's command uses is checked: NaN in a parameter it ignores is the spec's
    "unset". What the vehicle can *fly* is the planner's check of the whole mission.
    """

    def no(field: str, why: str) -> Refusal:
        return Refusal(item.seq, field, f"item {item.seq}: {field} {why}")

    positional = item.command != Command.DO_CHANGE_SPEED
    if item.frame not in SUPPORTED_FRAMES and (positional or item.frame != Frame.MISSION):
        return no("frame", f"{item.frame} is not a frame this vehicle supports")
    if item.command not in SUPPORTED_COMMANDS:
        return no("command", f"{item.command} is not a command this vehicle supports")
    params = (item.param1, item.param2, item.param3, item.param4)
    for k, value in enumerate(params, start=1):
        if math.isinf(value):  # never valid, used or not
            return no(f"param{k}", f"= {value:g} is not a number")
    for field, value in (("x", item.x), ("y", item.y)):
        if abs(value) >= INT32_MAX:
            return no(field, f"= {value} is outside int32")
    if item.command in (Command.NAV_WAYPOINT, Command.NAV_LOITER_TIME):
        if not math.isfinite(item.z):
            return no("z", f"= {item.z:g} is not a depth or altitude")
        if item.frame != Frame.LOCAL_NED:
            if abs(item.x) > 90 * DEG_E7:
                return no("x", f"= {item.x / DEG_E7:g} deg is not a latitude")
            if abs(item.y) > 180 * DEG_E7:
                return no("y", f"= {item.y / DEG_E7:g} deg is not a longitude")
    if item.command == Command.NAV_WAYPOINT and abs(item.param2) > MAX_ACCEPTANCE_M:
        return no("param2", f"acceptance radius {item.param2:g} m is beyond "
                  f"{MAX_ACCEPTANCE_M:g} m")  # fmt: skip
    if item.command == Command.NAV_LOITER_TIME and not 0.0 <= item.param1 <= MAX_LOITER_S:
        return no("param1", f"loiter time {item.param1:g} s is not in 0..{MAX_LOITER_S:g} s")
    if item.command == Command.DO_CHANGE_SPEED and not (
        item.param2 == -1.0 or (math.isfinite(item.param2) and 0.0 < item.param2 <= MAX_SPEED_M_S)
    ):  # -1: no change
        return no("param2", f"speed {item.param2:g} m/s is not -1 (no change) or in "
                  f"(0, {MAX_SPEED_M_S:g}] m/s")  # fmt: skip
    return None


def validate(item: MissionItem) -> MissionResult:
    """ACCEPTED, or the MAV_MISSION_RESULT that says what is wrong with ``item``."""
    why = refusal(item)
    return MissionResult.ACCEPTED if why is None else FIELD_ERRORS[why.field]
