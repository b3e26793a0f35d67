"""The ground side of the mission protocol: upload, download and clear over an endpoint.

The ground station answers the vehicle's requests; the vehicle owns the item timeouts during
an upload, so the client only resends MISSION_COUNT (or MISSION_REQUEST_LIST) when nothing at
all came back, and gives up with :class:`MissionTransferError` after ``timeout_s``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.link.codec import decode_mission_item, encode_mission_item
from auv_core.link.endpoint import Endpoint
from auv_core.mission.items import MissionItem

VEHICLE = (0, 0)  # broadcast: a connected endpoint reaches one vehicle, whatever its id
_RESULT_NAMES = {v: k for k, v in vars(mavlink).items() if k.startswith("MAV_MISSION_") and
                 isinstance(v, int) and k[12:13].isalpha() and "TYPE" not in k}  # fmt: skip


class MissionTransferError(RuntimeError):
    """An upload, download or clear failed; the message says how."""


def result_name(code: int) -> str:
    return _RESULT_NAMES.get(code, str(code))


def upload(ep: Endpoint, items: Sequence[MissionItem], *, timeout_s: float = 10.0) -> None:
    """Send ``items`` (seq 0..n-1) to the vehicle; raise unless it answers ACCEPTED."""
    count = mavlink.MAVLink_mission_count_message(*VEHICLE, len(items), 0)
    ep.send(count)
    deadline = last = time.monotonic()
    deadline += timeout_s
    while time.monotonic() < deadline:
        for msg, _ in ep.poll(0.1):
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                seq = int(msg.seq)
                if not 0 <= seq < len(items):
                    raise MissionTransferError(f"the vehicle asked for item {seq} of {len(items)}")
                ep.send(encode_mission_item(items[seq], VEHICLE))
                last = time.monotonic()
                deadline = last + timeout_s
            elif kind == "MISSION_ACK":
                if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                    raise MissionTransferError(f"upload refused: {result_name(int(msg.type))}")
                return
        if time.monotonic() - last > 1.5:
            ep.send(count)  # nothing came back at all: the count may have been lost
            last = time.monotonic()
    raise MissionTransferError(f"no answer from the vehicle within {timeout_s:g} s")


def download(ep: Endpoint, *, timeout_s: float = 10.0) -> list[MissionItem]:
    """The vehicle's active mission, requested item by item."""
    ep.send(mavlink.MAVLink_mission_request_list_message(*VEHICLE, 0))
    count: int | None = None
    items: list[MissionItem] = []
    deadline = time.monotonic() + timeout_s
    last = time.monotonic()
    while time.monotonic() < deadline:
        if count is not None and len(items) == count:
            ep.send(mavlink.MAVLink_mission_ack_message(*VEHICLE, mavlink.MAV_MISSION_ACCEPTED, 0))
            return items
        got = False
        for msg, _ in ep.poll(0.1):
            kind = msg.get_type()
            if kind == "MISSION_COUNT" and count is None:
                count, got = int(msg.count), True
            elif kind == "MISSION_ITEM_INT" and count is not None and msg.seq == len(items):
                items.append(decode_mission_item(msg))
                got = True
        now = time.monotonic()
        if count is None:
            if now - last > 1.5:
                ep.send(mavlink.MAVLink_mission_request_list_message(*VEHICLE, 0))
                last = now
        elif len(items) < count and (got or now - last > 0.5):
            ep.send(mavlink.MAVLink_mission_request_int_message(*VEHICLE, len(items), 0))
            last = now
    raise MissionTransferError(f"download incomplete after {timeout_s:g} s")


def clear(ep: Endpoint, *, timeout_s: float = 5.0) -> None:
    ep.send(mavlink.MAVLink_mission_clear_all_message(*VEHICLE, 0))
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for msg, _ in ep.poll(0.1):
            if msg.get_type() == "MISSION_ACK":
                if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                    raise MissionTransferError(f"clear refused: {result_name(int(msg.type))}")
                return
    raise MissionTransferError(f"no answer from the vehicle within {timeout_s:g} s")
