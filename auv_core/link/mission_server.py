"""The vehicle side of the MAVLink mission protocol, as a pure state machine.

https://mavlink.io/en/services/mission.html: upload (MISSION_COUNT, then MISSION_REQUEST_INT /
MISSION_ITEM_INT item by item, then MISSION_ACK), download (MISSION_REQUEST_LIST, MISSION_COUNT,
MISSION_REQUEST_INT / MISSION_ITEM_INT, MISSION_ACK from the ground), MISSION_CLEAR_ALL and
MISSION_SET_CURRENT. The machine never touches a socket or a clock: :meth:`MissionServer.handle`
takes a message, an opaque ``peer`` (whatever the caller uses to answer, e.g. an address) and
the time, and returns the messages to send with the peer each goes to, and the typed changes
(:data:`MissionChange`) for the vehicle; :meth:`tick` drives the item timeouts and retries,
which the vehicle side owns during an upload.

Changes, for the owner to apply (controller_service/node.py routes them to the autopilot):
:class:`MissionReplaced` when an upload is accepted, :class:`MissionCleared` on
MISSION_CLEAR_ALL or an empty upload, :class:`CurrentSet` on MISSION_SET_CURRENT. The current
item is not kept here: its owner (the autopilot) answers MISSION_SET_CURRENT with
MISSION_CURRENT, since only it knows the item and the mission's state. ``events`` are
(MAV_SEVERITY, text) for STATUSTEXT and logs; nothing depends on their wording.

Uploads are atomic: items are staged and replace the active mission only once the last one has
arrived, every item is valid (auv_core/mission/items.py, ``validate``), and the whole mission
passes the owner's ``check`` (what the vehicle can fly: speeds, depths, climbs). A check that
refuses names the item and the field at fault (:class:`Refusal`); the upload is then answered
with that field's MAV_MISSION_INVALID_PARAMn and the reason goes to ``events``. An item that
arrives out of order is dropped and the expected one requested again; a duplicate of the
previous item is tolerated, and re-requests the expected one if the last request is older
than ``item_timeout_s / 10`` (the ground resends what it sent last when it hears nothing: the
request may be what was lost). Replies are addressed to the requester's own system and
component ids.

On a lossy or shared link (issue 14): one upload runs at a time, owned by its peer (address
and ids). A MISSION_COUNT from the owner with the same count is a resend, not a new upload:
the items already staged stay and the expected one is requested. Another peer is told
MAV_MISSION_DENIED (busy) unless the running upload has stalled (no item for
``item_timeout_s``), which it then replaces: the answer to the busy peer is MAV_MISSION_ERROR
("not accepting mission commands right now": try again), not DENIED, which :meth:`refuse`
keeps for a partner that may not write at all. Starting uploads is rate-limited per peer
(``starts_per_s``, a burst of ``starts_burst``); a start over the limit is answered ERROR too. The
owner cancels with MISSION_ACK OPERATION_CANCELLED. If the final MISSION_ACK is lost, the
ground resends the last item, and is answered with the same ACK again. A MISSION_CLEAR_ALL
from another peer does not cancel an upload it does not own. The item timeouts and retries
count from the owner's last message, so an upload is given up only when its owner falls
silent. Only mission_type MISSION is served; a request for fences or rally points is answered
MAV_MISSION_UNSUPPORTED.

The deprecated float MISSION_ITEM and MISSION_REQUEST are accepted too: an uploader that
answers with MISSION_ITEM is asked for the rest with MISSION_REQUEST, and a MISSION_REQUEST on
download is answered with MISSION_ITEM. Items are stored as MISSION_ITEM_INT holds them
(auv_core/link/codec.py converts).

Coordinates: global frames carry degE7; MAV_FRAME_LOCAL_NED carries metres x 1e4, as the
MISSION_ITEM_INT spec says. MAVProxy (1.8.74) scales local x, y by 1e7 instead, whatever the
frame, so a local-frame plan uploaded from MAVProxy arrives 1000 times too far out: plan local
missions with ``auv-ground`` (or use global frames from MAVProxy). It cannot be told apart on
the wire, so it is documented rather than guessed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.link.access import RateLimit
from auv_core.link.codec import (
    command_name,
    decode_mission_item,
    decode_mission_item_float,
    encode_mission_item,
    encode_mission_item_float,
)
from auv_core.mission import items as _items
from auv_core.mission.items import FIELD_ERRORS, MissionItem, MissionResult, Refusal

MissionCheck = Callable[[tuple[MissionItem, ...]], Refusal | None]
WARNING, INFO = mavlink.MAV_SEVERITY_WARNING, mavlink.MAV_SEVERITY_INFO


@dataclass(frozen=True)
class MissionReplaced:
    """An upload was accepted: ``items`` are the active mission now."""

    items: tuple[MissionItem, ...]


@dataclass(frozen=True)
class MissionCleared:
    """The active mission was cleared (MISSION_CLEAR_ALL, or an upload of no items)."""


@dataclass(frozen=True)
class CurrentSet:
    """The ground asked for item ``seq`` (an item of the active mission) to be the current one."""

    seq: int


MissionChange = MissionReplaced | MissionCleared | CurrentSet
Out = list[tuple[Any, Any]]  # (message, peer)


class Handled(NamedTuple):
    """What :meth:`MissionServer.handle` makes of one message."""

    out: Out  # the replies, each with its peer
    changes: tuple[MissionChange, ...] = ()


@dataclass
class _Upload:
    peer: Any
    ids: tuple[int, int]
    count: int
    items: list[MissionItem]
    sent_at: float  # when the expected item was last requested
    progress_at: float  # when the upload began or last took an item
    retries: int = 0
    float_items: bool = False  # the ground answers with the deprecated MISSION_ITEM

    def owned_by(self, peer: Any, ids: tuple[int, int]) -> bool:
        return bool(peer == self.peer and ids == self.ids)


@dataclass(frozen=True)
class _Finished:
    """The last upload's end, to answer the resent last item of a ground whose ACK was lost."""

    peer: Any
    ids: tuple[int, int]
    count: int
    result: int


@dataclass
class _Download:
    peer: Any
    ids: tuple[int, int]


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
        starts_per_s: float = 0.5,
        starts_burst: float = 4.0,
    ) -> None:
        self.capacity, self.item_timeout_s, self.retries = capacity, item_timeout_s, retries
        self.check = check
        self.mission: tuple[MissionItem, ...] = mission  # what a download returns
        self.upload: _Upload | None = None
        self.download: _Download | None = None
        self.finished: _Finished | None = None
        self.starts: RateLimit[Any] = RateLimit(per_s=starts_per_s, burst=starts_burst)
        self.events: list[tuple[int, str]] = []  # (MAV_SEVERITY, text): for STATUSTEXT and logs

    @staticmethod
    def _ids(msg: Any) -> tuple[int, int]:
        return int(msg.get_srcSystem()), int(msg.get_srcComponent())

    @staticmethod
    def _ack(ids: tuple[int, int], result: int) -> Any:
        return mavlink.MAVLink_mission_ack_message(
            ids[0], ids[1], int(result), mavlink.MAV_MISSION_TYPE_MISSION
        )

    @staticmethod
    def _request(ids: tuple[int, int], seq: int, float_items: bool = False) -> Any:
        kind = (mavlink.MAVLink_mission_request_message if float_items
                else mavlink.MAVLink_mission_request_int_message)  # fmt: skip
        return kind(ids[0], ids[1], seq, mavlink.MAV_MISSION_TYPE_MISSION)

    def refuse(self, msg: Any, peer: Any) -> Out:
        """The answer to a mission write its receiver will not take (e.g. unsigned): DENIED."""
        return [(self._ack(self._ids(msg), MissionResult.DENIED), peer)]

    def handle(self, msg: Any, peer: Any, now: float) -> Handled:
        """React to one ground message: the replies, each with its peer, and the changes."""
        kind = msg.get_type()
        ids = self._ids(msg)
        mission_type = getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION)
        if kind in (
            "MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL",
        ) and mission_type != mavlink.MAV_MISSION_TYPE_MISSION:  # fmt: skip
            return Handled([(mavlink.MAVLink_mission_ack_message(
                ids[0], ids[1], MissionResult.UNSUPPORTED, mission_type), peer)])  # fmt: skip
        up = self.upload
        if up is not None and up.owned_by(peer, ids):
            up.retries = 0  # the owner is there: the item timeouts count from now on
        if kind == "MISSION_COUNT":
            return self._start_upload(int(msg.count), ids, peer, now)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._item(msg, ids, peer, now)
        if kind == "MISSION_REQUEST_LIST":
            self.download = _Download(peer, ids)
            count = mavlink.MAVLink_mission_count_message(
                ids[0], ids[1], len(self.mission), mavlink.MAV_MISSION_TYPE_MISSION
            )
            return Handled([(count, peer)])
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)
            if 0 <= seq < len(self.mission):
                item = self.mission[seq]
                out = encode_mission_item(item, ids) if kind == "MISSION_REQUEST_INT" else (
                    encode_mission_item_float(item, ids))  # fmt: skip
                return Handled([(out, peer)])
            return Handled([(self._ack(ids, MissionResult.INVALID_SEQUENCE), peer)])
        if kind == "MISSION_ACK" and up is not None and up.owned_by(peer, ids):
            if int(msg.type) == MissionResult.OPERATION_CANCELLED:
                self.upload = None
                self.events.append((INFO, f"upload cancelled by the ground at item "
                                          f"{len(up.items)}: mission unchanged"))  # fmt: skip
            return Handled([])
        if kind == "MISSION_ACK" and self.download is not None:
            self.download = None
            return Handled([])
        if kind == "MISSION_CLEAR_ALL":
            if up is not None and up.owned_by(peer, ids):
                self.upload = None
            self.mission = ()
            self.events.append((INFO, "mission cleared"))
            return Handled([(self._ack(ids, MissionResult.ACCEPTED), peer)], (MissionCleared(),))
        if kind == "MISSION_SET_CURRENT":
            seq = int(msg.seq)
            if not 0 <= seq < len(self.mission):
                return Handled([(self._ack(ids, MissionResult.INVALID_SEQUENCE), peer)])
            return Handled([], (CurrentSet(seq),))  # the owner answers with MISSION_CURRENT
        return Handled([])

    def _start_upload(self, count: int, ids: tuple[int, int], peer: Any, now: float) -> Handled:
        if count > self.capacity:
            self.events.append((INFO, f"upload of {count} items refused: capacity "
                                      f"{self.capacity}"))  # fmt: skip
            return Handled([(self._ack(ids, MissionResult.NO_SPACE), peer)])
        up = self.upload
        if up is not None and up.owned_by(peer, ids) and count == up.count:
            # The ground resending its count: keep what is staged, ask for what is missing.
            return Handled(self._rerequest(up, now, min_gap_s=0.0))
        if up is not None and not up.owned_by(peer, ids):
            if now - up.progress_at < self.item_timeout_s:
                return self._busy(ids, peer, "another station's upload is running")
            self.events.append((INFO, f"stalled upload at item {len(up.items)} given up for "
                                      "another station's"))  # fmt: skip
        if not self.starts.allow(peer, now):
            return self._busy(ids, peer, "too many uploads started from this station")
        self.finished = None
        if count == 0:
            self.mission, self.upload = (), None
            self.events.append((INFO, "mission cleared (an empty upload)"))
            return Handled([(self._ack(ids, MissionResult.ACCEPTED), peer)], (MissionCleared(),))
        # A new count from the owner (another size) is a new upload.
        self.upload = _Upload(peer, ids, count, [], now, now)
        return Handled([(self._request(ids, 0), peer)])

    def _busy(self, ids: tuple[int, int], peer: Any, why: str) -> Handled:
        self.events.append((WARNING, f"mission upload refused for now: {why}"))
        return Handled([(self._ack(ids, MissionResult.ERROR), peer)])

    def _rerequest(self, up: _Upload, now: float, *, min_gap_s: float) -> Out:
        """Ask the owner again for the expected item, unless asked less than ``min_gap_s`` ago."""
        if now - up.sent_at < min_gap_s:
            return []
        up.sent_at = now
        return [(self._request(up.ids, len(up.items), up.float_items), up.peer)]

    def _finish(self, up: _Upload, result: int) -> Out:
        self.upload = None
        self.finished = _Finished(up.peer, up.ids, up.count, int(result))
        return [(self._ack(up.ids, result), up.peer)]

    def _item(self, msg: Any, ids: tuple[int, int], peer: Any, now: float) -> Handled:
        up = self.upload
        seq = int(msg.seq)
        done = self.finished
        resent_last = done is not None and (done.peer, done.ids, done.count - 1) == (peer, ids, seq)
        if done is not None and resent_last and (up is None or not up.owned_by(peer, ids)):
            return Handled([(self._ack(ids, done.result), peer)])  # its ACK was lost: again
        if up is None or not up.owned_by(peer, ids):
            return Handled([])  # not part of an upload we run: never corrupt the active one
        if getattr(msg, "mission_type", 0) != mavlink.MAV_MISSION_TYPE_MISSION:
            return Handled([])
        float_item = msg.get_type() == "MISSION_ITEM"
        up.float_items = float_item
        expected = len(up.items)
        if seq != expected:
            # A duplicate of the last item is tolerated; anything else is out of order.
            gap = self.item_timeout_s / 10.0 if seq == expected - 1 else 0.0
            return Handled(self._rerequest(up, now, min_gap_s=gap))
        item = decode_mission_item_float(msg) if float_item else decode_mission_item(msg)
        bad = _items.refusal(item, command_name)
        if bad is not None:
            result = FIELD_ERRORS[bad.field]
            self.events.append((WARNING, f"upload refused: {bad.text} (MAV_MISSION_RESULT "
                                         f"{int(result)}); mission unchanged"))  # fmt: skip
            return Handled(self._finish(up, result))
        up.items.append(item)
        up.retries, up.sent_at, up.progress_at = 0, now, now
        if len(up.items) < up.count:
            return Handled([(self._request(ids, len(up.items), float_item), peer)])
        refusal = self.check(tuple(up.items)) if self.check is not None else None
        if refusal is not None:
            result = FIELD_ERRORS.get(refusal.field, MissionResult.ERROR)
            self.events.append((WARNING, f"upload refused: {refusal.text} (MAV_MISSION_RESULT "
                                         f"{int(result)}); mission unchanged"))  # fmt: skip
            return Handled(self._finish(up, result))
        self.mission = tuple(up.items)
        self.events.append((INFO, f"mission of {len(self.mission)} items accepted"))
        return Handled(self._finish(up, MissionResult.ACCEPTED),
                       (MissionReplaced(self.mission),))  # fmt: skip

    def tick(self, now: float) -> Out:
        """Re-request a late item; give the upload up after ``retries`` (the old mission stays).

        Nothing changes the mission here, so only replies come back."""
        up = self.upload
        if up is None or now - up.sent_at < self.item_timeout_s:
            return []
        if up.retries >= self.retries:
            self.upload = None
            self.events.append((INFO, f"upload timed out at item {len(up.items)}: mission "
                                      "unchanged"))  # fmt: skip
            return [(self._ack(up.ids, MissionResult.OPERATION_CANCELLED), up.peer)]
        up.retries += 1
        return self._rerequest(up, now, min_gap_s=0.0)
