"""The vehicle side of the MAVLink mission protocol, as a pure state machine.

https://mavlink.io/en/services/mission.html: upload (MISSION_COUNT, then MISSION_REQUEST_INT /
MISSION_ITEM_INT item by item, then MISSION_ACK), download (MISSION_REQUEST_LIST, MISSION_COUNT,
MISSION_REQUEST_INT / MISSION_ITEM_INT, MISSION_ACK from the ground), MISSION_CLEAR_ALL and
MISSION_SET_CURRENT. The machine never touches a socket or a clock: :meth:`MissionServer.handle`
takes a message, an opaque ``peer`` (whatever the caller uses to answer, e.g. an address) and
the time, and returns the messages to send with the peer each goes to; :meth:`tick` drives the
item timeouts and retries, which the vehicle side owns during an upload.

Uploads are atomic: items are staged and replace the active mission only once the last one has
arrived, every item is valid, and the whole mission passes the owner's ``check`` (what the
vehicle can fly: speeds, depths, climbs). A check that refuses names the item and the field
at fault (:class:`Refusal`); the upload is then answered with that field's
MAV_MISSION_INVALID_PARAMn and the reason goes to ``events``. An item that arrives out of
order is dropped and the expected one requested again; a duplicate of the previous item is
tolerated. Replies are addressed to
the requester's own system and component ids. Only mission_type MISSION is served; a request
for fences or rally points is answered MAV_MISSION_UNSUPPORTED.

The deprecated float MISSION_ITEM and MISSION_REQUEST are accepted too: an uploader that
answers with MISSION_ITEM is asked for the rest with MISSION_REQUEST, and a MISSION_REQUEST on
download is answered with MISSION_ITEM. Items are stored as MISSION_ITEM_INT holds them.

Coordinates: global frames carry degE7; MAV_FRAME_LOCAL_NED carries metres x 1e4, as the
MISSION_ITEM_INT spec says. MAVProxy (1.8.74) scales local x, y by 1e7 instead, whatever the
frame, so a local-frame plan uploaded from MAVProxy arrives 1000 times too far out: plan local
missions with ``auv-ground`` (or use global frames from MAVProxy). It cannot be told apart on
the wire, so it is documented rather than guessed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.link.codec import mission_current

SUPPORTED_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_LOCAL_NED,
        # The float frames too: ground stations (MAVProxy, Mission Planner) put them in
        # MISSION_ITEM_INT as well; the integer coordinates mean the same in both.
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)
_LOCAL_SCALE, _GLOBAL_SCALE = 1e4, 1e7
SUPPORTED_COMMANDS = frozenset(
    {mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_CMD_NAV_LOITER_TIME}
)
_PARAM_ERRORS = (
    mavlink.MAV_MISSION_INVALID_PARAM1,
    mavlink.MAV_MISSION_INVALID_PARAM2,
    mavlink.MAV_MISSION_INVALID_PARAM3,
    mavlink.MAV_MISSION_INVALID_PARAM4,
)
#: The MAV_MISSION_RESULT for a refusal of each field of an item.
FIELD_ERRORS = {
    "param1": mavlink.MAV_MISSION_INVALID_PARAM1,
    "param2": mavlink.MAV_MISSION_INVALID_PARAM2,
    "param3": mavlink.MAV_MISSION_INVALID_PARAM3,
    "param4": mavlink.MAV_MISSION_INVALID_PARAM4,
    "x": mavlink.MAV_MISSION_INVALID_PARAM5_X,
    "y": mavlink.MAV_MISSION_INVALID_PARAM6_Y,
    "z": mavlink.MAV_MISSION_INVALID_PARAM7,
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

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        return cls(
            seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
            current=int(msg.current), autocontinue=int(msg.autocontinue),
            param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
            param4=float(msg.param4), x=int(msg.x), y=int(msg.y), z=float(msg.z),
        )  # fmt: skip

    @classmethod
    def from_float_message(cls, msg: Any) -> MissionItem:
        """From the deprecated MISSION_ITEM: x, y in degrees (global) or metres (local)."""
        scale = _LOCAL_SCALE if int(msg.frame) == mavlink.MAV_FRAME_LOCAL_NED else _GLOBAL_SCALE
        x, y = float(msg.x), float(msg.y)
        if not (math.isfinite(x) and math.isfinite(y)):
            x = y = math.inf  # refused by validate(): the int fields cannot hold a NaN
        return cls(
            seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
            current=int(msg.current), autocontinue=int(msg.autocontinue),
            param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
            param4=float(msg.param4), x=_to_int(x * scale), y=_to_int(y * scale),
            z=float(msg.z),
        )  # fmt: skip

    def to_float_message(self, target: tuple[int, int]) -> Any:
        """As the deprecated MISSION_ITEM (float32 coordinates: about 1 m of latitude lost)."""
        scale = _LOCAL_SCALE if self.frame == mavlink.MAV_FRAME_LOCAL_NED else _GLOBAL_SCALE
        return mavlink.MAVLink_mission_item_message(
            target[0], target[1], self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4,
            self.x / scale, self.y / scale, self.z, mavlink.MAV_MISSION_TYPE_MISSION,
        )  # fmt: skip

    def to_message(self, target: tuple[int, int]) -> Any:
        return mavlink.MAVLink_mission_item_int_message(
            target[0], target[1], self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x,
            self.y, self.z, mavlink.MAV_MISSION_TYPE_MISSION,
        )  # fmt: skip


@dataclass(frozen=True)
class Refusal:
    """Why a whole mission is refused: the item, its field at fault (a key of FIELD_ERRORS),
    and a sentence for the operator that names the item."""

    seq: int
    field: str
    text: str


MissionCheck = Callable[[tuple[MissionItem, ...]], Refusal | None]

_INT32 = 2**31 - 1


def _to_int(v: float) -> int:
    """A coordinate for the int32 field; out of range (or infinite) becomes int32's edge."""
    if not math.isfinite(v) or abs(v) > _INT32:
        return _INT32 if v > 0 or math.isnan(v) else -_INT32
    return round(v)


def validate(item: MissionItem) -> int:
    """MAV_MISSION_ACCEPTED, or the MAV_MISSION_RESULT that says what is wrong with ``item``."""
    # MAV_FRAME_MISSION: "not a coordinate frame", what QGroundControl gives DO_ commands.
    positional = item.command != mavlink.MAV_CMD_DO_CHANGE_SPEED
    if item.frame not in SUPPORTED_FRAMES and (
        positional or item.frame != mavlink.MAV_FRAME_MISSION
    ):
        return int(mavlink.MAV_MISSION_UNSUPPORTED_FRAME)
    if item.command not in SUPPORTED_COMMANDS:
        return int(mavlink.MAV_MISSION_UNSUPPORTED)
    params = (item.param1, item.param2, item.param3, item.param4)
    for value, error in zip(params, _PARAM_ERRORS, strict=True):
        # NaN is the spec's "unused" for some params; infinities are never valid.
        if math.isinf(value):
            return int(error)
    if abs(item.x) >= _INT32:
        return int(mavlink.MAV_MISSION_INVALID_PARAM5_X)
    if abs(item.y) >= _INT32:
        return int(mavlink.MAV_MISSION_INVALID_PARAM6_Y)
    if item.command in (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_TIME):
        if not math.isfinite(item.z):
            return int(mavlink.MAV_MISSION_INVALID_PARAM7)
        if item.frame != mavlink.MAV_FRAME_LOCAL_NED:
            if abs(item.x) > 900_000_000:
                return int(mavlink.MAV_MISSION_INVALID_PARAM5_X)
            if abs(item.y) > 1_800_000_000:
                return int(mavlink.MAV_MISSION_INVALID_PARAM6_Y)
    if item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and not (
        item.param2 == -1.0 or (math.isfinite(item.param2) and 0.0 < item.param2 <= 5.0)
    ):  # -1: no change
        return int(mavlink.MAV_MISSION_INVALID_PARAM2)
    return int(mavlink.MAV_MISSION_ACCEPTED)


@dataclass
class _Upload:
    peer: Any
    ids: tuple[int, int]
    count: int
    items: list[MissionItem]
    sent_at: float
    retries: int = 0
    float_items: bool = False  # the ground answers with the deprecated MISSION_ITEM


@dataclass
class _Download:
    peer: Any
    ids: tuple[int, int]


Out = list[tuple[Any, Any]]  # (message, peer)


class MissionServer:
    """The vehicle's mission store and protocol (module docstring)."""

    def __init__(
        self,
        *,
        capacity: int = 1000,
        item_timeout_s: float = 1.5,
        retries: int = 5,
        mission: tuple[MissionItem, ...] = (),
        check: MissionCheck | None = None,
    ) -> None:
        self.capacity, self.item_timeout_s, self.retries = capacity, item_timeout_s, retries
        self.check = check
        self.mission: tuple[MissionItem, ...] = mission
        self.current = 0
        self.upload: _Upload | None = None
        self.download: _Download | None = None
        self.events: list[str] = []  # what happened, for STATUSTEXT and logs

    @staticmethod
    def _ids(msg: Any) -> tuple[int, int]:
        return int(msg.get_srcSystem()), int(msg.get_srcComponent())

    @staticmethod
    def _ack(ids: tuple[int, int], result: int) -> Any:
        return mavlink.MAVLink_mission_ack_message(
            ids[0], ids[1], result, mavlink.MAV_MISSION_TYPE_MISSION
        )

    @staticmethod
    def _request(ids: tuple[int, int], seq: int, float_items: bool = False) -> Any:
        kind = (mavlink.MAVLink_mission_request_message if float_items
                else mavlink.MAVLink_mission_request_int_message)  # fmt: skip
        return kind(ids[0], ids[1], seq, mavlink.MAV_MISSION_TYPE_MISSION)

    def handle(self, msg: Any, peer: Any, now: float) -> Out:
        """React to one ground message; return the replies, each with its peer."""
        kind = msg.get_type()
        ids = self._ids(msg)
        mission_type = getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION)
        if kind in (
            "MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL",
        ) and mission_type != mavlink.MAV_MISSION_TYPE_MISSION:  # fmt: skip
            return [(mavlink.MAVLink_mission_ack_message(
                ids[0], ids[1], mavlink.MAV_MISSION_UNSUPPORTED, mission_type), peer)]  # fmt: skip
        if kind == "MISSION_COUNT":
            return self._start_upload(int(msg.count), ids, peer, now)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._item(msg, ids, peer, now)
        if kind == "MISSION_REQUEST_LIST":
            self.download = _Download(peer, ids)
            count = mavlink.MAVLink_mission_count_message(
                ids[0], ids[1], len(self.mission), mavlink.MAV_MISSION_TYPE_MISSION
            )
            return [(count, peer)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)
            if 0 <= seq < len(self.mission):
                item = self.mission[seq]
                out = item.to_message(ids) if kind == "MISSION_REQUEST_INT" else (
                    item.to_float_message(ids))  # fmt: skip
                return [(out, peer)]
            return [(self._ack(ids, mavlink.MAV_MISSION_INVALID_SEQUENCE), peer)]
        if kind == "MISSION_ACK" and self.download is not None:
            self.download = None
            return []
        if kind == "MISSION_CLEAR_ALL":
            self.mission, self.current, self.upload = (), 0, None
            self.events.append("mission cleared")
            return [(self._ack(ids, mavlink.MAV_MISSION_ACCEPTED), peer)]
        if kind == "MISSION_SET_CURRENT":
            seq = int(msg.seq)
            if not 0 <= seq < len(self.mission):
                return [(self._ack(ids, mavlink.MAV_MISSION_INVALID_SEQUENCE), peer)]
            self.current = seq
            return [(mission_current(seq, len(self.mission)), peer)]
        return []

    def _start_upload(self, count: int, ids: tuple[int, int], peer: Any, now: float) -> Out:
        if count > self.capacity:
            self.events.append(f"upload of {count} items refused: capacity {self.capacity}")
            return [(self._ack(ids, mavlink.MAV_MISSION_NO_SPACE), peer)]
        if count == 0:
            self.mission, self.current, self.upload = (), 0, None
            self.events.append("mission cleared (an empty upload)")
            return [(self._ack(ids, mavlink.MAV_MISSION_ACCEPTED), peer)]
        # A new MISSION_COUNT restarts the upload (the ground resending it, or a new one).
        self.upload = _Upload(peer, ids, count, [], now)
        return [(self._request(ids, 0), peer)]

    def _item(self, msg: Any, ids: tuple[int, int], peer: Any, now: float) -> Out:
        up = self.upload
        if up is None or ids != up.ids:
            return []  # not part of an upload we run: ignore, never corrupt the active one
        if getattr(msg, "mission_type", 0) != mavlink.MAV_MISSION_TYPE_MISSION:
            return []
        float_item = msg.get_type() == "MISSION_ITEM"
        up.float_items = float_item
        expected = len(up.items)
        seq = int(msg.seq)
        if seq != expected:
            if seq == expected - 1:
                return []  # a duplicate of the last item: tolerated
            up.sent_at = now
            return [(self._request(ids, expected, float_item), peer)]  # out of order: ask again
        item = MissionItem.from_float_message(msg) if float_item else MissionItem.from_message(msg)
        result = validate(item)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self.upload = None
            self.events.append(f"upload refused: item {seq} (MAV_MISSION_RESULT {result})")
            return [(self._ack(ids, result), peer)]
        up.items.append(item)
        up.retries, up.sent_at = 0, now
        if len(up.items) < up.count:
            return [(self._request(ids, len(up.items), float_item), peer)]
        self.upload = None
        refusal = self.check(tuple(up.items)) if self.check is not None else None
        if refusal is not None:
            result = int(FIELD_ERRORS.get(refusal.field, mavlink.MAV_MISSION_ERROR))
            self.events.append(f"upload refused: {refusal.text} (MAV_MISSION_RESULT {result}); "
                               "mission unchanged")  # fmt: skip
            return [(self._ack(ids, result), peer)]
        self.mission, self.current = tuple(up.items), 0
        self.events.append(f"mission of {len(self.mission)} items accepted")
        return [(self._ack(ids, mavlink.MAV_MISSION_ACCEPTED), peer)]

    def tick(self, now: float) -> Out:
        """Re-request a late item; give the upload up after ``retries`` (the old mission stays)."""
        up = self.upload
        if up is None or now - up.sent_at < self.item_timeout_s:
            return []
        if up.retries >= self.retries:
            self.upload = None
            self.events.append(f"upload timed out at item {len(up.items)}: mission unchanged")
            return [(self._ack(up.ids, mavlink.MAV_MISSION_OPERATION_CANCELLED), up.peer)]
        up.retries += 1
        up.sent_at = now
        return [(self._request(up.ids, len(up.items), up.float_items), up.peer)]
