"""The vehicle side of the MAVLink parameter protocol, as a pure state machine.

https://mavlink.io/en/services/parameter.html: PARAM_REQUEST_LIST is answered with one
PARAM_VALUE per parameter (param_index i of param_count n); PARAM_REQUEST_READ names one
parameter by id (param_index -1) or by index; PARAM_SET is answered with a PARAM_VALUE holding
the value the vehicle now has. The machine never touches a socket or a clock:
:meth:`ParamServer.handle` takes a message and an opaque ``peer`` and returns the messages to
send, each with its peer; ``None`` means every ground peer (an accepted PARAM_SET is broadcast
so that every ground station stays current). Messages addressed to another system or component
are ignored (0 is the broadcast id).

Refusals. The spec: a vehicle that supports PARAM_ERROR sends it for any error, alongside the
PARAM_VALUE when the value can be known; a station without PARAM_ERROR learns of a refused
PARAM_SET from a PARAM_VALUE that holds the unchanged value (and of an unknown parameter from
silence, after its retries). So:

- an unknown id or index (read or set): PARAM_ERROR ``DOES_NOT_EXIST`` to the requester, and
  nothing else (there is no value to tell);
- a refused PARAM_SET of a known parameter: PARAM_ERROR to the requester (``VALUE_OUT_OF_RANGE``
  for a value the table refuses, ``TYPE_MISMATCH`` for a param_type that cannot be this
  parameter's, ``PERMISSION_DENIED`` for what the vehicle will not change now, e.g. while
  armed, or for an unsigned write), then the PARAM_VALUE with the unchanged value, to the
  requester only: the value did not change, so every other station's copy is still current,
  and a refused write cannot make the vehicle broadcast. PARAM_ERROR goes first so that a
  station that waits for either reads the reason, not an unexplained old value (MAVSDK 4.1
  reports it as its ParamResult, e.g. VALUE_OUT_OF_RANGE, instead of retrying to a TIMEOUT).

The reason, in words, goes to :attr:`ParamServer.events` (for STATUSTEXT) in every case.

The table and what a change does belong to the caller: ``table`` gives ``ids`` (their order
is param_index), ``value(id)`` and ``type_of(id)`` (MAV_PARAM_TYPE); ``apply(id, value)``
returns None when it has taken the value (the table then reports it) or a :class:`Refusal`.

Value encoding: bytewise (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE, as PX4 and MAVSDK
do, and as AUTOPILOT_VERSION announces): the ``param_value`` float field carries an integer
parameter's own bytes, little-endian in the field's first bytes and zero-padded (an INT32 1
travels as the float whose bits are 0x00000001, 1.4e-45); a REAL32 the number itself. Every
integer type that fits the field is encoded so (INT8 to UINT32); the 64-bit types do not fit
and are refused (``TYPE_UNSUPPORTED``). C-cast (the number as a float, ArduPilot's encoding)
is here too for the ground side of a vehicle that announces it (``param_client``).

A PARAM_SET is read by the type it declares: an integer type as the vehicle's own type,
bytewise; REAL32 as a number, which for an integer parameter must be an integer. The second
is what a station that does not know the encoding sends: MAVProxy 1.8.74 decodes bytewise
only when the HEARTBEAT says PX4 (it never reads AUTOPILOT_VERSION's flags) and otherwise sets
every parameter as a REAL32 float, so ``param set GDN_ANTIWINDUP 0`` still works from it.
What MAVProxy shows of an INT32 is the raw field, though (measured with 1.8.74 against this
controller): ``param show`` prints an INT32 1 as 1.401298464324817e-45 (0 as 0.0); ``param set
GDN_ANTIWINDUP 1`` is applied, and MAVProxy then reports "Failed to set GDN_ANTIWINDUP to 1
(invalid returned value 1.4e-45)" after its retries; and the parameter file it saves prints
1.4e-45 as 0.000000, so a MAVProxy save and load turns INT32 ones into zeros. Use
``auv-ground param`` (or MAVSDK, QGroundControl) for the INT32 parameters.
A REAL32 parameter set with an integer type, or an integer parameter with another integer
type, is refused (``TYPE_MISMATCH``). A REAL32 value arrives as a float32 and is taken as the
shortest decimal that is the same float32 (0.03, not 0.029999999329447746), so a value typed
with up to 6 significant digits (float32's guaranteed precision) is stored and written to the
gains file as typed.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any, Protocol

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.link.access import addressed_to

REAL32 = int(mavlink.MAV_PARAM_TYPE_REAL32)
INT32 = int(mavlink.MAV_PARAM_TYPE_INT32)
#: The integer types that fit the 4-byte field, as struct formats (little-endian, as the wire).
_FORMATS = {
    "UINT8": "<B",
    "INT8": "<b",
    "UINT16": "<H",
    "INT16": "<h",
    "UINT32": "<I",
    "INT32": "<i",
}
_INTEGER_FORMATS = {int(getattr(mavlink, f"MAV_PARAM_TYPE_{n}")): f for n, f in _FORMATS.items()}
TYPE_NAMES = {REAL32: "REAL32"} | {
    int(getattr(mavlink, f"MAV_PARAM_TYPE_{n}")): n for n in _FORMATS
}

# MAV_PARAM_ERROR. pymavlink 2.4.50's dialect stops at READ_ONLY (5); the current common.xml
# (the one MAVSDK 4.1 is built with) goes on with 6 TYPE_UNSUPPORTED, 7 TYPE_MISMATCH.
DOES_NOT_EXIST = int(mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST)
VALUE_OUT_OF_RANGE = int(mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
PERMISSION_DENIED = int(mavlink.MAV_PARAM_ERROR_PERMISSION_DENIED)
READ_ONLY = int(mavlink.MAV_PARAM_ERROR_READ_ONLY)
TYPE_UNSUPPORTED, TYPE_MISMATCH = 6, 7
ERROR_NAMES = {DOES_NOT_EXIST: "DOES_NOT_EXIST", VALUE_OUT_OF_RANGE: "VALUE_OUT_OF_RANGE",
               PERMISSION_DENIED: "PERMISSION_DENIED", READ_ONLY: "READ_ONLY",
               TYPE_UNSUPPORTED: "TYPE_UNSUPPORTED", TYPE_MISMATCH: "TYPE_MISMATCH"}  # fmt: skip


class Encoding(Enum):
    """How an integer parameter travels in the float field (module docstring)."""

    BYTEWISE = int(mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
    C_CAST = int(mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)


#: The encoding this vehicle uses, and the capability flag AUTOPILOT_VERSION announces.
ENCODING = Encoding.BYTEWISE
CAPABILITY = ENCODING.value

Out = list[tuple[Any, Any]]  # (message, peer); peer None: every ground peer


@dataclass(frozen=True)
class Refusal:
    """Why a value was not taken: a MAV_PARAM_ERROR and the words for STATUSTEXT."""

    error: int
    text: str


Apply = Callable[[str, float], Refusal | None]


class ParamTableLike(Protocol):
    """What the server reads: ids in param_index order, each one's value and MAV_PARAM_TYPE."""

    @property
    def ids(self) -> Sequence[str]: ...

    def value(self, param_id: str) -> float: ...

    def type_of(self, param_id: str) -> int: ...


def encode_value(value: float, param_type: int, encoding: Encoding = ENCODING) -> float:
    """The ``param_value`` field for ``value`` of ``param_type`` (module docstring).

    ValueError if the value does not fit the type (a finite REAL32 beyond float32, an integer
    type given a fraction or a number outside its range) or the type is not supported.
    """
    out = float(value)
    if param_type == REAL32:
        if np.isfinite(out) and abs(out) > float(np.finfo(np.float32).max):
            raise ValueError(f"{value!r} does not fit a float32 param_value")
        return out
    fmt = _INTEGER_FORMATS.get(param_type)
    if fmt is None:
        raise ValueError(f"unsupported MAV_PARAM_TYPE {param_type}")
    if not out.is_integer():
        raise ValueError(f"{value!r} is not an integer ({TYPE_NAMES[param_type]})")
    try:
        raw = struct.pack(fmt, int(out))
    except struct.error:
        raise ValueError(f"{value!r} does not fit {TYPE_NAMES[param_type]}") from None
    if encoding is Encoding.C_CAST:
        return out
    return float(struct.unpack("<f", raw.ljust(4, b"\x00"))[0])


def decode_value(field: float, param_type: int, encoding: Encoding = ENCODING) -> float:
    """The value a ``param_value`` field carries (module docstring: shortest float32 for a
    REAL32, the integer's bytes for an integer type, bytewise)."""
    if param_type == REAL32:
        return float(str(np.float32(field)))
    fmt = _INTEGER_FORMATS.get(param_type)
    if fmt is None or encoding is Encoding.C_CAST:
        return float(field)
    raw = struct.pack("<f", field)[: struct.calcsize(fmt)]
    return float(struct.unpack(fmt, raw)[0])


def wire_equal(a: float, b: float) -> bool:
    """True when two values are the same float32 (what a PARAM_VALUE can confirm)."""
    return bool(np.float32(a) == np.float32(b))


def param_id_of(msg: Any) -> str:
    """The param_id of a message as text (pymavlink gives str, cut at the first NUL)."""
    raw = msg.param_id
    if isinstance(raw, bytes):
        raw = raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(raw)


def param_error(msg: Any, error: int, index: int = -1) -> Any:
    """PARAM_ERROR answering ``msg``, addressed to its sender (an id that is not ASCII, which
    no parameter's is, comes back with '?' for what is not)."""
    pid = param_id_of(msg).encode("ascii", errors="replace")[:16]
    return mavlink.MAVLink_param_error_message(
        msg.get_srcSystem(), msg.get_srcComponent(), pid, index, error
    )


class ParamServer:
    """The vehicle's parameter protocol over a table (module docstring)."""

    def __init__(
        self, table: ParamTableLike, apply: Apply, *, sysid: int = 1, compid: int = 1
    ) -> None:
        self.table, self.apply = table, apply
        self.sysid, self.compid = sysid, compid
        self.ids = tuple(table.ids)
        self._index = {pid: i for i, pid in enumerate(self.ids)}
        self.events: list[str] = []  # what happened, for STATUSTEXT and logs

    def param_value(self, index: int) -> Any:
        """PARAM_VALUE of the parameter at ``index``, with its current value."""
        pid = self.ids[index]
        kind = self.table.type_of(pid)
        value = encode_value(self.table.value(pid), kind)
        return mavlink.MAVLink_param_value_message(
            pid.encode("ascii"), value, kind, len(self.ids), index
        )

    def _for_us(self, msg: Any) -> bool:
        return addressed_to(msg, self.sysid, self.compid)

    def refuse(self, msg: Any, peer: Any, error: int) -> Out:
        """The answer to a PARAM_SET that is not taken (``error`` a MAV_PARAM_ERROR): PARAM_ERROR,
        then the value kept (for a known parameter), both to the requester only."""
        found = self._index.get(param_id_of(msg))
        reply = param_error(msg, error, -1 if found is None else found)
        return [(reply, peer)] + ([] if found is None else [(self.param_value(found), peer)])

    def _unknown(self, msg: Any, peer: Any, text: str, index: int = -1) -> Out:
        self.events.append(text)
        return [(param_error(msg, DOES_NOT_EXIST, index), peer)]

    def handle(self, msg: Any, peer: Any) -> Out:
        """React to one ground message; return the replies, each with its peer."""
        kind = msg.get_type()
        if kind not in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            return []
        if not self._for_us(msg):
            return []
        if kind == "PARAM_REQUEST_LIST":
            return [(self.param_value(i), peer) for i in range(len(self.ids))]
        if kind == "PARAM_REQUEST_READ":
            index = int(msg.param_index)
            if index == -1:
                pid = param_id_of(msg)
                found = self._index.get(pid)
                if found is None:
                    return self._unknown(msg, peer, f"unknown parameter {pid}")
                index = found
            elif not 0 <= index < len(self.ids):
                return self._unknown(msg, peer, f"no parameter at index {index} of "
                                     f"{len(self.ids)}", index)  # fmt: skip
            return [(self.param_value(index), peer)]
        return self._set(msg, peer)

    def _set(self, msg: Any, peer: Any) -> Out:
        pid = param_id_of(msg)
        found = self._index.get(pid)
        if found is None:
            return self._unknown(msg, peer, f"unknown parameter {pid}")
        ours, theirs = self.table.type_of(pid), int(msg.param_type)
        if theirs not in (REAL32, ours):
            name = TYPE_NAMES.get(theirs, f"type {theirs}")
            error = TYPE_MISMATCH if theirs in TYPE_NAMES else TYPE_UNSUPPORTED
            refusal: Refusal | None = Refusal(error, f"{pid}: set as {name}, it is "
                                              f"{TYPE_NAMES[ours]}")  # fmt: skip
        else:
            value = decode_value(float(msg.param_value), ours if theirs == ours else REAL32)
            refusal = self.apply(pid, value)
        if refusal is None:
            return [(self.param_value(found), None)]
        self.events.append(refusal.text)
        return self.refuse(msg, peer, refusal.error)
