"""The link's basics (issue 15), over real sockets with real pymavlink frames: sequence numbers
that advance per link on every link, PING and TIMESYNC answered, SYSTEM_TIME streamed."""

from __future__ import annotations

import itertools
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
from conftest import HOST, Controller, Processes, auv_ground, free_port, scale
from lossy_proxy import LossyProxy
from pymavlink.dialects.v20 import development as mavlink  # the link's dialect: CURRENT_MODE too

from auv_core.link.endpoint import Endpoint, parse_address
from controller_service.parameters import IDS

GCS = (255, 190)
WRAP = 300  # frames per sender to see: more than 256, so the modulo is seen too


@dataclass
class Tap:
    """The datagrams a LossyProxy passed on, each way (upward: client -> server)."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    data: dict[bool, list[bytes]] = field(default_factory=lambda: {True: [], False: []})

    def __call__(self, upward: bool, datagram: bytes) -> None:
        with self.lock:
            self.data[upward].append(datagram)

    def seqs(self, upward: bool) -> dict[tuple[int, int], list[int]]:
        """The sequence numbers of each sender's frames that way, in the order sent."""
        parser = mavlink.MAVLink(None)
        with self.lock:
            datagrams = list(self.data[upward])
        out: dict[tuple[int, int], list[int]] = defaultdict(list)
        for datagram in datagrams:
            for msg in parser.parse_buffer(datagram) or []:
                out[(msg.get_srcSystem(), msg.get_srcComponent())].append(msg.get_seq())
        return dict(out)


@dataclass
class Stack:
    controller: Controller
    vehicle_tap: Tap  # upward: controller -> simulator


@pytest.fixture(scope="module")
def stack(module_processes: Processes) -> Iterator[Stack]:
    """Simulator and controller in lockstep, the vehicle link through a tapped relay."""
    sim_port = free_port()
    tap = Tap()
    with LossyProxy((HOST, sim_port), tap=tap) as relay:
        ctl = module_processes.controller("--mission-store", "none", vehicle_port=relay.port)
        module_processes.simulator("--lockstep", "--scenario", "2", "--duration", "100000",
                                   port=sim_port)  # fmt: skip
        yield Stack(ctl, tap)


def _advance_by_one(seqs: list[int]) -> bool:
    return all((b - a) % 256 == 1 for a, b in itertools.pairwise(seqs))


def _most_frames(tap: Tap, upward: bool) -> int:
    return max((len(s) for s in tap.seqs(upward).values()), default=0)


def _wait(cond: Callable[[], bool], what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + scale(timeout)
    while not cond():
        assert time.monotonic() < deadline, f"{what} within {scale(timeout):g} s"
        time.sleep(0.05)


def test_sequence_numbers_advance_on_the_vehicle_link(stack: Stack) -> None:
    tap = stack.vehicle_tap
    for upward, sender in ((True, "controller -> simulator"), (False, "simulator -> controller")):
        _wait(lambda: _most_frames(tap, upward) > WRAP, f"{WRAP} frames {sender}")  # noqa: B023
        for ids, seqs in tap.seqs(upward).items():
            assert _advance_by_one(seqs), (sender, ids, seqs[:20])
        assert len(tap.seqs(upward)) == 1  # one sender each way


def test_sequence_numbers_advance_on_the_ground_link(stack: Stack) -> None:
    """Ground tool -> controller and back, through ``auv-ground param list``."""
    tap = Tap()
    with LossyProxy((HOST, stack.controller.ground_port), tap=tap) as relay:
        res = auv_ground("param", "list", "--connect", relay.address, "--timeout",
                         f"{scale(30.0):g}")  # fmt: skip
    assert res.returncode == 0, res.stderr
    down, up = tap.seqs(False), tap.seqs(True)
    assert set(down) == {(1, 1)} and len(down[(1, 1)]) > len(IDS)  # the list, and telemetry
    assert _advance_by_one(down[(1, 1)]), down[(1, 1)][:20]
    assert set(up) == {GCS} and len(up[GCS]) >= 2
    assert _advance_by_one(up[GCS]), up[GCS]


def test_sequence_numbers_wrap_per_ground_peer(stack: Stack) -> None:
    """Two stations at once: each sees its own link's numbers advance by one, through 255 to
    0, although the controller also answers the other (two parameter lists each)."""
    eps = [Endpoint.connect(parse_address(stack.controller.address), sysid=GCS[0],
                            compid=GCS[1] + i) for i in range(2)]  # fmt: skip
    seqs: list[list[int]] = [[], []]
    try:
        request = mavlink.MAVLink_param_request_list_message(1, 1)
        for _ in range(2):
            for i, ep in enumerate(eps):
                ep.send(request)
                deadline = time.monotonic() + scale(30.0)
                values = 0
                while values < len(IDS):
                    assert time.monotonic() < deadline, "no parameter list"
                    for msg, _ in ep.poll(0.05):
                        seqs[i].append(msg.get_seq())
                        values += msg.get_type() == "PARAM_VALUE"
                for j, other in enumerate(eps):  # what came meanwhile, in order
                    seqs[j] += [m.get_seq() for m, _ in other.poll(0.0)]
    finally:
        for ep in eps:
            ep.close()
    for got in seqs:
        assert len(got) > WRAP and _advance_by_one(got), got[:20]


@pytest.fixture
def station(stack: Stack) -> Iterator[Endpoint]:
    ep = Endpoint.connect(parse_address(stack.controller.address), sysid=GCS[0], compid=GCS[1])
    yield ep
    ep.close()


def _until(ep: Endpoint, send: list[Any], want: Callable[[Any], bool]) -> list[Any]:
    """Send ``send`` (in order, again every second) until a message ``want`` accepts arrives;
    every message of that kind from the vehicle up to and including it."""
    kinds: list[Any] = []
    ep.send_many(send)
    deadline = last = time.monotonic()
    deadline += scale(30.0)
    while time.monotonic() < deadline:
        for msg, _ in ep.poll(0.05):
            if (msg.get_srcSystem(), msg.get_srcComponent()) != (1, 1):
                continue
            kinds.append(msg)
            if want(msg):
                return kinds
        if time.monotonic() - last > 1.0:
            ep.send_many(send)
            last = time.monotonic()
    raise AssertionError(f"no answer to {[m.get_type() for m in send]}")


def test_ping_request_is_answered_to_its_sender(station: Endpoint) -> None:
    """A request has target 0/0 (the spec); a PING with a target is someone's answer and
    is not answered (it arrives first: were it answered, that answer would come first)."""
    answer_like = mavlink.MAVLink_ping_message(111, 5, 1, 1)
    request = mavlink.MAVLink_ping_message(123456789, 7, 0, 0)
    seen = _until(station, [answer_like, request],
                  lambda m: m.get_type() == "PING" and m.seq == 7)  # fmt: skip
    pings = [m for m in seen if m.get_type() == "PING"]
    assert all(m.seq == 7 for m in pings)
    reply = pings[-1]
    assert (reply.time_usec, reply.target_system, reply.target_component) == (123456789, *GCS)


def test_timesync_request_is_answered_with_our_clock(station: Endpoint) -> None:
    answer_like = mavlink.MAVLink_timesync_message(5, 1)  # tc1 != 0: not a request
    first = _until(station, [answer_like, mavlink.MAVLink_timesync_message(0, 42)],
                   lambda m: m.get_type() == "TIMESYNC")  # fmt: skip
    syncs = [m for m in first if m.get_type() == "TIMESYNC"]
    assert [m.ts1 for m in syncs] == [42] and syncs[0].tc1 > 0
    second = _until(station, [mavlink.MAVLink_timesync_message(0, 43)],
                    lambda m: m.get_type() == "TIMESYNC" and m.ts1 == 43)[-1]  # fmt: skip
    assert second.tc1 > syncs[0].tc1  # a monotonic clock in nanoseconds


def test_system_time_streams_the_wall_clock(station: Endpoint) -> None:
    t0 = time.time()
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)  # heard: streams start
    times = _until(station, [hb], lambda m: m.get_type() == "SYSTEM_TIME")
    first = times[-1]
    t1 = time.time()
    assert t0 - 1e-3 <= first.time_unix_usec / 1e6 <= t1 + 1e-3  # built between the two
    later = _until(station, [hb], lambda m: m.get_type() == "SYSTEM_TIME")[-1]
    assert later.time_boot_ms > first.time_boot_ms > 0
    assert later.time_unix_usec > first.time_unix_usec
