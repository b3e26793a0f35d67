"""Third-party interop: MAVProxy uploads a mission to a running auv-controller, auv-ground reads it.

The plan is tests/data/mavproxy_global_relative_alt.waypoints, a QGC WPL 110 file as Mission
Planner or MAVProxy's own ``wp save`` write it: four NAV_WAYPOINTs near 43.25 N 5.30 E, z -3 to
-10 m (depth), and a DO_CHANGE_SPEED of 1 m/s, every row in frame 3 (MAV_FRAME_GLOBAL_RELATIVE_ALT).

What MAVProxy 1.8.74 does with it (MAVProxy/modules/lib/mission_item_protocol.py and
pymavlink/mavwp.py), checked on the wire through a relay below:

* ``wp load`` reads the rows into MISSION_ITEM objects (x, y in degrees, Python floats), sends
  MISSION_COUNT at once and answers every MISSION_REQUEST_INT with a MISSION_ITEM_INT (setting
  ``wp_use_mission_int``, on by default); it never sends the deprecated float MISSION_ITEM.
* The frame goes out as written: 3 stays 3, it is not turned into 6
  (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT). MAVLink has superseded 5 and 6 by 0 and 3 since 2024-03
  ("synonymous replacement", common.xml), so 3 in a MISSION_ITEM_INT means degE7 like 6.
* x, y = ``int(degrees * 1e7)`` for a command with a location (NAV_WAYPOINT): truncated toward
  zero, not rounded. 43.2545678 * 1e7 is 432545677.99999994 in binary floating point, so
  432545677 goes on the wire, 1e-7 degree (1.1 cm) south of the file. A command without one
  (DO_CHANGE_SPEED) sends ``int(x)``, ``int(y)`` unscaled: 0 here.
* params and z travel as float32 (exact for these values).
* seq 0 is not special on upload: it goes out as written, ``current`` 1 included. (mavwp only
  turns a Mission Planner home row with command 0 at seq 0 into NAV_WAYPOINT when loading.)

So the download returns the file unchanged except for that truncation. The controller serves
frames 1, 5 and 6 (auv_core.mission.items.SUPPORTED_FRAMES); while 3 is not among them it refuses
item 0 with MAV_MISSION_UNSUPPORTED_FRAME and the frame-3 case is an expected failure, checked to
fail for exactly that reason. The frame-6 copy of the same plan runs the whole path today.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import sys
import threading
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import pytest
from conftest import Proc, Processes, auv_ground, scale, wait_for_text
from pymavlink.dialects.v20 import common as mavlink

from auv_core.link.codec import decode_mission_item
from auv_core.mission.items import SUPPORTED_FRAMES, MissionItem
from auv_core.mission.wpl_file import read_wpl

pytest.importorskip("MAVProxy", reason="MAVProxy is not installed (pip install -e '.[test]')")

BIN = Path(sys.executable).parent
MAVPROXY = BIN / "mavproxy.py"
PLAN = Path(__file__).parent / "data" / "mavproxy_global_relative_alt.waypoints"
NAV_WAYPOINT, DO_CHANGE_SPEED = 16, 178
HAS_LOCATION = {NAV_WAYPOINT}  # MAV_CMD has_location, which decides MAVProxy's 1e7 scaling
GLOBAL_RELATIVE_ALT, GLOBAL_RELATIVE_ALT_INT = 3, 6
ACCEPTED = "mission of 5 items accepted"


class Relay:
    """UDP between MAVProxy and the controller, passed on unchanged; keeps what MAVProxy sent."""

    def __init__(self, controller_port: int) -> None:
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.back.connect(("127.0.0.1", controller_port))
        self.port = int(self.front.getsockname()[1])
        self.sent: list[Any] = []  # parsed messages from MAVProxy, in order
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Relay:
        self._thread.start()
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._stop.set()
        self._thread.join(timeout=scale(10.0))
        self.front.close()
        self.back.close()

    def _run(self) -> None:
        peer: tuple[str, int] | None = None
        while not self._stop.is_set():
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:  # e.g. ICMP port unreachable before the controller listens
                    continue
                if sock is self.front:
                    peer = addr
                    self._record(data)
                    with contextlib.suppress(OSError):
                        self.back.send(data)
                elif peer is not None:
                    with contextlib.suppress(OSError):
                        self.front.sendto(data, peer)

    def _record(self, data: bytes) -> None:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except mavlink.MAVError:  # an ardupilotmega-only message: not ours to read
            return
        self.sent.extend(m for m in msgs if m.get_type() != "BAD_DATA")

    def of_type(self, *kinds: str) -> list[Any]:
        return [m for m in list(self.sent) if m.get_type() in kinds]


def _file_rows(path: Path) -> list[list[str]]:
    lines = path.read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    return [line.split("\t") for line in lines[1:] if line.strip()]


def _f32(v: float) -> float:
    return float(np.float32(v))


def _as_mavproxy_sends(row: list[str]) -> MissionItem:
    """The MISSION_ITEM_INT MAVProxy 1.8.74 sends for one file row (module docstring)."""
    seq, cur, frame, cmd = (int(v) for v in row[:4])
    p1, p2, p3, p4, x, y, z = (float(v) for v in row[4:11])
    scale = 1e7 if cmd in HAS_LOCATION else 1.0  # whatever the frame, even LOCAL_NED
    return MissionItem(seq, frame, cmd, cur, int(row[11]), _f32(p1), _f32(p2), _f32(p3),
                       _f32(p4), int(x * scale), int(y * scale), _f32(z))  # fmt: skip


def _mavproxy(
    processes: Processes, tmp_path: Path, port: int, cmd: str, modules: str = "wp"
) -> Proc:
    """MAVProxy on ``udpout:127.0.0.1:PORT``, non-interactive, running ``cmd`` (commands
    separated by ``;``) with only the ``modules`` it needs, its output in ``mavproxy.log``."""
    # --target-system 1: --cmd runs before MAVProxy has heard a HEARTBEAT, and its
    # waypoint store is per target system; with the default 0 the plan lands in system
    # 0's store, the controller's heartbeat then switches the target to 1 and MAVProxy
    # answers MISSION_REQUEST_INT 0 with "Request for bad waypoint 0 (max 0)".
    # --default-modules: only what the test uses (the default set also loads adsb,
    # which needs Pillow, and modules that fetch parameters, fence and rally points).
    # HOME: MAVProxy creates ~/.mavproxy and runs ~/.mavinit.scr if there is one.
    # In a session of its own, stopped with whatever it starts: nothing outlives the test.
    return processes.start([sys.executable, str(MAVPROXY), f"--master=udpout:127.0.0.1:{port}",
                            "--non-interactive", f"--default-modules={modules}",
                            "--target-system=1", "--target-component=1",
                            f"--state-basedir={tmp_path / 'mavproxy'}", f"--cmd={cmd}"],
                           log="mavproxy.log", new_session=True, cwd=tmp_path,
                           env={**os.environ, "HOME": str(tmp_path),
                                "PYTHONUNBUFFERED": "1"})  # fmt: skip


@pytest.mark.skipif(not MAVPROXY.exists(), reason=f"no {MAVPROXY.name} next to {sys.executable}")
@pytest.mark.parametrize("frame", [GLOBAL_RELATIVE_ALT, GLOBAL_RELATIVE_ALT_INT])
def test_mavproxy_upload_comes_back_from_auv_ground_download(
    processes: Processes, tmp_path: Path, frame: int
) -> None:
    plan = tmp_path / "plan.waypoints"
    rows = _file_rows(PLAN)
    for row in rows:
        row[2] = str(frame)
    plan.write_text("QGC WPL 110\n" + "".join("\t".join(r) + "\n" for r in rows))
    sent_expected = [_as_mavproxy_sends(r) for r in rows]

    controller = processes.controller("--mission-store", "none")
    ctl_log = controller.log
    with Relay(controller.ground_port) as relay:
        mavproxy = _mavproxy(processes, tmp_path, relay.port, f"wp load {plan}")
        mp_log = mavproxy.log
        outcome = wait_for_text(ctl_log, ACCEPTED, "upload refused", "upload timed out",
                                timeout=60.0, what="upload from MAVProxy")  # fmt: skip
        mavproxy.wait_log("Got MISSION_ACK", timeout=30.0)  # MAVProxy's view of the upload
        mavproxy.stop(5.0)

    # What MAVProxy put on the wire: one MISSION_COUNT, then MISSION_ITEM_INT only.
    counts = relay.of_type("MISSION_COUNT")
    assert [(m.count, m.mission_type, m.target_system) for m in counts] == [(5, 0, 1)]
    assert relay.of_type("MISSION_ITEM") == []
    by_seq: dict[int, MissionItem] = {}
    for m in relay.of_type("MISSION_ITEM_INT"):
        item = decode_mission_item(m)
        assert by_seq.setdefault(item.seq, item) == item  # a re-request is answered alike
    wire = list(by_seq.values())
    assert wire, mp_log.read_text()
    assert wire == sent_expected[: len(wire)]  # frame as in the file, x/y truncated

    if frame not in SUPPORTED_FRAMES:
        # The controller refuses the very first item for its frame, and says so.
        code = mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        assert outcome == "upload refused", ctl_log.read_text()
        assert f"upload refused: item 0 (MAV_MISSION_RESULT {code})" in ctl_log.read_text()
        assert "Got MISSION_ACK: TYPE_MISSION: UNSUPPORTED_FRAME" in mp_log.read_text()
        assert [w.frame for w in wire] == [frame]
        pytest.xfail(
            f"MAVProxy sends frame {frame} (MAV_FRAME_GLOBAL_RELATIVE_ALT) unconverted in "
            "MISSION_ITEM_INT; the controller refuses it (MAV_MISSION_UNSUPPORTED_FRAME) "
            "until auv_core/mission/items.py SUPPORTED_FRAMES includes it"
        )
    assert outcome == ACCEPTED, ctl_log.read_text()
    assert "Got MISSION_ACK: TYPE_MISSION: ACCEPTED" in mp_log.read_text()
    assert wire == sent_expected

    back = tmp_path / "back.waypoints"
    down = auv_ground("mission", "download", "--connect", controller.address, "-o", str(back))
    assert down.returncode == 0, down.stderr
    got = read_wpl(back)
    assert got == sent_expected
    # Item by item against the file itself: frame, command, params, z exact, lat/lon to 1e-7.
    for item, row in zip(got, rows, strict=True):
        assert (item.frame, item.command, item.current, item.autocontinue) == (
            frame, int(row[3]), int(row[1]), int(row[11]))  # fmt: skip
        params = [item.param1, item.param2, item.param3, item.param4, item.z]
        assert params == [float(v) for v in (*row[4:8], row[10])]
        if item.command == NAV_WAYPOINT:
            assert abs(item.x * 1e-7 - float(row[8])) < 1.01e-7
            assert abs(item.y * 1e-7 - float(row[9])) < 1.01e-7
    # auv-ground's own upload rounds (wpl.read_wpl); only row 3 tells the two apart:
    # 43.2545678 -> 432545677 from MAVProxy, 432545678 rounded.
    rounded = read_wpl(plan)
    assert [a.seq for a, b in zip(got, rounded, strict=True) if a != b] == [3]
    assert (got[3].x, rounded[3].x, got[3].y) == (432545677, 432545678, rounded[3].y)
    assert got[1].command == DO_CHANGE_SPEED and got[1].param2 == 1.0


#: HEARTBEAT custom_mode of hold, in PX4's layout (main mode bits 16-23, sub mode bits 24-31):
#: AUTO (4) . LOITER (3). MAVProxy shows it as a number, "Mode(50593792)": for an autopilot
#: that is not PX4 it names modes from ArduPilot's table of the vehicle type (ArduSub's for a
#: submarine), which has no such number.
AUTO_LOITER = (4 << 16) | (3 << 24)


@pytest.mark.skipif(not MAVPROXY.exists(), reason=f"no {MAVPROXY.name} next to {sys.executable}")
def test_mavproxy_sets_hold_with_its_long_command(processes: Processes, tmp_path: Path) -> None:
    """MAVProxy's own ``long DO_SET_MODE 1 4 3`` (custom mode enabled, PX4's AUTO.LOITER, as
    MAVSDK sends for hold) is accepted and MAVProxy announces the new mode from the HEARTBEAT.

    MAVProxy's ``mode NAME`` cannot reach these modes: with autopilot GENERIC it offers
    ArduSub's names and numbers (STABILIZE 0 ... MANUAL 19, no HOLD), and sends the number as
    DO_SET_MODE param2 alone, which the vehicle reads as a PX4 main mode (the README's
    "Ground stations" says which commands to use instead)."""
    controller = processes.controller("--mission-store", "none")
    mavproxy = _mavproxy(processes, tmp_path, controller.ground_port, "long DO_SET_MODE 1 4 3",
                         modules="cmdlong")  # fmt: skip
    ack = mavproxy.wait_log("Got COMMAND_ACK: DO_SET_MODE: ", timeout=60.0)
    text = mavproxy.text()
    assert "Got COMMAND_ACK: DO_SET_MODE: ACCEPTED" in text, (ack, text, controller.text())
    mavproxy.wait_log(f"Mode Mode({AUTO_LOITER})", timeout=60.0)
