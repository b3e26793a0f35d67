"""MAVLink 2 message signing on one link: the secret key, outgoing timestamps, and the check of
every signed frame that arrives.

https://mavlink.io/en/guide/message_signing.html: a signed frame carries a link id, a 48-bit
timestamp (units of 10 us since 2015-01-01 00:00 UTC) and the first 6 bytes of
SHA-256(key + frame without the signature). A receiver keeps the last timestamp of each stream
(link id, system id, component id) and refuses one that does not go forward (a replay); a new
stream is accepted unless it is more than a minute behind the receiver's clock.

Why not pymavlink's own check (``MAVLink.signing``): it records a stream's timestamp *before*
it compares the signature, so one forged frame stamped in the future (which anyone can send)
makes every genuine frame after it "old", locking the real station out until its clock catches
up; and its table lives in one parser, so a frame replayed from another address would meet a
fresh table. Here the signature is checked first and only a frame that carries the key moves a
stream on, and one table serves every address of the link. pymavlink still writes the
signature of what we send (``MAVLink.signing``), with our timestamps.

The key is 32 bytes read from a file (:func:`load_key`), which must be exactly that long and
readable by its owner only; :class:`SigningKey` never shows the bytes in a repr or a log.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import stat
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

KEY_BYTES = 32
EPOCH_2015 = 1420070400.0  # 2015-01-01 00:00:00 UTC, s since the Unix epoch
TICKS_PER_S = 100_000  # the timestamp counts 10 us
NEW_STREAM_WINDOW = 60 * TICKS_PER_S  # a new stream may be this far behind our clock
_V2_MAGIC, _SIGNED_FLAG, _SIGNATURE_BLOCK = 0xFD, 0x01, 13


class Auth(enum.Enum):
    """What the signing check makes of one received frame."""

    SIGNED = "signed"  # the key's signature, and a timestamp that goes forward
    UNSIGNED = "unsigned"  # a MAVLink 2 frame without a signature
    BAD_SIGNATURE = "wrongly signed"  # a signature that is not the key's
    REPLAYED = "replayed"  # the key's signature, but a timestamp already seen (or too old)
    MAVLINK1 = "MAVLink 1"  # MAVLink 1 cannot be signed


@dataclass(frozen=True)
class SigningKey:
    """A 32-byte secret; its repr never shows it."""

    secret: bytes = field(repr=False)

    def __post_init__(self) -> None:
        if len(self.secret) != KEY_BYTES:
            raise ValueError(f"a signing key has {KEY_BYTES} bytes, not {len(self.secret)}")

    def __repr__(self) -> str:
        return "SigningKey(<secret>)"


def load_key(path: Path) -> SigningKey:
    """The key in ``path``: exactly 32 bytes (e.g. ``head -c 32 /dev/urandom > FILE``), in a
    regular file that neither its group nor others may read or write (``chmod 600 FILE``).
    ValueError naming the file and what is wrong (never its content)."""
    try:
        info = path.stat()
    except OSError as exc:
        raise ValueError(f"signing key {path}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        raise ValueError(f"signing key {path}: not a regular file")
    if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ValueError(f"signing key {path}: mode {stat.S_IMODE(info.st_mode):04o} lets its "
                         "group or others read it; chmod 600 it")  # fmt: skip
    if info.st_size != KEY_BYTES:
        raise ValueError(f"signing key {path}: {info.st_size} bytes, a key is exactly "
                         f"{KEY_BYTES} (head -c 32 /dev/urandom > FILE)")  # fmt: skip
    try:
        secret = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"signing key {path}: {exc.strerror or exc}") from None
    return SigningKey(secret)


def now_ticks(wall_s: float | None = None) -> int:
    """The signing clock at wall time ``wall_s`` (default now): 10 us ticks since 2015."""
    wall = time.time() if wall_s is None else wall_s
    return int((wall - EPOCH_2015) * TICKS_PER_S)


def frame_signature(secret: bytes, frame: bytes) -> bytes:
    """The 6-byte signature of a signed ``frame`` (all of it up to the signature itself)."""
    return hashlib.sha256(secret + frame[:-6]).digest()[:6]


@dataclass
class LinkSigning:
    """Signing state of one link: the key, the link id we sign with, our clock and the last
    timestamp of every stream heard (module docstring). Counts what it refused."""

    key: SigningKey
    link_id: int = 0
    timestamp: int = field(default_factory=now_ticks)  # the last one we sent or accepted
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)
    counts: dict[Auth, int] = field(default_factory=lambda: dict.fromkeys(Auth, 0))

    def next_timestamp(self) -> int:
        """The timestamp of the next frame we send: forward of every one before, and of now."""
        self.timestamp = max(self.timestamp + 1, now_ticks())
        return self.timestamp

    def check(self, frame: bytes, src: tuple[int, int]) -> Auth:
        """Check one received frame (its raw bytes) from system/component ``src``."""
        verdict = self._check(frame, src)
        self.counts[verdict] += 1
        return verdict

    def _check(self, frame: bytes, src: tuple[int, int]) -> Auth:
        if not frame or frame[0] != _V2_MAGIC:
            return Auth.MAVLINK1
        if len(frame) < 10 + 2 + _SIGNATURE_BLOCK or not frame[2] & _SIGNED_FLAG:
            return Auth.UNSIGNED
        if not hmac.compare_digest(frame_signature(self.key.secret, frame), frame[-6:]):
            return Auth.BAD_SIGNATURE  # nothing recorded: a forgery changes no state
        link_id = frame[-_SIGNATURE_BLOCK]
        stamp = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, src[0], src[1])
        last = self.streams.get(stream)
        if last is not None and stamp <= last:
            return Auth.REPLAYED
        if last is None and stamp + NEW_STREAM_WINDOW < self.timestamp:
            return Auth.REPLAYED  # a new stream from further back than a minute
        self.streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        return Auth.SIGNED

    def check_message(self, msg: Any) -> Auth:
        """:meth:`check` of a parsed pymavlink message (its frame and source ids)."""
        return self.check(bytes(msg.get_msgbuf()), (msg.get_srcSystem(), msg.get_srcComponent()))
