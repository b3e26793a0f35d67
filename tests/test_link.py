"""The wire seam: codec round trips (units, frames, float32) and the UDP endpoint."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from conftest import scale

from auv_core.kinematics import rotation_nb
from auv_core.link.codec import (
    CommandSample,
    StateSample,
    decode_command,
    decode_mission_item,
    decode_mission_item_float,
    decode_state,
    encode_command,
    encode_mission_item,
    encode_mission_item_float,
    encode_state,
    heartbeat,
    ms_of,
    statustext,
    us_of_ms,
)
from auv_core.link.endpoint import Endpoint, Watchdog, parse_address
from auv_core.mission import plan_file
from auv_core.mission.items import (
    INT32_MAX,
    Command,
    Frame,
    MissionItem,
    MissionResult,
    validate,
)


def _wire(msgs: list) -> list:  # type: ignore[type-arg]
    """Pack with one endpoint's encoder and parse as a receiver would."""
    a = Endpoint.listen(("127.0.0.1", 0), sysid=1, compid=200)
    try:
        data = b"".join(a.pack(m) for m in msgs)
    finally:
        a.close()
    from pymavlink.dialects.v20 import common as mavlink

    return list(mavlink.MAVLink(None).parse_buffer(data) or [])


f32 = np.float32


@pytest.mark.parametrize("seed", range(5))
def test_state_round_trip_through_bytes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    eta = np.concatenate([rng.uniform(-500, 500, 3), rng.uniform(-1.2, 1.2, 3)])
    nu = np.concatenate([rng.uniform(-2, 2, 3), rng.uniform(-0.5, 0.5, 3)])
    att, pos = _wire(list(encode_state(StateSample(123450, eta, nu))))
    assert (att.get_type(), pos.get_type()) == ("ATTITUDE", "LOCAL_POSITION_NED")
    out = decode_state(att, pos)
    assert out.t_ms == 123450
    # Positions and angles are float32 on the wire: exactly the float32 of the input.
    np.testing.assert_array_equal(out.eta, eta.astype(f32).astype(np.float64))
    np.testing.assert_array_equal(out.nu[3:], nu[3:].astype(f32).astype(np.float64))
    # The body velocity went out as NED velocity and came back: float32 accuracy.
    np.testing.assert_allclose(out.nu[:3], nu[:3], rtol=0, atol=2e-6 * 2)


def test_local_position_carries_ned_velocity() -> None:
    """Heading east (psi = 90 deg), surge 1.5 m/s is +1.5 m/s in E; z is down."""
    eta = np.array([10.0, 20.0, 3.0, 0.0, 0.0, math.pi / 2])
    nu = np.array([1.5, 0.0, 0.2, 0.0, 0.0, 0.1])
    att, pos = encode_state(StateSample(0, eta, nu))
    assert pos.vx == pytest.approx(0.0, abs=1e-12)
    assert pos.vy == pytest.approx(1.5)
    assert pos.vz == pytest.approx(0.2)
    assert (pos.x, pos.y, pos.z) == (10.0, 20.0, 3.0)
    assert att.yaw == pytest.approx(math.pi / 2) and att.yawspeed == pytest.approx(0.1)
    v_n = rotation_nb(0.3, -0.2, 1.0) @ np.array([1.0, 0.1, -0.1])
    _, pos2 = encode_state(StateSample(0, np.array([0, 0, 0, 0.3, -0.2, 1.0]),
                                       np.array([1.0, 0.1, -0.1, 0, 0, 0])))  # fmt: skip
    np.testing.assert_allclose([pos2.vx, pos2.vy, pos2.vz], v_n, atol=1e-12)


def test_mismatched_halves_are_refused() -> None:
    att, _ = encode_state(StateSample(10, np.zeros(6), np.zeros(6)))
    _, pos = encode_state(StateSample(20, np.zeros(6), np.zeros(6)))
    with pytest.raises(ValueError, match="not the same state"):
        decode_state(att, pos)


@pytest.mark.parametrize(("armed", "lockstep"), [(True, True), (False, True), (True, False)])
def test_command_round_trip(armed: bool, lockstep: bool) -> None:
    cmd = np.array([0.123456789, -1.0, 0.5, -0.333333333])
    (msg,) = _wire([encode_command(CommandSample(987654321000, cmd, armed, lockstep))])
    assert msg.get_type() == "HIL_ACTUATOR_CONTROLS"
    out = decode_command(msg)
    assert out.t_us == 987654321000
    assert (out.armed, out.lockstep) == (armed, lockstep)
    np.testing.assert_array_equal(out.command, cmd.astype(f32).astype(np.float64))
    assert list(msg.controls[4:]) == [0.0] * 12


def test_time_stamps() -> None:
    assert ms_of(12.34) == 12340
    assert ms_of(0.01 * 3) == 30  # not 29 from 0.030000000000000002 s
    assert us_of_ms(12340) == 12_340_000


def test_heartbeat_and_statustext() -> None:
    (hb,) = _wire([heartbeat(armed=True, state=4)])
    assert (hb.type, hb.autopilot, hb.system_status) == (12, 0, 4)  # SUBMARINE, GENERIC, ACTIVE
    assert hb.base_mode & 128  # SAFETY_ARMED
    (hb2,) = _wire([heartbeat(armed=False, state=3)])
    assert not hb2.base_mode & 128
    (st,) = _wire([statustext("x" * 80, 2)])
    assert st.severity == 2
    text = st.text.decode() if isinstance(st.text, bytes) else st.text
    assert text == "x" * 50


@pytest.mark.parametrize(
    ("numbers", "prefix"),
    [(Frame, "MAV_FRAME_"), (Command, "MAV_CMD_"), (MissionResult, "MAV_MISSION_")],
)
def test_the_mission_packages_numbers_are_mavlinks(numbers: type, prefix: str) -> None:
    """auv_core.mission writes the MAVLink numbers it needs without pymavlink: the same ones."""
    from pymavlink.dialects.v20 import common as mavlink

    for member in numbers:
        assert member == getattr(mavlink, prefix + member.name), member


def test_the_plan_files_vehicle_numbers_are_mavlinks() -> None:
    from pymavlink.dialects.v20 import common as mavlink

    assert plan_file.FIRMWARE_GENERIC == mavlink.MAV_AUTOPILOT_GENERIC
    assert plan_file.VEHICLE_SUBMARINE == mavlink.MAV_TYPE_SUBMARINE


MISSION_ITEMS = [
    MissionItem(0, 2, 178, 1, 1, 1.0, 1.5, -1.0, 0.0, 0, 0, 0.0),  # a speed, frame MISSION
    MissionItem(1, 1, 16, 0, 1, 0.0, 2.5, 0.0, math.nan, 15_000, -22_500, 4.25),  # local
    MissionItem(2, 6, 19, 0, 0, 30.0, 0.0, 0.0, math.nan, 432_512_345, -1_799_999_999, -3.5),
    MissionItem(3, 5, 16, 0, 1, 0.0, 1.0, 0.0, 0.0, -899_999_999, 53_000_000, 12.0),
]


@pytest.mark.parametrize("item", MISSION_ITEMS, ids=lambda it: f"seq{it.seq}")
def test_mission_item_int_round_trip(item: MissionItem) -> None:
    (msg,) = _wire([encode_mission_item(item, (255, 190))])
    assert msg.get_type() == "MISSION_ITEM_INT" and msg.mission_type == 0
    assert (msg.target_system, msg.target_component) == (255, 190)
    assert repr(decode_mission_item(msg)) == repr(item)  # repr: NaN equals NaN


@pytest.mark.parametrize("item", MISSION_ITEMS, ids=lambda it: f"seq{it.seq}")
def test_mission_item_float_round_trip(item: MissionItem) -> None:
    """x, y travel as float32 degrees or metres: exact locally, within half a float32 step of
    latitude and longitude (< 20 degE7, 2 m) in the global frames."""
    (msg,) = _wire([encode_mission_item_float(item, (255, 190))])
    assert msg.get_type() == "MISSION_ITEM"
    if item.frame == 1:
        assert (msg.x, msg.y) == (item.x / 1e4, item.y / 1e4)
    back = decode_mission_item_float(msg)
    tol = 0 if item.frame == 1 else 20
    assert abs(back.x - item.x) <= tol and abs(back.y - item.y) <= tol
    assert repr((back.seq, back.frame, back.command, back.current, back.autocontinue, back.param1,
                 back.param2, back.param3, back.param4, back.z)) == repr(
        (item.seq, item.frame, item.command, item.current, item.autocontinue, item.param1,
         item.param2, item.param3, item.param4, item.z))  # fmt: skip


def test_a_float_item_beyond_int32_is_refused_not_wrapped() -> None:
    for x in (math.inf, math.nan, 1e30):
        msg = _wire([encode_mission_item_float(MISSION_ITEMS[1], (1, 1))])[0]
        msg.x = x
        item = decode_mission_item_float(msg)
        assert abs(item.x) == INT32_MAX
        assert validate(item) == MissionResult.INVALID_PARAM5_X


def test_endpoint_exchange_keeps_every_message_and_survives_garbage() -> None:
    server = Endpoint.listen(("127.0.0.1", 0), sysid=1, compid=200)
    client = Endpoint.connect(server.local_address, sysid=1, compid=1)
    try:
        client.send(heartbeat(armed=False, state=3))
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.sendto(b"\x00\x01 not mavlink \xfd\xff", server.local_address)
        raw.close()
        got = []
        deadline = time.monotonic() + scale(10.0)
        while len(got) < 1 and time.monotonic() < deadline:
            got += server.poll(0.1)
        assert [m.get_type() for m, _ in got] == ["HEARTBEAT"]
        assert server.bad_packets >= 1
        assert got[0][1] == client.local_address  # the sender is known: replies can go back
        # Several messages in one datagram, and several datagrams: nothing dropped, in order.
        states = [encode_state(StateSample(10 * k, np.zeros(6), np.zeros(6))) for k in range(5)]
        for pair in states:
            server.send_many(list(pair))
        kinds: list[tuple[str, int]] = []
        deadline = time.monotonic() + scale(10.0)
        while len(kinds) < 10 and time.monotonic() < deadline:
            kinds += [(m.get_type(), m.time_boot_ms) for m, _ in client.poll(0.1)]
        assert kinds == [(k, 10 * i) for i in range(5) for k in ("ATTITUDE", "LOCAL_POSITION_NED")]
    finally:
        server.close()
        client.close()


def test_parse_address() -> None:
    assert parse_address("127.0.0.1:14550") == ("127.0.0.1", 14550)
    for bad in ("127.0.0.1", ":14550", "host:port", "h:70000"):
        with pytest.raises(ValueError, match="HOST:PORT"):
            parse_address(bad)


def test_watchdog_reports_loss_and_return_once() -> None:
    w = Watchdog(1.0)
    assert not w.check(100.0)  # never heard: nothing to lose
    assert not w.heard(100.0)
    assert not w.check(100.9)
    assert w.check(101.1)  # lost, said once
    assert not w.check(105.0)
    assert w.heard(106.0)  # back, said once
    assert not w.heard(106.1)
