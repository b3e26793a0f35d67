"""The ground link over real sockets: auv-ground and raw MAVLink against auv-controller + auv-sim.

One controller (``--home 10.5,-20.25,3``) and one lockstep simulator serve the whole module
(starting them costs seconds on a 2-core machine). The tests run in file order and each one
first puts the controller in the state it needs (disarmed, manual, which mission), so any one
of them can also run alone; the square mission needs the vehicle at rest, so it comes first.
Every wait is bounded by a deadline that scales with the machine (conftest.scale: generous,
an allowance for a stall); a wait for the vehicle to get somewhere is bounded in simulated
time as well. While the vehicle follows a reference, simulated time runs as fast as the
exchange allows (about 10x here); each test disarms when done, so that the simulator's 600 s
last the module.
"""

from __future__ import annotations

import math
import re
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from auv_core import link as _link  # noqa: F401  (sets MAVLINK20 before pymavlink loads)

# isort: split
from conftest import Processes, auv_ground, scale
from pymavlink.dialects.v20 import common as mavlink

from auv_core.link.codec import TextAssembler, heartbeat, statustext_chunks
from auv_core.link.commands import command_long
from auv_core.link.endpoint import Endpoint, parse_address
from auv_core.link.mission_client import clear, download, upload
from auv_core.mission.files import read_mission
from auv_core.mission.items import MissionItem
from auv_core.mission.planner import Home
from ground_tools.run import free_udp_port
from ground_tools.session import Session

HOME = Home(10.5, -20.25, 3.0)
ARMED_FLAG, MANUAL_FLAG, AUTO_FLAG = 128, 64, 4
MAV_STATE_ACTIVE = 4
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
#: HEARTBEAT.custom_mode in PX4's layout (main mode bits 16-23, sub mode 24-31): MANUAL,
#: AUTO.LOITER (hold), AUTO.MISSION; DO_SET_MODE takes the main and sub modes as param2, 3.
MANUAL, HOLD, MISSION = 1 << 16, (4 << 16) | (3 << 24), (4 << 16) | (4 << 24)
#: Wall-clock allowances (scaled): for an answer to a request, which comes at once unless the
#: machine stalls, and for a mission flown in lockstep, whose real bound is in simulated time.
REPLY_S, FLIGHT_S = 10.0, 300.0
SQUARE_TOML = """\
name = "square"
frame = "local_ned"
speed_m_s = 1.5
waypoints = [
{rows}
]
"""
Point = tuple[float, float, float]


def _square(origin: Point = (0.0, 0.0, 2.0), psi: float = 0.0, side: float = 20.0) -> list[Point]:
    """Four corners of a square (20 m sides), the first leg along heading ``psi``, turning right.

    From the simulator's initial state that is (0, 0), (20, 0), (20, 20), (0, 20) at 2 m.
    """
    fwd, right = (math.cos(psi), math.sin(psi)), (-math.sin(psi), math.cos(psi))
    x0, y0, z0 = (round(v, 2) for v in origin)
    return [(round(x0 + side * (a * fwd[0] + b * right[0]), 2),
             round(y0 + side * (a * fwd[1] + b * right[1]), 2), z0)
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1))]  # fmt: skip


def _square_file(directory: Path, corners: list[Point] | None = None) -> Path:
    rows = ",\n".join(f"    {{ north_m = {n}, east_m = {e}, down_m = {d} }}"
                      for n, e, d in corners or _square())  # fmt: skip
    path = directory / "square.toml"
    path.write_text(SQUARE_TOML.format(rows=rows))
    return path


# -- a ground station of our own ------------------------------------------------------------------
def _gcs_heartbeat() -> Any:
    hb = heartbeat(armed=False, state=MAV_STATE_ACTIVE)
    hb.type, hb.autopilot, hb.base_mode = mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0
    return hb


def _text(msg: Any) -> str:
    raw = msg.text if isinstance(msg.text, str) else msg.text.decode("utf-8", "replace")
    return str(raw).split("\0", 1)[0]


class Link:
    """A ground station on its own port: keeps every message it receives, in arrival order."""

    def __init__(self, address: str, sysid: int = 255, compid: int = 190) -> None:
        self.ids = (sysid, compid)
        self.ep = Endpoint.connect(parse_address(address), sysid=sysid, compid=compid)
        self.got: list[tuple[float, Any]] = []  # (wall time, message)
        self.texts: list[tuple[int, str]] = []  # (index in got, whole STATUSTEXT)
        self.sim_ms: list[tuple[int, int]] = []  # (index in got, LOCAL_POSITION_NED.time_boot_ms)
        self._assembler = TextAssembler()
        self._hello = -math.inf
        self.pump(0.0)

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.ep.close()

    def mark(self) -> int:
        return len(self.got)

    def send(self, *msgs: Any) -> None:
        self.ep.send_many(list(msgs))

    def pump(self, seconds: float) -> list[Any]:
        """Receive for ``seconds`` (one poll at least); keep and return what came."""
        new: list[Any] = []
        end = time.monotonic() + seconds
        while True:
            now = time.monotonic()
            if now - self._hello >= 1.0:  # the controller streams to the peers it hears
                self._hello = now
                self.ep.send(_gcs_heartbeat())
            for msg, _ in self.ep.poll(min(0.05, max(0.0, end - now))):
                new.append(msg)
                self.got.append((time.monotonic(), msg))
                if msg.get_type() == "LOCAL_POSITION_NED":
                    self.sim_ms.append((len(self.got) - 1, int(msg.time_boot_ms)))
                elif msg.get_type() == "STATUSTEXT":
                    whole = self._assembler.add(msg, msg.get_srcSystem())
                    if whole is not None:
                        self.texts.append((len(self.got) - 1, whole))
            if time.monotonic() >= end:
                return new

    def since(self, mark: int, kind: str | None = None) -> list[Any]:
        return [m for _, m in self.got[mark:] if kind is None or m.get_type() == kind]

    def texts_since(self, mark: int) -> list[str]:
        return [t for i, t in self.texts if i >= mark]

    def sim_time(self, mark: int | None = None) -> float:
        """Simulated time, s: the latest state received before ``mark`` (default: now), or the
        first one after it; -inf before any."""
        mark = self.mark() if mark is None else mark
        before = [ms for i, ms in self.sim_ms if i < mark]
        after = [ms for i, ms in self.sim_ms if i >= mark]
        ms = before[-1] if before else after[0] if after else None
        return -math.inf if ms is None else ms / 1000.0

    def _until(self, found: Callable[[], Any], timeout: float, sim_s: float | None,
               since: int, what: Callable[[], str]) -> Any:  # fmt: skip
        """``found()`` once it is not None; AssertionError after ``scale(timeout)`` of wall
        time or, with ``sim_s``, once ``sim_s`` of simulated time have passed since ``since``."""
        deadline = time.monotonic() + scale(timeout)
        while True:
            got = found()
            if got is not None:
                return got
            if time.monotonic() > deadline:
                raise AssertionError(f"no {what()} within {scale(timeout):g} s")
            if sim_s is not None and self.sim_time() - self.sim_time(since) > sim_s:
                raise AssertionError(f"no {what()} within {sim_s:g} s of simulated time")
            self.pump(0.05)

    def wait(
        self,
        pred: Callable[[Any], bool],
        timeout: float,
        what: str,
        since: int | None = None,
        *,
        sim_s: float | None = None,
    ) -> Any:
        """The first message after ``since`` (default: now) with ``pred``; fail after
        ``scale(timeout)`` of wall time, or ``sim_s`` of simulated time."""
        start = self.mark() if since is None else since
        checked = start

        def found() -> Any:
            nonlocal checked
            for _, msg in self.got[checked:]:
                if pred(msg):
                    return msg
            checked = len(self.got)
            return None

        return self._until(found, timeout, sim_s, start, lambda: what)

    def wait_text(
        self, needle: str, timeout: float, since: int | None = None, *, sim_s: float | None = None
    ) -> str:
        """The first whole STATUSTEXT after ``since`` with ``needle`` in it (deadlines as
        :meth:`wait`)."""
        start = self.mark() if since is None else since

        def found() -> str | None:
            return next((t for t in self.texts_since(start) if needle in t), None)

        def what() -> str:
            return f"STATUSTEXT with {needle!r} (got {self.texts_since(start)})"

        return str(self._until(found, timeout, sim_s, start, what))

    def pump_sim(self, seconds: float, timeout: float = FLIGHT_S) -> None:
        """Receive until ``seconds`` of simulated time have passed (``scale(timeout)`` at most)."""
        start = self.mark()
        self._until(lambda: True if self.sim_time() - self.sim_time(start) >= seconds else None,
                    timeout, None, start, lambda: f"{seconds:g} s of simulated time")  # fmt: skip

    def ack(self, command: int, since: int, timeout: float = REPLY_S) -> Any:
        return self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command,
                         timeout, f"COMMAND_ACK for {command}", since)  # fmt: skip

    def command(self, command: int, *params: float, timeout: float = REPLY_S) -> int:
        """One COMMAND_LONG (loopback does not lose it) and the result of its COMMAND_ACK."""
        mark = self.mark()
        self.send(command_long(command, *params))
        ack = self.ack(command, mark, timeout)
        assert (ack.target_system, ack.target_component) == self.ids
        return int(ack.result)

    def next_of(self, kind: str, timeout: float = REPLY_S) -> Any:
        """The next message of ``kind`` to arrive."""
        return self.wait(lambda m: m.get_type() == kind, timeout, kind)


def _is(kind: str, **fields: Any) -> Callable[[Any], bool]:
    return lambda m: m.get_type() == kind and all(getattr(m, k) == v for k, v in fields.items())


# -- processes ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Stack:
    address: str  # the controller's ground port, HOST:PORT
    tmp: Path


@pytest.fixture(scope="module")
def stack(module_processes: Processes) -> Stack:
    ctl = module_processes.controller("--mission-store", "none", "--home", "10.5,-20.25,3")
    module_processes.simulator("--lockstep", "--scenario", "2", "--initial-state", "0,0,2,0,0,0",
                               "--duration", "600", port=ctl.vehicle_port)  # fmt: skip
    with Link(ctl.address) as link:
        link.next_of("LOCAL_POSITION_NED", timeout=60.0)  # the vehicle link runs
    return Stack(ctl.address, module_processes.workdir)


def _ground(link: Link | None, *args: str) -> subprocess.CompletedProcess[str]:
    """``auv-ground ARGS``, while ``link`` keeps receiving (so nothing it is sent is lost)."""
    return auv_ground(*args, while_running=None if link is None else lambda: link.pump(0.05))


def _upload(stack: Stack, items: list[MissionItem]) -> None:
    ep = Endpoint.connect(parse_address(stack.address), sysid=255, compid=190)
    try:
        upload(ep, items, timeout_s=scale(30.0))
    finally:
        ep.close()


def _clear(stack: Stack) -> None:
    ep = Endpoint.connect(parse_address(stack.address), sysid=255, compid=190)
    try:
        clear(ep, timeout_s=scale(30.0))
    finally:
        ep.close()


def _quiet(link: Link) -> None:
    """Disarmed in the manual mode: nothing followed, the simulator at wall-clock pace."""
    assert link.command(400, 0.0) == ACCEPTED
    assert link.command(176, 1.0, 1.0) == ACCEPTED  # PX4's MANUAL


def _sim_rate(link: Link, mark: int) -> float:
    """Simulated seconds per wall second over the LOCAL_POSITION_NED received since ``mark``."""
    pos = [(t, m.time_boot_ms) for t, m in link.got[mark:] if m.get_type() == "LOCAL_POSITION_NED"]
    assert len(pos) >= 3, "too few states to measure the pace"
    return (pos[-1][1] - pos[0][1]) / 1000.0 / (pos[-1][0] - pos[0][0])


# -- 1. a local-frame mission through auv-ground --------------------------------------------------
def test_a_local_square_uploaded_armed_and_started_with_auv_ground_runs_to_its_end(
    stack: Stack,
) -> None:
    addr = stack.address
    with Link(addr) as link:
        _quiet(link)
        # The square starts where the vehicle is, along its heading: at the origin, heading
        # north, at 2 m, since this test runs first (a vehicle still coasting from another
        # test would be metres past the first corner by the time the mission starts).
        pos, att = link.next_of("LOCAL_POSITION_NED"), link.next_of("ATTITUDE")
        speed = math.hypot(pos.vx, pos.vy, pos.vz)
        assert speed < 0.2, f"the vehicle is not at rest ({speed:.2f} m/s): run this test first"
        corners = _square((pos.x, pos.y, pos.z), att.yaw)
        plan = _square_file(stack.tmp, corners)
        up = _ground(link, "mission", "upload", str(plan), "--connect", addr)
        assert up.returncode == 0 and "uploaded 5 items" in up.stdout, up.stderr
        arm = _ground(link, "arm", "--connect", addr)
        assert arm.returncode == 0 and "arm: ACCEPTED" in arm.stdout, (arm.stdout, arm.stderr)
        # Positions at 50 Hz and MISSION_CURRENT at 5 Hz of wall time: the mission takes a few
        # wall seconds only.
        assert link.command(511, 32, 20_000) == ACCEPTED
        assert link.command(511, 42, 200_000) == ACCEPTED
        mark = link.mark()
        try:
            start = _ground(link, "start", "--connect", addr)
            assert start.returncode == 0 and "start: ACCEPTED" in start.stdout, start.stderr
            hb_mark = link.mark()
            assert link.command(512, 0) == ACCEPTED  # a HEARTBEAT now, while the mission runs
            hb = link.wait(_is("HEARTBEAT"), REPLY_S, "HEARTBEAT", since=hb_mark)
            # About 70 s of simulated time from the start: 80 m at 1.5 m/s and the turns.
            done = link.wait_text("mission complete", FLIGHT_S, since=mark, sim_s=240.0)
            done_at = link.mark()
            hold = link.wait(_is("HEARTBEAT", custom_mode=HOLD), REPLY_S, "HEARTBEAT in hold")
            link.wait(_is("MISSION_CURRENT", mission_state=5), REPLY_S, "MISSION_CURRENT complete")
        finally:
            link.command(400, 0.0)
            link.command(511, 32, 0)
            link.command(511, 42, 0)
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC)
    assert hb.custom_mode == MISSION and hb.base_mode & ARMED_FLAG and hb.base_mode & AUTO_FLAG
    assert hb.system_status == MAV_STATE_ACTIVE
    assert hold.base_mode & ARMED_FLAG and "holding" in done
    # Every waypoint reached, in order; the vehicle within a few metres of it at that moment
    # (the first position sent after MISSION_ITEM_REACHED: 50 Hz, so < 0.5 m of travel).
    reached: list[int] = []
    where: dict[int, Any] = {}
    waiting: list[int] = []
    for _, m in link.got[mark:]:
        if m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(int(m.seq))
            waiting.append(int(m.seq))
        elif m.get_type() == "LOCAL_POSITION_NED" and waiting:
            for seq in waiting:
                where[seq] = m
            waiting = []
    assert reached == [1, 2, 3, 4]
    for seq in reached:
        p = where[seq]
        miss = math.dist((p.x, p.y, p.z), corners[seq - 1])
        assert miss < 5.0, f"item {seq}: vehicle {miss:.1f} m from it when reached"
    misses = [float(x) for t in link.texts_since(mark)
              for x in re.findall(r"reached item \d+, ([\d.]+) m off", t)]  # fmt: skip
    assert len(misses) == 4 and max(misses[1:]) < 5.0, misses  # the controller's own figures
    # MISSION_CURRENT while running: active, never going back, through the items.
    running = [m for _, m in link.got[mark:done_at]
               if m.get_type() == "MISSION_CURRENT" and m.mission_state == 3]  # fmt: skip
    seqs = [int(m.seq) for m in running]
    assert len(set(seqs)) >= 2 and seqs == sorted(seqs), seqs
    assert set(seqs) <= {0, 1, 2, 3, 4} and all(m.total == 5 for m in running)


# -- 2. DO_SET_MISSION_CURRENT and MISSION_SET_CURRENT while running ------------------------------
def test_set_current_while_running_and_out_of_range(stack: Stack) -> None:
    with Link(stack.address) as link:
        _quiet(link)
        # 100 m sides: the mission must still run when the last restart comes, and the legs
        # left after the first one take minutes of simulated time, not seconds.
        _upload(stack, read_mission(_square_file(stack.tmp, _square(side=100.0))))
        assert link.command(400, 1.0) == ACCEPTED
        try:
            mark = link.mark()
            assert link.command(300, 0, 0) == ACCEPTED
            link.wait_text("mission clock started", REPLY_S, since=mark)
            # The command and a MISSION_CURRENT request in one datagram: the controller handles
            # both before the next state, so the reply shows what the command did.
            mark = link.mark()
            link.send(command_long(224, 3), command_long(512, 42))
            assert int(link.ack(224, mark).result) == ACCEPTED
            req_ack = link.ack(512, mark)
            assert int(req_ack.result) == ACCEPTED
            after = next(i for i, (_, m) in enumerate(link.got) if m is req_ack)
            cur = link.wait(_is("MISSION_CURRENT"), REPLY_S, "MISSION_CURRENT", since=after)
            assert (cur.seq, cur.total, cur.mission_state) == (3, 5, 3)
            link.wait_text("mission restarted at item 3", REPLY_S, since=mark)

            mark = link.mark()
            assert link.command(224, 9) == FAILED  # items 0..4 only (the spec says FAILED)
            assert "no mission item 9" in link.wait_text("no mission item", REPLY_S, since=mark)
            hb = link.wait(_is("HEARTBEAT"), REPLY_S, "HEARTBEAT")
            assert hb.custom_mode == MISSION and hb.base_mode & ARMED_FLAG  # still running

            # MISSION_SET_CURRENT is answered with a MISSION_CURRENT: with the 1 Hz stream off,
            # the reply is the only one that can come. It is the autopilot's, the one owner of
            # the current item: the mission is still active.
            assert link.command(511, 42, -1) == ACCEPTED
            link.pump(scale(0.3))
            mark = link.mark()
            link.send(mavlink.MAVLink_mission_set_current_message(1, 1, 2))
            cur = link.wait(_is("MISSION_CURRENT"), REPLY_S, "MISSION_CURRENT", since=mark)
            assert (cur.seq, cur.total, cur.mission_state) == (2, 5, 3)
            link.wait_text("mission restarted at item 2", REPLY_S, since=mark)

            mark = link.mark()
            link.send(mavlink.MAVLink_mission_set_current_message(1, 1, 7))
            nak = link.wait(_is("MISSION_ACK"), REPLY_S, "MISSION_ACK", since=mark)
            assert nak.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
            assert (nak.target_system, nak.target_component) == link.ids
        finally:
            link.command(400, 0.0)
            link.command(511, 42, 0)


def test_do_set_mission_current_emits_mission_current(stack: Stack) -> None:
    with Link(stack.address) as link:
        _quiet(link)
        _upload(stack, read_mission(_square_file(stack.tmp)))
        try:
            assert link.command(511, 42, -1) == ACCEPTED  # no stream: only an emitted one
            link.pump(scale(0.3))
            mark = link.mark()
            assert link.command(224, 2) == ACCEPTED
            cur = link.wait(_is("MISSION_CURRENT"), REPLY_S, "MISSION_CURRENT", since=mark)
            assert cur.seq == 2
        finally:
            link.command(511, 42, 0)


# -- 3. refusals, unknown commands, two ground stations at once -----------------------------------
def test_every_command_is_answered_to_its_own_sender(stack: Stack) -> None:
    with Link(stack.address, 255, 190) as a, Link(stack.address, 254, 1) as b:
        _quiet(a)
        _upload(stack, read_mission(_square_file(stack.tmp)))  # a mission: only arming is missing
        b.pump(scale(0.2))
        mark_a, mark_b = a.mark(), b.mark()
        a.send(
            command_long(300, 0, 0),  # MISSION_START while disarmed
            command_long(21),  # NAV_LAND: not a command of this vehicle
            command_long(176, 0.0, 1.0),  # DO_SET_MODE without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        )
        b.send(
            command_long(179, 1, 0, 0, 0, 10.0, 20.0, 0.0),  # DO_SET_HOME
            command_long(21),
            command_long(176, 1.0, 7.0),  # main mode 7: none such
            command_long(400, 0.5),  # ARM_DISARM with a param1 that is neither 0 nor 1
            mavlink.MAVLink_command_int_message(1, 1, 0, 192, 0, 0, 0, 0, 0, 0, 0, 0, 0.0),
        )
        want = {
            a: ({300: DENIED, 21: UNSUPPORTED, 176: DENIED}, mark_a),
            # DO_REPOSITION without its change-mode flag, disarmed in manual: not now.
            b: ({179: UNSUPPORTED, 21: UNSUPPORTED, 176: DENIED, 400: DENIED,
                 192: TEMPORARILY_REJECTED}, mark_b),
        }  # fmt: skip
        deadline = time.monotonic() + scale(REPLY_S)
        while time.monotonic() < deadline:
            a.pump(0.05)
            b.pump(0.05)
            if all(len(lk.since(mk, "COMMAND_ACK")) >= len(w) for lk, (w, mk) in want.items()):
                break
        a.pump(scale(0.3))  # anything else that might come (a second ACK would be a bug)
        b.pump(scale(0.3))
        for lk, (expected, mk) in want.items():
            acks = lk.since(mk, "COMMAND_ACK")
            assert {int(m.command): int(m.result) for m in acks} == expected
            assert len(acks) == len(expected)  # one ACK each, none for the other station's
            assert all((m.target_system, m.target_component) == lk.ids for m in acks)
        texts = a.texts_since(mark_a)
        assert any("mission start refused: arm first" in t for t in texts), texts
        assert any(
            "DO_SET_MODE refused: param1 = 0 needs MAV_MODE_FLAG_CUSTOM_MODE_ENABLED" in t
            for t in texts
        ), texts
        assert any("main mode 7, sub mode 0 is not one of this vehicle's" in t for t in texts), (
            texts
        )
        hb = a.wait(_is("HEARTBEAT"), REPLY_S, "HEARTBEAT")
        assert not hb.base_mode & ARMED_FLAG and hb.custom_mode == MANUAL  # nothing changed


# -- 4. REQUEST_MESSAGE, and GLOBAL_POSITION_INT against LOCAL_POSITION_NED and home --------------
def test_requested_messages_and_a_consistent_global_position(stack: Stack) -> None:
    with Link(stack.address) as link:
        _quiet(link)
        replies = {}
        for msg_id, kind in ((242, "HOME_POSITION"), (148, "AUTOPILOT_VERSION")):
            mark = link.mark()
            assert link.command(512, msg_id) == ACCEPTED
            replies[kind] = link.wait(_is(kind), REPLY_S, kind, since=mark)
        mark = link.mark()
        assert link.command(410) == ACCEPTED  # GET_HOME_POSITION: the same message
        again = link.wait(_is("HOME_POSITION"), REPLY_S, "HOME_POSITION", since=mark)
        assert link.command(512, 9999) == UNSUPPORTED
        # Three requests in one datagram: built from the same state (same time_boot_ms).
        mark = link.mark()
        link.send(command_long(512, 33), command_long(512, 32), command_long(512, 30))
        link.wait(lambda m: len(link.since(mark, "COMMAND_ACK")) == 3, REPLY_S, "three ACKs", mark)
        assert [int(m.result) for m in link.since(mark, "COMMAND_ACK")] == [ACCEPTED] * 3
        link.pump(scale(0.3))
    home = replies["HOME_POSITION"]
    for h in (home, again):
        assert (h.latitude, h.longitude, h.altitude) == (105_000_000, -202_500_000, 3000)
        assert (h.x, h.y, h.z) == (0.0, 0.0, 0.0)  # the origin of the local frame
    caps = replies["AUTOPILOT_VERSION"].capabilities
    assert caps & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert caps & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    by_time: dict[int, dict[str, Any]] = {}
    for m in link.since(mark):
        if m.get_type() in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE"):
            by_time.setdefault(int(m.time_boot_ms), {})[m.get_type()] = m
    triples = [d for d in by_time.values() if len(d) == 3]
    assert triples, "no GLOBAL_POSITION_INT, LOCAL_POSITION_NED and ATTITUDE of one state"
    for d in triples:
        gpi, pos, att = d["GLOBAL_POSITION_INT"], d["LOCAL_POSITION_NED"], d["ATTITUDE"]
        lat, lon = HOME.global_of(pos.x, pos.y)
        assert abs(gpi.lat / 1e7 - lat) < 1e-6 and abs(gpi.lon / 1e7 - lon) < 1e-6
        assert abs(gpi.relative_alt - (-pos.z * 1e3)) <= 50  # altitude = minus depth
        assert abs(gpi.alt - (HOME.alt_m - pos.z) * 1e3) <= 50  # above sea level
        yaw_deg = math.degrees(att.yaw) % 360.0
        assert abs((gpi.hdg / 100.0 - yaw_deg + 180.0) % 360.0 - 180.0) <= 2.0
        for v_cm, v in ((gpi.vx, pos.vx), (gpi.vy, pos.vy), (gpi.vz, pos.vz)):
            assert abs(v_cm - v * 100.0) <= 1.5


def test_an_accepted_request_message_is_followed_by_the_message(stack: Stack) -> None:
    with Link(stack.address) as link:
        _quiet(link)  # manual: no reference, so no NAV_CONTROLLER_OUTPUT can be built
        mark = link.mark()
        result = link.command(512, 62)
        link.pump(scale(1.0))
        assert result == 1  # MAV_RESULT_TEMPORARILY_REJECTED: nothing to report yet
        assert result != ACCEPTED or link.since(mark, "NAV_CONTROLLER_OUTPUT")


# -- 5. SET_MESSAGE_INTERVAL ----------------------------------------------------------------------
def _count(link: Link, kind: str, grace: float, window: float) -> int:
    link.pump(grace)
    mark = link.mark()
    link.pump(window)
    return len(link.since(mark, kind))


def test_message_interval_sets_disables_and_restores_a_stream(stack: Stack) -> None:
    with Link(stack.address) as link:
        try:
            assert link.command(511, 30, 500_000) == ACCEPTED  # ATTITUDE at 2 Hz
            n = _count(link, "ATTITUDE", 0.3, 3.0)
            assert 4 <= n <= 9, n
            assert link.command(511, 30, -1) == ACCEPTED  # disabled
            assert _count(link, "ATTITUDE", 0.3, 1.5) == 0
            mark = link.mark()
            assert link.command(512, 30) == ACCEPTED  # a disabled stream can still be asked
            link.wait(_is("ATTITUDE"), REPLY_S, "requested ATTITUDE", since=mark)
        finally:
            assert link.command(511, 30, 0) == ACCEPTED  # the default rate again
        n = _count(link, "ATTITUDE", 0.3, 2.0)
        assert 14 <= n <= 26, n  # about 10 Hz


# -- 6. the deprecated float protocol -------------------------------------------------------------
def _float_items() -> list[Any]:
    """MISSION_ITEMs (float, MAV_FRAME_GLOBAL_RELATIVE_ALT, degrees) around home."""
    out = [mavlink.MAVLink_mission_item_message(1, 1, 0, 3, 178, 1, 1, 1.0, 1.2, -1.0, 0.0,
                                                0.0, 0.0, 0.0, 0)]  # fmt: skip
    for seq, (n, e, depth) in enumerate([(0.0, 0.0, 2.0), (25.0, 5.0, 3.0), (25.0, 30.0, 3.0)], 1):
        lat, lon = HOME.global_of(n, e)
        out.append(mavlink.MAVLink_mission_item_message(1, 1, seq, 3, 16, 0, 1, 0.0, 1.0, 0.0,
                                                        math.nan, lat, lon, -depth, 0))  # fmt: skip
    return out


def _f32_equal(a: float, b: float) -> bool:
    """Equal within float32 precision (NaN equals NaN: an unused yaw)."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= float(np.spacing(np.float32(abs(a))))


def test_deprecated_float_mission_items_upload_and_download(stack: Stack) -> None:
    sent = _float_items()
    with Link(stack.address, 250, 1) as link:
        _quiet(link)
        mark = link.mark()
        link.send(mavlink.MAVLink_mission_count_message(1, 1, len(sent), 0))
        requests: list[tuple[str, int]] = []
        deadline = time.monotonic() + scale(30.0)
        ack = None
        while ack is None and time.monotonic() < deadline:
            for m in link.pump(0.05):
                kind = m.get_type()
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                    assert (m.target_system, m.target_component) == (250, 1)
                    requests.append((kind, int(m.seq)))
                    link.send(sent[m.seq])  # a float item, whatever was asked
                elif kind == "MISSION_ACK":
                    ack = m
        assert ack is not None, f"no MISSION_ACK; requests {requests}"
        assert ack.type == mavlink.MAV_MISSION_ACCEPTED
        assert (ack.target_system, ack.target_component) == (250, 1)
        # The first request is the modern one; once the station answered with a float item
        # the rest are asked for with the deprecated MISSION_REQUEST.
        assert requests == [("MISSION_REQUEST_INT", 0)] + [
            ("MISSION_REQUEST", s) for s in (1, 2, 3)
        ]
        link.wait_text("mission of 4 items accepted", REPLY_S, since=mark)

        link.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
        count = link.wait(_is("MISSION_COUNT"), REPLY_S, "MISSION_COUNT")
        assert count.count == len(sent)
        got = []
        for seq in range(len(sent)):
            mark = link.mark()
            link.send(mavlink.MAVLink_mission_request_message(1, 1, seq, 0))
            got.append(
                link.wait(_is("MISSION_ITEM", seq=seq), REPLY_S, f"MISSION_ITEM {seq}", mark)
            )
        mark = link.mark()
        link.send(mavlink.MAVLink_mission_request_int_message(1, 1, 2, 0))
        as_int = link.wait(_is("MISSION_ITEM_INT", seq=2), REPLY_S, "MISSION_ITEM_INT 2", mark)
        link.send(mavlink.MAVLink_mission_ack_message(1, 1, 0, 0))
    for a, b in zip(sent, got, strict=True):
        assert (b.frame, b.command, b.autocontinue) == (a.frame, a.command, a.autocontinue)
        for field in ("param1", "param2", "param3", "param4", "x", "y", "z"):
            assert _f32_equal(getattr(a, field), getattr(b, field)), (a.seq, field)
    lat, lon = HOME.global_of(25.0, 5.0)
    assert abs(as_int.x / 1e7 - lat) < 1e-6 and abs(as_int.y / 1e7 - lon) < 1e-6
    assert as_int.frame == 3 and as_int.z == -3.0


# -- 7. a global-frame mission, followed ----------------------------------------------------------
@dataclass(frozen=True)
class Dive:
    z0: float  # the depth it started at
    target: float  # the depth of the last two waypoints
    points: list[Point]  # north, east, depth of the waypoints
    items: list[MissionItem]  # the mission as downloaded
    phases: dict[str, list[Any]]  # "descent", "level", "hold": what arrived in each


@pytest.fixture(scope="module")
def dive(stack: Stack) -> Dive:
    """A 3-waypoint global-frame mission from where the vehicle is, 3 m down, then level."""
    with Link(stack.address) as link:
        _quiet(link)
        pos, att = link.next_of("LOCAL_POSITION_NED"), link.next_of("ATTITUDE")
        x0, y0, z0, psi = pos.x, pos.y, pos.z, att.yaw
        target = z0 + 3.0
        points = [(x0, y0, z0)] + [(x0 + d * math.cos(psi), y0 + d * math.sin(psi), target)
                                   for d in (20.0, 40.0)]  # fmt: skip
        rows = []
        for n, e, depth in points:
            lat, lon = HOME.global_of(n, e)
            rows.append(
                f"    {{ lat_deg = {lat:.9f}, lon_deg = {lon:.9f}, depth_m = {depth:.3f} }}"
            )
        plan = stack.tmp / "dive.toml"
        plan.write_text('frame = "global"\nspeed_m_s = 1.0\nwaypoints = [\n'
                        + ",\n".join(rows) + "\n]\n")  # fmt: skip
        up = _ground(link, "mission", "upload", str(plan), "--connect", stack.address)
        assert up.returncode == 0, up.stderr
        ep = Endpoint.connect(parse_address(stack.address), sysid=255, compid=190)
        try:
            items = download(ep, timeout_s=scale(30.0))
        finally:
            ep.close()
        assert link.command(511, 62, 50_000) == ACCEPTED  # NAV_CONTROLLER_OUTPUT at 20 Hz
        assert link.command(400, 1.0) == ACCEPTED
        mark = link.mark()
        try:
            assert link.command(300, 0, 0) == ACCEPTED
            # About 45 s of simulated time: 40 m at 1 m/s, and the transit to the start.
            link.wait_text("mission complete", FLIGHT_S, since=mark, sim_s=240.0)
            link.pump_sim(30.0)  # some of the hold orbit that follows, at the depth it ended at
        finally:
            link.command(400, 0.0)
            link.command(511, 62, 0)
    phases: dict[str, list[Any]] = {"descent": [], "level": [], "hold": []}
    phase = "descent"
    for _, m in link.got[mark:]:
        if m.get_type() == "MISSION_ITEM_REACHED" and m.seq == 2:
            phase = "level"
        elif m.get_type() == "STATUSTEXT" and "mission complete" in _text(m):
            phase = "hold"
        phases[phase].append(m)
    return Dive(z0, target, points, items, phases)


def test_a_global_frame_mission_takes_the_vehicle_to_its_depth(dive: Dive) -> None:
    wps = [it for it in dive.items if it.command == 16]
    assert [it.frame for it in wps] == [mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT] * 3
    for it, (n, e, depth) in zip(wps, dive.points, strict=True):
        assert it.z == pytest.approx(-depth, abs=1e-3)  # altitude = minus depth
        assert HOME.ned_of(it.x / 1e7, it.y / 1e7) == pytest.approx((n, e), abs=0.02)
    everything = [m for ms in dive.phases.values() for m in ms]
    assert [int(m.seq) for m in everything if m.get_type() == "MISSION_ITEM_REACHED"] == [1, 2, 3]
    level = [m.z for m in dive.phases["level"] if m.get_type() == "LOCAL_POSITION_NED"]
    err = [m.alt_error for m in dive.phases["level"] if m.get_type() == "NAV_CONTROLLER_OUTPUT"]
    assert level and err, "nothing on the level leg"
    # It goes down to the commanded depth and stays about there (how well: the next test): on
    # the level leg it reaches it, its mean depth and mean error (depth - desired depth) are
    # within a metre of it, and it never comes back up near the start depth.
    seen = (dive.z0, dive.target, level, err)
    assert max(level) > dive.target - 0.5, seen
    assert abs(float(np.mean(level)) - dive.target) < 1.0, seen
    assert abs(float(np.mean(err))) < 0.75, seen
    assert min(level) > dive.z0 + 1.5, seen


# -- 8. modes through auv-ground ------------------------------------------------------------------
def test_modes_hold_manual_and_mission_without_a_mission(stack: Stack) -> None:
    addr = stack.address
    with Link(addr) as link:
        _quiet(link)
        _upload(stack, read_mission(_square_file(stack.tmp)))
        assert link.command(400, 1.0) == ACCEPTED
        try:
            res = _ground(link, "mode", "hold", "--connect", addr)
            assert res.returncode == 0 and "mode hold: ACCEPTED" in res.stdout, res.stderr
            hb = link.wait(_is("HEARTBEAT", custom_mode=HOLD), REPLY_S, "HEARTBEAT in hold")
            assert hb.base_mode & ARMED_FLAG and hb.system_status == MAV_STATE_ACTIVE
            link.wait(_is("NAV_CONTROLLER_OUTPUT"), REPLY_S, "NAV_CONTROLLER_OUTPUT in hold")
            mark = link.mark()
            link.pump(scale(1.0))  # a pace, simulated over wall seconds: any window will do
            following = _sim_rate(link, mark)
            assert following > 2.0, following  # a reference: as fast as the exchange allows

            res = _ground(link, "mode", "manual", "--connect", addr)
            assert res.returncode == 0 and "mode manual: ACCEPTED" in res.stdout, res.stderr
            link.pump(scale(0.3))
            mark = link.mark()
            link.pump(scale(1.5))
            # No reference: no NAV_CONTROLLER_OUTPUT, and the controller answers with the safe
            # output at wall-clock pace (nothing to follow).
            assert link.since(mark, "NAV_CONTROLLER_OUTPUT") == []
            beats = link.since(mark, "HEARTBEAT")
            assert beats and all(b.custom_mode == MANUAL for b in beats)
            assert all(b.base_mode & MANUAL_FLAG and b.base_mode & ARMED_FLAG for b in beats)
            assert 0.5 < _sim_rate(link, mark) < 1.6
        finally:
            link.command(400, 0.0)
        _clear(stack)
        res = _ground(link, "mode", "mission", "--connect", addr)
        assert res.returncode == 1, (res.stdout, res.stderr)
        assert "mode mission: DENIED" in res.stdout
        assert "vehicle: mission mode refused: no mission" in res.stdout


# -- 9. long STATUSTEXT in chunks -----------------------------------------------------------------
def test_a_long_refusal_travels_in_chunks_and_is_joined_back(stack: Stack) -> None:
    with Link(stack.address) as link:
        _quiet(link)
        _clear(stack)  # nothing to follow: arming is refused with a long reason
        mark = link.mark()
        res = _ground(link, "arm", "--connect", stack.address)
        link.pump(scale(0.3))
        assert res.returncode == 1 and "arm: DENIED" in res.stdout, (res.stdout, res.stderr)
        chunked: dict[int, list[Any]] = {}
        for m in link.since(mark, "STATUSTEXT"):
            if m.id != 0:
                chunked.setdefault(int(m.id), []).append(m)
        refusals = [c for c in chunked.values() if _text(c[0]).startswith("arming refused")]
        assert refusals, [_text(m) for m in link.since(mark, "STATUSTEXT")]
        chunks = refusals[-1]
        assert [m.chunk_seq for m in chunks] == list(range(len(chunks))) and len(chunks) >= 2
        assert all(len(_text(m).encode()) == 50 for m in chunks[:-1])
        assert len(_text(chunks[-1]).encode()) < 50
        whole = "".join(_text(m) for m in chunks)
        assert whole.startswith("arming refused: no mission") and len(whole) > 50
        assert f"vehicle: {whole}\n" in res.stdout  # auv-ground printed it joined
        assert whole in link.texts_since(mark)
        # ground_tools.session keeps the joined texts too.
        with Session(stack.address) as session:
            assert session.command(176, 0.0, 1.0, timeout=scale(REPLY_S)) == DENIED
            session.poll(scale(0.3))
            assert any("needs MAV_MODE_FLAG_CUSTOM_MODE_ENABLED" in t for t in session.texts)


def _wire(msgs: list[Any], src: int = 1) -> list[Any]:
    """``msgs`` as a receiver gets them: packed by system ``src``, parsed by pymavlink."""
    enc = mavlink.MAVLink(None, srcSystem=src, srcComponent=1)
    return mavlink.MAVLink(None).parse_buffer(b"".join(m.pack(enc) for m in msgs)) or []


@pytest.mark.parametrize("n", [0, 1, 49, 50, 51, 99, 100, 101, 149, 150, 151, 255])
def test_statustext_chunks_round_trip_through_the_text_assembler(n: int) -> None:
    text = "".join("abcdefghijklmnopqrstuvwxyz0123456789 -:,."[i % 41] for i in range(n))
    chunks = statustext_chunks(text, 4, 77)
    if n <= 50:
        assert len(chunks) == 1 and chunks[0].id == 0  # fits: an ordinary STATUSTEXT
    else:
        assert len(chunks) == n // 50 + 1  # an exact multiple of 50 ends with an empty chunk
        assert [c.chunk_seq for c in chunks] == list(range(len(chunks)))
        assert all(c.id == 77 for c in chunks)
    parsed = _wire(chunks)
    assert [m.severity for m in parsed] == [4] * len(chunks)
    assembler = TextAssembler()
    out = [assembler.add(m, m.get_srcSystem()) for m in parsed]
    assert out[:-1] == [None] * (len(out) - 1) and out[-1] == text


def test_a_lost_chunk_drops_that_text_and_not_the_next() -> None:
    text = "x" * 60 + "y" * 60
    first, _lost, last = _wire(statustext_chunks(text, 6, 5))
    assembler = TextAssembler()
    assert assembler.add(first, 1) is None
    assert assembler.add(last, 1) is None  # chunk 1 never came: dropped, not garbled
    for m in _wire(statustext_chunks(text, 6, 5)):  # the same text again, complete
        out = assembler.add(m, 1)
    assert out == text
    # The first chunk lost: the rest never make a text.
    head_lost = _wire(statustext_chunks("z" * 130, 6, 6))[1:]
    assert [assembler.add(m, 1) for m in head_lost] == [None, None]
    # The same id from two systems, interleaved, are two texts.
    one, two = (
        _wire(statustext_chunks("1" * 70, 6, 9), 1),
        _wire(statustext_chunks("2" * 70, 6, 9), 2),
    )
    assert assembler.add(one[0], 1) is None and assembler.add(two[0], 2) is None
    assert assembler.add(one[1], 1) == "1" * 70 and assembler.add(two[1], 2) == "2" * 70


def test_a_multibyte_character_across_the_chunk_boundary_survives() -> None:
    """Texts go as ASCII: a character a chunk boundary would cut arrives as '?', the rest whole."""
    text = "a" * 49 + "\u03c3" + "b" * 10  # sigma: 2 bytes in UTF-8, bytes 49 and 50
    assembler = TextAssembler()
    out = [assembler.add(m, 1) for m in _wire(statustext_chunks(text, 6, 3))]
    assert out == [None, "a" * 49 + "?" + "b" * 10]


# -- 10. auv-ground status ------------------------------------------------------------------------
def _fields(stdout: str) -> dict[str, str]:
    out = {}
    for line in stdout.splitlines():
        key, _, value = line.partition("  ")
        out[key.strip()] = value.strip()
    return out


def test_status_once_prints_the_vehicle_and_fails_on_silence(stack: Stack) -> None:
    with Link(stack.address) as link:
        _quiet(link)
        _upload(stack, read_mission(_square_file(stack.tmp)))
        res = _ground(link, "status", "--once", "--connect", stack.address, "--timeout",
                      f"{scale(REPLY_S):g}")  # fmt: skip
        link.pump(scale(0.3))
        assert res.returncode == 0, res.stderr
        f = _fields(res.stdout)
        assert f["mode"] == "MANUAL" and f["armed"] == "disarmed", res.stdout
        nums = re.fullmatch(r"N (\S+) E (\S+) D (\S+) m", f["position"])
        assert nums is not None, f["position"]
        # The controller streams the same messages to both stations: the position shown is
        # the one this station got with the time shown (0.1 s and 0.1 m resolution).
        shown_t = float(f["time"].removesuffix(" s"))
        same = [m for m in link.since(0, "LOCAL_POSITION_NED")
                if abs(m.time_boot_ms / 1000.0 - shown_t) <= 0.051]  # fmt: skip
        assert same, f["time"]
        shown = [float(v) for v in nums.groups()]
        assert min(math.dist(shown, (m.x, m.y, m.z)) for m in same) < 0.2, (shown, f["time"])
        assert f["mission"] == "item 0/4 not started", res.stdout
        assert {"time", "speed", "global", "heading"} <= f.keys()
    silent = f"127.0.0.1:{free_udp_port()}"  # nothing listens there
    t0 = time.monotonic()
    res = _ground(None, "status", "--once", "--connect", silent, "--timeout", "1")
    assert res.returncode == 1 and res.stdout == ""
    assert f"no HEARTBEAT from {silent} within 1 s" in res.stderr
    assert time.monotonic() - t0 < scale(15.0)  # the 1 s timeout plus the interpreter's start


def test_the_session_hello_is_a_ground_station_heartbeat() -> None:
    vehicle = Endpoint.listen(("127.0.0.1", 0), sysid=1, compid=1)
    try:
        with Session(f"127.0.0.1:{vehicle.local_address[1]}") as session:
            session.poll(0.05)
            deadline = time.monotonic() + scale(REPLY_S)
            beats: list[Any] = []
            while not beats and time.monotonic() < deadline:
                beats = [m for m, _ in vehicle.poll(0.1) if m.get_type() == "HEARTBEAT"]
    finally:
        vehicle.close()
    assert beats and beats[0].type == mavlink.MAV_TYPE_GCS
    assert (beats[0].get_srcSystem(), beats[0].get_srcComponent()) == (255, 190)
    assert beats[0].autopilot == mavlink.MAV_AUTOPILOT_INVALID


def test_no_mission_is_reported_as_the_spec_says(stack: Stack) -> None:
    """MISSION_CURRENT.total is UINT16_MAX with no mission (0 would mean "not supported")."""
    _clear(stack)
    with Link(stack.address) as link:
        mark = link.mark()
        assert link.command(512, 42) == ACCEPTED
        cur = link.wait(_is("MISSION_CURRENT"), REPLY_S, "MISSION_CURRENT", since=mark)
        assert (cur.total, cur.mission_state) == (65535, 1)  # MISSION_STATE_NO_MISSION


def test_a_command_with_nan_parameters_is_refused_not_fatal(stack: Stack) -> None:
    with Link(stack.address) as link:
        for command in (300, 176, 224, 512, 400):
            assert link.command(command, math.nan, math.nan) == 2  # DENIED
        assert link.command(512, 0) == ACCEPTED  # and the controller is still there


def test_ping_answers_for_a_live_process_and_fails_on_silence(stack: Stack) -> None:
    with Link(stack.address) as link:
        alive = _ground(link, "ping", "--connect", stack.address)
        assert alive.returncode == 0 and "alive (MAV_TYPE 12" in alive.stdout, alive.stderr
    silent = f"127.0.0.1:{free_udp_port()}"
    res = auv_ground("ping", "--connect", silent, "--timeout", "1")
    assert res.returncode == 1 and f"no HEARTBEAT from {silent}" in res.stderr
