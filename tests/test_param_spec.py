"""The parameter protocol as the spec and real stations read it, against a running, armed
auv-controller: the encoding AUTOPILOT_VERSION announces (bytewise) used for every INT32, and
refusals answered with PARAM_ERROR (issue 15). Raw pymavlink frames first, then the real
MAVSDK-Python (4.1, the native binding) through its own param plugin, then auv-ground."""

from __future__ import annotations

import asyncio
import struct
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from conftest import Processes, auv_ground, scale
from pymavlink.dialects.v20 import common as mavlink

from auv_core.link.commands import REQUEST_MESSAGE, command_long
from auv_core.link.endpoint import Endpoint, parse_address
from auv_core.link.param_protocol import (
    DOES_NOT_EXIST,
    INT32,
    PERMISSION_DENIED,
    REAL32,
    TYPE_MISMATCH,
    VALUE_OUT_OF_RANGE,
)

GCS = (255, 190)
BYTEWISE = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
C_CAST = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST


def _bits(value: float) -> bytes:
    return struct.pack("<f", value)


@pytest.fixture(scope="module")
def vehicle(module_processes: Processes) -> str:
    """A controller following Scenario 2 (armed): the ground address."""
    ctl = module_processes.controller("--mission-store", "none", "--scenario", "2",
                                      "--autostart")  # fmt: skip
    module_processes.simulator("--lockstep", "--scenario", "2", "--duration", "100000",
                               port=ctl.vehicle_port)  # fmt: skip
    return ctl.address


@pytest.fixture
def station(vehicle: str) -> Iterator[Endpoint]:
    ep = Endpoint.connect(parse_address(vehicle), sysid=GCS[0], compid=GCS[1])
    yield ep
    ep.close()


def _until(ep: Endpoint, request: Any, want: Callable[[Any], bool], timeout: float = 30.0) -> list:
    """Send ``request`` (again every second) until a message ``want`` accepts arrives; every
    message from the vehicle up to and including it, in order."""
    seen: list[Any] = []
    ep.send(request)
    deadline = last = time.monotonic()
    deadline += scale(timeout)
    while time.monotonic() < deadline:
        for msg, _ in ep.poll(0.05):
            if msg.get_srcComponent() == 1 and msg.get_srcSystem() == 1:
                seen.append(msg)
                if want(msg):
                    return seen
        if time.monotonic() - last > 1.0:
            ep.send(request)
            last = time.monotonic()
    raise AssertionError(f"no answer to {request.get_type()} within {scale(timeout):g} s")


def _about(pid: str, *kinds: str) -> Callable[[Any], bool]:
    return lambda m: m.get_type() in kinds and m.param_id == pid


def _set(pid: str, field: float, kind: int) -> Any:
    return mavlink.MAVLink_param_set_message(1, 1, pid.encode(), field, kind)


def test_autopilot_version_announces_bytewise(station: Endpoint) -> None:
    seen = _until(station, command_long(REQUEST_MESSAGE, 148),
                  lambda m: m.get_type() == "AUTOPILOT_VERSION")  # fmt: skip
    caps = int(seen[-1].capabilities)
    assert caps & BYTEWISE and not caps & C_CAST


def test_int32_values_travel_bytewise(station: Endpoint) -> None:
    read = mavlink.MAVLink_param_request_read_message(1, 1, b"GDN_ANTIWINDUP", -1)
    value = _until(station, read, _about("GDN_ANTIWINDUP", "PARAM_VALUE"))[-1]
    assert value.param_type == INT32 and _bits(value.param_value) == struct.pack("<i", 1)
    # Set bytewise (as MAVSDK and PX4 stations do): 0, then 1 again.
    for n in (0, 1):
        field = struct.unpack("<f", struct.pack("<i", n))[0]
        echo = _until(station, _set("GDN_ANTIWINDUP", field, INT32),
                      _about("GDN_ANTIWINDUP", "PARAM_VALUE", "PARAM_ERROR"))[-1]  # fmt: skip
        assert echo.get_type() == "PARAM_VALUE" and _bits(echo.param_value) == _bits(field)
    # A station that does not know the encoding (MAVProxy with a GENERIC autopilot) sets an
    # integer parameter as a REAL32 number: read as the number it is.
    echo = _until(station, _set("GDN_MODE", 1.0, REAL32),
                  _about("GDN_MODE", "PARAM_VALUE", "PARAM_ERROR"))[-1]  # fmt: skip
    assert echo.get_type() == "PARAM_ERROR" and echo.error == PERMISSION_DENIED  # armed: rebuild
    echo = _until(station, _set("GDN_AWRATE", 0.0, REAL32),
                  _about("GDN_AWRATE", "PARAM_VALUE", "PARAM_ERROR"))[-1]  # fmt: skip
    assert echo.get_type() == "PARAM_VALUE" and echo.param_type == INT32
    assert _bits(echo.param_value) == struct.pack("<i", 0)
    _until(station, _set("GDN_AWRATE", struct.unpack("<f", struct.pack("<i", 1))[0], INT32),
           _about("GDN_AWRATE", "PARAM_VALUE"))  # fmt: skip


@pytest.mark.parametrize(
    ("pid", "field", "kind", "error"),
    [
        ("FNT_ALPHA", 1.5, REAL32, VALUE_OUT_OF_RANGE),  # out of (0, 1)
        ("GDN_ANTIWINDUP", 1.0, INT32, VALUE_OUT_OF_RANGE),  # C-cast 1.0 read bytewise: 1065353216
        ("FNT_ALPHA", 0.6, REAL32, PERMISSION_DENIED),  # a rebuild, while armed
        ("RCH_Z1", 2.0, INT32, TYPE_MISMATCH),  # a REAL32 parameter sent as an INT32
    ],
)
def test_a_refused_set_is_answered_with_param_error_then_the_kept_value(
    station: Endpoint, pid: str, field: float, kind: int, error: int
) -> None:
    read = mavlink.MAVLink_param_request_read_message(1, 1, pid.encode(), -1)
    before = _until(station, read, _about(pid, "PARAM_VALUE"))[-1]
    seen = _until(station, _set(pid, field, kind), _about(pid, "PARAM_VALUE"))
    answers = [m for m in seen if m.get_type() in ("PARAM_ERROR", "PARAM_VALUE")]
    assert [m.get_type() for m in answers][-2:] == ["PARAM_ERROR", "PARAM_VALUE"]
    reason, kept = answers[-2:]
    assert (reason.target_system, reason.target_component) == GCS  # to the requester
    assert reason.error == error and reason.param_index == before.param_index
    assert _bits(kept.param_value) == _bits(before.param_value)  # unchanged


def test_an_unknown_parameter_is_answered_does_not_exist(station: Endpoint) -> None:
    for request in (mavlink.MAVLink_param_request_read_message(1, 1, b"NO_SUCH", -1),
                    _set("NO_SUCH", 1.0, REAL32)):  # fmt: skip
        reply = _until(station, request, _about("NO_SUCH", "PARAM_ERROR", "PARAM_VALUE"))[-1]
        assert reply.get_type() == "PARAM_ERROR" and reply.error == DOES_NOT_EXIST
        assert (reply.target_system, reply.target_component) == GCS
    index = mavlink.MAVLink_param_request_read_message(1, 1, b"", 30000)
    reply = _until(station, index, lambda m: m.get_type() == "PARAM_ERROR")[-1]
    assert (reply.error, reply.param_index) == (DOES_NOT_EXIST, 30000)


def test_mavsdk_param_plugin_reads_sets_and_reports_refusals(vehicle: str) -> None:
    """The real MAVSDK-Python: int and float parameters, the whole list, and refusals as its
    ParamResult (before: INT32 read as 1065353216, set_param_int and refusals TIMEOUT)."""
    pytest.importorskip("mavsdk", reason="mavsdk is not installed (pip install -e '.[test]')")
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.param.param import ParamAsync
    from mavsdk.plugins.param.param import ParamError, ParamResult

    async def session() -> dict[str, Any]:
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        await sdk.add_any_connection(f"udpout://{vehicle}")
        system = await sdk.first_autopilot(timeout_s=scale(30.0))
        param = ParamAsync(system)
        out: dict[str, Any] = {"antiwindup": await param.get_param_int("GDN_ANTIWINDUP")}
        await param.set_param_int("GDN_ANTIWINDUP", 0)
        out["after_set_0"] = await param.get_param_int("GDN_ANTIWINDUP")
        await param.set_param_int("GDN_ANTIWINDUP", 1)
        out["after_set_1"] = await param.get_param_int("GDN_ANTIWINDUP")
        out["z1"] = await param.get_param_float("RCH_Z1")
        await param.set_param_float("RCH_Z1", 4.25)
        out["z1_set"] = await param.get_param_float("RCH_Z1")
        await param.set_param_float("RCH_Z1", out["z1"])
        every = await param.get_all_params()
        out["ints"] = {p.name: p.value for p in every.int_params}
        out["floats"] = {p.name: p.value for p in every.float_params}
        for name, call in (("out_of_range", param.set_param_float("FNT_ALPHA", 1.5)),
                           ("int_out_of_range", param.set_param_int("GDN_ANTIWINDUP", 5)),
                           ("unknown_get", param.get_param_float("NO_SUCH")),
                           ("unknown_set", param.set_param_float("NO_SUCH", 1.0))):  # fmt: skip
            try:
                await call
                out[name] = None
            except ParamError as exc:
                out[name] = exc.result
        return out

    got = asyncio.run(session())
    assert (got["antiwindup"], got["after_set_0"], got["after_set_1"]) == (1, 0, 1)
    assert (got["z1"], got["z1_set"]) == (5.0, 4.25)
    assert got["ints"]["GDN_ANTIWINDUP"] == 1 and got["ints"]["GDN_MODE"] == 0
    assert got["floats"]["FNT_ALPHA"] == 0.5 and "GDN_ANTIWINDUP" not in got["floats"]
    assert got["out_of_range"] == ParamResult.VALUE_OUT_OF_RANGE
    assert got["int_out_of_range"] == ParamResult.VALUE_OUT_OF_RANGE
    assert got["unknown_get"] == ParamResult.DOES_NOT_EXIST
    assert got["unknown_set"] == ParamResult.DOES_NOT_EXIST


def test_auv_ground_param_set_prints_the_refusal(vehicle: str) -> None:
    res = auv_ground("param", "set", "FNT_ALPHA", "1.5", "--connect", vehicle,
                     "--timeout", f"{scale(30.0):g}")  # fmt: skip
    assert res.returncode == 1
    assert "FNT_ALPHA refused: VALUE_OUT_OF_RANGE (FNT_ALPHA = 1.5 not in (0, 1))" in res.stderr
    res = auv_ground("param", "set", "NO_SUCH", "1", "--connect", vehicle,
                     "--timeout", f"{scale(30.0):g}")  # fmt: skip
    assert res.returncode == 1 and "NO_SUCH refused: DOES_NOT_EXIST" in res.stderr
    res = auv_ground("param", "get", "GDN_ANTIWINDUP", "--connect", vehicle)
    assert res.returncode == 0 and res.stdout.strip() == "GDN_ANTIWINDUP = 1", res.stderr
