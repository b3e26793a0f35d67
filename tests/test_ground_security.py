"""The ground port under a stranger on the same host (issue 14, findings 3 and 9): routing by
target_system / target_component, MAVLink 2 signing of writes, and per-peer rate limits.

Everything goes over real UDP sockets to a real ``auv-controller``. "Ignored" is shown without
waiting a fixed time: after the stranger's messages, the same socket sends a request that is
answered; datagrams from one socket to another on the loopback are handled in order, so once
that answer is in, every earlier message has been handled.
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import (
    HOST,
    Controller,
    Processes,
    RecordingSession,
    as_sent,
    auv_ground,
    run_program,
    scale,
)
from pymavlink.dialects.v20 import common as mavlink

from auv_core.link import param_client
from auv_core.link.access import RateLimit, addressed_to, is_write
from auv_core.link.commands import command_long
from auv_core.link.endpoint import Endpoint, parse_address
from auv_core.link.mission_client import MissionTransferError, download, upload
from auv_core.link.signing import Auth, LinkSigning, SigningKey, frame_signature, now_ticks
from auv_core.mission.files import read_mission
from ground_tools.session import GROUND_COMPID, GROUND_SYSID

ROOT = Path(__file__).resolve().parents[1]
SQUARE = ROOT / "missions" / "square_local.toml"
ARM, SET_MODE, INTERVAL, REQUEST_MESSAGE = 400, 176, 511, 512
HEARTBEAT_ID = 0
PARAM = "GDN_UMAX"


# -- helpers ----------------------------------------------------------------------------------
def _endpoint(
    address: str, sysid: int = GROUND_SYSID, signing: LinkSigning | None = None
) -> Endpoint:
    """A ground endpoint that has said hello (a GCS HEARTBEAT), so telemetry comes to it."""
    ep = Endpoint.connect(parse_address(address), sysid=sysid, compid=GROUND_COMPID,
                          signing=signing)  # fmt: skip
    ep.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    return ep


def _collect(
    ep: Endpoint, until: Callable[[Any], bool], what: str, timeout: float = 20.0
) -> list[Any]:
    """Every message ``ep`` receives up to and including the first for which ``until`` holds."""
    got: list[Any] = []
    deadline = time.monotonic() + scale(timeout)
    while time.monotonic() < deadline:
        for msg, _ in ep.poll(0.05):
            got.append(msg)
            if until(msg):
                return got
    raise AssertionError(f"no {what} within {scale(timeout):g} s")


def _acks(ep: Endpoint, command: int, n: int = 1) -> list[int]:
    """The results of the next ``n`` COMMAND_ACKs for ``command``."""
    results: list[int] = []

    def done(msg: Any) -> bool:
        if msg.get_type() == "COMMAND_ACK" and msg.command == command:
            results.append(int(msg.result))
        return len(results) >= n

    _collect(ep, done, f"{n} COMMAND_ACK for {command}")
    return results


def _barrier(ep: Endpoint) -> list[Any]:
    """Send a request that is answered and return what came before its answer (module doc).
    It is resent each second: a datagram that met a full receive buffer is lost."""
    got: list[Any] = []
    deadline = time.monotonic() + scale(20.0)
    sent = -math.inf
    while time.monotonic() < deadline:
        if time.monotonic() - sent >= 1.0:
            ep.send(command_long(REQUEST_MESSAGE, HEARTBEAT_ID))
            sent = time.monotonic()
        for msg, _ in ep.poll(0.05):
            got.append(msg)
            if msg.get_type() == "COMMAND_ACK" and msg.command == REQUEST_MESSAGE:
                return got
    raise AssertionError(f"no answer to the barrier within {scale(20.0):g} s")


def _heartbeat(address: str) -> Any:
    with RecordingSession(address) as s:
        s.latest.pop("HEARTBEAT", None)
        s.wait_for({"HEARTBEAT"}, scale(20.0))
        return s.latest["HEARTBEAT"]


def _armed(address: str) -> bool:
    return bool(_heartbeat(address).base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def _key_file(path: Path, secret: bytes) -> Path:
    path.write_bytes(secret)
    path.chmod(0o600)
    return path


# -- finding 3: target_system / target_component ---------------------------------------------
def test_writes_addressed_to_another_system_are_ignored(
    processes: Processes, tmp_path: Path
) -> None:
    """From another port, sysid 66, target_system 99 (or our system but component 99): ARM,
    DISARM, a mode, a mission upload, CLEAR_ALL and PARAM_SET change nothing and get no answer;
    the operator's broadcast-addressed writes still work."""
    store, gains = tmp_path / "store.waypoints", tmp_path / "saved_gains.toml"
    ctl = processes.controller("--mission-store", str(store), "--save-gains", str(gains))
    operator = _endpoint(ctl.address)
    stranger = _endpoint(ctl.address, sysid=66)
    try:
        items = read_mission(SQUARE)
        upload(operator, items, timeout_s=scale(30.0))
        mission = download(operator, timeout_s=scale(30.0))
        assert len(mission) == len(items)
        stored = store.read_bytes()
        before = param_client.get(operator, PARAM, scale(10.0))
        for target in ((99, 0), (99, 1), (1, 99)):
            stranger.send_many([
                command_long(ARM, 1.0, target=target),
                command_long(SET_MODE, 1.0, 1.0, target=target),
                mavlink.MAVLink_mission_clear_all_message(*target, 0),
                mavlink.MAVLink_mission_count_message(*target, 1, 0),
                mavlink.MAVLink_param_set_message(*target, PARAM.encode(), before / 2.0,
                                                  mavlink.MAV_PARAM_TYPE_REAL32),
            ])  # fmt: skip
            answered = [m.get_type() for m in _barrier(stranger)]
            assert "MISSION_ACK" not in answered and "MISSION_REQUEST_INT" not in answered
            assert [m for m in answered if m == "COMMAND_ACK"] == ["COMMAND_ACK"]  # the barrier
        assert not _armed(ctl.address)
        assert int(_heartbeat(ctl.address).custom_mode) == 1 << 16  # still manual (PX4's 1)
        assert repr(download(operator, timeout_s=scale(30.0))) == repr(mission)  # NaN: repr
        assert store.read_bytes() == stored
        assert param_client.get(operator, PARAM, scale(10.0)) == before
        assert not gains.exists()
        # The operator arms (broadcast ids); the stranger's DISARM for system 99 changes nothing.
        operator.send(command_long(ARM, 1.0, target=(1, 1)))
        assert _acks(operator, ARM) == [mavlink.MAV_RESULT_ACCEPTED]
        stranger.send(command_long(ARM, 0.0, target=(99, 1)))
        _barrier(stranger)
        assert _armed(ctl.address)
    finally:
        operator.close()
        stranger.close()
    ctl.stop()
    assert "addressed to another system or component" in ctl.text()


def test_routing_rule_and_what_writes() -> None:
    """The spec's rule: our ids or 0 for each; a message without targets is a broadcast."""

    def parsed(msg: Any) -> Any:
        (out,) = mavlink.MAVLink(None).parse_buffer(msg.pack(mavlink.MAVLink(None, 255, 190)))
        return out

    assert addressed_to(parsed(command_long(ARM, 1.0, target=(0, 0))), 1, 1)
    assert addressed_to(parsed(command_long(ARM, 1.0, target=(1, 0))), 1, 1)
    assert addressed_to(parsed(command_long(ARM, 1.0, target=(1, 1))), 1, 1)
    assert not addressed_to(parsed(command_long(ARM, 1.0, target=(99, 1))), 1, 1)
    assert not addressed_to(parsed(command_long(ARM, 1.0, target=(1, 99))), 1, 1)
    assert addressed_to(parsed(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)), 1, 1)
    assert is_write(parsed(command_long(ARM, 1.0)))
    assert not is_write(parsed(command_long(REQUEST_MESSAGE, 0.0)))
    assert is_write(parsed(mavlink.MAVLink_mission_clear_all_message(1, 1, 0)))
    assert not is_write(parsed(mavlink.MAVLink_mission_request_list_message(1, 1, 0)))
    assert is_write(parsed(mavlink.MAVLink_param_set_message(1, 1, b"X", 1.0, 9)))
    assert not is_write(parsed(mavlink.MAVLink_param_request_list_message(1, 1)))


# -- deliverable 2: MAVLink 2 signing ---------------------------------------------------------
@pytest.fixture(scope="module")
def signed(
    module_processes: Processes, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Controller, SigningKey]:
    """A controller that signs its ground link, with a mission to arm for, and its key."""
    tmp = tmp_path_factory.mktemp("signed")
    secret = os.urandom(32)
    key = _key_file(tmp / "ground.key", secret)
    args = ("--mission-store", "none", "--scenario", "2", "--signing-key", str(key))
    ctl = module_processes.controller(*args, log=tmp / "signed.log")
    return ctl, SigningKey(secret)


def test_a_signed_station_is_obeyed_and_an_unsigned_one_only_reads(
    signed: tuple[Controller, SigningKey],
) -> None:
    ctl, key = signed
    station = _endpoint(ctl.address, signing=LinkSigning(key))
    stranger = _endpoint(ctl.address)
    try:
        # Reads stay open: heartbeats, streams, the mission and the parameters.
        got = _collect(stranger, lambda m: m.get_type() == "HEARTBEAT", "HEARTBEAT")
        assert got[-1].get_signed() is False  # our parser has no key: it does not check
        assert len(param_client.fetch_all(stranger, scale(20.0))) > 10
        assert download(stranger, timeout_s=scale(30.0)) == []
        value = param_client.get(stranger, PARAM, scale(10.0))
        # Unsigned writes: refused, answered, and nothing changes.
        stranger.send(command_long(ARM, 1.0))
        assert _acks(stranger, ARM) == [mavlink.MAV_RESULT_DENIED]
        with pytest.raises(MissionTransferError, match="DENIED"):
            upload(stranger, read_mission(SQUARE), timeout_s=scale(30.0))
        with pytest.raises(param_client.ParamTransferError, match="refused"):
            param_client.set(stranger, PARAM, value / 2.0, scale(10.0))
        assert not _armed(ctl.address)
        # The signed station: obeyed, and its writes change the vehicle.
        upload(station, read_mission(SQUARE), timeout_s=scale(30.0))
        assert len(download(stranger, timeout_s=scale(30.0))) == len(read_mission(SQUARE))
        half = param_client.set(station, PARAM, value / 2.0, scale(10.0))
        assert half == pytest.approx(value / 2.0)
        station.send(command_long(ARM, 1.0))
        assert _acks(station, ARM) == [mavlink.MAV_RESULT_ACCEPTED]
        assert _armed(ctl.address)
        station.send(command_long(ARM, 0.0))
        assert _acks(station, ARM) == [mavlink.MAV_RESULT_ACCEPTED]
        param_client.set(station, PARAM, value, scale(10.0))
    finally:
        station.close()
        stranger.close()


def test_wrong_key_replay_mavlink1_and_a_forged_future_stamp_are_refused_without_lockout(
    signed: tuple[Controller, SigningKey],
) -> None:
    ctl, key = signed
    station = _endpoint(ctl.address, signing=LinkSigning(key))
    forger = _endpoint(ctl.address, signing=LinkSigning(SigningKey(os.urandom(32))))
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.bind((HOST, 0))
    raw.setblocking(False)
    try:
        forger.send(command_long(ARM, 1.0))
        assert _acks(forger, ARM) == [mavlink.MAV_RESULT_DENIED]  # wrongly signed
        # A genuine signed frame, captured and replayed from the same and from another port.
        frame = station.pack(command_long(INTERVAL, 32, 100_000))
        station.sock.send(frame)
        assert _acks(station, INTERVAL) == [mavlink.MAV_RESULT_ACCEPTED]
        # Replays are dropped unanswered (a late copy on a lossy link is no error either).
        station.sock.send(frame)
        raw.sendto(frame, parse_address(ctl.address))
        raw_ep = Endpoint(GROUND_SYSID, GROUND_COMPID, raw, target=parse_address(ctl.address))
        for ep in (station, raw_ep):
            assert not [m for m in _barrier(ep) if m.get_type() == "COMMAND_ACK"
                        and m.command == INTERVAL]  # fmt: skip
        # MAVLink 1 cannot be signed: its writes are refused.
        v1_packer = mavlink.MAVLink(None, GROUND_SYSID, GROUND_COMPID)
        v1 = command_long(INTERVAL, 32, 100_000).pack(v1_packer, force_mavlink1=True)
        station.sock.send(v1)
        assert _acks(station, INTERVAL) == [mavlink.MAV_RESULT_DENIED]
        # A forged frame with the station's own ids and link id, stamped a day ahead: refused,
        # and the station's next genuine frame (stamped now) is still taken.
        forged = _forged(command_long(INTERVAL, 32, 100_000), now_ticks() + 86_400 * 100_000)
        station.sock.send(forged)
        assert _acks(station, INTERVAL) == [mavlink.MAV_RESULT_DENIED]
        station.send(command_long(INTERVAL, 32, 0))
        assert _acks(station, INTERVAL) == [mavlink.MAV_RESULT_ACCEPTED]
    finally:
        station.close()
        forger.close()
        raw.close()


def _forged(msg: Any, stamp: int) -> bytes:
    """``msg`` from the ground station's ids, signed with a key that is not the vehicle's."""
    mav = mavlink.MAVLink(None, GROUND_SYSID, GROUND_COMPID)
    mav.signing.secret_key, mav.signing.sign_outgoing = os.urandom(32), True
    mav.signing.link_id, mav.signing.timestamp = 0, stamp
    return bytes(msg.pack(mav))


def test_pymavlinks_own_check_would_let_a_forged_future_stamp_lock_the_station_out() -> None:
    """Why the check is ours (auv_core/link/signing.py): pymavlink records the stamp of a
    forged frame before it compares the signature, so the genuine frames after it are "old"."""
    secret = os.urandom(32)
    station = mavlink.MAVLink(None, GROUND_SYSID, GROUND_COMPID)
    station.signing.secret_key, station.signing.sign_outgoing = secret, True
    station.signing.timestamp = now_ticks()
    forged = _forged(command_long(ARM, 1.0), now_ticks() + 86_400 * 100_000)
    genuine = bytes(command_long(ARM, 1.0).pack(station))

    theirs = mavlink.MAVLink(None)
    theirs.signing.secret_key = secret
    theirs.robust_parsing = True
    assert [m.get_type() for m in theirs.parse_buffer(forged) or []] == ["BAD_DATA"]
    assert [m.get_type() for m in theirs.parse_buffer(genuine) or []] == ["BAD_DATA"]  # locked out

    ours = LinkSigning(SigningKey(secret))
    assert ours.check(forged, (GROUND_SYSID, GROUND_COMPID)) is Auth.BAD_SIGNATURE
    assert ours.check(genuine, (GROUND_SYSID, GROUND_COMPID)) is Auth.SIGNED
    assert ours.check(genuine, (GROUND_SYSID, GROUND_COMPID)) is Auth.REPLAYED
    assert frame_signature(secret, genuine) == genuine[-6:]


@pytest.mark.parametrize(
    ("content", "mode", "says"),
    [
        (b"x" * 31, 0o600, "31 bytes, a key is exactly 32"),
        (b"x" * 64, 0o600, "64 bytes"),
        (b"x" * 32, 0o644, "chmod 600"),
        (None, 0o600, "No such file"),
    ],
)  # fmt: skip
def test_a_bad_key_file_is_a_clear_error(tmp_path: Path, content: bytes | None, mode: int,
                                         says: str) -> None:  # fmt: skip
    path = tmp_path / "key"
    if content is not None:
        path.write_bytes(content)
        path.chmod(mode)
    for program in ("auv-controller", "auv-ground"):
        if program == "auv-controller":
            args: tuple[str, ...] = ("--signing-key", str(path), "--ground", f"{HOST}:0")
        else:
            args = ("arm", "--signing-key", str(path))
        done = run_program(program, *args, timeout=60.0)
        assert done.returncode == 2, done.stderr
        assert says in done.stderr and str(path) in done.stderr
        if content is not None:
            assert content.decode() not in done.stderr


def test_auv_ground_signs_with_its_key(
    signed: tuple[Controller, SigningKey], tmp_path: Path
) -> None:
    ctl, key = signed
    path = _key_file(tmp_path / "station.key", key.secret)
    denied = auv_ground("mode", "hold", "--connect", ctl.address)
    assert denied.returncode == 1 and "DENIED" in denied.stdout
    assert "refused: unsigned" in denied.stdout  # the vehicle says why
    done = auv_ground("mode", "manual", "--connect", ctl.address, "--signing-key", str(path))
    assert done.returncode == 0 and "ACCEPTED" in done.stdout, done.stdout + done.stderr


# -- finding 9: what one sender can make the vehicle send -------------------------------------
FLOOD = 2000


def test_a_flood_of_refused_commands_does_not_flood_the_watchers(processes: Processes) -> None:
    """Each refused command makes a STATUSTEXT; a watcher gets a rate-limited few of them."""
    ctl = processes.controller("--mission-store", "none")
    watcher = RecordingSession(ctl.address)
    flooder = _endpoint(ctl.address, sysid=66)
    try:
        watcher.wait_for({"HEARTBEAT"}, scale(20.0))
        start = time.monotonic()
        nan_arm = command_long(ARM, float("nan"))
        for k in range(FLOOD):
            flooder.send(nan_arm)
            if k % 50 == 0:
                flooder.poll(0.0)
                watcher.poll(0.0)
        assert len(_acks(flooder, ARM, 1)) == 1
        _barrier(flooder)
        watcher.poll(0.1)
        elapsed = time.monotonic() - start
        texts = watcher.texts  # whole texts, their chunks joined
        # The bound grows with however long the flood took: a count, not a timing assertion.
        allowed = 10 + 2.0 * elapsed + 2
        assert len(texts) <= allowed, f"{len(texts)} texts in {elapsed:.1f} s: {texts[:3]}"
        print(
            f"{FLOOD} refused commands in {elapsed:.2f} s: the watcher got {len(texts)} STATUSTEXT"
        )
    finally:
        watcher.close()
        flooder.close()
    ctl.stop()
    assert "reports not sent (rate limit)" in ctl.text()


def test_a_stranger_restarting_uploads_at_100_hz_cannot_stop_the_operators(
    processes: Processes, tmp_path: Path
) -> None:
    ctl = processes.controller("--mission-store", "none")
    plan = ROOT / "missions" / "scenario2.toml"
    stranger = _endpoint(ctl.address, sysid=66)
    sent = [0]
    last = [0.0]

    def flood() -> None:
        now = time.monotonic()
        if now - last[0] >= 0.01:
            stranger.send(mavlink.MAVLink_mission_count_message(0, 0, 3, 0))
            last[0], sent[0] = now, sent[0] + 1
        stranger.poll(0.002)

    try:
        start = time.monotonic()
        done = auv_ground("mission", "upload", str(plan), "--connect", ctl.address,
                          timeout=120.0, while_running=flood)  # fmt: skip
        elapsed = time.monotonic() - start
        assert done.returncode == 0, done.stderr
        assert "uploaded 102 items" in done.stdout
        ep = _endpoint(ctl.address)
        try:
            assert repr(download(ep, timeout_s=scale(30.0))) == repr(as_sent(read_mission(plan)))
        finally:
            ep.close()
        print(f"102-item upload against {sent[0]} MISSION_COUNT from a stranger: {elapsed:.1f} s")
    finally:
        stranger.close()


def test_rate_limit_is_a_token_bucket_per_key() -> None:
    limit = RateLimit[str](per_s=2.0, burst=3.0)
    assert [limit.allow("a", 0.0) for _ in range(4)] == [True, True, True, False]
    assert limit.allow("b", 0.0)  # another key has its own bucket
    assert not limit.allow("a", 0.2) and limit.allow("a", 0.6)
    assert limit.take_refused("a") == 2 and limit.take_refused("a") == 0
    assert limit.total_refused == 2


# Last: it stops the module's signed controller to read its counts.
def test_the_refusals_are_counted_and_the_key_never_logged(
    signed: tuple[Controller, SigningKey],
) -> None:
    ctl, key = signed
    stranger = _endpoint(ctl.address)
    try:
        stranger.send(command_long(ARM, 1.0))
        assert _acks(stranger, ARM) == [mavlink.MAV_RESULT_DENIED]
    finally:
        stranger.close()
    ctl.stop()
    log = ctl.text()
    assert "ground link on" in log and "(signed: writes need the key)" in log
    counts = log.rsplit("ground link refused or ignored: ", 1)[1].splitlines()[0]
    kinds = ("unsigned writes", "wrongly signed writes", "replayed writes", "MAVLink 1 writes")
    for why in kinds:
        assert why in counts, counts
    assert key.secret.hex() not in log and repr(key) == "SigningKey(<secret>)"
