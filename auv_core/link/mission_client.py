"""The ground side of the mission protocol: upload, download and clear over an endpoint.

Made for lossy links (issue 14). Each transfer has one overall deadline, ``timeout_s``, which
nothing extends; past it :class:`MissionTransferError` says how far it got.

- Upload: the vehicle asks for each item and owns the item timeouts. MISSION_COUNT is resent
  only until the vehicle's first request arrives; after that the client never sends it again
  (a new count would be a new upload). A vehicle busy with another station's upload answers
  the count MAV_MISSION_ERROR: the count is offered again until it is taken or the deadline
  passes. When nothing comes back for a while (:class:`Patience`: four round trips as
  measured on this link, within ``RESEND_MIN_S`` and ``RESEND_S``) it resends the
  item it sent last, which the vehicle takes if it was lost, or answers with a request for the
  next one (or, after the last item, with its ACK again) if the reply was lost. Uploads are
  atomic on the vehicle, so a failed one leaves its mission as it was; the client says so, and
  cancels the vehicle's partial upload (MISSION_ACK OPERATION_CANCELLED) on its way out.
- Download: the count, then the missing items requested ``BATCH`` at a time in one datagram,
  and re-requested when the link goes quiet, whatever order they come back in.
- Clear: MISSION_CLEAR_ALL resent until its ACK arrives. Clearing twice is clearing once, so a
  lost ACK costs one resend, not a false failure.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.link.codec import decode_mission_item, encode_mission_item
from auv_core.link.endpoint import Endpoint
from auv_core.mission.items import MissionItem

VEHICLE = (0, 0)  # broadcast: a connected endpoint reaches one vehicle, whatever its id
RESEND_S = 0.5  # a transfer that hears nothing for this long sends its last message again
RESEND_MIN_S = 0.15  # an upload on a fast link resends sooner, but never sooner than this
QUIET_S = 0.3  # a download that hears nothing for this long re-requests what is missing
BATCH = 10  # items requested per datagram in a download
_RESULT_NAMES = {v: k for k, v in vars(mavlink).items() if k.startswith("MAV_MISSION_") and
                 isinstance(v, int) and k[12:13].isalpha() and "TYPE" not in k}  # fmt: skip
_ACCEPTED = int(mavlink.MAV_MISSION_ACCEPTED)
_BUSY = int(mavlink.MAV_MISSION_ERROR)  # "not accepting mission commands right now"


class MissionTransferError(RuntimeError):
    """An upload, download or clear failed; the message says how."""


def result_name(code: int) -> str:
    return _RESULT_NAMES.get(code, str(code))


def _for_me(ep: Endpoint, msg: Any) -> bool:
    """A mission reply addressed to this ground station (or broadcast)."""
    return int(getattr(msg, "target_system", 0)) in (0, ep.sysid) and int(
        getattr(msg, "mission_type", 0)
    ) == int(mavlink.MAV_MISSION_TYPE_MISSION)


class Patience:
    """How long an upload waits for an answer before it resends: four round trips, from a
    smoothed estimate of the time between an item sent and the next request, clamped to
    [RESEND_MIN_S, RESEND_S] (a lost round trip costs little on a fast link, and a slow radio
    is not flooded with resends)."""

    def __init__(self) -> None:
        self.rtt_s: float | None = None

    def heard(self, round_trip_s: float) -> None:
        self.rtt_s = round_trip_s if self.rtt_s is None else 0.8 * self.rtt_s + 0.2 * round_trip_s

    @property
    def wait_s(self) -> float:
        if self.rtt_s is None:
            return RESEND_S
        return min(RESEND_S, max(RESEND_MIN_S, 4.0 * self.rtt_s))


def upload(ep: Endpoint, items: Sequence[MissionItem], *, timeout_s: float = 60.0) -> None:
    """Send ``items`` (seq 0..n-1) to the vehicle; raise unless it answers ACCEPTED."""
    n = len(items)
    last: Any = mavlink.MAVLink_mission_count_message(*VEHICLE, n, 0)
    ep.send(last)
    start = sent_at = time.monotonic()
    asked = 0  # items the vehicle has asked for so far (the highest seq + 1)
    busy = resent = False
    patience = Patience()
    while (now := time.monotonic()) < start + timeout_s:
        for msg, _ in ep.poll(min(0.05, max(0.0, start + timeout_s - now))):
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and _for_me(ep, msg):
                seq = int(msg.seq)
                if not 0 <= seq < n:
                    raise MissionTransferError(f"the vehicle asked for item {seq} of {n}")
                now = time.monotonic()
                if seq == asked and not resent:
                    patience.heard(now - sent_at)  # a clean round trip: no resend in between
                last = encode_mission_item(items[seq], VEHICLE)
                ep.send(last)
                sent_at, asked, resent = now, max(asked, seq + 1), False
            elif kind == "MISSION_ACK" and _for_me(ep, msg):
                result = int(msg.type)
                if result == _ACCEPTED:
                    return
                if result != _BUSY or asked:
                    raise MissionTransferError(f"upload refused: {result_name(result)} "
                                               "(the vehicle's STATUSTEXT says why)")  # fmt: skip
                busy = True  # another station's upload runs: offer the count again
        if time.monotonic() - sent_at > patience.wait_s:
            ep.send(last)  # the count until the vehicle asks, then the item sent last
            sent_at, resent = time.monotonic(), True
    ep.send(mavlink.MAVLink_mission_ack_message(
        *VEHICLE, int(mavlink.MAV_MISSION_OPERATION_CANCELLED), 0))  # fmt: skip
    if asked:
        got = f"the vehicle had asked for {asked} of {n} items"
    else:
        got = "it was busy with another station's upload" if busy else "no request came back"
    raise MissionTransferError(f"upload incomplete after {timeout_s:g} s ({got}); uploads are "
                               "atomic: the vehicle's mission is unchanged")  # fmt: skip


def download(ep: Endpoint, *, timeout_s: float = 60.0) -> list[MissionItem]:
    """The vehicle's active mission, its items requested in batches until all have come."""
    request_list = mavlink.MAVLink_mission_request_list_message(*VEHICLE, 0)
    ep.send(request_list)
    count: int | None = None
    items: dict[int, MissionItem] = {}
    outstanding: set[int] = set()
    start = asked_at = time.monotonic()
    while (now := time.monotonic()) < start + timeout_s:
        if count is not None and len(items) == count:
            ep.send(mavlink.MAVLink_mission_ack_message(*VEHICLE, _ACCEPTED, 0))
            return [items[i] for i in range(count)]
        for msg, _ in ep.poll(min(0.05, max(0.0, start + timeout_s - now))):
            kind = msg.get_type()
            if kind == "MISSION_COUNT" and count is None and _for_me(ep, msg):
                count = int(msg.count)
                asked_at = -float("inf")  # ask at once
            elif kind == "MISSION_ITEM_INT" and count is not None and 0 <= msg.seq < count:
                if int(msg.seq) not in items:
                    items[int(msg.seq)] = decode_mission_item(msg)
                    asked_at = time.monotonic()
                outstanding.discard(int(msg.seq))
        now = time.monotonic()
        if count is None:
            if now - asked_at > RESEND_S:
                ep.send(request_list)
                asked_at = now
        elif not outstanding or now - asked_at > QUIET_S:
            missing = [i for i in range(count) if i not in items][:BATCH]
            if missing:
                ep.send_many([mavlink.MAVLink_mission_request_int_message(*VEHICLE, i, 0)
                              for i in missing])  # fmt: skip
            outstanding, asked_at = set(missing), now
    have = f"{len(items)} of {count} items" if count is not None else "no MISSION_COUNT"
    raise MissionTransferError(f"download incomplete after {timeout_s:g} s ({have})")


def clear(ep: Endpoint, *, timeout_s: float = 30.0) -> None:
    """Clear the vehicle's mission: MISSION_CLEAR_ALL until it is acknowledged."""
    clear_all = mavlink.MAVLink_mission_clear_all_message(*VEHICLE, 0)
    start = sent_at = time.monotonic()
    ep.send(clear_all)
    while (now := time.monotonic()) < start + timeout_s:
        for msg, _ in ep.poll(min(0.05, max(0.0, start + timeout_s - now))):
            if msg.get_type() == "MISSION_ACK" and _for_me(ep, msg):
                if int(msg.type) != _ACCEPTED:
                    raise MissionTransferError(f"clear refused: {result_name(int(msg.type))}")
                return
        if time.monotonic() - sent_at > RESEND_S:
            ep.send(clear_all)  # the clear or its ACK was lost: clearing again is harmless
            sent_at = time.monotonic()
    raise MissionTransferError(f"no answer from the vehicle within {timeout_s:g} s")
