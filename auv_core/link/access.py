"""Who may do what on a listening link: the routing rule for addressed messages, which messages
write (change the vehicle) rather than read, and a per-peer rate limit.

Routing (https://mavlink.io/en/guide/routing.html): a message with ``target_system`` and
``target_component`` is for the systems and components it names, 0 meaning all of them; a
component acts on those addressed to it or broadcast, and on nothing else. A message without
target fields (HEARTBEAT) is a broadcast.

Writes: every COMMAND_LONG / COMMAND_INT except the two that only ask for a message
(REQUEST_MESSAGE, GET_HOME_POSITION); the mission protocol's upload, clear and set-current
messages; PARAM_SET. Everything else reads: heartbeats, the telemetry streams, the mission
download, parameter reads. With signing on (auv_core/link/signing.py) only writes need a
signature, so telemetry stays readable to any station.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)

_READ_COMMANDS = frozenset({int(mavlink.MAV_CMD_REQUEST_MESSAGE),
                            int(mavlink.MAV_CMD_GET_HOME_POSITION)})  # fmt: skip
_WRITE_MESSAGES = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
                             "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "PARAM_SET",
                             "SET_MODE"})  # fmt: skip

Key = TypeVar("Key")


def addressed_to(msg: Any, sysid: int, compid: int) -> bool:
    """Whether system ``sysid``, component ``compid`` should act on ``msg`` (module docstring)."""
    target_system = getattr(msg, "target_system", None)
    if target_system is None:
        return True
    if int(target_system) not in (0, sysid):
        return False
    return int(getattr(msg, "target_component", 0)) in (0, compid)


def is_write(msg: Any) -> bool:
    """Whether ``msg`` would change the vehicle (module docstring)."""
    kind = msg.get_type()
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        return int(msg.command) not in _READ_COMMANDS
    return kind in _WRITE_MESSAGES


@dataclass
class _Bucket:
    tokens: float
    at: float
    refused: int = 0


@dataclass
class RateLimit(Generic[Key]):
    """A token bucket per key (a peer): ``burst`` at once, then ``per_s`` a second.

    Pure: the caller gives the time. ``refused`` counts what each key was refused since it was
    last allowed, for a one-line summary when it is allowed again."""

    per_s: float
    burst: float
    _buckets: dict[Key, _Bucket] = field(default_factory=dict)
    total_refused: int = 0

    def allow(self, key: Key, now: float) -> bool:
        bucket = self._buckets.get(key)
        if bucket is None:
            bucket = self._buckets[key] = _Bucket(self.burst, now)
        bucket.tokens = min(self.burst, bucket.tokens + (now - bucket.at) * self.per_s)
        bucket.at = now
        if bucket.tokens >= 1.0:
            bucket.tokens -= 1.0
            return True
        bucket.refused += 1
        self.total_refused += 1
        return False

    def take_refused(self, key: Key) -> int:
        """How many times ``key`` was refused since this was last asked (and reset it)."""
        bucket = self._buckets.get(key)
        if bucket is None:
            return 0
        n, bucket.refused = bucket.refused, 0
        return n

    def forget(self, key: Key) -> None:
        self._buckets.pop(key, None)
