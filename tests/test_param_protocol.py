"""The parameter protocol: the vehicle's state machine with parsed MAVLink messages, then the
ground client against it over real sockets."""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from conftest import scale
from pymavlink.dialects.v20 import common as mavlink

from auv_core.link import param_client
from auv_core.link.codec import autopilot_version, statustext
from auv_core.link.commands import REQUEST_MESSAGE, parse_command
from auv_core.link.endpoint import Endpoint
from auv_core.link.param_client import ParamTransferError
from auv_core.link.param_protocol import (
    DOES_NOT_EXIST,
    INT32,
    REAL32,
    VALUE_OUT_OF_RANGE,
    Encoding,
    ParamServer,
    Refusal,
    decode_value,
    encode_value,
    wire_equal,
)
from controller_service.gains import load_gains
from controller_service.parameters import IDS, ParamError, ParamTable

GAINS = load_gains()
GCS = (255, 190)
PEER = ("127.0.0.1", 14555)
N = len(IDS)


def _from(ids: tuple[int, int], msg: Any) -> Any:
    """``msg`` as the other side receives it: packed by a node with ``ids``, then parsed."""
    enc = mavlink.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])
    (out,) = mavlink.MAVLink(None).parse_buffer(msg.pack(enc))
    return out


def _apply_to(table: ParamTable) -> Callable[[str, float], Refusal | None]:
    """The callback a node gives the server: validate, then keep the new gains."""

    def apply(pid: str, value: float) -> Refusal | None:
        try:
            table.gains = table.set(pid, value)
        except ParamError as exc:
            return Refusal(VALUE_OUT_OF_RANGE, str(exc))
        return None

    return apply


@pytest.fixture
def server() -> ParamServer:
    table = ParamTable(GAINS)
    return ParamServer(table, _apply_to(table))


def _read(pid: str = "", index: int = -1, target: tuple[int, int] = (1, 1)) -> Any:
    return _from(GCS, mavlink.MAVLink_param_request_read_message(*target, pid.encode(), index))


def _set(pid: str, value: float, kind: int = REAL32, target: tuple[int, int] = (1, 1)) -> Any:
    return _from(GCS, mavlink.MAVLink_param_set_message(*target, pid.encode(), value, kind))


def _list(target: tuple[int, int] = (1, 1)) -> Any:
    return _from(GCS, mavlink.MAVLink_param_request_list_message(*target))


def _values(out: list[tuple[Any, Any]]) -> list[Any]:
    return [_from((1, 1), msg) for msg, _ in out]


def test_request_list_sends_every_parameter_by_index(server: ParamServer) -> None:
    out = server.handle(_list(), PEER)
    assert len(out) == N and all(peer == PEER for _, peer in out)
    msgs = _values(out)
    assert [m.get_type() for m in msgs] == ["PARAM_VALUE"] * N
    assert [m.param_index for m in msgs] == list(range(N))
    assert {m.param_count for m in msgs} == {N}
    assert [m.param_id for m in msgs] == list(IDS)
    table = ParamTable(GAINS)
    for m in msgs:
        assert m.param_type == table.type_of(m.param_id)
        value = decode_value(m.param_value, m.param_type)
        assert wire_equal(value, table.value(m.param_id)), m.param_id
    assert server.events == []


def test_request_read_by_id_and_by_index(server: ParamServer) -> None:
    ((by_id, peer),) = server.handle(_read("RCH_X4_P"), PEER)
    m = _from((1, 1), by_id)
    assert peer == PEER
    assert (m.param_id, m.param_index, m.param_count) == ("RCH_X4_P", IDS.index("RCH_X4_P"), N)
    assert m.param_value == 4.0 and m.param_type == REAL32
    ((by_index, _),) = server.handle(_read("ignored", 5), PEER)  # the id is ignored then
    assert _from((1, 1), by_index).param_id == IDS[5]
    ((mode, _),) = server.handle(_read("GDN_MODE"), PEER)
    assert _from((1, 1), mode).param_type == INT32 and _from((1, 1), mode).param_value == 0.0


def test_unknown_parameter_gets_param_error_and_an_event(server: ParamServer) -> None:
    for request, index in ((_read("NO_SUCH"), -1), (_read(index=N), N), (_read(index=-2), -2),
                           (_set("NO_SUCH", 1.0), -1)):  # fmt: skip
        ((reply, peer),) = server.handle(request, PEER)  # no value: there is none to tell
        m = _from((1, 1), reply)
        assert (m.get_type(), m.error, m.param_index) == ("PARAM_ERROR", DOES_NOT_EXIST, index)
        assert (m.target_system, m.target_component, peer) == (*GCS, PEER)  # to the requester
    assert server.events == [
        "unknown parameter NO_SUCH",
        f"no parameter at index {N} of {N}",
        f"no parameter at index -2 of {N}",
        "unknown parameter NO_SUCH",
    ]


def test_an_id_that_is_not_ascii_is_answered_not_fatal(server: ParamServer) -> None:
    """Found by tests/test_fuzz.py: the PARAM_ERROR echoes the id, which must pack."""
    for request, echoed in (
        (_read("NO\u00e9\u00e8"), "NO????"),
        (_set("\u00ff" * 5, 1.0), "?" * 10),
    ):
        ((reply, _),) = server.handle(request, PEER)  # the UTF-8 bytes, each one a '?'
        m = _from((1, 1), reply)
        assert (m.get_type(), m.error, m.param_id) == ("PARAM_ERROR", DOES_NOT_EXIST, echoed)


def test_set_accepted_is_broadcast_with_the_new_value(server: ParamServer) -> None:
    ((reply, peer),) = server.handle(_set("FNT_X1_U", 2.25), PEER)
    m = _from((1, 1), reply)
    assert peer is None  # every ground peer
    assert (m.param_id, m.param_value, m.param_index) == ("FNT_X1_U", 2.25, IDS.index("FNT_X1_U"))
    assert server.table.value("FNT_X1_U") == 2.25
    assert server.events == []
    # A float32 on the wire is taken as the decimal it was typed as.
    server.handle(_set("RCH_DELTA", 0.03), PEER)
    assert server.table.value("RCH_DELTA") == 0.03


def test_set_int32_flags_and_enum(server: ParamServer) -> None:
    ((reply, _),) = server.handle(_set("GDN_ANTIWINDUP", 0.0, INT32), PEER)
    assert _from((1, 1), reply).param_value == 0.0
    server.handle(_set("GDN_MODE", encode_value(1, INT32), INT32), PEER)
    assert server.table.value("GDN_MODE") == 1.0
    assert server.table.gains.guidance.mode == "literal"  # type: ignore[attr-defined]
    assert server.table.gains.guidance.anti_windup is False  # type: ignore[attr-defined]


def test_set_refused_keeps_the_value_and_says_why(server: ParamServer) -> None:
    (error, to), (reply, peer) = server.handle(_set("FNT_ALPHA", 1.5), PEER)
    e, m = _from((1, 1), error), _from((1, 1), reply)
    assert (e.get_type(), e.param_id, e.error) == ("PARAM_ERROR", "FNT_ALPHA", VALUE_OUT_OF_RANGE)
    assert to == peer == PEER  # the reason, then the old value, to the requester only
    assert (m.param_id, m.param_value) == ("FNT_ALPHA", 0.5)
    assert server.events == ["FNT_ALPHA = 1.5 not in (0, 1)"]
    assert server.table.gains == GAINS  # type: ignore[attr-defined]
    # A C-cast INT32 (1 sent as 1.0 but declared INT32) is read bytewise, as the vehicle
    # announces: 1065353216, refused, not misread as 1.
    (_, _), (reply, _) = server.handle(_set("GDN_MODE", 1.0, INT32), PEER)
    assert _from((1, 1), reply).param_value == 0.0
    assert server.events[-1] == "GDN_MODE = 1.06535322e+09 not in [0, 1]"


@pytest.mark.parametrize("target", [(2, 1), (1, 2), (7, 0)])
def test_messages_for_another_target_are_ignored(server: ParamServer, target: tuple) -> None:
    assert server.handle(_list(target), PEER) == []
    assert server.handle(_read("FNT_X1_U", target=target), PEER) == []
    assert server.handle(_set("FNT_X1_U", 2.0, target=target), PEER) == []
    assert server.table.gains == GAINS and server.events == []  # type: ignore[attr-defined]


def test_broadcast_target_is_served(server: ParamServer) -> None:
    assert len(server.handle(_list((0, 0)), PEER)) == N
    assert len(server.handle(_read("FNT_X1_U", target=(1, 0)), PEER)) == 1


def test_other_messages_are_not_the_servers(server: ParamServer) -> None:
    hb = _from(GCS, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    assert server.handle(hb, PEER) == []


@pytest.mark.parametrize("value", [0.03, 1e-5, 2.25, 1234.56, 0.636364, 7.0, 98765.4])
def test_real32_values_round_trip_as_typed(value: float) -> None:
    """Any decimal of up to 6 significant digits (float32's guaranteed precision)."""
    field = float(np.float32(encode_value(value, REAL32)))  # what the wire carries
    assert decode_value(field, REAL32) == value


@pytest.mark.parametrize("value", [0.0, 1.0, -1.0, 2**31 - 1, -(2**31)])
def test_int32_values_are_bytewise(value: float) -> None:
    field = float(np.float32(encode_value(value, INT32)))  # what the wire carries
    assert struct.pack("<f", field) == struct.pack("<i", int(value))
    assert decode_value(field, INT32) == value


def test_encode_refuses_what_a_float32_cannot_hold() -> None:
    with pytest.raises(ValueError, match="float32"):
        encode_value(1e39, REAL32)


# --- over real sockets ------------------------------------------------------------------


class _Vehicle:
    """A ParamServer behind an Endpoint.listen, run by a small loop in a thread; it announces
    its parameter encoding in AUTOPILOT_VERSION when asked, as the controller does."""

    def __init__(self, drop: Callable[[Any], bool] = lambda msg: False) -> None:
        self.table = ParamTable(GAINS)
        self.server = ParamServer(self.table, _apply_to(self.table))
        self.ep = Endpoint.listen(("127.0.0.1", 0), sysid=1, compid=1)
        self.drop = drop
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            for msg, addr in self.ep.poll(0.02):
                req = parse_command(msg)
                if req is not None and req.command == REQUEST_MESSAGE and req.params[0] == 148:
                    self.ep.send(autopilot_version((0, 1, 0), 1), to=addr)
                for reply, peer in self.server.handle(msg, addr):
                    if not self.drop(reply):
                        self.ep.send(reply, to=peer)  # peer None: every ground peer
                for text in self.server.events:
                    self.ep.send(statustext(text))
                self.server.events.clear()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=scale(5.0))
        self.ep.close()


@pytest.fixture
def link() -> Iterator[tuple[_Vehicle, Endpoint]]:
    vehicle = _Vehicle()
    ground = Endpoint.connect(vehicle.ep.local_address, sysid=255, compid=190)
    yield vehicle, ground
    ground.close()
    vehicle.close()


def test_client_fetch_get_set_over_sockets(link: tuple[_Vehicle, Endpoint]) -> None:
    vehicle, ep = link
    values = param_client.fetch_all(ep, 5.0)
    assert list(values) == list(IDS)
    assert all(wire_equal(values[pid], vehicle.table.value(pid)) for pid in IDS)
    assert param_client.get(ep, "FNT_X1_U") == 1.5
    assert param_client.set(ep, "FNT_X1_U", 2.25) == 2.25
    assert param_client.get(ep, "FNT_X1_U") == 2.25
    assert vehicle.table.gains.fontsm.X1[0] == 2.25
    assert param_client.set(ep, "GDN_ANTIWINDUP", 0) == 0.0
    assert vehicle.table.gains.guidance.anti_windup is False
    assert param_client.set(ep, "GDN_ANTIWINDUP", 1) == 1.0  # bytewise: not the float 1.0
    assert vehicle.table.gains.guidance.anti_windup is True
    assert param_client.get(ep, "GDN_ANTIWINDUP") == 1.0
    assert param_client.set(ep, "RCH_DELTA", 0.03, param_type=REAL32) == 0.03
    assert vehicle.table.gains.reaching.delta_s == 0.03


def test_client_set_refused_raises_with_the_vehicles_reason(
    link: tuple[_Vehicle, Endpoint],
) -> None:
    vehicle, ep = link
    with pytest.raises(ParamTransferError, match=r"FNT_ALPHA refused: VALUE_OUT_OF_RANGE "
                       r"\(FNT_ALPHA = 1.5 not in \(0, 1\)\)") as refused:  # fmt: skip
        param_client.set(ep, "FNT_ALPHA", 1.5)
    assert refused.value.error == VALUE_OUT_OF_RANGE
    assert vehicle.table.gains.fontsm.alpha == 0.5
    # An unknown parameter is an answer (PARAM_ERROR), not a timeout.
    with pytest.raises(ParamTransferError, match=r"NO_SUCH not read: DOES_NOT_EXIST") as unknown:
        param_client.get(ep, "NO_SUCH", scale(30.0))
    assert unknown.value.error == DOES_NOT_EXIST
    with pytest.raises(ParamTransferError, match=r"NO_SUCH refused: DOES_NOT_EXIST"):
        param_client.set(ep, "NO_SUCH", 1.0, scale(30.0))


def test_client_re_requests_what_the_list_lost() -> None:
    lost: set[int] = {3, 17, 64, N - 1}
    first_time = set(lost)

    def drop(msg: Any) -> bool:
        if msg.get_type() == "PARAM_VALUE" and msg.param_index in first_time:
            first_time.discard(msg.param_index)  # lost once, answered when asked again
            return True
        return False

    vehicle = _Vehicle(drop)
    ep = Endpoint.connect(vehicle.ep.local_address, sysid=255, compid=190)
    try:
        values = param_client.fetch_all(ep, 5.0)
    finally:
        ep.close()
        vehicle.close()
    assert list(values) == list(IDS) and not first_time
    assert values[IDS[17]] == float(np.float32(vehicle.table.value(IDS[17])))


def test_client_fetch_times_out_without_a_vehicle() -> None:
    silent = Endpoint.listen(("127.0.0.1", 0), sysid=1, compid=1)
    ep = Endpoint.connect(silent.local_address, sysid=255, compid=190)
    try:
        with pytest.raises(ParamTransferError, match=r"no parameters after 0\.5 s"):
            param_client.fetch_all(ep, 0.5)
    finally:
        ep.close()
        silent.close()


@pytest.mark.parametrize(
    ("kind", "fmt", "values"),
    [
        (mavlink.MAV_PARAM_TYPE_UINT8, "<B", [0, 1, 255]),
        (mavlink.MAV_PARAM_TYPE_INT8, "<b", [-128, -1, 0, 127]),
        (mavlink.MAV_PARAM_TYPE_UINT16, "<H", [0, 65535]),
        (mavlink.MAV_PARAM_TYPE_INT16, "<h", [-32768, 32767]),
        (mavlink.MAV_PARAM_TYPE_UINT32, "<I", [0, 1, 2**32 - 1]),
        (INT32, "<i", [-(2**31), 0, 1, 2**31 - 1]),
    ],
)
def test_every_integer_type_travels_bytewise(kind: int, fmt: str, values: list[int]) -> None:
    """The integer's own bytes, little-endian, first in the field and zero-padded (PX4's and
    MAVSDK's layout); back to the same integer."""
    for value in values:
        field = float(np.float32(encode_value(value, kind)))  # what the wire carries
        assert struct.pack("<f", field) == struct.pack(fmt, value).ljust(4, b"\x00")
        assert decode_value(field, kind) == value
    with pytest.raises(ValueError, match="does not fit"):
        encode_value(max(values) + 1, kind)
    with pytest.raises(ValueError, match="not an integer"):
        encode_value(0.5, kind)


def test_the_64_bit_types_are_refused() -> None:
    for kind in (mavlink.MAV_PARAM_TYPE_INT64, mavlink.MAV_PARAM_TYPE_REAL64):
        with pytest.raises(ValueError, match="unsupported"):
            encode_value(1, kind)


def test_c_cast_is_the_number_itself() -> None:
    assert encode_value(1, INT32, Encoding.C_CAST) == 1.0
    assert decode_value(1.0, INT32, Encoding.C_CAST) == 1.0


def test_the_client_uses_the_encoding_the_vehicle_announces(
    link: tuple[_Vehicle, Endpoint],
) -> None:
    _, ep = link
    assert param_client.encoding_of(ep, scale(10.0)) is Encoding.BYTEWISE
    # A vehicle that announces C-cast, and one that does not answer: C-cast.
    other = Endpoint.listen(("127.0.0.1", 0), sysid=1, compid=1)
    station = Endpoint.connect(other.local_address, sysid=255, compid=190)
    try:
        assert param_client.encoding_of(station, 0.2) is Encoding.C_CAST  # silent
        c_cast = autopilot_version((0, 1, 0), 1)
        c_cast.capabilities = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        station.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # heard: a peer
        deadline = time.monotonic() + scale(10.0)
        while not other.peers:
            assert time.monotonic() < deadline
            other.poll(0.05)
        other.send(c_cast)
        assert param_client.encoding_of(station, scale(10.0)) is Encoding.C_CAST
    finally:
        station.close()
        other.close()
