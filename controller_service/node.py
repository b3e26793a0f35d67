"""The controller process: the control law between the vehicle link and the ground link.

Vehicle link: it sends HEARTBEAT to the simulator (so the simulator learns where to answer), and
for every state (ATTITUDE + LOCAL_POSITION_NED with the same time_boot_ms) it sends exactly one
HIL_ACTUATOR_CONTROLS echoing that time. A state it has already answered (a resend) gets the
same answer again without stepping the law twice, so lockstep runs are repeatable bit for bit.
Disarmed, it answers with zeros. A state with NaN or infinity gets the safe output and is
reported. If the vehicle link falls silent the controller says so, once, and keeps serving the
ground link.

Simulated time while disarmed: in lockstep the simulator advances only when the controller
answers, so a disarmed controller that answered at once would let hours of simulated time pass
(the vehicle drifting in the current) while an operator prepares a mission. A disarmed
controller therefore paces its answers to the wall clock: simulated time runs at real-time
speed until it is armed, then as fast as the exchange allows.

Ground link: it listens, sends HEARTBEAT at 1 Hz to every ground peer heard, and forwards
ATTITUDE and LOCAL_POSITION_NED to them at ``telemetry_hz`` of simulated time. Missions,
commands and parameters come with their own issue.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.link.codec import (
    CommandSample,
    decode_state,
    encode_command,
    encode_state,
    heartbeat,
    mission_current,
    statustext,
    us_of_ms,
)
from auv_core.link.commands import (
    ACCEPTED,
    ARM_DISARM,
    DENIED,
    SET_MESSAGE_INTERVAL,
    UNSUPPORTED,
    CommandRequest,
    command_ack,
    parse_command,
)
from auv_core.link.endpoint import Address, Endpoint, Watchdog
from auv_core.link.mission import MissionItem, MissionServer
from auv_core.link.wpl import MissionFileError, read_wpl, write_wpl
from auv_core.trajectories import Reference
from controller_service.controller import N_OUT, OUT_SLICES

SYSID, COMPID = 1, 1
_ATTITUDE_ID, _LOCAL_POSITION_NED_ID = 30, 32
MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4

#: Flight-log arrays: name -> width (t is 1).
FLIGHT_LOG = {
    "t": 1,
    "eta": 6,
    "eta_d": 6,
    "nu": 6,
    **{k: b - a for k, (a, b) in OUT_SLICES.items()},
}


@dataclass(frozen=True)
class NodeConfig:
    vehicle: Address
    ground: Address
    reference: Reference | None  # what to follow once armed
    autostart: bool
    flight_log: Path | None
    lockstep: bool = True
    link_timeout_s: float = 1.0
    telemetry_hz: float = 10.0
    mission_store: Path | None = None  # the active mission, kept across restarts


class ControllerNode:
    def __init__(self, cfg: NodeConfig, controller: Any, log: Any = sys.stderr) -> None:
        self.cfg, self.controller, self.log = cfg, controller, log
        self.vehicle = Endpoint.connect(cfg.vehicle, sysid=SYSID, compid=COMPID)
        self.ground = Endpoint.listen(cfg.ground, sysid=SYSID, compid=COMPID)
        self.armed = cfg.autostart and cfg.reference is not None
        self.watchdog = Watchdog(cfg.link_timeout_s)
        self.stop = False
        self._pending: dict[int, dict[str, Any]] = {}
        self._last_answer: tuple[int, Any] | None = None
        self._rows: list[FloatArray] = []
        self._row = np.zeros(N_OUT)
        self._last_hb = -math.inf
        self._last_tel_ms = -(10**12)
        self.invalid_states = 0
        self.missions = MissionServer(mission=self._load_mission())
        self.telemetry_hz = cfg.telemetry_hz
        self._last_mission_current = -math.inf
        self._deferred: tuple[float, int, Any] | None = None  # (due wall time, t_ms, answer)
        self._pace: tuple[float, int] | None = None  # (wall, t_ms) where disarmed pacing began

    def say(self, text: str, severity: int = 6) -> None:
        print(f"auv-controller: {text}", file=self.log, flush=True)
        self.ground.send(statustext(text, severity))

    def _signal(self, signum: int, frame: FrameType | None) -> None:
        del frame
        self.stop = True
        print(f"auv-controller: {signal.Signals(signum).name}, stopping", file=self.log,
              flush=True)  # fmt: skip

    def _warm_up(self) -> None:
        """Load the compiled law before the first state arrives, on a throwaway twin."""
        if self.cfg.reference is None:
            return
        twin = type(self.controller)(
            method=self.controller.method, gains=self.controller.gains,
            model=self.controller.model, dt=self.controller.dt,
        )  # fmt: skip
        twin.step_into(self.cfg.reference.sample(0.0), np.zeros(6), np.zeros(6), np.zeros(N_OUT))

    def run(self) -> int:
        signal.signal(signal.SIGINT, self._signal)
        signal.signal(signal.SIGTERM, self._signal)
        try:
            self._warm_up()
            self._loop()
        finally:
            self._finish()
        return 0

    def _loop(self) -> None:
        g = self.ground.local_address
        print(
            f"auv-controller: vehicle link to {self.cfg.vehicle[0]}:{self.cfg.vehicle[1]}, "
            f"ground link on {g[0]}:{g[1]}, {'armed' if self.armed else 'disarmed'}",
            file=self.log,
            flush=True,
        )
        while not self.stop:
            now = time.monotonic()
            # 1 Hz, but 5 Hz until the vehicle has been heard: the simulator learns where to send
            # its states from this heartbeat, and in real time its clock is already running.
            hb_period = 1.0 if self.watchdog.last_heard is not None else 0.2
            if now - self._last_hb >= hb_period:
                self._last_hb = now
                state = MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY
                hb = heartbeat(armed=self.armed, state=state)
                self.vehicle.send(hb)
                self.ground.send(hb)
            wait = 0.005
            if self._deferred is not None:
                wait = min(wait, max(0.0, self._deferred[0] - time.monotonic()))
            for msg, _addr in self.vehicle.poll(wait):
                self._vehicle_message(msg)
            if self._deferred is not None and time.monotonic() >= self._deferred[0]:
                _, t_def, answer = self._deferred
                self._deferred = None
                self.vehicle.send(answer)
                self._last_answer = (t_def, answer)
            for msg, addr in self.ground.poll(0.0):
                self._ground_message(msg, addr)
            self._mission_tick(time.monotonic())
            if self.watchdog.check(time.monotonic()):
                self.say("vehicle link lost: no state for "
                         f"{self.cfg.link_timeout_s:g} s", severity=2)  # fmt: skip

    def _ground_message(self, msg: Any, addr: Address) -> None:
        """Commands and the mission protocol (parameters come with issue 5)."""
        req = parse_command(msg)
        if req is not None:
            self.ground.send(command_ack(req, self._command(req)), to=addr)
            return
        for out, peer in self.missions.handle(msg, addr, time.monotonic()):
            self.ground.send(out, to=peer)
        self._mission_events()

    def _command(self, req: CommandRequest) -> int:
        """Carry out a command; its MAV_RESULT. Anything not listed is UNSUPPORTED."""
        if req.command == ARM_DISARM:
            if req.params[0] == 1.0:
                if self.cfg.reference is None:
                    self.say("arming refused: nothing to follow (start with --scenario)")
                    return DENIED
                if not self.armed:
                    self.controller.reset()
                    self.armed = True
                    self.say("armed")
                return ACCEPTED
            if req.params[0] == 0.0:
                if self.armed:
                    self.armed = False
                    self.say("disarmed")
                return ACCEPTED
            return DENIED
        if req.command == SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(req.params[0]), req.params[1]
            if msg_id not in (_ATTITUDE_ID, _LOCAL_POSITION_NED_ID):
                return UNSUPPORTED
            if interval_us == 0.0:
                self.telemetry_hz = self.cfg.telemetry_hz
            elif interval_us < 0.0:
                self.telemetry_hz = 0.0
            else:
                self.telemetry_hz = 1e6 / interval_us
            return ACCEPTED
        return UNSUPPORTED

    def _mission_tick(self, now: float) -> None:
        for out, peer in self.missions.tick(now):
            self.ground.send(out, to=peer)
        self._mission_events()
        if now - self._last_mission_current >= 1.0 and self.ground.peers:
            self._last_mission_current = now
            self.ground.send(mission_current(self.missions.current, len(self.missions.mission)))

    def _mission_events(self) -> None:
        changed = False
        while self.missions.events:
            event = self.missions.events.pop(0)
            changed |= event.startswith(("mission of", "mission cleared"))
            self.say(event)
        if changed and self.cfg.mission_store is not None:
            store = self.cfg.mission_store
            store.parent.mkdir(parents=True, exist_ok=True)
            write_wpl(store, list(self.missions.mission))  # atomic: written aside, renamed

    def _load_mission(self) -> tuple[MissionItem, ...]:
        store = self.cfg.mission_store
        if store is None or not store.exists():
            return ()
        try:
            items = tuple(read_wpl(store))
        except MissionFileError as exc:
            print(f"auv-controller: ignoring the stored mission: {exc}", file=self.log)
            return ()
        print(f"auv-controller: active mission of {len(items)} items from {store}",
              file=self.log, flush=True)  # fmt: skip
        return items

    def _vehicle_message(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind not in ("ATTITUDE", "LOCAL_POSITION_NED"):
            return
        if self.watchdog.heard(time.monotonic()):
            self.say("vehicle link back")
        t_ms = int(msg.time_boot_ms)
        if self._deferred is not None and t_ms == self._deferred[1]:
            return  # a resend of a state whose paced answer is already scheduled
        if self._last_answer is not None and t_ms == self._last_answer[0]:
            if kind == "LOCAL_POSITION_NED":
                self.vehicle.send(self._last_answer[1])  # a resend: the same answer again
            return
        slot = self._pending.setdefault(t_ms, {})
        slot[kind] = msg
        if len(slot) < 2:
            return
        del self._pending[t_ms]
        for old in [k for k in self._pending if k < t_ms]:
            del self._pending[old]  # halves of states that will never complete
        self._answer(t_ms, slot["ATTITUDE"], slot["LOCAL_POSITION_NED"])

    def _answer(self, t_ms: int, att: Any, pos: Any) -> None:
        state = decode_state(att, pos)
        finite = bool(np.all(np.isfinite(state.eta)) and np.all(np.isfinite(state.nu)))
        row = self._row
        row[:] = 0.0
        eta_d = np.full(6, np.nan)
        if not finite:
            self.invalid_states += 1
            if self.invalid_states == 1 or self.invalid_states % 100 == 0:
                self.say(f"invalid state at t = {t_ms / 1000:.2f} s: safe output "
                         f"({self.invalid_states} so far)", severity=3)  # fmt: skip
        elif self.armed and self.cfg.reference is not None:
            ref = self.cfg.reference.sample(t_ms / 1000.0)
            eta_d = ref.eta_d
            try:
                self.controller.step_into(ref, state.eta, state.nu, row)
            except (ValueError, ArithmeticError) as exc:  # e.g. a singular attitude
                row[:] = 0.0
                finite = False
                self.say(f"control law failed at t = {t_ms / 1000:.2f} s: {exc}; safe output",
                         severity=2)  # fmt: skip
        a, b = OUT_SLICES["command"]
        answer = encode_command(
            CommandSample(us_of_ms(t_ms), row[a:b].copy(), self.armed and finite, self.cfg.lockstep)
        )
        due = self._pace_due(t_ms)
        if due is None:
            self.vehicle.send(answer)
            self._last_answer = (t_ms, answer)
        else:
            self._deferred = (due, t_ms, answer)
        if self.cfg.flight_log is not None:
            self._rows.append(np.concatenate([[t_ms / 1000.0], state.eta, eta_d, state.nu, row]))
        if (
            self.telemetry_hz > 0
            and t_ms - self._last_tel_ms >= 1000.0 / self.telemetry_hz
            and self.ground.peers
        ):
            self._last_tel_ms = t_ms
            self.ground.send_many(list(encode_state(state)))

    def _pace_due(self, t_ms: int) -> float | None:
        """Wall time at which to answer state ``t_ms``, or None to answer now (see docstring)."""
        if self.armed or not self.cfg.lockstep:
            self._pace = None
            return None
        now = time.monotonic()
        if self._pace is None or t_ms < self._pace[1]:
            self._pace = (now, t_ms)
        due = self._pace[0] + (t_ms - self._pace[1]) / 1000.0
        return due if due > now else None

    def _finish(self) -> None:
        if self.cfg.flight_log is not None:
            write_flight_log(self.cfg.flight_log, np.array(self._rows).reshape(-1, _WIDTH))
            print(f"auv-controller: wrote {len(self._rows)} rows to {self.cfg.flight_log}",
                  file=self.log, flush=True)  # fmt: skip
        self.vehicle.close()
        self.ground.close()


_WIDTH = sum(FLIGHT_LOG.values())


def write_flight_log(path: Path, rows: FloatArray) -> None:
    """Named arrays (NPZ) or one CSV with a header, written atomically."""
    tmp = path.with_name(path.name + ".partial")
    if path.suffix.lower() == ".csv":
        header = []
        for name, width in FLIGHT_LOG.items():
            header += [name] if width == 1 else [f"{name}_{i}" for i in range(width)]
        np.savetxt(tmp, rows, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    else:
        arrays: dict[str, Any] = _columns(rows)
        with tmp.open("wb") as fh:
            np.savez(fh, **arrays)
    tmp.replace(path)


def _columns(rows: FloatArray) -> dict[str, FloatArray]:
    """Flight-log rows (n, width) split into the named arrays of FLIGHT_LOG."""
    out: dict[str, FloatArray] = {}
    col = 0
    for name, width in FLIGHT_LOG.items():
        out[name] = rows[:, col] if width == 1 else rows[:, col : col + width]
        col += width
    return out


def read_flight_log(path: Path) -> dict[str, FloatArray]:
    """The arrays of a flight log written by :func:`write_flight_log`."""
    if path.suffix.lower() == ".csv":
        rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    else:
        with np.load(path) as data:
            return {name: np.asarray(data[name]) for name in FLIGHT_LOG}
    return _columns(rows)
