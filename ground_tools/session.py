"""A ground station's session with the vehicle: commands, and the vehicle's state as it streams.

Every ground command of ``auv-ground`` opens one (``--connect``: HOST:PORT or a pymavlink UDP
connection string), says hello with a HEARTBEAT so the controller starts streaming to it, and
keeps what arrives: the latest message of each type, and every STATUSTEXT, so that a refusal
can be shown with the vehicle's own reason.
"""

from __future__ import annotations

import time
from typing import Any

from auv_core.link.codec import TextAssembler, heartbeat
from auv_core.link.commands import RESULT_NAMES, command_long
from auv_core.link.endpoint import Endpoint, open_connection
from auv_core.link.signing import LinkSigning
from auv_core.mission.items import DEG_E7
from controller_service.modes import shown_name

GROUND_SYSID, GROUND_COMPID = 255, 190  # a ground control station's ids
MISSION_STATES = {0: "", 1: "no mission", 2: "not started", 3: "active", 4: "paused",
                  5: "complete"}  # fmt: skip
_GCS, _INVALID = 6, 8  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID (not a flight controller)


class LinkError(RuntimeError):
    """The vehicle did not answer; the message says what was waited for."""


class Session:
    """``signing``: sign everything sent (auv_core/link/signing.py), for a controller that
    takes only signed writes."""

    def __init__(self, connect: str, signing: LinkSigning | None = None) -> None:
        self.connect = connect
        self.ep: Endpoint = open_connection(connect, sysid=GROUND_SYSID, compid=GROUND_COMPID,
                                            signing=signing)  # fmt: skip
        self.latest: dict[str, Any] = {}
        self.texts: list[str] = []
        self._hello = 0.0
        self._assembler = TextAssembler()

    def close(self) -> None:
        self.ep.close()

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _say_hello(self) -> None:
        now = time.monotonic()
        if now - self._hello >= 1.0:
            self._hello = now
            hb = heartbeat(armed=False, state=4)
            hb.type, hb.autopilot, hb.base_mode = _GCS, _INVALID, 0
            self.ep.send(hb)

    def poll(self, timeout: float) -> list[Any]:
        """Receive for up to ``timeout`` s; keep and return what came."""
        self._say_hello()
        got = [m for m, _ in self.ep.poll(timeout)]
        for msg in got:
            kind = msg.get_type()
            self.latest[kind] = msg
            if kind == "STATUSTEXT":
                text = self._assembler.add(msg, msg.get_srcSystem())
                if text is not None:
                    self.texts.append(text)
        return got

    def wait_for(self, kinds: set[str], timeout: float) -> None:
        """Until one message of each of ``kinds`` has arrived; LinkError after ``timeout``."""
        deadline = time.monotonic() + timeout
        while not kinds <= self.latest.keys():
            if time.monotonic() > deadline:
                missing = ", ".join(sorted(kinds - self.latest.keys()))
                raise LinkError(f"no {missing} from {self.connect} within {timeout:g} s")
            self.poll(0.1)

    def command(self, command: int, *params: float, timeout: float = 5.0) -> int:
        """COMMAND_LONG until its COMMAND_ACK arrives (resent each second); the MAV_RESULT."""
        deadline = time.monotonic() + timeout
        confirmation, sent = 0, -1.0
        while time.monotonic() < deadline:
            if time.monotonic() - sent >= 1.0:
                msg = command_long(command, *params)
                msg.confirmation = min(confirmation, 255)
                self.ep.send(msg)
                sent, confirmation = time.monotonic(), confirmation + 1
            for msg in self.poll(0.05):
                if msg.get_type() == "COMMAND_ACK" and msg.command == command:
                    return int(msg.result)
        raise LinkError(f"no COMMAND_ACK for command {command} from {self.connect} "
                        f"within {timeout:g} s")  # fmt: skip


def result_name(result: int) -> str:
    return RESULT_NAMES.get(result, str(result))


def status_fields(latest: dict[str, Any]) -> dict[str, str]:
    """What ``auv-ground status`` shows, from the latest message of each type."""
    out: dict[str, str] = {}
    hb = latest.get("HEARTBEAT")
    if hb is not None:
        armed = bool(hb.base_mode & 128)
        out["mode"] = shown_name(int(hb.custom_mode))
        out["armed"] = "armed" if armed else "disarmed"
    pos = latest.get("LOCAL_POSITION_NED")
    if pos is not None:
        out["time"] = f"{pos.time_boot_ms / 1000.0:.1f} s"
        out["position"] = f"N {pos.x:.1f} E {pos.y:.1f} D {pos.z:.1f} m"
        out["speed"] = f"{(pos.vx**2 + pos.vy**2 + pos.vz**2) ** 0.5:.2f} m/s"
    gpi = latest.get("GLOBAL_POSITION_INT")
    if gpi is not None:
        depth = -gpi.relative_alt / 1e3
        out["global"] = f"{gpi.lat / DEG_E7:.6f}, {gpi.lon / DEG_E7:.6f}, depth {depth:.1f} m"
        out["heading"] = f"{round(gpi.hdg / 100.0) % 360} deg"
    nav = latest.get("NAV_CONTROLLER_OUTPUT")
    if nav is not None and out.get("mode") != "MANUAL":
        out["error"] = f"horizontal {nav.xtrack_error:.2f} m, depth {nav.alt_error:+.2f} m"
        if out.get("mode") == "MISSION":
            out["next waypoint"] = f"{nav.wp_dist} m at {nav.target_bearing % 360} deg"
    cur = latest.get("MISSION_CURRENT")
    if cur is not None:
        state = MISSION_STATES.get(int(getattr(cur, "mission_state", 0)), "")
        total = int(getattr(cur, "total", 0))
        have = 0 < total < 65535  # 65535: no mission, 0: not supported
        out["mission"] = f"item {cur.seq}/{total - 1} {state}".rstrip() if have else state
    return out
