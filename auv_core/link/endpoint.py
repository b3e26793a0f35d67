"""UDP endpoints carrying MAVLink 2, with one receive loop that dispatches every message.

An endpoint either listens on a known address (the simulator's vehicle port, the controller's
ground port) and replies to every peer it has heard, or talks to one known peer from an
ephemeral port. ``poll`` reads whatever has arrived, parses it and returns every message with
its sender: nothing is filtered by type, so nothing is dropped (DESIGN.md §4).

With a :class:`~auv_core.link.signing.LinkSigning`, every frame sent is signed with the link's
key and every frame received is checked; the verdict travels with the message (:func:`auth_of`)
and the receiver decides what an unsigned one may do (controller_service/node.py: read only).

Sequence numbers: every frame on a link carries the next of that link's sequence numbers
(modulo 256), so that a station measuring loss from the gaps sees the truth. A link is one
destination: the target of a connecting endpoint, each peer of a listening one (a reply
addressed to one ground station is no gap in another's count). pymavlink advances ``seq``
only in ``MAVLink.send``; this endpoint packs frames itself, so it keeps the counters, one per
link for both codecs: pymavlink's (:meth:`Endpoint.pack`) and the precompiled one of the
vehicle link's per-cycle messages (:meth:`Endpoint.send_compiled`, auv_core/link/fastcodec.py).

The vehicle link's lockstep path (issue 16): ``send_compiled`` packs ATTITUDE,
LOCAL_POSITION_NED and HIL_ACTUATOR_CONTROLS into the endpoint's one preallocated buffer, and
``poll(timeout, compiled=True)`` reads them with ``fastcodec.decode``, handing them on as
:class:`~auv_core.link.fastcodec.Frame` tuples; every other message (HEARTBEAT included, so
that hellos and sessions are read in one form) is a pymavlink message as before.
"""

from __future__ import annotations

import contextlib
import select
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

# The development dialect: common.xml and the messages still in development that the vehicle
# sends (AVAILABLE_MODES, CURRENT_MODE), so that every endpoint parses them.
from pymavlink.dialects.v20 import development as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.link import fastcodec
from auv_core.link.fastcodec import Frame
from auv_core.link.signing import Auth, LinkSigning

Address = tuple[str, int]
_MAX_DATAGRAM = 65535
_COMPILED_PER_DATAGRAM = 4  # frames send_compiled packs into one datagram, at most
#: A precompiled packer (``fastcodec.pack_*``) and its fields after the header's.
CompiledFrame = tuple[Callable[..., int], tuple[Any, ...]]


def parse_address(text: str) -> Address:
    """'HOST:PORT' -> (host, port), with a clear error."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"address must be HOST:PORT, got {text!r}")
    return host, int(port)


def open_connection(
    text: str, *, sysid: int, compid: int, signing: LinkSigning | None = None
) -> Endpoint:
    """An endpoint for a ground tool's ``--connect``.

    ``HOST:PORT`` and pymavlink's ``udpout:HOST:PORT`` send to a vehicle that listens there
    (the controller's ground port). ``udpin:HOST:PORT`` and ``udp:HOST:PORT`` (pymavlink's
    listening forms) bind that address and talk to whoever sends to it, e.g. a MAVProxy
    ``--out``. Serial and TCP links are refused with a clear error: the controller speaks UDP.
    """
    scheme, sep, rest = text.partition(":")
    if sep and scheme in ("udpout", "udpin", "udp"):
        address = parse_address(rest)
        if scheme == "udpout":
            return Endpoint.connect(address, sysid=sysid, compid=compid, signing=signing)
        return Endpoint.listen(address, sysid=sysid, compid=compid, signing=signing)
    if sep and scheme in ("tcp", "tcpin", "serial", "com"):
        raise ValueError(f"{text!r}: only UDP links are supported (HOST:PORT, udpout:, udpin:)")
    return Endpoint.connect(parse_address(text), sysid=sysid, compid=compid, signing=signing)


def auth_of(msg: mavlink.MAVLink_message | Frame) -> Auth | None:
    """The signing verdict of a received message; None when its endpoint does not sign."""
    if isinstance(msg, Frame):
        return msg.auth
    return getattr(msg, "link_auth", None)


def source_of(msg: mavlink.MAVLink_message | Frame) -> tuple[int, int]:
    """(system id, component id) of a received message, in either form."""
    if isinstance(msg, Frame):
        return msg.sysid, msg.compid
    return msg.get_srcSystem(), msg.get_srcComponent()


def _message_of(frame: Frame) -> mavlink.MAVLink_message:
    """The pymavlink message of a :class:`Frame` (its ids and sequence number kept)."""
    msg = mavlink.mavlink_map[frame.msgid](*frame.fields)
    msg._header = mavlink.MAVLink_header(frame.msgid, seq=frame.seq, srcSystem=frame.sysid,
                                         srcComponent=frame.compid)  # fmt: skip
    if frame.auth is not None:
        msg.link_auth = frame.auth
    return msg


@dataclass
class Peer:
    address: Address
    last_heard: float  # wall clock (time.monotonic)
    sysid: int
    compid: int


@dataclass
class Endpoint:
    """A MAVLink-over-UDP endpoint (see module docstring)."""

    sysid: int
    compid: int
    sock: socket.socket
    target: Address | None = None  # the one peer of a connecting endpoint
    peers: dict[Address, Peer] = field(default_factory=dict)
    received: int = 0
    bad_packets: int = 0
    signing: LinkSigning | None = None

    def __post_init__(self) -> None:
        self._mav = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        self._parsers: dict[Address, mavlink.MAVLink] = {}
        self._seq: dict[Address | None, int] = {}  # the next sequence number of each link
        self._buf = bytearray(_COMPILED_PER_DATAGRAM * fastcodec.MAX_FRAME)  # send_compiled's

    @classmethod
    def listen(
        cls, address: Address, *, sysid: int, compid: int, signing: LinkSigning | None = None
    ) -> Endpoint:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(address)
        sock.setblocking(False)
        return cls(sysid=sysid, compid=compid, sock=sock, signing=signing)

    @classmethod
    def connect(
        cls, address: Address, *, sysid: int, compid: int, signing: LinkSigning | None = None
    ) -> Endpoint:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1" if address[0] in ("127.0.0.1", "localhost") else "", 0))
        # Connected: the kernel drops datagrams from anyone but the peer.
        sock.connect(address)
        sock.setblocking(False)
        return cls(sysid=sysid, compid=compid, sock=sock, target=address, signing=signing)

    @property
    def local_address(self) -> Address:
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def close(self) -> None:
        self.sock.close()

    def pack(self, msg: mavlink.MAVLink_message, to: Address | None = None) -> bytes:
        """``msg`` as one frame on the link to ``to`` (default: the target), with that link's
        next sequence number."""
        self._mav.seq = self._next_seq(to if to is not None else self.target)
        if self.signing is not None:
            # pymavlink writes the signature; the key, link id and timestamp are ours.
            mav_signing = self._mav.signing
            mav_signing.secret_key = self.signing.key.secret
            mav_signing.sign_outgoing = True
            mav_signing.link_id = self.signing.link_id
            mav_signing.timestamp = self.signing.next_timestamp()
        return bytes(msg.pack(self._mav))

    def _next_seq(self, link: Address | None) -> int:
        """The next sequence number of the link to ``link`` (module docstring)."""
        seq = self._seq.get(link, 0)
        self._seq[link] = (seq + 1) % 256
        return seq

    def send_compiled(self, frames: Sequence[CompiledFrame], to: Address | None = None) -> None:
        """Send ``frames`` (``(fastcodec.pack_*, fields)``) in one datagram, packed in the
        endpoint's buffer with each link's sequence numbers and signing, as :meth:`send_many`
        sends pymavlink messages."""
        if len(frames) > _COMPILED_PER_DATAGRAM:
            raise ValueError(f"at most {_COMPILED_PER_DATAGRAM} frames in one datagram")
        one = to if to is not None else self.target
        buf, view = self._buf, memoryview(self._buf)
        for addr in [one] if one is not None else list(self.peers):
            n = 0
            for pack, fields in frames:
                n = pack(buf, n, self._next_seq(addr), self.sysid, self.compid, *fields,
                         signing=self.signing)  # fmt: skip
            self._sendto(view[:n], addr)

    def send(self, msg: mavlink.MAVLink_message, to: Address | None = None) -> None:
        """Send to ``to``, else to the target, else to every peer heard."""
        self.send_many([msg], to)

    def send_many(self, msgs: list[mavlink.MAVLink_message], to: Address | None = None) -> None:
        """Send several messages in one datagram (one wake-up of the receiver, not several)."""
        one = to if to is not None else self.target
        links = [one] if one is not None else list(self.peers)  # else every peer heard
        for addr in links:  # packed per link: each has its own sequence
            self._sendto(b"".join(self.pack(m, addr) for m in msgs), addr)

    def forget_silent(self, now: float, timeout_s: float) -> list[Address]:
        """Drop the peers not heard for ``timeout_s``: a listening endpoint stops sending to a
        ground tool that has gone. The addresses dropped."""
        gone = [a for a, p in self.peers.items() if now - p.last_heard > timeout_s]
        for addr in gone:
            del self.peers[addr]
            self._parsers.pop(addr, None)
            self._seq.pop(addr, None)
        return gone

    def _sendto(self, data: bytes | memoryview, addr: Address) -> None:
        # A peer that went away (ICMP port unreachable) must not take the sender down; the
        # watchdog reports the silence.
        with contextlib.suppress(OSError):
            self.sock.sendto(data, addr)

    def poll(self, timeout: float, *, compiled: bool = False) -> list[tuple[Any, Address]]:
        """Wait up to ``timeout`` s for datagrams; return every message parsed, with sender.
        ``compiled``: the vehicle link's per-cycle messages as :class:`Frame` (module
        docstring)."""
        out: list[tuple[Any, Address]] = []
        ready, _, _ = select.select([self.sock], [], [], max(0.0, timeout))
        if not ready:
            return out
        while True:
            try:
                data, addr = self.sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            addr = (str(addr[0]), int(addr[1]))
            parser = self._parsers.get(addr)
            if parser is None:
                parser = self._parsers[addr] = mavlink.MAVLink(None)
                parser.robust_parsing = True
            try:
                if compiled:
                    msgs = fastcodec.decode(data, parser, self.signing)
                else:
                    msgs = parser.parse_buffer(data) or []
            except mavlink.MAVError:
                self.bad_packets += 1
                continue
            now = time.monotonic()
            for msg in msgs:
                if isinstance(msg, Frame):
                    if msg.msgid == fastcodec.HEARTBEAT_ID:
                        msg = _message_of(msg)  # read in one form
                elif msg.get_type() == "BAD_DATA":
                    self.bad_packets += 1
                    continue
                elif self.signing is not None:
                    msg.link_auth = self.signing.check_message(msg)
                self.received += 1
                peer = self.peers.get(addr)
                if peer is None:
                    peer = self.peers[addr] = Peer(addr, now, *source_of(msg))
                peer.last_heard = now
                out.append((msg, addr))
        return out


class Watchdog:
    """Tracks when a link was last heard and says once when it goes silent or comes back."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.last_heard: float | None = None
        self.lost = False

    def heard(self, now: float) -> bool:
        """Record traffic; True if the link had been reported lost (it is back)."""
        self.last_heard = now
        if self.lost:
            self.lost = False
            return True
        return False

    def check(self, now: float) -> bool:
        """True once, when the link has just been silent for longer than the timeout."""
        if self.last_heard is None or self.lost:
            return False
        if now - self.last_heard > self.timeout_s:
            self.lost = True
            return True
        return False
