"""Which sender a vehicle link serves: one controller session, everyone else ignored and counted.

The simulator's port is open to anyone on the host, and before this binding it applied the
first HIL_ACTUATOR_CONTROLS that echoed the tick, from whoever sent it (issue 14, finding 2).
A :class:`PeerBinding` picks one peer and admits only its messages:

* A *valid hello* is a HEARTBEAT from a flight controller: component MAV_COMP_ID_AUTOPILOT1
  (1), MAV_TYPE_SUBMARINE (the vehicle this project flies) and an autopilot other than
  MAV_AUTOPILOT_INVALID, from the configured address and system id if any were given. A
  ground station's heartbeat (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID) is not a hello, nor is
  any other message: a command that echoes the tick binds nothing.
* The first valid hello binds its sender (address and system/component id). From then on only
  messages from that address, with those ids, are admitted.
* A bound peer silent for ``release_s`` (a controller that died or was restarted on a new
  port) is released, and the next valid hello binds again. With a configured address the
  binding never moves to another address; with a configured system id, never to another id.

Everything else is counted (:attr:`ignored`, by sender in :attr:`strangers`) and dropped.
Pure: the caller passes the time and does the I/O.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.link.endpoint import source_of
from auv_core.link.fastcodec import Frame

Address = tuple[str, int]
MAX_STRANGERS = 1024  # senders counted one by one; a flood from more ports counts in ignored


def is_controller_hello(msg: Any) -> bool:
    """True for a HEARTBEAT that a controller of this vehicle sends (see module docstring)."""
    return bool(
        type(msg) is not Frame  # a per-cycle message: Endpoint.poll hands HEARTBEAT as pymavlink's
        and msg.get_type() == "HEARTBEAT"
        and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
        and msg.type == mavlink.MAV_TYPE_SUBMARINE
        and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
    )


@dataclass
class PeerBinding:
    """The one peer a vehicle link serves (module docstring)."""

    address: Address | None = None  # configured: only this sender may bind
    sysid: int | None = None  # configured: only this system id may bind
    release_s: float = 3.0
    bound: Address | None = None
    bound_ids: tuple[int, int] | None = None
    ignored: int = 0
    strangers: dict[Address, int] = field(default_factory=dict)
    changed: bool = False  # the last admit() bound a new peer
    _last_heard: float = 0.0

    def __post_init__(self) -> None:
        if self.sysid is not None and not 1 <= self.sysid <= 255:
            raise ValueError(f"controller system id must be in 1..255, got {self.sysid}")
        if self.address is not None:  # compare with what recvfrom reports: a dotted address
            self.address = (socket.gethostbyname(self.address[0]), self.address[1])
        if not self.release_s > 0.0:
            raise ValueError(f"release time must be > 0 s, got {self.release_s}")

    def describe(self) -> str:
        if self.bound is None or self.bound_ids is None:
            return "none"
        return f"{self.bound[0]}:{self.bound[1]} (system {self.bound_ids[0]})"

    def admit(self, msg: Any, addr: Address, now: float) -> bool:
        """Whether ``msg`` from ``addr`` belongs to the bound session (binding on a hello);
        afterwards :attr:`changed` says whether this call bound a new peer."""
        self.changed = False
        ids = source_of(msg)  # a pymavlink message or a fastcodec Frame
        if self.bound is not None and now - self._last_heard > self.release_s:
            self.bound = self.bound_ids = None  # gone: the next hello may bind
        if self.bound is None and self._may_bind(msg, addr):
            self.bound, self.bound_ids, self.changed = addr, ids, True
        if addr == self.bound and ids == self.bound_ids:
            self._last_heard = now
            return True
        self.ignored += 1
        if addr in self.strangers or len(self.strangers) < MAX_STRANGERS:
            self.strangers[addr] = self.strangers.get(addr, 0) + 1
        return False

    def _may_bind(self, msg: Any, addr: Address) -> bool:
        if not is_controller_hello(msg):
            return False
        if self.address is not None and addr != self.address:
            return False
        return self.sysid is None or msg.get_srcSystem() == self.sysid
