"""The mission protocol state machine (vehicle side), driven with real, parsed MAVLink messages.

It answers the ground and returns typed changes for the vehicle; it keeps no current item.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from auv_core.link.codec import decode_mission_item
from auv_core.link.mission_server import (
    CurrentSet,
    MissionChange,
    MissionCleared,
    MissionReplaced,
    MissionServer,
)
from auv_core.mission.items import MissionItem, Refusal, validate

GCS = (255, 190)
OTHER = (250, 1)
PEER = ("127.0.0.1", 14555)


def _from(ids: tuple[int, int], msg: object) -> object:
    """``msg`` as the vehicle receives it: packed by a ground station with ``ids``, parsed."""
    enc = mavlink.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])
    (out,) = mavlink.MAVLink(None).parse_buffer(msg.pack(enc))  # type: ignore[attr-defined]
    return out


def _wp(seq: int, north_m: float, east_m: float, depth_m: float, frame: int = 1) -> object:
    return mavlink.MAVLink_mission_item_int_message(
        1, 1, seq, frame, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, math.nan,
        round(north_m * 1e4), round(east_m * 1e4), depth_m, 0,
    )  # fmt: skip


def _upload(server: MissionServer, items: list[object], ids: tuple[int, int] = GCS,
            changes: list[MissionChange] | None = None) -> list:  # fmt: skip
    """The replies to an upload of ``items``; its changes are appended to ``changes``."""
    got = server.handle(_from(ids, mavlink.MAVLink_mission_count_message(1, 1, len(items), 0)),
                        PEER, 0.0)  # fmt: skip
    replies, seen = list(got.out), list(got.changes)
    for item in items:
        got = server.handle(_from(ids, item), PEER, 0.1)
        replies += got.out
        seen += got.changes
    if changes is not None:
        changes += seen
    return replies


def test_upload_requests_each_item_and_accepts_atomically() -> None:
    s = MissionServer()
    changes: list[MissionChange] = []
    replies = _upload(s, [_wp(0, 0, 0, 2), _wp(1, 10, 0, 3), _wp(2, 10, 10, 4)], changes=changes)
    kinds = [(m.get_type(), getattr(m, "seq", None)) for m, _ in replies]
    assert kinds == [("MISSION_REQUEST_INT", 0), ("MISSION_REQUEST_INT", 1),
                     ("MISSION_REQUEST_INT", 2), ("MISSION_ACK", None)]  # fmt: skip
    ack = replies[-1][0]
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert (ack.target_system, ack.target_component) == GCS  # addressed to the requester
    assert all(peer == PEER for _, peer in replies)
    assert [it.x for it in s.mission] == [0, 100_000, 100_000]
    assert changes == [MissionReplaced(s.mission)]  # one change, once the last item is in


@pytest.mark.parametrize(
    ("field", "result"),
    [("param2", mavlink.MAV_MISSION_INVALID_PARAM2), ("z", mavlink.MAV_MISSION_INVALID_PARAM7),
     ("x", mavlink.MAV_MISSION_INVALID_PARAM5_X)],
)  # fmt: skip
def test_a_whole_mission_the_check_refuses_keeps_the_old_one(field: str, result: int) -> None:
    seen: list[tuple[MissionItem, ...]] = []

    def check(items: tuple[MissionItem, ...]) -> Refusal | None:
        seen.append(items)
        return Refusal(1, field, "item 1: too much") if items[1].z > 3.5 else None

    s = MissionServer(check=check)
    assert _upload(s, [_wp(0, 0, 0, 2), _wp(1, 10, 0, 3)])[-1][0].type == 0
    changes: list[MissionChange] = []
    replies = _upload(s, [_wp(0, 0, 0, 2), _wp(1, 10, 0, 4)], changes=changes)
    assert replies[-1][0].type == result and s.upload is None
    assert [it.z for it in s.mission] == [2.0, 3.0]  # the accepted one stays
    assert changes == []  # nothing for the vehicle to change
    text = f"upload refused: item 1: too much (MAV_MISSION_RESULT {result}); mission unchanged"
    assert s.events[-1] == (mavlink.MAV_SEVERITY_WARNING, text)
    assert len(seen) == 2 and len(seen[1]) == 2  # called once per upload, with every item


def test_download_returns_what_was_uploaded() -> None:
    s = MissionServer()
    _upload(s, [_wp(0, 1.5, -2.25, 2), _wp(1, 30, 40, 5)])
    (count, _), = s.handle(_from(GCS, mavlink.MAVLink_mission_request_list_message(1, 1, 0)),
                           PEER, 1.0).out  # fmt: skip
    assert count.get_type() == "MISSION_COUNT" and count.count == 2
    got = []
    for seq in range(2):
        (item, _), = s.handle(_from(GCS, mavlink.MAVLink_mission_request_int_message(1, 1, seq, 0)),
                              PEER, 1.0).out  # fmt: skip
        got.append(decode_mission_item(_from((1, 1), item)))
    assert repr(got) == repr(list(s.mission))  # repr: equal NaNs (unused yaw) compare equal
    assert (got[0].x, got[0].y, got[0].z) == (15_000, -22_500, 2.0)
    assert s.handle(_from(GCS, mavlink.MAVLink_mission_ack_message(1, 1, 0, 0)), PEER, 1.0) == (
        [],
        (),
    )


def test_out_of_order_item_is_re_requested_and_duplicate_tolerated() -> None:
    s = MissionServer()
    s.handle(_from(GCS, mavlink.MAVLink_mission_count_message(1, 1, 3, 0)), PEER, 0.0)
    s.handle(_from(GCS, _wp(0, 0, 0, 1)), PEER, 0.1)
    ((req, _),) = s.handle(_from(GCS, _wp(2, 9, 9, 9)), PEER, 0.2).out  # skipped item 1
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 1
    assert s.handle(_from(GCS, _wp(0, 0, 0, 1)), PEER, 0.3).out == []  # duplicate of item 0
    s.handle(_from(GCS, _wp(1, 5, 5, 2)), PEER, 0.4)
    ((ack, _),) = s.handle(_from(GCS, _wp(2, 9, 9, 3)), PEER, 0.5).out
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert [it.z for it in s.mission] == [1.0, 2.0, 3.0]


@pytest.mark.parametrize(
    ("item", "result"),
    [
        (_wp(0, 0, 0, math.nan), mavlink.MAV_MISSION_INVALID_PARAM7),
        (_wp(0, 0, 0, 2, frame=8), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),  # MAV_FRAME_BODY_NED
        (mavlink.MAVLink_mission_item_int_message(1, 1, 0, 1, 21, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0),
         mavlink.MAV_MISSION_UNSUPPORTED),  # NAV_LAND: no
        (_wp(0, 0, 0, 2, frame=mavlink.MAV_FRAME_GLOBAL_INT), mavlink.MAV_MISSION_ACCEPTED),
    ],
)  # fmt: skip
def test_invalid_items_are_refused_and_the_old_mission_stays(item: object, result: int) -> None:
    s = MissionServer()
    _upload(s, [_wp(0, 1, 1, 1)])
    before = s.mission
    ((ack, _),) = _upload(s, [item])[-1:]
    assert ack.get_type() == "MISSION_ACK" and ack.type == result
    if result != mavlink.MAV_MISSION_ACCEPTED:
        assert s.mission == before


def test_capacity_and_mission_type() -> None:
    s = MissionServer(capacity=2)
    count = mavlink.MAVLink_mission_count_message(1, 1, 3, 0)
    ((ack, _),) = s.handle(_from(GCS, count), PEER, 0).out
    assert ack.type == mavlink.MAV_MISSION_NO_SPACE
    fence = mavlink.MAVLink_mission_count_message(1, 1, 1, mavlink.MAV_MISSION_TYPE_FENCE)
    ((ack, _),) = s.handle(_from(GCS, fence), PEER, 0).out
    assert ack.type == mavlink.MAV_MISSION_UNSUPPORTED and ack.mission_type == 1


def test_item_timeout_retries_then_cancels_keeping_the_old_mission() -> None:
    s = MissionServer(item_timeout_s=1.5, retries=2)
    _upload(s, [_wp(0, 1, 1, 1)])
    before = s.mission
    s.handle(_from(GCS, mavlink.MAVLink_mission_count_message(1, 1, 2, 0)), PEER, 10.0)
    s.handle(_from(GCS, _wp(0, 2, 2, 2)), PEER, 10.1)
    assert s.tick(11.0) == []  # not late yet
    ((req, _),) = s.tick(11.7)
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 1
    ((req, _),) = s.tick(13.3)
    assert req.seq == 1
    ((ack, peer),) = s.tick(14.9)
    assert ack.type == mavlink.MAV_MISSION_OPERATION_CANCELLED and peer == PEER
    assert s.mission == before and s.upload is None


def test_items_from_another_station_do_not_enter_an_upload() -> None:
    s = MissionServer()
    s.handle(_from(GCS, mavlink.MAVLink_mission_count_message(1, 1, 1, 0)), PEER, 0.0)
    assert s.handle(_from(OTHER, _wp(0, 9, 9, 9)), PEER, 0.1) == ([], ())
    ((ack, _),) = s.handle(_from(GCS, _wp(0, 1, 2, 3)), PEER, 0.2).out
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and s.mission[0].z == 3.0


def test_clear_and_set_current_are_changes_for_the_vehicle() -> None:
    """MISSION_SET_CURRENT is a CurrentSet for the owner of the current item (which answers it
    with MISSION_CURRENT); one out of range is refused here; a clear is a MissionCleared."""
    s = MissionServer()
    _upload(s, [_wp(0, 0, 0, 1), _wp(1, 1, 1, 1)])
    assert not hasattr(s, "current")  # one owner: the autopilot
    got = s.handle(_from(GCS, mavlink.MAVLink_mission_set_current_message(1, 1, 1)), PEER, 0)
    assert got == ([], (CurrentSet(1),))
    ((bad, _),), changes = s.handle(
        _from(GCS, mavlink.MAVLink_mission_set_current_message(1, 1, 5)), PEER, 0
    )
    assert bad.type == mavlink.MAV_MISSION_INVALID_SEQUENCE and changes == ()
    assert (bad.target_system, bad.target_component) == GCS
    ((ack, _),), changes = s.handle(
        _from(GCS, mavlink.MAVLink_mission_clear_all_message(1, 1, 0)), PEER, 0
    )
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and s.mission == ()
    assert changes == (MissionCleared(),)


def test_an_empty_upload_clears_and_says_so() -> None:
    server = MissionServer(mission=(MissionItem(0, 1, 16, 1, 1, 0, 1, 0, 0, 0, 0, 2.0),))
    replies, changes = server.handle(
        _from(GCS, mavlink.MAVLink_mission_count_message(1, 1, 0, 0)), PEER, 0.0
    )
    assert replies[0][0].type == mavlink.MAV_MISSION_ACCEPTED and changes == (MissionCleared(),)
    assert server.mission == ()
    assert server.events == [(mavlink.MAV_SEVERITY_INFO, "mission cleared (an empty upload)")]


def test_speed_minus_one_keeps_the_speed_and_a_loiter_needs_a_position() -> None:
    keep = MissionItem(1, 2, 178, 0, 1, 1.0, -1.0, -1.0, 0.0, 0, 0, 0.0)
    assert validate(keep) == mavlink.MAV_MISSION_ACCEPTED
    loiter = MissionItem(2, 1, 19, 0, 1, 30.0, 0.0, 0.0, 0.0, 0, 0, float("nan"))
    assert validate(loiter) == mavlink.MAV_MISSION_INVALID_PARAM7


# -- issue 14: a shared, lossy link ------------------------------------------------------------
OTHER_PEER = ("127.0.0.1", 14666)


def _count(n: int) -> object:
    return mavlink.MAVLink_mission_count_message(1, 1, n, 0)


def test_a_resent_count_keeps_what_is_staged_and_asks_for_what_is_missing() -> None:
    s = MissionServer()
    s.handle(_from(GCS, _count(3)), PEER, 0.0)
    s.handle(_from(GCS, _wp(0, 0, 0, 1)), PEER, 0.1)
    ((req, peer),) = s.handle(_from(GCS, _count(3)), PEER, 0.2).out
    assert req.seq == 1 and peer == PEER and len(s.upload.items) == 1  # type: ignore[union-attr]
    ((req, _),) = s.handle(_from(GCS, _count(2)), PEER, 0.3).out  # another size: a new upload
    assert req.seq == 0 and s.upload is not None and s.upload.count == 2


def test_one_upload_at_a_time_and_a_stalled_one_gives_way() -> None:
    s = MissionServer(item_timeout_s=1.5)
    s.handle(_from(GCS, _count(2)), PEER, 0.0)
    s.handle(_from(GCS, _wp(0, 0, 0, 1)), PEER, 0.1)
    ((busy, peer),) = s.handle(_from(OTHER, _count(5)), OTHER_PEER, 0.5).out
    assert busy.type == mavlink.MAV_MISSION_ERROR and peer == OTHER_PEER
    assert (busy.target_system, busy.target_component) == OTHER
    assert s.upload is not None and s.upload.peer == PEER  # the operator's goes on
    # The same ids from another address are another peer too.
    ((busy, _),) = s.handle(_from(GCS, _count(5)), OTHER_PEER, 0.6).out
    assert busy.type == mavlink.MAV_MISSION_ERROR
    # No item for item_timeout_s: the stalled upload gives way.
    ((req, peer),) = s.handle(_from(OTHER, _count(5)), OTHER_PEER, 1.7).out
    assert req.seq == 0 and peer == OTHER_PEER and s.upload.count == 5


def test_uploads_started_are_rate_limited_per_peer() -> None:
    s = MissionServer(starts_per_s=0.5, starts_burst=2.0)
    assert s.handle(_from(GCS, _count(1)), PEER, 0.0).out[0][0].get_type() == "MISSION_REQUEST_INT"
    assert s.handle(_from(GCS, _count(2)), PEER, 0.1).out[0][0].seq == 0
    ((ack, _),) = s.handle(_from(GCS, _count(3)), PEER, 0.2).out
    assert ack.type == mavlink.MAV_MISSION_ERROR and s.upload.count == 2  # type: ignore[union-attr]
    assert s.handle(_from(GCS, _count(3)), PEER, 2.5).out[0][0].seq == 0  # a token back


def test_the_owner_cancels_and_a_strangers_clear_does_not() -> None:
    s = MissionServer()
    s.handle(_from(GCS, _count(2)), PEER, 0.0)
    clear = mavlink.MAVLink_mission_clear_all_message(1, 1, 0)
    s.handle(_from(OTHER, clear), OTHER_PEER, 0.1)
    assert s.upload is not None  # not the stranger's to end
    cancel = mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0)
    s.handle(_from(OTHER, cancel), OTHER_PEER, 0.2)
    assert s.upload is not None
    assert s.handle(_from(GCS, cancel), PEER, 0.3) == ([], ())
    assert s.upload is None


def test_a_lost_final_ack_is_answered_again_and_only_to_its_uploader() -> None:
    s = MissionServer()
    replies = _upload(s, [_wp(0, 0, 0, 1), _wp(1, 1, 1, 2)])
    assert replies[-1][0].type == mavlink.MAV_MISSION_ACCEPTED
    ((again, peer),) = s.handle(_from(GCS, _wp(1, 1, 1, 2)), PEER, 1.0).out
    assert again.type == mavlink.MAV_MISSION_ACCEPTED and peer == PEER
    assert s.handle(_from(OTHER, _wp(1, 1, 1, 2)), OTHER_PEER, 1.1) == ([], ())


def test_a_duplicate_item_re_requests_the_expected_one_at_most_every_tenth_timeout() -> None:
    s = MissionServer(item_timeout_s=1.5)
    s.handle(_from(GCS, _count(3)), PEER, 0.0)
    s.handle(_from(GCS, _wp(0, 0, 0, 1)), PEER, 1.0)  # item 1 requested at 1.0
    assert s.handle(_from(GCS, _wp(0, 0, 0, 1)), PEER, 1.1).out == []
    ((req, _),) = s.handle(_from(GCS, _wp(0, 0, 0, 1)), PEER, 1.2).out
    assert req.seq == 1
