"""The vehicle link between auv-sim and auv-controller under attack, loss and restarts (issue 14,
findings 2, 6 and 7), over real UDP sockets on 127.0.0.1 with the real processes.

* Peer binding: the simulator serves one controller session and ignores everyone else.
* Late replies: in real time a reply that misses its period is applied on the next one; in
  lockstep a duplicate or old state gets the cached answer, never a new law step.
* Sessions: a restarted simulator resets the law's memory; a restarted controller restores its
  mission progress and says it needs arming.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from conftest import HOST, Processes, wait_sim_time

from auv_core.link.codec import CommandSample, encode_command, heartbeat
from auv_core.link.endpoint import Endpoint
from vehicle_sim.truthlog import field, read_table

#: What an intruder commands: exact in float32, and nothing a controller would send.
MARKER = np.array([0.25, -0.25, 0.25, -0.25])


def _command_rows(truth: dict[str, Any], command: np.ndarray) -> int:
    """How many periods of a truth log ran under ``command``."""
    return int(np.all(field(truth, "command") == command, axis=1).sum())


class Intruder:
    """A second sender on its own port that acts as a controller would: it says hello with a
    controller's HEARTBEAT (same system and component id), answers every state it receives at
    once with :data:`MARKER`, and sprays answers for ticks it has not seen (a blind guess at
    the simulator's clock), on a thread until :meth:`close`."""

    def __init__(self, sim_port: int, *, spray_s: float = 20.0, period_ms: int = 10) -> None:
        self.ep = Endpoint.connect((HOST, sim_port), sysid=1, compid=1)
        self.states = 0
        self.sent = 0
        self._spray = [k * period_ms for k in range(round(spray_s * 1000 / period_ms))]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _answer(self, t_ms: int) -> None:
        self.ep.send(encode_command(CommandSample(t_ms * 1000, MARKER, True, True)))
        self.sent += 1

    def _run(self) -> None:
        last_hb, cursor = 0.0, 0
        while not self._stop.is_set():
            now = time.monotonic()
            if now - last_hb >= 0.2:
                last_hb = now
                self.ep.send(heartbeat(armed=True, state=4))
            for msg, _ in self.ep.poll(0.001):
                if msg.get_type() == "LOCAL_POSITION_NED":
                    self.states += 1
                    self._answer(int(msg.time_boot_ms))
            for t_ms in self._spray[cursor : cursor + 20]:
                self._answer(t_ms)
            cursor = (cursor + 20) % len(self._spray)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.ep.close()


def _stats(path: Path) -> dict[str, Any]:
    return dict(json.loads(path.read_text()))


# -- finding 2: peer binding ----------------------------------------------------------------------
def test_an_intruder_echoing_the_tick_never_flies_an_armed_vehicle(
    processes: Processes, tmp_path: Path
) -> None:
    """Issue 14 finding 2: a second sender won 74.5% of the periods against an armed controller."""
    ctl = processes.controller("--scenario", "2", "--autostart", log="ctl.log")
    truth_log, stats = tmp_path / "truth.npz", tmp_path / "stats.json"
    sim = processes.simulator("--scenario", "2", "--duration", "20", "--truth-log",
                              str(truth_log), "--stats-json", str(stats),
                              port=ctl.vehicle_port)  # fmt: skip
    wait_sim_time(ctl.address, 0.5)
    intruder = Intruder(ctl.vehicle_port)
    try:
        assert sim.wait(timeout=300.0) == 0
    finally:
        intruder.close()
    truth = read_table(truth_log)
    assert intruder.sent > 1000  # it really tried
    assert _command_rows(truth, MARKER) == 0  # not one period under the intruder's command
    assert intruder.states == 0  # and it was sent no state
    doc = _stats(stats)
    assert doc["cycles"] == 2000
    assert doc["ignored_messages"] >= intruder.sent // 2 and doc["ignored_senders"] == 1
    assert "senders other than the controller session" in sim.text()  # the periodic line


def test_an_intruder_cannot_bypass_a_disarmed_controllers_pacing(
    processes: Processes, tmp_path: Path
) -> None:
    """Issue 14 finding 2: against a disarmed controller the intruder won every period and
    simulated time ran as fast as it could answer."""
    ctl = processes.controller(log="ctl.log")
    truth_log, stats = tmp_path / "truth.npz", tmp_path / "stats.json"
    sim = processes.simulator("--duration", "10000", "--truth-log", str(truth_log),
                              "--stats-json", str(stats), port=ctl.vehicle_port)  # fmt: skip
    wait_sim_time(ctl.address, 0.5)
    intruder = Intruder(ctl.vehicle_port)
    try:
        wait_sim_time(ctl.address, 3.5)
    finally:
        intruder.close()
    sim.signal(signal.SIGTERM)
    assert sim.wait() == 0
    doc = _stats(stats)
    assert 0.6 < doc["realtime_factor"] < 1.4, doc  # still the wall clock's pace
    truth = read_table(truth_log)
    assert _command_rows(truth, MARKER) == 0
    np.testing.assert_array_equal(field(truth, "command"), 0.0)  # disarmed: zeros only
    assert intruder.states == 0 and doc["ignored_messages"] > 0
