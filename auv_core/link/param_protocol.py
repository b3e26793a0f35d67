"""The vehicle side of the MAVLink parameter protocol, as a pure state machine.

https://mavlink.io/en/services/parameter.html: PARAM_REQUEST_LIST is answered with one
PARAM_VALUE per parameter (param_index i of param_count n); PARAM_REQUEST_READ names one
parameter by id (param_index -1) or by index, and an unknown one gets no answer at all;
PARAM_SET is answered with a PARAM_VALUE holding the value the vehicle now has. The machine
never touches a socket or a clock: :meth:`ParamServer.handle` takes a message and an opaque
``peer`` and returns the messages to send, each with its peer; ``None`` means every ground
peer (an accepted PARAM_SET is broadcast so that every ground station stays current). A refused
PARAM_SET is answered to the requester only, with the unchanged value, and the reason goes to
:attr:`ParamServer.events` (for STATUSTEXT), as do requests for unknown parameters. Messages
addressed to another system or component are ignored (0 is the broadcast id).

The table and what a change does belong to the caller: ``table`` gives ``ids`` (their order
is param_index), ``value(id)`` and ``type_of(id)`` (MAV_PARAM_TYPE); ``apply(id, value)``
returns None when it has taken the value (the table then reports it) or the reason it refuses.

Value encoding: C-cast (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST, as ArduPilot and MAVProxy
do): ``param_value`` carries the number itself, an INT32 parameter as the float of its value
(1 is 1.0). The INT32 parameters here are 0/1 flags and a two-valued enum, exact in a float.
The ``param_type`` of a PARAM_SET is not trusted: the vehicle knows each parameter's type. A
ground station that encodes bytewise sends 1 as the bit pattern 1.4e-45, which is refused as
not an integer, so the mismatch cannot slip through as a value. A REAL32 value arrives as a
float32 and is taken as the shortest decimal that is the same float32 (0.03, not
0.029999999329447746), so a value typed with up to 6 significant digits (float32's guaranteed
precision) is stored and written to the gains file as typed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.link.access import addressed_to

REAL32 = int(mavlink.MAV_PARAM_TYPE_REAL32)
INT32 = int(mavlink.MAV_PARAM_TYPE_INT32)
CAPABILITY = int(mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)

Out = list[tuple[Any, Any]]  # (message, peer); peer None: every ground peer
Apply = Callable[[str, float], str | None]


class ParamTableLike(Protocol):
    """What the server reads: ids in param_index order, each one's value and MAV_PARAM_TYPE."""

    @property
    def ids(self) -> Sequence[str]: ...

    def value(self, param_id: str) -> float: ...

    def type_of(self, param_id: str) -> int: ...


def encode_value(value: float, param_type: int) -> float:
    """The ``param_value`` field for ``value`` (C-cast: the number itself, for every type).

    ValueError if a finite value does not fit a float32 (the field would not pack).
    """
    out = float(value)
    if np.isfinite(out) and abs(out) > float(np.finfo(np.float32).max):
        raise ValueError(f"{value!r} does not fit a float32 param_value")
    if param_type not in (REAL32, INT32):
        raise ValueError(f"unsupported MAV_PARAM_TYPE {param_type}")
    return out


def decode_value(field: float, param_type: int) -> float:
    """The value a ``param_value`` field carries (module docstring: C-cast, shortest float32)."""
    if param_type == REAL32:
        return float(str(np.float32(field)))
    return float(field)


def wire_equal(a: float, b: float) -> bool:
    """True when two values travel as the same float32 (what a PARAM_VALUE can confirm)."""
    return bool(np.float32(a) == np.float32(b))


def param_id_of(msg: Any) -> str:
    """The param_id of a message as text (pymavlink gives str, cut at the first NUL)."""
    raw = msg.param_id
    if isinstance(raw, bytes):
        raw = raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(raw)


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

    def unchanged(self, msg: Any, peer: Any) -> Out:
        """The answer to a PARAM_SET its receiver will not take (e.g. unsigned): the value it
        keeps, to the requester only (nothing for an unknown parameter)."""
        found = self._index.get(param_id_of(msg))
        return [] if found is None else [(self.param_value(found), peer)]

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
                    self.events.append(f"unknown parameter {pid}")
                    return []
                index = found
            elif not 0 <= index < len(self.ids):
                self.events.append(f"no parameter at index {index} of {len(self.ids)}")
                return []
            return [(self.param_value(index), peer)]
        pid = param_id_of(msg)
        found = self._index.get(pid)
        if found is None:
            self.events.append(f"unknown parameter {pid}")
            return []
        value = decode_value(float(msg.param_value), self.table.type_of(pid))
        reason = self.apply(pid, value)
        reply = self.param_value(found)
        if reason is None:
            return [(reply, None)]
        self.events.append(reason)
        return [(reply, peer)]
