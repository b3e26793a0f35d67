"""The mission protocol on a lossy ground link (issue 14, finding 5), through tests/lossy_proxy.py
between ``auv-ground`` and a real ``auv-controller``.

Scenario 2's 102-item mission (missions/scenario2.toml, what ``auv-ground mission upload``
sends for the demo) goes through 20% loss each way; it must complete within the client's
overall deadline, or fail with a clear error and leave the vehicle's mission as it was, never a
half mission. Downloads to check go straight to the controller, not through the proxy.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import POLL_S, Controller, Processes, as_sent, auv_ground, scale
from lossy_proxy import Impairment, LossyProxy
from pymavlink.dialects.v20 import common as mavlink

from auv_core.link.codec import encode_mission_item
from auv_core.link.endpoint import Endpoint, parse_address
from auv_core.link.mission_client import download, upload
from auv_core.mission.files import read_mission
from ground_tools.session import GROUND_COMPID, GROUND_SYSID

ROOT = Path(__file__).resolve().parents[1]
SCENARIO2 = ROOT / "missions" / "scenario2.toml"
SQUARE = ROOT / "missions" / "square_local.toml"
LOSSY = Impairment(loss=0.2)


def _ep(ctl: Controller) -> Endpoint:
    return Endpoint.connect(parse_address(ctl.address), sysid=GROUND_SYSID, compid=GROUND_COMPID)


def _mission_of(ctl: Controller) -> str:
    """The controller's active mission, downloaded over a clean link (its repr: NaN-safe)."""
    ep = _ep(ctl)
    try:
        return repr(download(ep, timeout_s=scale(30.0)))
    finally:
        ep.close()


def _ground_port(ctl: Controller) -> tuple[str, int]:
    return parse_address(ctl.address)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_scenario2_uploads_whole_through_20_percent_loss_both_ways(
    processes: Processes, seed: int
) -> None:
    ctl = processes.controller("--mission-store", "none")
    items = read_mission(SCENARIO2)
    assert len(items) == 102
    with LossyProxy(_ground_port(ctl), up=LOSSY, down=LOSSY, seed=seed) as proxy:
        start = time.monotonic()
        done = auv_ground("mission", "upload", str(SCENARIO2), "--connect", proxy.address,
                          "--timeout", f"{scale(60.0):g}", timeout=scale(120.0))  # fmt: skip
        elapsed = time.monotonic() - start
        up, down = proxy.up.stats, proxy.down.stats
    lost = f"up {up.dropped}/{up.received} dropped, down {down.dropped}/{down.received}"
    print(f"seed {seed}: 102 items through 20% loss both ways in {elapsed:.1f} s ({lost})")
    assert done.returncode == 0, done.stderr
    assert "uploaded 102 items" in done.stdout
    assert up.dropped > 0 and down.dropped > 0  # the link did lose datagrams
    assert _mission_of(ctl) == repr(as_sent(items))
    assert "mission of 102 items accepted" in ctl.text()


def _controller_flying_the_square(processes: Processes) -> Controller:
    """A controller with the square mission uploaded (cleanly): the one a lossy link must keep."""
    ctl = processes.controller("--mission-store", "none")
    ep = _ep(ctl)
    try:
        upload(ep, read_mission(SQUARE), timeout_s=scale(30.0))
    finally:
        ep.close()
    return ctl


def test_an_upload_cut_off_midway_fails_clearly_and_leaves_the_old_mission(
    processes: Processes,
) -> None:
    ctl = _controller_flying_the_square(processes)
    before = _mission_of(ctl)
    with LossyProxy(_ground_port(ctl), seed=4) as proxy:

        def cut() -> None:  # the link dies once 40 datagrams have gone up
            if proxy.up.stats.delivered >= 40:
                proxy.up.impairment = proxy.down.impairment = Impairment(loss=1.0)
            time.sleep(POLL_S)  # how often it looks again (conftest), not a wait

        done = auv_ground("mission", "upload", str(SCENARIO2), "--connect", proxy.address,
                          "--timeout", "5", timeout=scale(120.0), while_running=cut)  # fmt: skip
    assert done.returncode == 1
    assert "upload incomplete after 5 s" in done.stderr, done.stderr
    assert "of 102 items" in done.stderr and "mission is unchanged" in done.stderr
    assert _mission_of(ctl) == before  # never half a mission


def test_clear_is_resent_until_acknowledged(processes: Processes) -> None:
    """The first CLEAR_ALLs clear the vehicle but their ACKs are lost; the client keeps
    sending, and reports success once an ACK comes through."""
    ctl = _controller_flying_the_square(processes)
    with LossyProxy(_ground_port(ctl), down=Impairment(loss=1.0), seed=5) as proxy:

        def heal() -> None:  # the downlink comes back once the vehicle has cleared
            if "mission cleared" in ctl.text():
                proxy.down.impairment = Impairment()
            time.sleep(POLL_S)  # how often it looks again (conftest), not a wait

        done = auv_ground("mission", "clear", "--connect", proxy.address, timeout=scale(120.0),
                          while_running=heal)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "cleared the mission" in done.stdout
    assert _mission_of(ctl) == "[]"


# -- the vehicle side over real sockets ------------------------------------------------------
def _next(ep: Endpoint, kind: str) -> Any:
    deadline = time.monotonic() + scale(20.0)
    while time.monotonic() < deadline:
        for msg, _ in ep.poll(0.05):
            if msg.get_type() == kind:
                return msg
    raise AssertionError(f"no {kind} within {scale(20.0):g} s")


def test_a_resent_count_keeps_the_partial_upload_and_a_lost_final_ack_is_sent_again(
    processes: Processes,
) -> None:
    ctl = processes.controller("--mission-store", "none")
    items = read_mission(SQUARE)[:3]
    ep = _ep(ctl)
    try:
        count = mavlink.MAVLink_mission_count_message(0, 0, 3, 0)
        ep.send(count)
        assert _next(ep, "MISSION_REQUEST_INT").seq == 0
        ep.send(encode_mission_item(items[0], (0, 0)))
        assert _next(ep, "MISSION_REQUEST_INT").seq == 1
        ep.send(count)  # the same count again (a resend): the upload goes on at item 1
        assert _next(ep, "MISSION_REQUEST_INT").seq == 1
        ep.send(encode_mission_item(items[1], (0, 0)))
        assert _next(ep, "MISSION_REQUEST_INT").seq == 2
        ep.send(encode_mission_item(items[2], (0, 0)))
        assert _next(ep, "MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
        # Its ACK "lost": the ground resends the last item and hears the same ACK again.
        ep.send(encode_mission_item(items[2], (0, 0)))
        assert _next(ep, "MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
    finally:
        ep.close()
    assert _mission_of(ctl) == repr(as_sent(items))
    assert ctl.text().count("mission of 3 items accepted") == 1


def test_a_signed_upload_survives_duplicates_and_reordering(
    processes: Processes, tmp_path: Path
) -> None:
    """With signing on, the link's own duplicates and late copies look like replays: they are
    dropped unanswered, and the upload completes."""
    key = tmp_path / "ground.key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o600)
    ctl = processes.controller("--mission-store", "none", "--signing-key", str(key))
    rough = Impairment(loss=0.1, jitter_s=0.02, duplicate=0.05, reorder=0.1)
    items = read_mission(SCENARIO2)
    with LossyProxy(_ground_port(ctl), up=rough, down=rough, seed=6) as proxy:
        start = time.monotonic()
        done = auv_ground("mission", "upload", str(SCENARIO2), "--connect", proxy.address,
                          "--signing-key", str(key), "--timeout", f"{scale(60.0):g}",
                          timeout=scale(120.0))  # fmt: skip
        elapsed = time.monotonic() - start
        duplicated = proxy.up.stats.duplicated
    print(f"signed, 10% loss, 20 ms jitter, 5% duplicates, reordering: {elapsed:.1f} s")
    assert done.returncode == 0, done.stderr
    assert duplicated > 0
    assert _mission_of(ctl) == repr(as_sent(items))
