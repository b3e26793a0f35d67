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
from collections.abc import Callable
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
    """MAV_CMD values of the commands a mission may hold (the planner says what each does)."""

    NAV_WAYPOINT = 16  # param1: hold (s, ignored), param2: acceptance radius (m), param4: yaw
    NAV_LOITER_UNLIM = 17  # param3: orbit radius (m; sign: direction, 0: the hold radius)
    NAV_LOITER_TURNS = 18  # param1: turns, param3: radius as above
    NAV_LOITER_TIME = 19  # param1: seconds, param3: radius as above
    NAV_RETURN_TO_LAUNCH = 20
    NAV_DELAY = 93  # param1: seconds (-1: use the time of day in params 2-4, refused)
    DO_JUMP = 177  # param1: the item to jump to, param2: how many times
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
#: The commands whose item is a point (x, y, z) of the path.
POSITIONAL_COMMANDS = frozenset(
    {Command.NAV_WAYPOINT, Command.NAV_LOITER_UNLIM, Command.NAV_LOITER_TURNS,
     Command.NAV_LOITER_TIME}
)  # fmt: skip
#: The orbits: a loiter round the item's point (param3 its radius).
LOITER_COMMANDS = frozenset(
    {Command.NAV_LOITER_UNLIM, Command.NAV_LOITER_TURNS, Command.NAV_LOITER_TIME}
)
SUPPORTED_COMMANDS = POSITIONAL_COMMANDS | {
    Command.NAV_RETURN_TO_LAUNCH, Command.NAV_DELAY, Command.DO_JUMP, Command.DO_CHANGE_SPEED
}  # fmt: skip
#: The fastest DO_CHANGE_SPEED an item may carry (m/s): 3x the AUV2000's 1.5 m/s. What the
#: vehicle may fly is lower (the planner's limits).
MAX_SPEED_M_S = 5.0
#: The longest NAV_LOITER_TIME or NAV_DELAY (s): a day, beyond any dive of a battery-powered
#: AUV this size.
MAX_LOITER_S = 86_400.0
#: The most turns a NAV_LOITER_TURNS may ask: at 1 m/s on the 30 m hold radius, 22 days.
MAX_TURNS = 10_000.0
#: The widest orbit a loiter may ask (m).
MAX_ORBIT_RADIUS_M = 1000.0
#: The most times a DO_JUMP may repeat (the planner also caps the whole expanded mission:
#: auv_core/mission/planner.py, MAX_FLOWN_ITEMS).
MAX_JUMP_REPEAT = 1000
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


def _whole(value: float) -> bool:
    return math.isfinite(value) and value == math.floor(value)


def refusal(item: MissionItem, command_name: Callable[[int], str | None] | None = None,
            ) -> Refusal | None:  # fmt: skip
    """None if the wire can carry ``item`` and the vehicle can read it, else which field is
    wrong and why (``field``: a key of :data:`FIELD_ERRORS`).

    Only what the item's command uses is checked: NaN in a parameter it ignores is the spec's
    "unset". What the vehicle can *fly* is the planner's check of the whole mission.
    ``command_name``: MAVLink's name of a command number (the wire knows them all:
    auv_core/link/codec.py), so that a refused command is named, not only numbered.
    """

    def no(field: str, why: str) -> Refusal:
        return Refusal(item.seq, field, f"item {item.seq}: {field} {why}")

    positional = item.command in POSITIONAL_COMMANDS
    if item.command not in SUPPORTED_COMMANDS:
        name = command_name(item.command) if command_name is not None else None
        named = f"{item.command} ({name})" if name else f"{item.command}"
        return no("command", f"{named} is not a command this vehicle supports")
    if item.frame not in SUPPORTED_FRAMES and (positional or item.frame != Frame.MISSION):
        return no("frame", f"{item.frame} is not a frame this vehicle supports")
    params = (item.param1, item.param2, item.param3, item.param4)
    for k, value in enumerate(params, start=1):
        if math.isinf(value):  # never valid, used or not
            return no(f"param{k}", f"= {value:g} is not a number")
    for field, value in (("x", item.x), ("y", item.y)):
        if abs(value) >= INT32_MAX:
            return no(field, f"= {value} is outside int32")
    if positional:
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
    if item.command in (Command.NAV_LOITER_TIME, Command.NAV_DELAY) and not (
        0.0 <= item.param1 <= MAX_LOITER_S
    ):
        if item.command == Command.NAV_DELAY and item.param1 == -1.0:
            return no("param1", "-1 asks to wait until a time of day (params 2-4): this "
                      "vehicle keeps no time of day; give the delay in seconds")  # fmt: skip
        return no("param1", f"loiter time {item.param1:g} s is not in 0..{MAX_LOITER_S:g} s")
    if item.command == Command.NAV_DELAY:
        for k, value in ((2, item.param2), (3, item.param3), (4, item.param4)):
            if not (math.isnan(value) or value == -1.0):  # -1 or NaN: unused
                return no(f"param{k}", f"= {value:g}: a delay until a time of day is not "
                          "supported (params 2-4 must be -1); give it in seconds")  # fmt: skip
    if item.command == Command.NAV_LOITER_TURNS and not 0.0 < item.param1 <= MAX_TURNS:
        return no("param1", f"{item.param1:g} turns is not in (0, {MAX_TURNS:g}]")
    if item.command in LOITER_COMMANDS and not (
        math.isnan(item.param3) or abs(item.param3) <= MAX_ORBIT_RADIUS_M
    ):
        return no("param3", f"orbit radius {item.param3:g} m is beyond "
                  f"{MAX_ORBIT_RADIUS_M:g} m")  # fmt: skip
    if item.command == Command.DO_JUMP:
        if not (_whole(item.param1) and 0.0 <= item.param1 < INT32_MAX):
            return no("param1", f"= {item.param1:g} is not an item number")
        if item.param2 == -1.0:
            return no("param2", "-1 repeats for ever: this vehicle flies only missions that "
                      f"end; give a count up to {MAX_JUMP_REPEAT}")  # fmt: skip
        if not (_whole(item.param2) and 0.0 <= item.param2 <= MAX_JUMP_REPEAT):
            return no("param2", f"repeat count {item.param2:g} is not a whole number in "
                      f"0..{MAX_JUMP_REPEAT}")  # fmt: skip
    if item.command == Command.DO_CHANGE_SPEED and not (
        item.param2 == -1.0 or (math.isfinite(item.param2) and 0.0 < item.param2 <= MAX_SPEED_M_S)
    ):  # -1: no change
        return no("param2", f"speed {item.param2:g} m/s is not -1 (no change) or in "
                  f"(0, {MAX_SPEED_M_S:g}] m/s")  # fmt: skip
    return None


def validate(item: MissionItem,
             command_name: Callable[[int], str | None] | None = None) -> MissionResult:  # fmt: skip
    """ACCEPTED, or the MAV_MISSION_RESULT that says what is wrong with ``item``."""
    why = refusal(item, command_name)
    return MissionResult.ACCEPTED if why is None else FIELD_ERRORS[why.field]
