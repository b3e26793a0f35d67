"""The vehicle link between auv-sim and auv-controller under attack, loss and restarts (issue 14,
findings 2, 6 and 7), over real UDP sockets on 127.0.0.1 with the real processes.

* Peer binding: the simulator serves one controller session and ignores everyone else.
* Late replies: in real time a reply that misses its period is applied on the next one; in
  lockstep a duplicate or old state gets the cached answer, never a new law step.
* Sessions: a restarted simulator resets the law's memory; a restarted controller restores its
  mission progress and says it needs arming.
"""

from __future__ import annotations

import itertools
import json
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import HOST, Processes, RecordingSession, free_port, scale, wait_sim_time
from lossy_proxy import Impairment, LossyProxy

from auv_core.link.binding import PeerBinding
from auv_core.link.codec import (
    CommandSample,
    StateSample,
    decode_command,
    encode_command,
    encode_state,
    heartbeat,
)
from auv_core.link.commands import ACCEPTED, ARM_DISARM, DO_SET_MODE, MISSION_START
from auv_core.link.endpoint import Endpoint
from auv_core.link.mission_client import upload
from auv_core.mission.files import read_mission
from auv_core.trajectories import sample_series, scenario_reference
from controller_service.flight_log import read_flight_log
from vehicle_sim.truthlog import field, read_table

MISSIONS_DIR = Path(__file__).parent / "data" / "missions"
#: A lockstep run compared bit for bit must not meet the safe output because a busy machine
#: stalled a process for half a second (the default --safe-after): that is not what is tested.
PATIENT = ("--safe-after", f"{scale(10.0):g}")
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


# -- finding 2: peer binding --------------------------------------------------------------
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
    # Counted while it ran (the intruder carries on until closed, after the simulator ends).
    assert doc["ignored_messages"] > 100 and doc["ignored_senders"] == 1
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


def _states_heard(intruder: Endpoint, mine: Endpoint, sim: tuple[str, int]) -> tuple[int, int]:
    """Both endpoints say a controller's hello to the simulator at ``sim`` (5 Hz, the intruder
    first) until ``mine`` has been sent 20 states: how many states each was sent."""
    heard = [0, 0]
    deadline, hello = time.monotonic() + scale(60.0), 0.0
    while time.monotonic() < deadline and heard[1] < 20:
        if time.monotonic() - hello >= 0.2:
            hello = time.monotonic()
            for e in (intruder, mine):
                e.send(heartbeat(armed=False, state=4), to=sim)
        for i, e in enumerate((intruder, mine)):
            heard[i] += sum(m.get_type() == "LOCAL_POSITION_NED" for m, _ in e.poll(0.02))
    return heard[0], heard[1]


def test_a_configured_controller_is_the_only_one_served(processes: Processes) -> None:
    """--controller HOST:PORT: a valid hello from any other address binds nothing, even first."""
    mine = Endpoint.listen((HOST, 0), sysid=1, compid=1)
    other = Endpoint.listen((HOST, 0), sysid=1, compid=1)
    try:
        port = free_port()
        sim = processes.simulator("--duration", "10000", "--controller",
                                  f"localhost:{mine.local_address[1]}", port=port)  # fmt: skip
        intruder, served = _states_heard(other, mine, (HOST, port))
        assert served >= 20 and intruder == 0
        sim.check_alive()
    finally:
        mine.close()
        other.close()


def test_a_configured_system_id_is_the_only_one_served(processes: Processes) -> None:
    """--controller-sysid N: a hello from another system id binds nothing."""
    mine = Endpoint.listen((HOST, 0), sysid=7, compid=1)
    other = Endpoint.listen((HOST, 0), sysid=1, compid=1)
    try:
        port = free_port()
        processes.simulator("--duration", "10000", "--controller-sysid", "7", port=port)
        intruder, served = _states_heard(other, mine, (HOST, port))
        assert served >= 20 and intruder == 0
    finally:
        mine.close()
        other.close()


def _received(listener: Endpoint, count: int) -> list[tuple[Any, tuple[str, int]]]:
    """The next ``count`` messages at ``listener``, with their senders."""
    got: list[tuple[Any, tuple[str, int]]] = []
    deadline = time.monotonic() + scale(10.0)
    while len(got) < count and time.monotonic() < deadline:
        got += listener.poll(0.1)
    assert len(got) == count, got
    return got


def test_the_binding_rules_on_real_messages() -> None:
    """PeerBinding on messages that crossed real sockets, at times it is given: a ground
    station's heartbeat or a command binds nothing; a controller's hello binds; a stranger is
    counted; the bound peer silent past the release time lets the next hello bind."""
    listener = Endpoint.listen((HOST, 0), sysid=1, compid=200)
    a = Endpoint.connect(listener.local_address, sysid=1, compid=1)
    b = Endpoint.connect(listener.local_address, sysid=1, compid=1)
    gcs = Endpoint.connect(listener.local_address, sysid=255, compid=190)
    try:
        ground_hb = heartbeat(armed=False, state=4)
        ground_hb.type, ground_hb.autopilot = 6, 8  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
        gcs.send(ground_hb)
        b.send(encode_command(CommandSample(0, MARKER, True, True)))
        a.send(heartbeat(armed=False, state=4))
        b.send(heartbeat(armed=False, state=4))
        binding = PeerBinding(release_s=3.0)
        admitted = [binding.admit(m, addr, 0.0) for m, addr in _received(listener, 4)]
        assert admitted == [False, False, True, False]
        assert binding.bound == a.local_address and binding.ignored == 3
        assert binding.strangers == {gcs.local_address: 1, b.local_address: 2}
        b.send(heartbeat(armed=False, state=4))
        ((msg, addr),) = _received(listener, 1)
        assert not binding.admit(msg, addr, 2.9)  # a still holds it
        b.send(heartbeat(armed=False, state=4))
        ((msg, addr),) = _received(listener, 1)
        assert binding.admit(msg, addr, 3.1) and binding.changed  # a silent for 3.1 s: released
        assert binding.bound == b.local_address
    finally:
        for ep in (a, b, gcs, listener):
            ep.close()


def test_the_controller_answers_only_its_simulators_states(processes: Processes) -> None:
    """States from another system id at the simulator's address, or from another address,
    get no answer and step no law; the simulator's own are answered in order."""
    sim_ep = Endpoint.listen((HOST, 0), sysid=1, compid=200)
    forged = Endpoint(sysid=66, compid=200, sock=sim_ep.sock)  # same socket, other system id
    stranger = Endpoint.listen((HOST, 0), sysid=1, compid=200)
    try:
        ctl = processes.controller("--scenario", "2", "--autostart", "--mission-store", "none",
                                   vehicle_port=sim_ep.local_address[1], log="ctl.log")  # fmt: skip
        deadline = time.monotonic() + scale(120.0)
        while not sim_ep.peers and time.monotonic() < deadline:
            sim_ep.poll(0.1)
        assert sim_ep.peers, "the controller never said hello"
        ctl_vehicle = next(iter(sim_ep.peers))
        eta = np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
        answered: list[int] = []
        for t_ms, sender in ((0, sim_ep), (10, forged), (20, stranger), (30, sim_ep)):
            sender.send_many(list(encode_state(StateSample(t_ms, eta, np.zeros(6)))),
                             to=ctl_vehicle)  # fmt: skip
            if sender is not sim_ep:
                continue
            deadline = time.monotonic() + scale(10.0)
            while t_ms not in answered and time.monotonic() < deadline:
                answered += [decode_command(m).t_us // 1000 for m, _ in sim_ep.poll(0.1)
                             if m.get_type() == "HIL_ACTUATOR_CONTROLS"]  # fmt: skip
        assert answered == [0, 30]  # in order: the forged and the stranger's were never answered
        assert not [m for m, _ in stranger.poll(0.0) if m.get_type() == "HIL_ACTUATOR_CONTROLS"]
        assert ctl.stop() == 0
        assert "2 messages from other system ids ignored" in ctl.text()  # both halves
    finally:
        sim_ep.close()
        stranger.close()


# -- finding 6: late replies and duplicates -----------------------------------------------
#: The issue's vehicle link: 10% loss, up to 20 ms of jitter, 2% duplicates, some reordering.
LOSSY = Impairment(loss=0.10, jitter_s=0.020, duplicate=0.02, reorder=0.05)


def _fly(
    processes: Processes,
    workdir: Path,
    *,
    duration_s: float,
    timing: str,
    proxy: bool,
    seed: int = 1,
) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """Scenario 2 through the real processes, through a :class:`LossyProxy` on the vehicle
    link if ``proxy``: the truth log, the flight log and the simulator's stats."""
    workdir.mkdir(parents=True, exist_ok=True)
    sim_port = free_port()
    relay = LossyProxy((HOST, sim_port), up=LOSSY, down=LOSSY, seed=seed) if proxy else None
    try:
        flight = workdir / "flight.npz"
        ctl = processes.controller(
            "--scenario", "2", "--autostart", "--mission-store", "none",
            "--flight-log", str(flight),
            *(["--realtime"] if timing == "--realtime" else []),
            vehicle_port=relay.port if relay is not None else sim_port,
            log=workdir / "ctl.log",
        )  # fmt: skip
        truth, stats = workdir / "truth.npz", workdir / "stats.json"
        sim = processes.simulator("--scenario", "2", timing, "--duration", f"{duration_s:g}",
                                  "--truth-log", str(truth), "--stats-json", str(stats),
                                  *(PATIENT if timing == "--lockstep" else ()),
                                  port=sim_port, log=workdir / "sim.log")  # fmt: skip
        assert sim.wait(timeout=600.0 + 3.0 * duration_s) == 0, sim.text()[-2000:]
        assert ctl.stop() == 0
    finally:
        if relay is not None:
            relay.close()
    return read_table(truth), read_flight_log(flight), _stats(stats)


def test_lockstep_through_a_lossy_link_is_bit_identical_to_a_clean_run(
    processes: Processes, tmp_path: Path
) -> None:
    """Issue 14 finding 6: late duplicate states got fresh law steps (3008 flight-log rows for
    3000 cycles, time going backwards), and the run was no longer repeatable."""
    # 8 s: 800 exchanges through the lossy proxy, each waiting out its jitter (~25 ms).
    clean = _fly(processes, tmp_path / "clean", duration_s=8.0, timing="--lockstep", proxy=False)
    lossy = _fly(processes, tmp_path / "lossy", duration_s=8.0, timing="--lockstep", proxy=True)
    flight = lossy[1]
    assert len(flight["t"]) == 800 and np.all(np.diff(flight["t"]) > 0.0)  # one step per state
    for name in clean[0]:
        np.testing.assert_array_equal(lossy[0][name], clean[0][name], err_msg=name)
    assert lossy[2]["safe_events"] == 0
    assert "new simulator session (" not in (tmp_path / "lossy" / "ctl.log").read_text()


def _position_mae(truth: dict[str, Any]) -> float:
    """Mean distance (m) of the simulated vehicle from Scenario 2's reference, by ground truth."""
    t = truth["t_s"]
    eta_d, _, _ = sample_series(scenario_reference(2), t)
    return float(np.mean(np.linalg.norm(field(truth, "eta")[:, :3] - eta_d[:, :3], axis=1)))


def _realtime_through_jitter(processes: Processes, tmp_path: Path, duration_s: float) -> None:
    clean = _fly(processes, tmp_path / "clean", duration_s=duration_s, timing="--realtime",
                 proxy=False)  # fmt: skip
    lossy = _fly(processes, tmp_path / "lossy", duration_s=duration_s, timing="--realtime",
                 proxy=True)  # fmt: skip
    truth, stats = lossy[0], lossy[2]
    mae_clean, mae_lossy = _position_mae(clean[0]), _position_mae(truth)
    # Most replies were applied, not thrown away for missing their own period (the old
    # simulator changed its command in 8% of the periods here, a clean link in all of them).
    changed = np.any(np.diff(field(truth, "command"), axis=0) != 0.0, axis=1)
    print(f"position MAE clean {mae_clean:.4f} m, lossy {mae_lossy:.4f} m; command changed "
          f"in {changed.mean():.1%} of the periods")  # fmt: skip
    assert mae_lossy <= 1.5 * mae_clean, (mae_lossy, mae_clean)
    assert changed.mean() > 0.3, changed.mean()
    print(f"late replies applied {stats['late_replies']}, superseded "
          f"{stats['superseded_replies']} in {stats['cycles']} periods")  # fmt: skip
    # Late replies were applied, and the truth log says how late: every applied command
    # answered a state at most a few periods old, never one from the future.
    assert stats["late_replies"] > 0
    age = truth["t_s"] - truth["cmd_state_t_s"]
    applied = np.isfinite(age)
    assert applied.mean() > 0.95
    assert np.all(age[applied] >= -1e-9)
    assert np.any(age[applied] > 0.005)  # some were a period late (or held)


def test_realtime_through_jitter_applies_late_replies_and_tracks(
    processes: Processes, tmp_path: Path
) -> None:
    """Issue 14 finding 6: with 20 ms of jitter the simulator applied 598 of 6000 commands and
    tracked at twice the clean error. Metric: the mean distance of the simulated vehicle from
    the reference over the run, from the simulator's truth log."""
    _realtime_through_jitter(processes, tmp_path, 15.0)


@pytest.mark.slow
def test_realtime_through_jitter_full_length(processes: Processes, tmp_path: Path) -> None:
    _realtime_through_jitter(processes, tmp_path, 200.0)


# -- finding 7: sessions and restarts ---------------------------------------------
def _split_sessions(flight: dict[str, Any]) -> list[dict[str, Any]]:
    """A flight log cut where simulated time goes back (one piece per simulator session)."""
    cuts = [0, *(np.flatnonzero(np.diff(flight["t"]) < 0.0) + 1), len(flight["t"])]
    return [{k: v[a:b] for k, v in flight.items()} for a, b in itertools.pairwise(cuts)]


def test_a_restarted_simulator_gets_a_fresh_law(processes: Processes, tmp_path: Path) -> None:
    """Issue 14 finding 7: a simulator restarted from t = 0 met the law's old integrators and
    fractional memory (lambda 7e-4 against 0). Two identical lockstep runs of Scenario 2, one
    after the other, through one controller: the second is flown as the first, bit for bit."""
    flight_log = tmp_path / "flight.npz"
    ctl = processes.controller("--scenario", "2", "--autostart", "--mission-store", "none",
                               "--flight-log", str(flight_log), log="ctl.log")  # fmt: skip
    for run in ("a", "b"):
        sim = processes.simulator("--scenario", "2", "--duration", "3", *PATIENT,
                                  port=ctl.vehicle_port, log=f"sim_{run}.log")  # fmt: skip
        assert sim.wait() == 0
    assert ctl.stop() == 0
    first, second = _split_sessions(read_flight_log(flight_log))
    assert len(first["t"]) == len(second["t"]) == 300
    for key in first:
        np.testing.assert_array_equal(second[key], first[key], err_msg=key)
    assert ctl.text().count("new simulator session (") == 1  # one reset, not one per sign of it


MISSION = MISSIONS_DIR / "depth_step.toml"  # (0, 0, 2) -> (20, 0, 5) -> (220, 0, 5), 1 m/s


def _start_mission(session: RecordingSession) -> None:
    upload(session.ep, read_mission(MISSION))
    for cmd, params in ((ARM_DISARM, (1.0,)), (MISSION_START, (0.0, 0.0))):
        assert session.command(cmd, *params, timeout=scale(10.0)) == ACCEPTED, session.texts[-3:]


def _latest(session: RecordingSession, kind: str, timeout: float = 30.0) -> Any:
    """The next ``kind`` message sent from now on (LinkError after ``scale(timeout)``)."""
    while session.poll(0.0):
        pass  # what was sent before now, waiting in the socket
    session.latest.pop(kind, None)
    session.wait_for({kind}, scale(timeout))
    return session.latest[kind]


def test_a_simulator_restart_in_a_mission_holds_instead_of_jumping_back(
    processes: Processes, tmp_path: Path
) -> None:
    """Issue 14 finding 7: after a simulator restart the mission's reference jumped back while
    progress said item 4. Now: the vehicle holds where it is, progress kept, and it says so."""
    flight_log = tmp_path / "flight.npz"
    ctl = processes.controller("--mission-store", str(tmp_path / "store.wpl"), "--flight-log",
                               str(flight_log), log="ctl.log")  # fmt: skip
    with RecordingSession(ctl.address) as session:
        session.wait_for({"HEARTBEAT"}, scale(30.0))
        _start_mission(session)
        sim = processes.simulator("--duration", "10000", "--initial-state", "0,0,2,0,0,0",
                                  port=ctl.vehicle_port, log="sim_a.log")  # fmt: skip
        ctl.wait_log("reached item 1", timeout=120.0)
        sim.kill()
        # The simulator comes back from t = 0, somewhere else, for 3 s.
        sim = processes.simulator("--duration", "3", "--initial-state", "30,10,3,0,0,0",
                                  port=ctl.vehicle_port, log="sim_b.log")  # fmt: skip
        assert sim.wait() == 0
        assert _latest(session, "MISSION_CURRENT").seq == 2  # progress kept: heading for item 2
        assert _latest(session, "HEARTBEAT").custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER
    assert ctl.stop() == 0
    second = _split_sessions(read_flight_log(flight_log))[-1]
    assert len(second["t"]) == 300
    # The reference starts where the vehicle is (an orbit from there), not back on the path.
    start = np.flatnonzero(np.isfinite(second["eta_d"][:, 0]))[0]
    gap = np.linalg.norm(second["eta_d"][start, :3] - second["eta"][start, :3])
    assert gap < 0.5, gap
    assert any("holding, mission paused at item 2" in t for t in session.texts)


def test_a_restarted_controller_resumes_its_mission_progress_disarmed(
    processes: Processes, tmp_path: Path
) -> None:
    """Issue 14 finding 7: a restarted controller came back disarmed, progress lost."""
    store = tmp_path / "store.wpl"
    ctl = processes.controller("--mission-store", str(store), log="ctl_a.log")
    with RecordingSession(ctl.address) as session:
        session.wait_for({"HEARTBEAT"}, scale(30.0))
        _start_mission(session)
    processes.simulator("--duration", "10000", "--initial-state", "0,0,2,0,0,0",
                        port=ctl.vehicle_port)  # fmt: skip
    ctl.wait_log("reached item 1", timeout=120.0)
    ctl.kill()
    again = processes.controller("--mission-store", str(store), vehicle_port=ctl.vehicle_port,
                                 log="ctl_b.log")  # fmt: skip
    with RecordingSession(again.address) as session:
        assert _latest(session, "MISSION_CURRENT").seq == 2  # where it was heading
        hb = _latest(session, "HEARTBEAT")
        assert not hb.base_mode & 128  # MAV_MODE_FLAG_SAFETY_ARMED: it boots disarmed
        deadline = time.monotonic() + scale(30.0)
        while not any("arm and start it to resume" in t for t in session.texts):
            assert time.monotonic() < deadline, session.texts
            session.poll(0.1)
        # Armed and in mission mode, it flies on from item 2, not from the start.
        assert session.command(ARM_DISARM, 1.0, timeout=scale(10.0)) == ACCEPTED
        assert session.command(DO_SET_MODE, 1.0, 4.0, 4.0, timeout=scale(10.0)) == ACCEPTED
        again.wait_log("mission clock started", timeout=60.0)
    assert "item 2" in again.text().split("mission clock started", 1)[1].splitlines()[0]
