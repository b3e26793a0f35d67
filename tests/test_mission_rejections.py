"""Every refusal of the mission protocol over a real socket, the active mission unharmed.

Two kinds: an item the wire cannot carry (validate(), item by item), and a whole mission that
asks more than the vehicle can fly (the controller's check once the last item is in: speeds
above GDN_UMAX, depths outside the vehicle's band, legs steeper than it can climb), each
answered with the MAV_MISSION_RESULT of the field at fault and a STATUSTEXT naming the item.
"""

from __future__ import annotations

import math
import time

import pytest
from conftest import Processes, scale, upload_by_hand
from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (MAVLink 2 before pymavlink loads)
from auv_core.link import param_client
from auv_core.link.codec import encode_mission_item
from auv_core.link.endpoint import Endpoint, parse_address
from auv_core.link.mission_client import download, upload
from auv_core.mission.items import MissionItem

GOOD = [
    MissionItem(0, 1, 16, 1, 1, 0.0, 1.0, 0.0, math.nan, 0, 0, 2.0),
    MissionItem(1, 1, 16, 0, 1, 0.0, 1.0, 0.0, math.nan, 300_000, 0, 2.0),
    MissionItem(2, 6, 16, 0, 1, 0.0, 1.0, 0.0, math.nan, 432_000_000, 53_000_000, -4.0),
]


@pytest.fixture(scope="module")
def ground(module_processes: Processes) -> str:
    return module_processes.controller("--mission-store", "none").address


def _client(address: str) -> Endpoint:
    return Endpoint.connect(parse_address(address), sysid=255, compid=190)


def _upload_raw(ep: Endpoint, items: list[MissionItem], *, stop_after: int | None = None) -> int:
    """Upload by hand; the MISSION_ACK type, or -1 when ``stop_after`` items were sent and the
    client then fell silent until the vehicle gave up."""
    ep.send(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0))
    sent = 0
    deadline = time.monotonic() + scale(30.0)
    while time.monotonic() < deadline:
        for msg, _ in ep.poll(0.1):
            kind = msg.get_type()
            if kind == "MISSION_REQUEST_INT" and (stop_after is None or sent < stop_after):
                ep.send(encode_mission_item(items[msg.seq], (1, 1)))
                sent += 1
            elif kind == "MISSION_ACK":
                assert (msg.target_system, msg.target_component) == (255, 190)
                return int(msg.type)
    raise AssertionError("no MISSION_ACK")


def _replace(i: int, **kw: object) -> list[MissionItem]:
    items = list(GOOD)
    fields = {**items[i].__dict__, **kw}
    items[i] = MissionItem(**fields)  # type: ignore[arg-type]
    return items


@pytest.mark.parametrize(
    ("items", "result"),
    [
        (_replace(1, z=math.nan), mavlink.MAV_MISSION_INVALID_PARAM7),  # NaN depth
        (_replace(2, x=950_000_000), mavlink.MAV_MISSION_INVALID_PARAM5_X),  # 95 deg north
        (_replace(2, y=-1_850_000_000), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        (_replace(1, frame=8), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),  # MAV_FRAME_BODY_NED
        (_replace(1, command=21), mavlink.MAV_MISSION_UNSUPPORTED),  # NAV_LAND
        (_replace(1, param1=math.inf), mavlink.MAV_MISSION_INVALID_PARAM1),
    ],
)
def test_an_invalid_item_is_refused_and_the_mission_stays(ground, items, result) -> None:  # type: ignore[no-untyped-def]
    ep = _client(ground)
    try:
        upload(ep, GOOD, timeout_s=scale(30.0))
        assert _upload_raw(ep, items) == result
        assert len(download(ep, timeout_s=scale(30.0))) == len(GOOD)
    finally:
        ep.close()


def test_a_count_beyond_capacity_is_no_space(ground: str) -> None:
    ep = _client(ground)
    try:
        upload(ep, GOOD, timeout_s=scale(30.0))
        ep.send(mavlink.MAVLink_mission_count_message(1, 1, 1001, 0))
        deadline = time.monotonic() + scale(10.0)
        acks = []
        while not acks and time.monotonic() < deadline:
            acks = [m for m, _ in ep.poll(0.1) if m.get_type() == "MISSION_ACK"]
        assert acks and acks[0].type == mavlink.MAV_MISSION_NO_SPACE
        assert len(download(ep, timeout_s=scale(30.0))) == len(GOOD)
    finally:
        ep.close()


def test_an_upload_that_stops_mid_way_times_out_and_the_mission_stays(ground: str) -> None:
    ep = _client(ground)
    try:
        upload(ep, GOOD, timeout_s=scale(30.0))
        longer = [*GOOD, MissionItem(3, 1, 16, 0, 1, 0.0, 1.0, 0.0, math.nan, 0, 500_000, 3.0)]
        t0 = time.monotonic()
        assert _upload_raw(ep, longer, stop_after=2) == mavlink.MAV_MISSION_OPERATION_CANCELLED
        assert time.monotonic() - t0 > 5.0  # it re-requested item 2 before it gave up
        got = download(ep, timeout_s=scale(30.0))
        assert [it.x for it in got] == [it.x for it in GOOD]
    finally:
        ep.close()


SPEED = MissionItem(1, 2, 178, 0, 1, 1.0, 2.0, -1.0, 0.0, 0, 0, 0.0)  # DO_CHANGE_SPEED 2 m/s


def _with(i: int, item: MissionItem) -> list[MissionItem]:
    """GOOD with ``item`` put in at ``i`` (the items after it renumbered)."""
    items = [*GOOD[:i], item, *GOOD[i:]]
    return [MissionItem(**{**it.__dict__, "seq": k}) for k, it in enumerate(items)]  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("items", "result", "text"),
    [
        (_with(1, SPEED), mavlink.MAV_MISSION_INVALID_PARAM2,
         "item 1: speed 2.0 m/s above the vehicle's 1.5 m/s (GDN_UMAX)"),
        (_replace(1, z=150.0), mavlink.MAV_MISSION_INVALID_PARAM7,
         "item 1: depth 150.0 m below the vehicle's 100.0 m maximum"),
        (_replace(0, z=-1.0), mavlink.MAV_MISSION_INVALID_PARAM7,
         "item 0: depth -1.0 m above the vehicle's 0.0 m minimum"),
        (_replace(2, z=-40.0), mavlink.MAV_MISSION_INVALID_PARAM7,  # 38 m down over 30 m
         "item 2: the leg to it descends at 51.7 deg, steeper than the vehicle's 20.0 deg"),
    ],
)  # fmt: skip
def test_a_mission_beyond_the_vehicle_is_refused_naming_the_item(  # type: ignore[no-untyped-def]
    ground, items, result, text
) -> None:
    ep = _client(ground)
    try:
        upload(ep, GOOD, timeout_s=scale(30.0))
        got, texts = upload_by_hand(ep, items)
        assert got == result
        assert any(text in t for t in texts), texts
        assert [it.z for it in download(ep, timeout_s=scale(30.0))] == [
            it.z for it in GOOD
        ]  # the old mission stays
    finally:
        ep.close()


def test_the_speed_limit_is_gdn_umax_as_it_is_now(ground: str) -> None:
    ep = _client(ground)
    slow = _with(1, MissionItem(1, 2, 178, 0, 1, 1.0, 1.2, -1.0, 0.0, 0, 0, 0.0))
    try:
        assert _upload_raw(ep, slow) == mavlink.MAV_MISSION_ACCEPTED  # 1.2 <= 1.5
        assert param_client.set(ep, "GDN_UMAX", 1.0, scale(30.0)) == pytest.approx(1.0)
        got, texts = upload_by_hand(ep, slow)
        assert got == mavlink.MAV_MISSION_INVALID_PARAM2
        assert any("item 1: speed 1.2 m/s above the vehicle's 1.0 m/s (GDN_UMAX)" in t
                   for t in texts), texts  # fmt: skip
    finally:
        param_client.set(ep, "GDN_UMAX", 1.5, scale(30.0))
        ep.close()
