"""The precompiled vehicle-link codec (auv_core/link/fastcodec.py, issue 16) against pymavlink,
its reference: every frame it packs byte for byte as ``msg.pack(mav)`` packs it, for thousands
of random and edge values (zeros that truncate, NaN and infinities, extremes, negative zero,
every sequence number, id ranges), signed or not; decoding of pymavlink's frames (truncated,
signed) to the same fields; corrupted datagrams giving exactly pymavlink's messages (bad CRC,
wrong length, partial frames kept for the next datagram); several frames in one datagram; and
the codec over real UDP sockets and with a real lockstep ``auv-sim``.
"""

from __future__ import annotations

import math
import random
import socket
import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import HOST, Processes, free_port, scale

from auv_core.link import fastcodec
from auv_core.link.endpoint import Endpoint
from auv_core.link.fastcodec import Frame
from auv_core.link.fastcodec_bench import benchmark
from auv_core.link.signing import Auth, LinkSigning, SigningKey, now_ticks
from vehicle_sim.truthlog import field, read_table

# pymavlink through the wire seam's own import (MAVLINK20 set first), for the reference frames.
mavlink = fastcodec.mavlink

FLT_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
EDGE_FLOATS = [
    0.0, -0.0, math.nan, -math.nan, math.inf, -math.inf, 1.0, -1.0,
    2.0,  # 00 00 00 40: zero bytes inside a field
    FLT_MAX, -FLT_MAX, 1.1754943508222875e-38, 1.401298464324817e-45, -1.401298464324817e-45,
    5e-324,  # a double that float32 rounds to zero
    0.1, math.pi, 1e-7, 123456.789, 3.4028235677973366e38,  # rounds down to FLT_MAX
    struct.unpack("<f", b"\x01\x00\xc0\x7f")[0],  # a NaN with a payload
    struct.unpack("<d", b"\x01\x00\x00\x00\x00\x00\xf8\x7f")[0],  # a double NaN with a payload
]  # fmt: skip
U32_EDGES = [0, 1, 255, 256, 65535, 2**24, 2**31, 2**32 - 1]
U64_EDGES = [0, 1, 255, 2**32, 2**63, 2**64 - 1]
U8_EDGES = [0, 1, 127, 128, 254, 255]
KEY = SigningKey(bytes(range(32)))


def _float(rng: random.Random) -> float:
    """A value pymavlink can pack as float32: an edge, a random float32, a random double, a
    plain number."""
    while True:
        kind = rng.randrange(4)
        if kind == 0:
            x = rng.choice(EDGE_FLOATS)
        elif kind == 1:
            x = struct.unpack("<f", rng.randbytes(4))[0]
        elif kind == 2:
            x = struct.unpack("<d", rng.randbytes(8))[0]
        else:
            x = rng.uniform(-10.0, 10.0)
        try:
            struct.pack("<f", x)
        except OverflowError:
            continue  # beyond float32: both codecs refuse it (test_out_of_range_values)
        return x


def _uint(rng: random.Random, bits: int, edges: list[int]) -> int:
    return rng.choice(edges) if rng.random() < 0.3 else rng.randrange(2**bits)


def _zero_tail(rng: random.Random, values: list[Any]) -> list[Any]:
    """Often the trailing values zeroed (MAVLink 2 then cuts the payload short)."""
    if rng.random() < 0.35:
        k = rng.randrange(len(values) + 1)
        values = values[:k] + [type(v)(0) for v in values[k:]]
    return values


# One row per message: its pymavlink class, random field values in declared order (as the
# class takes them), and the fastcodec packer called with those values.
Case = tuple[Any, Callable[[random.Random], list[Any]], Callable[..., int]]


def _attitude_values(rng: random.Random) -> list[Any]:
    return _zero_tail(rng, [_uint(rng, 32, U32_EDGES)] + [_float(rng) for _ in range(6)])


def _hil_values(rng: random.Random) -> list[Any]:
    controls = [_float(rng) for _ in range(rng.randrange(17))]
    controls = _zero_tail(rng, controls)
    mode = _uint(rng, 8, U8_EDGES) if rng.random() < 0.7 else 0  # 0 lets the zeros truncate
    return [_uint(rng, 64, U64_EDGES), controls, mode, _uint(rng, 64, U64_EDGES)]


def _heartbeat_values(rng: random.Random) -> list[Any]:
    v = [_uint(rng, 8, U8_EDGES), _uint(rng, 8, U8_EDGES), _uint(rng, 8, U8_EDGES),
         _uint(rng, 32, U32_EDGES), _uint(rng, 8, U8_EDGES), _uint(rng, 8, U8_EDGES)]  # fmt: skip
    return _zero_tail(rng, v)


def _pymavlink_message(cls: Any, values: list[Any]) -> Any:
    if cls is mavlink.MAVLink_hil_actuator_controls_message:
        time_usec, controls, mode, flags = values
        return cls(time_usec, [*controls, *[0.0] * (16 - len(controls))], mode, flags)
    return cls(*values)


CASES: dict[str, Case] = {
    "ATTITUDE": (mavlink.MAVLink_attitude_message, _attitude_values, fastcodec.pack_attitude),
    "LOCAL_POSITION_NED": (mavlink.MAVLink_local_position_ned_message, _attitude_values,
                           fastcodec.pack_local_position_ned),
    "HIL_ACTUATOR_CONTROLS": (mavlink.MAVLink_hil_actuator_controls_message, _hil_values,
                              fastcodec.pack_hil_actuator_controls),
    "HEARTBEAT": (mavlink.MAVLink_heartbeat_message, _heartbeat_values, fastcodec.pack_heartbeat),
}  # fmt: skip


def _reference(msg: Any, seq: int, sysid: int, compid: int, *, link_id: int = 0,
               stamp: int | None = None) -> bytes:  # fmt: skip
    """pymavlink's frame of ``msg``: ``msg.pack(mav)`` with these ids (signed with KEY, link
    ``link_id`` and timestamp ``stamp`` if one is given)."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    if stamp is not None:
        mav.signing.secret_key = KEY.secret
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = stamp
    return bytes(msg.pack(mav))


def _ids(rng: random.Random) -> tuple[int, int]:
    return _uint(rng, 8, U8_EDGES), _uint(rng, 8, U8_EDGES)


def _future_signing(rng: random.Random) -> LinkSigning:
    """A sender whose next timestamps are known: its clock is set ahead of the wall clock, so
    ``next_timestamp`` is the last one plus one."""
    return LinkSigning(KEY, link_id=rng.randrange(256), timestamp=now_ticks() + 10**9)


# -- packing ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(CASES))
def test_packed_frames_are_pymavlinks_byte_for_byte(name: str) -> None:
    """2000 random and edge field sets, random ids, at a random offset of a dirty buffer:
    the bytes written are pymavlink's frame, nothing before it changes, nor anything past the
    MAX_FRAME bytes it may use."""
    cls, values_of, pack = CASES[name]
    rng = random.Random(f"pack {name}")
    buf = bytearray(b"\xaa" * (3 * fastcodec.MAX_FRAME))
    truncated = 0
    for _ in range(2000):
        values = values_of(rng)
        seq, (sysid, compid) = rng.randrange(256), _ids(rng)
        offset = rng.randrange(fastcodec.MAX_FRAME)
        before = bytes(buf)
        end = pack(buf, offset, seq, sysid, compid, *values)
        ref = _reference(_pymavlink_message(cls, values), seq, sysid, compid)
        assert bytes(buf[offset:end]) == ref, (values, seq, sysid, compid)
        room = offset + fastcodec.MAX_FRAME
        assert buf[:offset] == before[:offset] and buf[room:] == before[room:]
        truncated += ref[1] < cls.unpacker.size
    assert truncated > 300  # the trailing-zero cut was met often, not by luck


@pytest.mark.parametrize("name", list(CASES))
def test_every_sequence_number_and_id_range(name: str) -> None:
    """seq 0-255 each, with ids at their extremes and in between."""
    cls, values_of, pack = CASES[name]
    rng = random.Random(f"seq {name}")
    buf = bytearray(fastcodec.MAX_FRAME)
    for seq in range(256):
        for sysid, compid in ((0, 0), (255, 255), (1, 1), (seq, 255 - seq)):
            values = values_of(rng)
            end = pack(buf, 0, seq, sysid, compid, *values)
            assert bytes(buf[:end]) == _reference(_pymavlink_message(cls, values), seq, sysid,
                                                  compid)  # fmt: skip


@pytest.mark.parametrize("name", list(CASES))
def test_signed_frames_are_pymavlinks_and_pass_the_projects_check(name: str) -> None:
    """Signed with a LinkSigning (link id, its next timestamp, the project's signature), each
    frame is what pymavlink signs with the same key, link id and timestamp, and the receiving
    side's LinkSigning accepts it."""
    cls, values_of, pack = CASES[name]
    rng = random.Random(f"signed {name}")
    buf = bytearray(fastcodec.MAX_FRAME)
    receiver = LinkSigning(KEY)
    for _ in range(300):
        signing = _future_signing(rng)
        stamp = signing.timestamp + 1
        values = values_of(rng)
        seq, (sysid, compid) = rng.randrange(256), _ids(rng)
        end = pack(buf, 0, seq, sysid, compid, *values, signing=signing)
        ref = _reference(_pymavlink_message(cls, values), seq, sysid, compid,
                         link_id=signing.link_id, stamp=stamp)  # fmt: skip
        assert bytes(buf[:end]) == ref
        assert signing.timestamp == stamp  # the next frame goes forward
        assert receiver.check(bytes(buf[:end]), (sysid, compid)) is Auth.SIGNED


def test_two_frames_in_one_buffer_are_pymavlinks_two_frames() -> None:
    """The simulator's datagram: ATTITUDE then LOCAL_POSITION_NED packed one after the other."""
    buf = bytearray(2 * fastcodec.MAX_FRAME)
    att, pos = (1000, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0), (1000, 1.0, 2.0, 3.0, -0.5, 0.0, 0.25)
    n = fastcodec.pack_attitude(buf, 0, 7, 1, 1, *att)
    n = fastcodec.pack_local_position_ned(buf, n, 8, 1, 1, *pos)
    expected = _reference(mavlink.MAVLink_attitude_message(*att), 7, 1, 1) + _reference(
        mavlink.MAVLink_local_position_ned_message(*pos), 8, 1, 1
    )
    assert bytes(buf[:n]) == expected


def test_out_of_range_values_are_refused_as_pymavlink_refuses_them() -> None:
    """A float beyond float32, a negative or too large integer, a sequence number past 255:
    both codecs raise the same exception; the fast codec also refuses more than 16 controls and
    a buffer without room for a frame, with a ValueError that says so."""
    buf = bytearray(fastcodec.MAX_FRAME)
    bad = [
        ((1, 1e39, 0.0, 0.0, 0.0, 0.0, 0.0), 0, OverflowError),
        ((1, -math.inf, 0.0, 0.0, 0.0, 0.0, -1e300), 0, OverflowError),
        ((-1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0, struct.error),
        ((2**32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0, struct.error),
        ((1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 256, struct.error),
    ]
    for values, seq, error in bad:
        with pytest.raises(error):
            _reference(mavlink.MAVLink_attitude_message(*values), seq, 1, 1)
        with pytest.raises(error):
            fastcodec.pack_attitude(buf, 0, seq, 1, 1, *values)
    with pytest.raises(ValueError, match="16 controls, not 17"):
        fastcodec.pack_hil_actuator_controls(buf, 0, 0, 1, 1, 0, [0.0] * 17, 0, 0)
    with pytest.raises(ValueError, match="needs 280 bytes from offset 1"):
        fastcodec.pack_heartbeat(buf, 1, 0, 1, 1, 12, 0, 0, 0, 4)


# -- decoding ---------------------------------------------------------------------------------
def _bits(v: Any) -> Any:
    """A field value compared bit for bit (NaN payloads, negative zero)."""
    if isinstance(v, float):
        return struct.pack("<d", v)
    if isinstance(v, list | tuple):
        return tuple(_bits(x) for x in v)
    return v


def _same(item: Any, msg: Any) -> bool:
    """Is ``item`` (fastcodec's) the message pymavlink made of the same bytes?"""
    if isinstance(item, Frame):
        fields = [getattr(msg, name) for name in msg.get_fieldnames()]
        return (item.msgid, item.seq, item.sysid, item.compid) == (
            msg.get_msgId(), msg.get_seq(), msg.get_srcSystem(), msg.get_srcComponent()
        ) and _bits(item.fields) == _bits(fields)  # fmt: skip
    return bool(
        item.get_type() == msg.get_type()
        and bytes(item.get_msgbuf()) == bytes(msg.get_msgbuf())
        and getattr(item, "reason", None) == getattr(msg, "reason", None)
    )


def _parser() -> Any:
    p = mavlink.MAVLink(None)
    p.robust_parsing = True  # as Endpoint parses
    return p


def _assert_same_as_pymavlink(datagrams: list[bytes]) -> list[Any]:
    """Decode ``datagrams`` in turn with fastcodec and with pymavlink (a parser each, as one
    sender's stream): the same messages come out of each datagram, and the parsers hold the
    same partial frame after each. What fastcodec gave, all datagrams together."""
    ours, theirs = _parser(), _parser()
    out: list[Any] = []
    for data in datagrams:
        got, ref = fastcodec.decode(data, ours), theirs.parse_buffer(data) or []
        assert len(got) == len(ref), (data.hex(), got, [str(m) for m in ref])
        for item, msg in zip(got, ref, strict=True):
            assert _same(item, msg), (data.hex(), item, str(msg))
            if msg.get_msgId() in fastcodec.FAST_IDS:
                assert isinstance(item, Frame)  # one form per message, whoever parsed it
        assert bytes(ours.buf[ours.buf_index :]) == bytes(theirs.buf[theirs.buf_index :])
        out.extend(got)
    return out


def _random_frame(rng: random.Random, *, signed: bool = False) -> bytes:
    cls, values_of, _ = CASES[rng.choice(list(CASES))]
    seq, (sysid, compid) = rng.randrange(256), _ids(rng)
    stamp = now_ticks() + rng.randrange(10**6) if signed else None
    return _reference(_pymavlink_message(cls, values_of(rng)), seq, sysid, compid,
                      link_id=rng.randrange(256), stamp=stamp)  # fmt: skip


def test_pymavlinks_frames_decode_to_its_fields_on_the_fast_path() -> None:
    """8000 frames of pymavlink's (a third of them cut short by MAVLink 2, some signed): the
    same fields as pymavlink parses, and read by fastcodec itself (the parser saw none)."""
    rng = random.Random("decode")
    frames = [_random_frame(rng, signed=rng.random() < 0.2) for _ in range(8000)]
    ours = _parser()
    for frame in frames:
        (item,) = fastcodec.decode(frame, ours)
        (msg,) = _parser().parse_buffer(frame)
        assert isinstance(item, Frame) and _same(item, msg), (frame.hex(), item, str(msg))
        assert item.auth is None  # no LinkSigning given: no verdict
    assert ours.total_packets_received == 0
    cut = sum(f[1] < mavlink.mavlink_map[f[7] | f[8] << 8].unpacker.size for f in frames)
    assert cut > 2000


def test_signed_frames_get_the_projects_verdict() -> None:
    """With a LinkSigning, each Frame carries its check: the key's signature is SIGNED, the same
    frame again REPLAYED, another key's BAD_SIGNATURE, an unsigned frame UNSIGNED; the
    verdicts are counted as Endpoint's are."""
    buf = bytearray(fastcodec.MAX_FRAME)
    sender = LinkSigning(KEY, link_id=3)
    n = fastcodec.pack_attitude(buf, 0, 0, 1, 1, 10, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0, signing=sender)
    signed = bytes(buf[:n])
    n = fastcodec.pack_attitude(buf, 0, 1, 1, 1, 20, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    unsigned = bytes(buf[:n])
    forged = _reference(mavlink.MAVLink_attitude_message(30, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0), 2,
                        1, 1, link_id=3, stamp=now_ticks() + 5)  # fmt: skip
    forged = forged[:-6] + bytes(6)  # not the key's signature
    receiver, parser = LinkSigning(KEY), _parser()
    verdicts = [item.auth for data in (signed, signed, forged, unsigned)
                for item in fastcodec.decode(data, parser, receiver)]  # fmt: skip
    assert verdicts == [Auth.SIGNED, Auth.REPLAYED, Auth.BAD_SIGNATURE, Auth.UNSIGNED]
    assert receiver.counts[Auth.SIGNED] == 1 and receiver.counts[Auth.REPLAYED] == 1


def _other_frames(rng: random.Random) -> list[bytes]:
    """Frames fastcodec leaves to pymavlink: other messages, MAVLink 1, an unknown id."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    text = mavlink.MAVLink_statustext_message(6, b"hello", 0, 0)
    command = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, *[math.nan] * 6)
    v1 = bytes(mavlink.MAVLink_attitude_message(5, 1.0, 2.0, 3.0, 0, 0, 0).pack(mav, True))
    unknown = bytearray(bytes(text.pack(mav)))
    unknown[7] = 0xEE  # msgid 0xEE..., not in the dialect
    return [bytes(text.pack(mav)), bytes(command.pack(mav)), v1, bytes(unknown),
            rng.randbytes(rng.randrange(1, 8))]  # fmt: skip


def test_a_datagram_of_several_frames_gives_pymavlinks_messages_in_order() -> None:
    """Fast frames around other messages, MAVLink 1, garbage: every message, in order."""
    rng = random.Random("several")
    for _ in range(300):
        parts = [_random_frame(rng, signed=rng.random() < 0.2) for _ in range(rng.randrange(1, 5))]
        parts += rng.sample(_other_frames(rng), rng.randrange(3))
        rng.shuffle(parts)
        _assert_same_as_pymavlink([b"".join(parts)])
    # The simulator's datagram reads as two Frames, nothing left to pymavlink.
    att = _reference(mavlink.MAVLink_attitude_message(10, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0), 0, 1, 1)
    pos = _reference(mavlink.MAVLink_local_position_ned_message(10, 1, 2, 3, 0, 0, 0), 1, 1, 1)
    parser = _parser()
    items = fastcodec.decode(att + pos, parser)
    assert [i.msgid for i in items] == [fastcodec.ATTITUDE_ID, fastcodec.LOCAL_POSITION_NED_ID]
    assert items[0].fields == (10, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    assert parser.total_packets_received == 0


def _corrupt(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    kind = rng.randrange(6)
    if kind == 0:  # a bit flipped anywhere
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif kind == 1:  # a wrong length byte
        b[1] = rng.randrange(256)
    elif kind == 2:  # the datagram cut short
        del b[rng.randrange(1, len(b)) :]
    elif kind == 3:  # bytes inserted
        at = rng.randrange(len(b) + 1)
        b[at:at] = rng.randbytes(rng.randrange(1, 6))
    elif kind == 4:  # incompat flags nobody knows
        b[2] = rng.choice([2, 3, 0x80, 0xFF])
    else:  # the CRC broken
        b[-1 if b[2] & 1 == 0 else -14] ^= 0xFF
    return bytes(b)


def test_corrupted_datagrams_give_exactly_pymavlinks_messages() -> None:
    """Bad CRC, wrong length, cut, inserted bytes, unknown flags, in 3000 datagrams of one
    stream: fastcodec's messages are pymavlink's (BAD_DATA with its reasons), and a partial
    frame is kept for the next datagram as pymavlink keeps it."""
    rng = random.Random("corrupt")
    datagrams = []
    for _ in range(3000):
        data = b"".join(_random_frame(rng, signed=rng.random() < 0.2)
                        for _ in range(rng.randrange(1, 4)))  # fmt: skip
        datagrams.append(_corrupt(rng, data) if rng.random() < 0.7 else data)
    items = _assert_same_as_pymavlink(datagrams)
    kinds = {type(i).__name__ for i in items}
    assert {"Frame", "MAVLink_bad_data"} <= kinds
    reasons = " | ".join(i.reason for i in items if type(i).__name__ == "MAVLink_bad_data")
    for why in ("invalid MAVLink CRC", "invalid incompat_flags", "Bad prefix"):
        assert why in reasons  # each way of failing was met


def test_a_bad_crc_a_wrong_length_and_unknown_flags_are_refused_as_pymavlink_does() -> None:
    """The cases by hand: a frame with a wrong CRC is BAD_DATA (and the frame after it is
    read); a length byte longer than the frame leaves it waiting in the parser, and the next
    datagram is read through it exactly as pymavlink reads it; a frame with an unknown incompat
    flag is BAD_DATA even when its CRC is right."""
    att = _reference(mavlink.MAVLink_attitude_message(10, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0), 0, 1, 1)
    bad_crc = att[:-1] + bytes([att[-1] ^ 0x55])
    (bad, good) = _assert_same_as_pymavlink([bad_crc + att])
    assert bad.get_type() == "BAD_DATA" and "CRC" in bad.reason and isinstance(good, Frame)
    too_long = att[:1] + bytes([att[1] + 20]) + att[2:]
    items = _assert_same_as_pymavlink([too_long, att, att])
    assert items and all(not isinstance(i, Frame) or i.fields[0] == 10 for i in items)
    too_short = att[:1] + bytes([att[1] - 4]) + att[2:]
    assert _assert_same_as_pymavlink([too_short])  # BAD_DATA, then what the rest makes
    # An incompat flag nobody knows, under a CRC that is right: refused all the same.
    flagged = bytearray(att)
    flagged[2] = 0x02
    crc = mavlink.x25crc(bytes(flagged[1:-2]) + bytes([mavlink.MAVLink_attitude_message.crc_extra]))
    flagged[-2:] = crc.crc.to_bytes(2, "little")
    (refused,) = _assert_same_as_pymavlink([bytes(flagged)])
    assert "invalid incompat_flags" in refused.reason


def _framed(msg_cls: Any, payload: bytes, seq: int = 0) -> bytes:
    """A MAVLink 2 frame of ``msg_cls`` around any payload, with a right CRC."""
    head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, 1, 1, msg_cls.id & 0xFFFF,
                       msg_cls.id >> 16)  # fmt: skip
    crc = mavlink.x25crc(head[1:] + payload + bytes([msg_cls.crc_extra])).crc
    return head + payload + crc.to_bytes(2, "little")


def test_payloads_longer_or_emptier_than_pymavlink_sends_read_as_it_reads_them() -> None:
    """A payload with bytes past the known fields (a newer dialect's extensions) reads the known
    ones; an empty payload reads as all zeros; both as pymavlink reads them, on the fast path."""
    body = mavlink.MAVLink_attitude_message.unpacker.pack(7, 0.5, -0.5, 1.5, 0.0, 0.0, 0.25)
    frames = [_framed(mavlink.MAVLink_attitude_message, body + b"\x01\x02\x03\x04"),
              _framed(mavlink.MAVLink_hil_actuator_controls_message, b""),
              _framed(mavlink.MAVLink_heartbeat_message, b"\x00\x0c")]  # fmt: skip
    longer, empty, short = _assert_same_as_pymavlink([b"".join(frames)])
    assert longer.fields == (7, 0.5, -0.5, 1.5, 0.0, 0.0, 0.25)
    assert empty.fields == (0, (0.0,) * 16, 0, 0)
    assert short.fields == (0, 0, 0, 0x0C00, 0, 0)  # two bytes: custom_mode's low half


# -- over real sockets and with the real simulator --------------------------------------------
def _udp_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((HOST, 0))
    s.settimeout(scale(10.0))
    return s


def test_fast_frames_over_udp_read_by_endpoint_and_back() -> None:
    """A datagram packed by fastcodec reaches an Endpoint (pymavlink) as the values sent, in
    float32; an Endpoint's pymavlink datagram decodes with fastcodec to the same messages."""
    listener = Endpoint.listen((HOST, 0), sysid=1, compid=1)
    sender = _udp_socket()
    try:
        buf = bytearray(2 * fastcodec.MAX_FRAME)
        n = fastcodec.pack_attitude(buf, 0, 41, 1, 1, 2500, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03)
        n = fastcodec.pack_local_position_ned(buf, n, 42, 1, 1, 2500, 10.0, -5.0, 2.5, 1.5, 0, 0)
        sender.sendto(memoryview(buf)[:n], listener.local_address)
        got: list[Any] = []
        deadline = time.monotonic() + scale(10.0)
        while len(got) < 2 and time.monotonic() < deadline:
            got += [m for m, _ in listener.poll(0.1)]
        assert [m.get_type() for m in got] == ["ATTITUDE", "LOCAL_POSITION_NED"]
        assert [m.get_seq() for m in got] == [41, 42]
        f32 = np.float32
        assert (got[0].roll, got[0].yawspeed) == (float(f32(0.1)), float(f32(0.03)))
        assert (got[1].x, got[1].z, got[1].vy) == (10.0, 2.5, 0.0)

        talker = Endpoint.connect(sender.getsockname(), sysid=1, compid=1)
        try:
            controls = [0.25, -0.5, 0.0, 0.125] + [0.0] * 12
            msgs = [mavlink.MAVLink_hil_actuator_controls_message(2500_000, controls, 128, 1),
                    mavlink.MAVLink_heartbeat_message(12, 0, 81, 0, 4, 3)]  # fmt: skip
            talker.send_many(msgs)
            data, _ = sender.recvfrom(65535)
        finally:
            talker.close()
        hil, hb = fastcodec.decode(data, _parser())
        assert hil.fields == (2500_000, tuple(controls), 128, 1)
        assert hb.fields == (12, 0, 81, 0, 4, 3)
        _assert_same_as_pymavlink([data])
    finally:
        listener.close()
        sender.close()


def test_a_lockstep_simulator_runs_on_fast_frames(processes: Processes, tmp_path: Path) -> None:
    """A controller made of fastcodec alone flies a real lockstep ``auv-sim``: its HEARTBEAT
    binds the simulator, every datagram the simulator sends decodes as pymavlink decodes it,
    and every period of the truth log ran under the command it packed."""
    port, truth_log = free_port(), tmp_path / "truth.npz"
    sim = processes.simulator("--lockstep", "--duration", "1", "--safe-after", f"{scale(10):g}",
                              "--truth-log", str(truth_log), port=port)  # fmt: skip
    command = (0.25, -0.125, 0.0, 0.5)  # exact in float32
    sock = _udp_socket()
    sock.settimeout(0.2)
    buf = bytearray(fastcodec.MAX_FRAME)
    ours, theirs = _parser(), _parser()
    seq, hello_at, answered = 0, -math.inf, 0
    halves: dict[int, set[int]] = {}
    deadline = time.monotonic() + scale(60.0)
    try:
        while sim.popen.poll() is None and time.monotonic() < deadline:
            if time.monotonic() - hello_at > 0.5:  # a controller's hello, then 2 Hz
                n = fastcodec.pack_heartbeat(buf, 0, seq, 1, 1, mavlink.MAV_TYPE_SUBMARINE,
                                             mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 4)  # fmt: skip
                sock.sendto(memoryview(buf)[:n], (HOST, port))
                seq, hello_at = (seq + 1) & 255, time.monotonic()
            try:
                data = sock.recv(65535)
            except TimeoutError:
                continue
            items = fastcodec.decode(data, ours)
            ref = theirs.parse_buffer(data) or []
            assert len(items) == len(ref) and all(map(_same, items, ref))
            for item in items:
                if isinstance(item, Frame) and item.msgid in (30, 32):
                    t_ms = item.fields[0]
                    halves.setdefault(t_ms, set()).add(item.msgid)
                    if len(halves[t_ms]) == 2:
                        n = fastcodec.pack_hil_actuator_controls(
                            buf, 0, seq, 1, 1, t_ms * 1000, command,
                            mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 1,
                        )  # fmt: skip
                        sock.sendto(memoryview(buf)[:n], (HOST, port))
                        seq, answered = (seq + 1) & 255, answered + 1
        assert sim.wait(60.0) == 0, sim.text()
    finally:
        sock.close()
    truth = read_table(truth_log)
    rows = field(truth, "command")
    assert len(rows) >= 100 and answered >= 100  # 1 s at 100 Hz
    assert np.all(rows == np.array(command)), rows[~np.all(rows == np.array(command), axis=1)]


def test_the_codec_benchmark_reports_every_figure_with_its_spread() -> None:
    """codec_us_per_message for both codecs, pack and parse apart, each with p90, p99 and the
    mean beside the median (orders of the statistics only: no timing is asserted)."""
    out = benchmark(rounds=8, batch=2)
    for op in ("pack_", "parse_", ""):
        for impl in ("pymavlink", "compiled"):
            key = f"codec_{op}us_per_message_{impl}"
            median, p90, p99, mean = (out[key + s] for s in ("", "_p90", "_p99", "_mean"))
            assert 0.0 < median <= p90 <= p99 and math.isfinite(mean) and mean > 0.0, key
    assert out["codec_speedup"] > 0.0 and out["codec_fastcrc"] in (0.0, 1.0)
    with pytest.raises(ValueError, match="rounds >= 2"):
        benchmark(rounds=1)
