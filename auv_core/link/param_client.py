"""The ground side of the parameter protocol: fetch all, get and set over an endpoint.

The ground station owns the retries here: it re-requests by index what a PARAM_REQUEST_LIST
left out, resends PARAM_REQUEST_READ and PARAM_SET until the PARAM_VALUE it waits for comes
back, and gives up with :class:`ParamTransferError` after ``timeout_s``.

Values are encoded as the vehicle announces in AUTOPILOT_VERSION (asked for with
REQUEST_MESSAGE before the first transfer: bytewise or C-cast,
``auv_core/link/param_protocol.py``); a vehicle that announces neither, or does not answer,
is taken as C-cast, the number itself, which is what a station that knows nothing sends.

A refusal: a PARAM_ERROR addressed to us says why in the vehicle's terms (DOES_NOT_EXIST,
VALUE_OUT_OF_RANGE, ...), at once, with no retries; from a vehicle without PARAM_ERROR, a
PARAM_SET answered with another value than the one sent is refused too. Either way the
vehicle's STATUSTEXT naming the parameter, if one arrives, gives the reason in words.
"""

from __future__ import annotations

import time
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.link.commands import REQUEST_MESSAGE, command_long
from auv_core.link.endpoint import Endpoint
from auv_core.link.param_protocol import (
    ERROR_NAMES,
    Encoding,
    decode_value,
    encode_value,
    param_id_of,
    wire_equal,
)

# Broadcast ids: a connected endpoint reaches one vehicle, whatever its system id (several
# vehicles each have their own controller port).
VEHICLE = (0, 0)
AUTOPILOT_COMPID, GCS_SYSID = 1, 255
RESEND_S = 0.5  # a request with no answer for this long is sent again
QUIET_S = 0.3  # a list transfer that goes quiet this long re-requests what is missing
BATCH = 20  # missing parameters re-requested per round (one datagram)
STATUSTEXT_WAIT_S = 0.5  # how long a refusal waits for the vehicle's reason
VERSION_WAIT_S = 1.5  # how long to wait for AUTOPILOT_VERSION before taking C-cast
AUTOPILOT_VERSION_ID = 148


class ParamTransferError(RuntimeError):
    """A parameter transfer failed or a value was refused; the message says how.

    ``error`` is the vehicle's MAV_PARAM_ERROR when it sent one (None otherwise)."""

    def __init__(self, text: str, error: int | None = None) -> None:
        super().__init__(text)
        self.error = error


def _from_vehicle(msg: Any) -> bool:
    return msg.get_srcComponent() == AUTOPILOT_COMPID and msg.get_srcSystem() != GCS_SYSID


def encoding_of(ep: Endpoint, timeout_s: float = VERSION_WAIT_S) -> Encoding:
    """The parameter encoding the vehicle announces in AUTOPILOT_VERSION (module docstring)."""
    request = command_long(REQUEST_MESSAGE, AUTOPILOT_VERSION_ID)
    ep.send(request)
    deadline = last = time.monotonic()
    deadline += timeout_s
    while time.monotonic() < deadline:
        for msg, _ in ep.poll(0.05):
            if msg.get_type() == "AUTOPILOT_VERSION" and _from_vehicle(msg):
                caps = int(msg.capabilities)
                return Encoding.BYTEWISE if caps & Encoding.BYTEWISE.value else Encoding.C_CAST
        if time.monotonic() - last > RESEND_S:
            ep.send(request)
            last = time.monotonic()
    return Encoding.C_CAST


def _error_of(msg: Any) -> str:
    return ERROR_NAMES.get(int(msg.error), f"error {int(msg.error)}")


def _read_request(param_id: str = "", index: int = -1) -> Any:
    return mavlink.MAVLink_param_request_read_message(*VEHICLE, param_id.encode("ascii"), index)


def fetch_all(
    ep: Endpoint, timeout_s: float = 10.0, *, encoding: Encoding | None = None
) -> dict[str, float]:
    """Every parameter of the vehicle, id -> value, in param_index order.

    ``encoding`` None: the one the vehicle announces (:func:`encoding_of`)."""
    deadline = time.monotonic() + timeout_s
    encoding = _encoding(ep, encoding, timeout_s)
    request_list = mavlink.MAVLink_param_request_list_message(*VEHICLE)
    ep.send(request_list)
    got: dict[int, tuple[str, float]] = {}
    count: int | None = None
    last_news = time.monotonic()
    while count is None or len(got) < count:
        now = time.monotonic()
        if now >= deadline:
            have = f"{len(got)} of {count}" if count is not None else "no"
            raise ParamTransferError(f"{have} parameters after {timeout_s:g} s")
        for msg, _ in ep.poll(0.05):
            if msg.get_type() != "PARAM_VALUE" or not _from_vehicle(msg):
                continue
            if count is None:
                count = int(msg.param_count)
            index = int(msg.param_index)
            if 0 <= index < count and index not in got:
                value = decode_value(float(msg.param_value), int(msg.param_type), encoding)
                got[index] = (param_id_of(msg), value)
                last_news = time.monotonic()
        if time.monotonic() - last_news > QUIET_S:
            if count is None:
                ep.send(request_list)
            else:
                missing = [i for i in range(count) if i not in got][:BATCH]
                ep.send_many([_read_request(index=i) for i in missing])
            last_news = time.monotonic()
    return dict(got[i] for i in range(count))


def _wait_value(ep: Endpoint, request: Any, param_id: str, timeout_s: float) -> tuple[Any, str]:
    """Send ``request`` until a PARAM_VALUE for ``param_id`` arrives, or a PARAM_ERROR about it
    addressed to us; that message, and the STATUSTEXTs that came with it."""
    texts: list[str] = []
    ep.send(request)
    deadline = last = time.monotonic()
    deadline += timeout_s
    while time.monotonic() < deadline:
        found = None
        for msg, _ in ep.poll(0.05):  # the whole batch: a STATUSTEXT may follow the value
            if not _from_vehicle(msg):
                continue
            kind = msg.get_type()
            if kind == "STATUSTEXT":
                texts.append(str(msg.text))
            elif (kind == "PARAM_VALUE" or (kind == "PARAM_ERROR" and _to_us(ep, msg))) and (
                found is None and param_id_of(msg) == param_id
            ):
                found = msg
        if found is not None:
            return found, "\n".join(texts)
        if time.monotonic() - last > RESEND_S:
            ep.send(request)
            last = time.monotonic()
    raise ParamTransferError(f"no PARAM_VALUE for {param_id} within {timeout_s:g} s")


def _to_us(ep: Endpoint, msg: Any) -> bool:
    return int(msg.target_system) in (0, ep.sysid) and int(msg.target_component) in (0, ep.compid)


def _refused(ep: Endpoint, param_id: str, error: Any, texts: str, what: str) -> ParamTransferError:
    """The error for a PARAM_ERROR about ``param_id``, with the vehicle's reason if it comes."""
    reason = _reason(ep, param_id, texts)
    name = _error_of(error)
    return ParamTransferError(f"{param_id} {what}: {name}{f' ({reason})' if reason else ''}",
                              int(error.error))  # fmt: skip


def _encoding(ep: Endpoint, encoding: Encoding | None, timeout_s: float) -> Encoding:
    return encoding or encoding_of(ep, min(VERSION_WAIT_S, timeout_s / 2))


def get(
    ep: Endpoint, param_id: str, timeout_s: float = 5.0, *, encoding: Encoding | None = None
) -> float:
    """The value of one parameter, read by id (``encoding`` None: the vehicle's, asked)."""
    encoding = _encoding(ep, encoding, timeout_s)
    try:
        msg, texts = _wait_value(ep, _read_request(param_id), param_id, timeout_s)
    except ParamTransferError as exc:
        raise ParamTransferError(f"{exc} (unknown parameter?)") from None
    if msg.get_type() == "PARAM_ERROR":
        raise _refused(ep, param_id, msg, texts, "not read")
    return decode_value(float(msg.param_value), int(msg.param_type), encoding)


def set(  # shadows the builtin on purpose: the protocol's verb, next to get
    ep: Endpoint,
    param_id: str,
    value: float,
    timeout_s: float = 5.0,
    *,
    param_type: int | None = None,
    encoding: Encoding | None = None,
) -> float:
    """Set one parameter and return the value the vehicle now holds.

    Without ``param_type`` the parameter is read first (which also says whether it exists);
    without ``encoding``, the vehicle is asked for its own. ParamTransferError if the vehicle
    refuses (its PARAM_ERROR, or another value kept) or does not answer.
    """
    encoding = _encoding(ep, encoding, timeout_s)
    if param_type is None:
        msg, texts = _wait_value(ep, _read_request(param_id), param_id, timeout_s)
        if msg.get_type() == "PARAM_ERROR":
            raise _refused(ep, param_id, msg, texts, "refused")
        param_type = int(msg.param_type)
    try:
        field = encode_value(value, param_type, encoding)
    except ValueError as exc:
        raise ParamTransferError(f"{param_id}: {exc}") from None
    request = mavlink.MAVLink_param_set_message(
        *VEHICLE, param_id.encode("ascii"), field, param_type
    )
    reply, texts = _wait_value(ep, request, param_id, timeout_s)
    if reply.get_type() == "PARAM_ERROR":
        raise _refused(ep, param_id, reply, texts, "refused")
    now = decode_value(float(reply.param_value), int(reply.param_type), encoding)
    if wire_equal(now, decode_value(field, param_type, encoding)):
        return now
    reason = _reason(ep, param_id, texts)
    raise ParamTransferError(f"{param_id} refused: {reason or f'the vehicle kept {now:g}'}")


def _reason(ep: Endpoint, param_id: str, texts: str) -> str:
    """The vehicle's STATUSTEXT about ``param_id``, waiting briefly for it to arrive."""
    lines = texts.splitlines()
    deadline = time.monotonic() + STATUSTEXT_WAIT_S
    while True:
        for line in lines:
            if param_id in line:
                return line
        if time.monotonic() >= deadline:
            return ""
        lines = [
            str(msg.text)
            for msg, _ in ep.poll(0.05)
            if msg.get_type() == "STATUSTEXT" and _from_vehicle(msg)
        ]
