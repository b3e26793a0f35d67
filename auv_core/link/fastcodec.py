"""Precompiled MAVLink 2 codecs for the vehicle link's per-cycle messages (issue 16).

Every lockstep cycle carries ATTITUDE (30) and LOCAL_POSITION_NED (32) from the simulator and
HIL_ACTUATOR_CONTROLS (93) back; HEARTBEAT (0) comes along once a second. pymavlink builds an
object per message and walks its fields in Python (about 6 us to pack, 6-8 us to parse, DESIGN.md
§8); here each message is one precompiled ``struct`` layout (pymavlink's own, so the field order,
sorted by size, and the float32 rounding of doubles are pymavlink's by construction) packed
straight into a caller's buffer, and decoding returns plain tuples. pymavlink stays the
reference (the tests check every frame byte for byte against ``msg.pack(mav)``) and the codec of
everything else (``auv_core/link/codec.py``).

Packing, into a preallocated buffer (no message objects, no bytes but the sent view)::

    buf = bytearray(2 * MAX_FRAME)
    n = pack_attitude(buf, 0, seq, sysid, compid, t_ms, roll, pitch, yaw, p, q, r)
    n = pack_local_position_ned(buf, n, (seq + 1) & 255, sysid, compid, t_ms, x, y, z, vx, vy, vz)
    sock.sendto(memoryview(buf)[:n], address)  # both frames in one datagram

Each ``pack_*`` writes one frame at ``buf[offset:]`` and returns the offset after it; ``buf``
must have ``MAX_FRAME`` bytes free there (the bytes past the frame are scratch: the payload is
packed whole before its trailing zeros are cut). The frame is exactly what pymavlink 2.4.50 sends:
MAVLink 2 header, the payload with its trailing zero bytes cut (one byte at least), the X.25
CRC with the message's CRC_EXTRA. The caller owns the sequence number (``seq``, 0-255): the
endpoint that also sends pymavlink messages must hand out one counter to both, as ground
stations count loss from its gaps. Values out of a field's range raise ``struct.error`` (a
float beyond float32 raises ``OverflowError``), as pymavlink's packing does. With
``signing`` (a :class:`~auv_core.link.signing.LinkSigning`) the frame is signed as
``Endpoint.pack`` signs: the link's id, its next timestamp and the project's
:func:`~auv_core.link.signing.frame_signature`.

Decoding, one received datagram at a time::

    for item in decode(datagram, parser):
        if type(item) is Frame and item.msgid == ATTITUDE_ID:
            t_ms, roll, pitch, yaw, p, q, r = item.fields

:func:`decode` reads the frames of ``FAST_IDS`` itself: it checks the length, the incompat
flags (0, or 1 for signed) and the CRC, zero-extends a truncated payload, and returns a
:class:`Frame` (ids, sequence and the fields in pymavlink's declared order, as
``MAVLink_*_message(...)`` takes them: HIL_ACTUATOR_CONTROLS' ``controls`` as a 16-tuple).
Every other byte goes to ``parser`` (the sender's ``pymavlink.MAVLink``, with
``robust_parsing`` as ``Endpoint`` sets it), so nothing is lost and the same messages come
out as from ``parser.parse_buffer(datagram)``, in the same order: other messages as pymavlink
objects, a frame that fails a check as pymavlink's BAD_DATA, a partial frame kept in the
parser for the next datagram (which then goes whole through pymavlink, as it holds the
start), and a fast message that pymavlink ends up parsing is handed back as a :class:`Frame`
too, so each message has one form. A parser given pymavlink's own signing key reads
everything itself. The parser's counters
(``total_packets_received``...) do not see the frames read here. With ``signing`` each
:class:`Frame` of a signed or unsigned MAVLink 2 frame carries the project's verdict
(:meth:`LinkSigning.check`, which counts it); pymavlink messages are returned unchecked, for
the caller to check as ``Endpoint.poll`` does.

Wiring into the nodes (after issue 15's Endpoint changes): ``Endpoint.poll`` calls
``decode(data, parser, self.signing)`` where it now calls ``parser.parse_buffer(data)`` and
hands each :class:`Frame` on as it is; the simulator keeps one ``bytearray(2 * MAX_FRAME)``,
packs ATTITUDE and LOCAL_POSITION_NED with the endpoint's next two sequence numbers and sends
the view; the controller packs HIL_ACTUATOR_CONTROLS the same way. Turning fields into the
state (the body velocity rotated out of NED) stays in ``codec.py``, on floats.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from operator import itemgetter
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.link.signing import Auth, LinkSigning, frame_signature

_MAGIC = mavlink.PROTOCOL_MARKER_V2
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id lo, hi
_HEADER_LEN = _HEADER.size  # 10
_CRC_LEN = 2
_SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN  # 13: link id, 6-byte timestamp, signature
#: The most bytes one frame takes (a full 255-byte payload, signed).
MAX_FRAME = _HEADER_LEN + 255 + _CRC_LEN + _SIGNATURE_LEN

_ATTITUDE = mavlink.MAVLink_attitude_message
_LOCAL_POSITION_NED = mavlink.MAVLink_local_position_ned_message
_HIL_ACTUATOR_CONTROLS = mavlink.MAVLink_hil_actuator_controls_message
_HEARTBEAT = mavlink.MAVLink_heartbeat_message
ATTITUDE_ID: int = _ATTITUDE.id
LOCAL_POSITION_NED_ID: int = _LOCAL_POSITION_NED.id
HIL_ACTUATOR_CONTROLS_ID: int = _HIL_ACTUATOR_CONTROLS.id
HEARTBEAT_ID: int = _HEARTBEAT.id
HIL_CONTROLS_LEN = 16

if mavlink.mcrf4xx is not None:  # pymavlink's compiled CRC (the fastcrc wheel)
    _crc16: Callable[[Any, int], int] = mavlink.mcrf4xx
else:  # pragma: no cover  (pymavlink without fastcrc: its pure-Python X.25, same sums)

    def _crc16(data: Any, crc: int) -> int:
        acc = mavlink.x25crc()
        acc.crc = crc
        acc.accumulate(bytes(data))
        return int(acc.crc)


class Frame(NamedTuple):
    """One decoded message of ``FAST_IDS``: its header and its fields (module docstring)."""

    msgid: int
    seq: int
    sysid: int
    compid: int
    fields: tuple[Any, ...]  # in pymavlink's declared order (``fieldnames``)
    auth: Auth | None = None  # the signing verdict, when decoded with a LinkSigning


class _Spec(NamedTuple):
    """A message's precompiled layout: pymavlink's payload struct (fields sorted by size), its
    CRC_EXTRA, and the reordering of the unpacked wire tuple into the declared field order."""

    msgid: int
    body: struct.Struct
    crc_extra: int
    extra_byte: bytes
    names: tuple[str, ...]
    declared: Callable[[tuple[Any, ...]], tuple[Any, ...]]


def _as_is(values: tuple[Any, ...]) -> tuple[Any, ...]:
    return values


def _declared_order(cls: Any) -> Callable[[tuple[Any, ...]], tuple[Any, ...]]:
    """The unpacked wire tuple -> the fields in declared order, from pymavlink's own tables:
    ``ordered_fieldnames`` is the wire order, ``array_lengths`` (in that order) an array's
    width (0: one value). An array comes out as a tuple."""
    slots: dict[str, int | slice] = {}
    at = 0
    for name, width in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True):
        slots[name] = slice(at, at + width) if width else at
        at += max(width, 1)
    items = [slots[name] for name in cls.fieldnames]
    if items == list(range(len(items))):
        return _as_is
    return itemgetter(*items)


def _spec(cls: Any) -> _Spec:
    return _Spec(cls.id, cls.unpacker, cls.crc_extra, bytes([cls.crc_extra]),
                 tuple(cls.fieldnames), _declared_order(cls))  # fmt: skip


_SPECS: dict[int, _Spec] = {
    s.msgid: s
    for s in map(_spec, (_ATTITUDE, _LOCAL_POSITION_NED, _HIL_ACTUATOR_CONTROLS, _HEARTBEAT))
}
_make_frame = Frame._make  # a Frame from one tuple, without NamedTuple's keyword handling
#: The message ids :func:`decode` reads itself; pymavlink reads the rest.
FAST_IDS = frozenset(_SPECS)
_ZEROS = bytes(255)
_CONTROL_PAD = [(0.0,) * (HIL_CONTROLS_LEN - k) for k in range(HIL_CONTROLS_LEN + 1)]


# -- packing ----------------------------------------------------------------------------------
def _seal(
    buf: bytearray, offset: int, spec: _Spec, seq: int, sysid: int, compid: int,
    signing: LinkSigning | None,
) -> int:  # fmt: skip
    """Finish the frame whose full payload is packed at ``buf[offset + 10:]``: cut its trailing
    zeros, write the header and the CRC (and the signature); the offset after the frame."""
    start = offset + _HEADER_LEN
    end = start + spec.body.size
    if buf[end - 1] == 0:  # MAVLink 2 sends no trailing zero bytes, but one byte at least
        end = start + max(1, len(buf[start:end].rstrip(b"\x00")))
    flags = _SIGNED if signing is not None else 0
    msgid = spec.msgid
    _HEADER.pack_into(buf, offset, _MAGIC, end - start, flags, 0, seq, sysid, compid,
                      msgid & 0xFFFF, msgid >> 16)  # fmt: skip
    # The CRC covers header (without the magic), payload and CRC_EXTRA: the extra byte sits
    # where the CRC goes, for one pass over contiguous bytes.
    buf[end] = spec.crc_extra
    crc = _crc16(memoryview(buf)[offset + 1 : end + 1], 0xFFFF)
    buf[end] = crc & 0xFF
    buf[end + 1] = crc >> 8
    end += _CRC_LEN
    if signing is None:
        return end
    stamp = signing.next_timestamp() & 0xFFFF_FFFF_FFFF  # 48 bits, as pymavlink writes it
    buf[end] = signing.link_id
    buf[end + 1 : end + 7] = stamp.to_bytes(6, "little")
    end += _SIGNATURE_LEN
    buf[end - 6 : end] = frame_signature(signing.key.secret, bytes(buf[offset:end]))
    return end


def _room(buf: bytearray, offset: int) -> None:
    if offset < 0 or len(buf) - offset < MAX_FRAME:
        raise ValueError(f"a frame needs {MAX_FRAME} bytes from offset {offset}; the buffer "
                         f"has {len(buf)}")  # fmt: skip


def pack_attitude(
    buf: bytearray, offset: int, seq: int, sysid: int, compid: int, time_boot_ms: int,
    roll: float, pitch: float, yaw: float, rollspeed: float, pitchspeed: float, yawspeed: float,
    *, signing: LinkSigning | None = None,
) -> int:  # fmt: skip
    """ATTITUDE at ``buf[offset:]``; the offset after it (module docstring)."""
    _room(buf, offset)
    _ATTITUDE.unpacker.pack_into(buf, offset + _HEADER_LEN, time_boot_ms, roll, pitch, yaw,
                                 rollspeed, pitchspeed, yawspeed)  # fmt: skip
    return _seal(buf, offset, _SPECS[ATTITUDE_ID], seq, sysid, compid, signing)


def pack_local_position_ned(
    buf: bytearray, offset: int, seq: int, sysid: int, compid: int, time_boot_ms: int,
    x: float, y: float, z: float, vx: float, vy: float, vz: float,
    *, signing: LinkSigning | None = None,
) -> int:  # fmt: skip
    """LOCAL_POSITION_NED at ``buf[offset:]``; the offset after it (module docstring)."""
    _room(buf, offset)
    _LOCAL_POSITION_NED.unpacker.pack_into(buf, offset + _HEADER_LEN, time_boot_ms, x, y, z,
                                           vx, vy, vz)  # fmt: skip
    return _seal(buf, offset, _SPECS[LOCAL_POSITION_NED_ID], seq, sysid, compid, signing)


def pack_hil_actuator_controls(
    buf: bytearray, offset: int, seq: int, sysid: int, compid: int, time_usec: int,
    controls: Sequence[float], mode: int, flags: int, *, signing: LinkSigning | None = None,
) -> int:  # fmt: skip
    """HIL_ACTUATOR_CONTROLS at ``buf[offset:]``; the offset after it. ``controls``: up to 16
    values, the rest sent as zeros (the node sends its four)."""
    if len(controls) > HIL_CONTROLS_LEN:
        raise ValueError(f"HIL_ACTUATOR_CONTROLS holds {HIL_CONTROLS_LEN} controls, "
                         f"not {len(controls)}")  # fmt: skip
    _room(buf, offset)
    pad = _CONTROL_PAD[len(controls)]
    _HIL_ACTUATOR_CONTROLS.unpacker.pack_into(buf, offset + _HEADER_LEN, time_usec, flags,
                                              *controls, *pad, mode)  # fmt: skip
    return _seal(buf, offset, _SPECS[HIL_ACTUATOR_CONTROLS_ID], seq, sysid, compid, signing)


def pack_heartbeat(
    buf: bytearray, offset: int, seq: int, sysid: int, compid: int, mav_type: int,
    autopilot: int, base_mode: int, custom_mode: int, system_status: int,
    mavlink_version: int = 3, *, signing: LinkSigning | None = None,
) -> int:  # fmt: skip
    """HEARTBEAT at ``buf[offset:]``; the offset after it (``mav_type`` is its ``type``)."""
    _room(buf, offset)
    _HEARTBEAT.unpacker.pack_into(buf, offset + _HEADER_LEN, custom_mode, mav_type, autopilot,
                                  base_mode, system_status, mavlink_version)  # fmt: skip
    return _seal(buf, offset, _SPECS[HEARTBEAT_ID], seq, sysid, compid, signing)


# -- decoding ---------------------------------------------------------------------------------
def frame_of(msg: Any, signing: LinkSigning | None = None) -> Frame:
    """The :class:`Frame` of a pymavlink message of ``FAST_IDS`` (one the parser read)."""
    spec = _SPECS[msg.get_msgId()]
    fields = tuple(tuple(v) if isinstance(v, list) else v
                   for v in (getattr(msg, name) for name in spec.names))  # fmt: skip
    auth = signing.check_message(msg) if signing is not None else None
    return Frame(spec.msgid, msg.get_seq(), msg.get_srcSystem(), msg.get_srcComponent(), fields,
                 auth)  # fmt: skip


def decode(data: bytes, parser: Any, signing: LinkSigning | None = None) -> list[Frame | Any]:
    """Every message in datagram ``data``, in order: :class:`Frame` for ``FAST_IDS``, pymavlink
    messages (BAD_DATA included) for the rest, as ``parser`` would give them (module
    docstring). ``parser``: the sender's ``pymavlink.MAVLink``, kept between datagrams."""
    out: list[Frame | Any] = []
    n = len(data)
    pos = 0
    # A parser holding the start of a frame reads on; one with pymavlink's own signing
    # checks every frame itself.
    if parser.buf_len() == 0 and parser.signing.secret_key is None:
        while n - pos >= _HEADER_LEN + _CRC_LEN and data[pos] == _MAGIC:
            _, mlen, flags, _, seq, sysid, compid, lo, hi = _HEADER.unpack_from(data, pos)
            crc_at = pos + _HEADER_LEN + mlen
            end = crc_at + _CRC_LEN + (_SIGNATURE_LEN if flags & _SIGNED else 0)
            if end > n:
                break  # a partial frame: the parser keeps it for the next datagram
            spec = _SPECS.get(lo | hi << 16)
            if (
                spec is not None
                and flags <= _SIGNED
                and _crc16(spec.extra_byte, _crc16(data[pos + 1 : crc_at], 0xFFFF))
                == data[crc_at] | data[crc_at + 1] << 8
            ):
                out.append(_frame(data, pos, end, mlen, seq, sysid, compid, spec, signing))
            else:  # another message, or one that fails a check: pymavlink's, from this frame
                out.extend(_parsed(parser, data[pos:end], signing))
            pos = end
    if pos < n:
        out.extend(_parsed(parser, data[pos:] if pos else data, signing))
    return out


def _frame(
    data: bytes, pos: int, end: int, mlen: int, seq: int, sysid: int, compid: int, spec: _Spec,
    signing: LinkSigning | None,
) -> Frame:  # fmt: skip
    """The :class:`Frame` of the checked frame at ``data[pos:end]``."""
    body = spec.body
    start = pos + _HEADER_LEN
    if mlen >= body.size:
        values = body.unpack_from(data, start)
    else:  # MAVLink 2 cut the payload's trailing zeros
        values = body.unpack(data[start : start + mlen] + _ZEROS[: body.size - mlen])
    auth = signing.check(bytes(data[pos:end]), (sysid, compid)) if signing is not None else None
    return _make_frame((spec.msgid, seq, sysid, compid, spec.declared(values), auth))


def _parsed(parser: Any, chunk: Any, signing: LinkSigning | None) -> list[Frame | Any]:
    """pymavlink's messages from ``chunk``, those of ``FAST_IDS`` as :class:`Frame`."""
    msgs = parser.parse_buffer(chunk) or []
    return [frame_of(m, signing) if m.get_msgId() in _SPECS else m for m in msgs]
