"""Issue 16 deliverable 1: the lockstep exchange on the precompiled codec, over real sockets.

The simulator's per-cycle frames are fastcodec's and its heartbeats and instruments
pymavlink's: every frame it sends must still be exactly what pymavlink packs, on one sequence
counter per link; and its --stats-json reports the cycle's percentiles (warm-up left out).
"""

from __future__ import annotations

import itertools
import json
import socket
import time
from pathlib import Path
from typing import Any

from conftest import HOST, Processes, free_port, scale
from pymavlink.dialects.v20 import development as mavlink

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)
from auv_core.link.codec import heartbeat
from auv_core.link.endpoint import Endpoint, auth_of
from auv_core.link.fastcodec import HIL_ACTUATOR_CONTROLS_ID, Frame, pack_hil_actuator_controls
from auv_core.link.signing import Auth, LinkSigning, SigningKey


def test_lockstep_stats_report_the_cycles_percentiles(processes: Processes, tmp_path: Path) -> None:
    """The bench's lockstep_cycle_us is a median: the simulator must report the cycle's own
    percentiles, not only the mean (before: cycle_us alone)."""
    ctl = processes.controller("--scenario", "2", "--autostart", log="ctl.log")
    stats = tmp_path / "stats.json"
    sim = processes.simulator("--scenario", "2", "--duration", "30", "--stats-json", str(stats),
                              port=ctl.vehicle_port)  # fmt: skip
    assert sim.wait(timeout=scale(300.0)) == 0
    doc = json.loads(stats.read_text())
    assert doc["cycles"] == 3000
    p50, p90, p99 = (doc[f"cycle_us_p{q}"] for q in (50, 90, 99))
    assert 0.0 < p50 <= p90 <= p99, doc


def test_the_simulators_frames_are_pymavlinks_on_one_sequence(processes: Processes) -> None:
    """A controller of pymavlink's own, answering every state: each frame the simulator sends
    (compiled states, pymavlink heartbeats and instruments) is byte for byte what pymavlink
    packs from the message it parses, and the sequence numbers run on without a gap."""
    port = free_port()
    sim = processes.simulator("--duration", "10000", port=port)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    sock.settimeout(scale(5.0))
    me = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = mavlink.MAVLink(None)
    packer = mavlink.MAVLink(None)
    frames: list[tuple[int, bytes, bytes]] = []  # (seq, as received, as pymavlink packs it)
    kinds: set[str] = set()
    deadline = time.monotonic() + scale(60.0)
    try:
        while len(frames) < 1500 and time.monotonic() < deadline:
            sock.sendto(heartbeat(armed=False, state=4).pack(me), (HOST, port))
            try:
                data = sock.recv(65535)
            except TimeoutError:
                continue
            for msg in parser.parse_buffer(data) or []:
                assert msg.get_type() != "BAD_DATA", data
                kinds.add(msg.get_type())
                hdr = msg.get_header()
                packer.seq, packer.srcSystem, packer.srcComponent = (
                    hdr.seq, hdr.srcSystem, hdr.srcComponent)  # fmt: skip
                frames.append((hdr.seq, bytes(msg.get_msgbuf()), bytes(msg.pack(packer))))
                if msg.get_type() == "LOCAL_POSITION_NED":  # the state's second half: answer
                    reply = mavlink.MAVLink_hil_actuator_controls_message(
                        msg.time_boot_ms * 1000, [0.0] * 16, 0, 1)  # fmt: skip
                    sock.sendto(reply.pack(me), (HOST, port))
    finally:
        sock.close()
        sim.stop()
    assert len(frames) >= 1500, f"only {len(frames)} frames from the simulator"
    assert {"ATTITUDE", "LOCAL_POSITION_NED", "HEARTBEAT", "SCALED_PRESSURE"} <= kinds, kinds
    for seq, got, want in frames:
        assert got == want, (seq, got.hex(), want.hex())
    seqs = [s for s, _, _ in frames]
    gaps = [(a, b) for a, b in itertools.pairwise(seqs) if b != (a + 1) % 256]
    assert gaps == [], gaps[:5]


def test_compiled_frames_are_signed_as_pymavlinks_and_share_the_sequence() -> None:
    """A signing endpoint's compiled frames carry the link's signature (the receiving
    endpoint, reading them compiled, judges them SIGNED, as it does its pymavlink messages)
    and take their sequence numbers from the same counter as its pymavlink messages."""
    key = SigningKey(bytes(range(32)))
    server = Endpoint.listen((HOST, 0), sysid=1, compid=200, signing=LinkSigning(key))
    client = Endpoint.connect(server.local_address, sysid=1, compid=1, signing=LinkSigning(key))
    try:
        client.send(heartbeat(armed=False, state=4))
        client.send_compiled(((pack_hil_actuator_controls, (1000, [0.5, -0.25], 0, 1)),))
        client.send(heartbeat(armed=False, state=4))
        got: list[Any] = []
        deadline = time.monotonic() + scale(10.0)
        while len(got) < 3 and time.monotonic() < deadline:
            got += [msg for msg, _ in server.poll(0.1, compiled=True)]
    finally:
        client.close()
        server.close()
    assert len(got) == 3, got
    frame = got[1]
    assert isinstance(frame, Frame) and frame.msgid == HIL_ACTUATOR_CONTROLS_ID
    assert frame.fields[1][:2] == (0.5, -0.25) and frame.auth is Auth.SIGNED
    assert [auth_of(m) for m in got] == [Auth.SIGNED] * 3
    assert [got[0].get_seq(), frame.seq, got[2].get_seq()] == [0, 1, 2]
