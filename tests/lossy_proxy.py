"""A lossy UDP link on the loopback for tests and the soak benchmark: drop, delay, duplicate and
reorder datagrams between a client and a server, each direction on its own seeded random stream.

The client talks to ``proxy.address`` instead of the server; the proxy forwards what it hears to
the server from one upstream socket and sends the server's replies back to the last client that
spoke. Delays are uniform in ``[0, jitter_s]`` per datagram, so datagrams overtake each other
(reordering) whenever the jitter exceeds the gap between them; ``reorder`` additionally holds a
datagram back by one more ``jitter_s``. Nothing is parsed: the proxy is as blind as a radio.
A ``tap`` sees every datagram as it arrives (``upward`` True for client -> server), before any
impairment: a test reads the frames each side sent.
"""

from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

HOST = "127.0.0.1"
_BUFFER_BYTES = 4 << 20


@dataclass(frozen=True)
class Impairment:
    """What one direction of the link does to a datagram, each a probability but the jitter."""

    loss: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {value}")
        if not 0.0 <= self.jitter_s <= 10.0:
            raise ValueError(f"jitter_s must be in [0, 10] s, got {self.jitter_s}")


@dataclass
class DirectionStats:
    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    delivered: int = 0


@dataclass
class _Direction:
    impairment: Impairment
    rng: random.Random
    stats: DirectionStats = field(default_factory=DirectionStats)

    def schedule(self, now: float) -> list[float]:
        """The send times of one received datagram: none if dropped, two if duplicated."""
        self.stats.received += 1
        imp = self.impairment
        if self.rng.random() < imp.loss:
            self.stats.dropped += 1
            return []
        copies = 2 if self.rng.random() < imp.duplicate else 1
        if copies == 2:
            self.stats.duplicated += 1
        times = []
        for _ in range(copies):
            delay = self.rng.uniform(0.0, imp.jitter_s)
            if self.rng.random() < imp.reorder:
                delay += imp.jitter_s
            times.append(now + delay)
        return times


class LossyProxy:
    """A UDP relay between one client (whoever spoke last) and ``server`` (host, port).

    ``up`` impairs client -> server, ``down`` server -> client. Use as a context manager; the
    relay runs on a daemon thread until :meth:`close`.
    """

    def __init__(
        self,
        server: tuple[str, int],
        *,
        up: Impairment = Impairment(),
        down: Impairment = Impairment(),
        seed: int = 0,
        tap: Callable[[bool, bytes], None] | None = None,
    ) -> None:
        self.server = server
        self.tap = tap
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind((HOST, 0))
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back.bind((HOST, 0))
        for sock in (self._front, self._back):
            sock.setblocking(False)
            # A burst waits in the buffer while the relay thread is descheduled: the only
            # losses are the ones asked for (the kernel caps this at net.core.rmem_max).
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _BUFFER_BYTES)
        self.port = self._front.getsockname()[1]
        self.address = f"{HOST}:{self.port}"
        self.up = _Direction(up, random.Random(seed * 2 + 1))
        self.down = _Direction(down, random.Random(seed * 2 + 2))
        self._client: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, bool, bytes]] = []  # (due, order, upward, data)
        self._order = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-proxy", daemon=True)
        self._thread.start()

    def __enter__(self) -> LossyProxy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._front.close()
        self._back.close()

    def _enqueue(self, direction: _Direction, upward: bool, data: bytes, now: float) -> None:
        for due in direction.schedule(now):
            self._order += 1
            heapq.heappush(self._queue, (due, self._order, upward, data))

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, upward, data = heapq.heappop(self._queue)
                try:
                    if upward:
                        self._back.sendto(data, self.server)
                        self.up.stats.delivered += 1
                    elif self._client is not None:
                        self._front.sendto(data, self._client)
                        self.down.stats.delivered += 1
                except OSError:
                    pass  # the peer is gone: a radio does not care
            timeout = 0.05 if not self._queue else max(0.0, min(0.05, self._queue[0][0] - now))
            ready, _, _ = select.select([self._front, self._back], [], [], timeout)
            now = time.monotonic()
            for sock in ready:
                while True:
                    try:
                        data, addr = sock.recvfrom(65536)
                    except OSError:  # BlockingIOError: drained
                        break
                    upward = sock is self._front
                    if not upward and addr != self.server:
                        continue
                    if self.tap is not None:
                        self.tap(upward, data)
                    if upward:
                        self._client = addr
                    self._enqueue(self.up if upward else self.down, upward, data, now)
