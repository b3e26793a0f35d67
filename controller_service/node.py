"""The controller process: the control law between the vehicle link and the ground link.

Vehicle link: it sends HEARTBEAT to the simulator (so the simulator learns where to answer), and
for every state (ATTITUDE + LOCAL_POSITION_NED with the same time_boot_ms) it sends exactly one
HIL_ACTUATOR_CONTROLS echoing that time. A state it has already answered (a resend) gets the
same answer again without stepping the law twice, so lockstep runs are repeatable bit for bit.
With nothing to follow (disarmed, or in the manual/stop mode) it answers with the safe output:
zeros. A state with NaN or infinity gets the safe output and is reported. If the vehicle link
falls silent the controller says so, once, and keeps serving the ground link.

Simulated time while nothing is followed: in lockstep the simulator advances only when the
controller answers, so a controller that answered at once would let hours of simulated time
pass (the vehicle drifting in the current) while an operator prepares a mission. While it has
nothing to follow the controller therefore paces its answers to the wall clock: simulated time
runs at real-time speed until it is armed in a mode with a reference (hold or mission), then
as fast as the exchange allows.

Ground link (DESIGN.md §4): it listens and serves every ground peer it hears. HEARTBEAT at 1 Hz
with the real mode and state; the mission protocol (auv_core/link/mission.py); commands with
COMMAND_ACK (controller_service/autopilot.py holds the modes); telemetry streams at wall-clock
rates, each settable with SET_MESSAGE_INTERVAL or sent once with REQUEST_MESSAGE; STATUSTEXT
for every event.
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

from auv_core.files import csv_text, npz_bytes, write_atomic
from auv_core.kinematics import FloatArray
from auv_core.link.codec import (
    CommandSample,
    StateSample,
    autopilot_version,
    decode_state,
    encode_command,
    encode_state,
    global_position_int,
    heartbeat,
    home_position,
    mission_current,
    mission_item_reached,
    nav_controller_output,
    statustext_chunks,
    sys_status,
    us_of_ms,
)
from auv_core.link.commands import (
    ACCEPTED,
    ARM_DISARM,
    CUSTOM_MODE_ENABLED,
    DENIED,
    DO_SET_MISSION_CURRENT,
    DO_SET_MODE,
    GET_HOME_POSITION,
    MISSION_START,
    REQUEST_MESSAGE,
    SET_MESSAGE_INTERVAL,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    CommandRequest,
    command_ack,
    parse_command,
)
from auv_core.link.endpoint import Address, Endpoint, Watchdog
from auv_core.link.mission import MissionItem, MissionServer, Refusal
from auv_core.link.param_protocol import ParamServer
from auv_core.link.wpl import MissionFileError, read_wpl, write_wpl
from auv_core.mission_path import MissionPath
from auv_core.trajectories import Reference
from controller_service.autopilot import Autopilot
from controller_service.controller import N_OUT, OUT_SLICES
from controller_service.fast import make_controller
from controller_service.mission import (
    DEFAULT_HOME,
    Home,
    MissionError,
    MissionLimits,
    MissionRefused,
    mission_limits,
    plan_mission,
)
from controller_service.parameters import ParamError, ParamTable, needs_rebuild, write_gains_overlay
from controller_service.telemetry import BlockClock, actuator_limits, make_tap

SYSID, COMPID = 1, 1
GROUND_PEER_TIMEOUT_S = 10.0
MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
HEARTBEAT_ID, SYS_STATUS_ID, ATTITUDE_ID, LOCAL_POSITION_NED_ID = 0, 1, 30, 32
GLOBAL_POSITION_INT_ID, MISSION_CURRENT_ID, NAV_CONTROLLER_OUTPUT_ID = 33, 42, 62
AUTOPILOT_VERSION_ID, HOME_POSITION_ID = 148, 242
#: Telemetry streams and their default rates (Hz of wall time).
DEFAULT_RATES = {
    ATTITUDE_ID: 10.0,
    LOCAL_POSITION_NED_ID: 10.0,
    GLOBAL_POSITION_INT_ID: 5.0,
    SYS_STATUS_ID: 1.0,
    MISSION_CURRENT_ID: 1.0,
    NAV_CONTROLLER_OUTPUT_ID: 2.0,
    HOME_POSITION_ID: 0.2,
}
_ONE_SHOT = frozenset({HEARTBEAT_ID, AUTOPILOT_VERSION_ID, *DEFAULT_RATES})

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
    scenario: Reference | None  # followed in mission mode instead of the mission, if given
    autostart: bool
    flight_log: Path | None
    lockstep: bool = True
    link_timeout_s: float = 1.0
    mission_store: Path | None = None  # the active mission, kept across restarts
    home: Home = DEFAULT_HOME
    save_gains: Path | None = None  # every accepted PARAM_SET rewrites this overlay file
    rerun: str = "off"  # the telemetry tap's sink (controller_service/telemetry.py)
    rerun_hz: float = 20.0  # its rows per simulated second
    recording_id: str | None = None  # to merge with other recordings of the same run
    sysid: int = SYSID  # MAVLink system id: one per vehicle


class ControllerNode:
    def __init__(self, cfg: NodeConfig, controller: Any, log: Any = sys.stderr) -> None:
        self.cfg, self.controller, self.log = cfg, controller, log
        self.vehicle = Endpoint.connect(cfg.vehicle, sysid=cfg.sysid, compid=COMPID)
        self.ground = Endpoint.listen(cfg.ground, sysid=cfg.sysid, compid=COMPID)
        self.watchdog = Watchdog(cfg.link_timeout_s)
        self.stop = False
        self._pending: dict[int, dict[str, Any]] = {}
        self._last_answer: tuple[int, Any] | None = None
        self._rows: list[FloatArray] = []
        self._row = np.zeros(N_OUT)
        self._last_hb = -math.inf
        self.invalid_states = 0
        self._text_id = 0
        stored = self._load_mission()
        self.missions = MissionServer(mission=stored, check=self._check_upload)
        self.autopilot = Autopilot(home=cfg.home, mission=stored, scenario=cfg.scenario,
                                   autostart=cfg.autostart, limits=self.limits)  # fmt: skip
        self.tap = make_tap(cfg.rerun, runs=[controller.method], recording_id=cfg.recording_id,
                            limits=actuator_limits(controller.model), log=log,
                            hz=cfg.rerun_hz)  # fmt: skip
        self._tap_rows: list[FloatArray] = []
        self._tap_clock = BlockClock()
        self.params = ParamTable.from_gains(controller.gains)
        self.param_server = ParamServer(self.params, self._apply_param, sysid=cfg.sysid,
                                        compid=COMPID)  # fmt: skip
        self.rates = dict(DEFAULT_RATES)
        self._last_sent: dict[int, float] = {}
        self._latest: StateSample | None = None
        self._eta_d: FloatArray | None = None  # the reference of the latest state, if followed
        self._deferred: tuple[float, int, Any] | None = None  # (due wall time, t_ms, answer)
        self._pace: tuple[float, int] | None = None  # (wall, t_ms) where pacing began

    @property
    def armed(self) -> bool:
        return self.autopilot.armed

    @property
    def limits(self) -> MissionLimits:
        """What a mission may ask: the vehicle file's [operating] table and GDN_UMAX now."""
        return mission_limits(self.controller.model, self.controller.gains.guidance.u_max_m_s)

    def _check_upload(self, items: tuple[MissionItem, ...]) -> Refusal | None:
        """Refuse an upload that asks more than the vehicle can fly (the autopilot would not
        follow it either); a mission that cannot make a path at all is accepted and said so,
        as before (it may be the first half of what the operator is building)."""
        try:
            plan_mission(items, self.cfg.home, limits=self.limits)
        except MissionRefused as exc:
            return exc.refusal
        except MissionError:
            return None
        return None

    def say(self, text: str, severity: int = 6) -> None:
        print(f"auv-controller: {text}", file=self.log, flush=True)
        if self.tap.enabled:
            t = self._latest.t_ms / 1000.0 if self._latest is not None else 0.0
            level = "ERROR" if severity <= 3 else "WARN" if severity == 4 else "INFO"
            self.tap.event(self.controller.method, t, text, level)
        self._text_id = self._text_id % 65535 + 1
        self.ground.send_many(statustext_chunks(text, severity, self._text_id))

    def _signal(self, signum: int, frame: FrameType | None) -> None:
        del frame
        self.stop = True
        print(f"auv-controller: {signal.Signals(signum).name}, stopping", file=self.log,
              flush=True)  # fmt: skip

    def _warm_up(self) -> None:
        """Load the compiled law and path before the first state arrives (on throwaway twins).

        Loading them from numba's cache takes about a second: mid-run, that would stall the
        simulator past its link timeout.
        """
        twin = type(self.controller)(
            method=self.controller.method, gains=self.controller.gains,
            model=self.controller.model, dt=self.controller.dt,
        )  # fmt: skip
        path = MissionPath([(0.0, 0.0, 1.0), (10.0, 0.0, 1.0), (20.0, 5.0, 1.0)], [1.0, 1.0])
        twin.step_into(path.sample(1.0), np.zeros(6), np.zeros(6), np.zeros(N_OUT))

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
                hb = self._heartbeat()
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
            now = time.monotonic()
            for out, peer in self.missions.tick(now):
                self.ground.send(out, to=peer)
            self._events()
            self._telemetry(now)
            # Ground stations send HEARTBEAT at 1 Hz; one silent for this long has gone.
            self.ground.forget_silent(now, GROUND_PEER_TIMEOUT_S)
            if self.watchdog.check(time.monotonic()):
                self.say("vehicle link lost: no state for "
                         f"{self.cfg.link_timeout_s:g} s", severity=2)  # fmt: skip

    def _heartbeat(self) -> Any:
        ap = self.autopilot
        state = MAV_STATE_ACTIVE if ap.armed else MAV_STATE_STANDBY
        return heartbeat(armed=ap.armed, state=state, custom_mode=int(ap.mode))

    # -- ground link ----------------------------------------------------------------------------
    def _ground_message(self, msg: Any, addr: Address) -> None:
        req = parse_command(msg)
        if req is not None:
            result = self._command(req)
            self.ground.send(command_ack(req, result), to=addr)
            if result == ACCEPTED and req.command in (REQUEST_MESSAGE, GET_HOME_POSITION):
                msg_id = HOME_POSITION_ID if req.command == GET_HOME_POSITION else req.params[0]
                out = self._message(int(msg_id))
                if out is not None:
                    self.ground.send(out, to=addr)
            if result == ACCEPTED and req.command == DO_SET_MISSION_CURRENT:
                self.ground.send(self._message(MISSION_CURRENT_ID), to=addr)  # as the spec asks
            self._events()
            return
        if msg.get_type().startswith("PARAM_"):
            for out, peer in self.param_server.handle(msg, addr):
                self.ground.send(out, to=peer)  # peer None: every ground peer
            while self.param_server.events:
                self.say(self.param_server.events.pop(0), 4)
            return
        for out, peer in self.missions.handle(msg, addr, time.monotonic()):
            self.ground.send(out, to=peer)
        if msg.get_type() == "MISSION_SET_CURRENT" and 0 <= msg.seq < self.autopilot.n_items:
            self.autopilot.set_current(int(msg.seq))
        self._events()

    def _command(self, req: CommandRequest) -> int:
        """Carry out a command; its MAV_RESULT. Anything not listed is UNSUPPORTED."""
        ap, p = self.autopilot, req.params
        if not (math.isfinite(p[0]) and math.isfinite(p[1])):
            self.say(f"command {req.command} refused: param1 and param2 must be numbers", 4)
            return DENIED
        if req.command == ARM_DISARM:
            if p[0] == 1.0:
                return ap.arm()
            return ap.disarm() if p[0] == 0.0 else DENIED
        if req.command == DO_SET_MODE:
            if not int(p[0]) & CUSTOM_MODE_ENABLED:
                self.say("DO_SET_MODE needs a custom mode: 0 manual, 1 hold, 2 mission", 4)
                return DENIED
            return ap.set_mode(int(p[1]))
        if req.command == MISSION_START:
            return ap.start_mission(int(p[0]), int(p[1]))
        if req.command == DO_SET_MISSION_CURRENT:
            result = ap.set_current(int(p[0]))
            if result == ACCEPTED:
                self.missions.current = int(p[0])
            return result
        if req.command == SET_MESSAGE_INTERVAL:
            msg_id, interval_us = int(p[0]), p[1]
            if msg_id not in DEFAULT_RATES:
                return UNSUPPORTED
            if interval_us == 0.0:
                self.rates[msg_id] = DEFAULT_RATES[msg_id]
            elif interval_us < 0.0:
                self.rates[msg_id] = 0.0
            else:
                self.rates[msg_id] = 1e6 / interval_us
            return ACCEPTED
        if req.command == REQUEST_MESSAGE:
            if int(p[0]) not in _ONE_SHOT:
                return UNSUPPORTED
            # A state message before the first state (or NAV_CONTROLLER_OUTPUT while nothing is
            # followed) cannot be sent yet.
            return ACCEPTED if self._message(int(p[0])) is not None else TEMPORARILY_REJECTED
        if req.command == GET_HOME_POSITION:
            return ACCEPTED
        return UNSUPPORTED

    def _apply_param(self, param_id: str, value: float) -> str | None:
        """Take a new parameter value (None) or say why not; runs between control steps.

        The single-threaded loop handles ground messages between states, so a change always
        lands between two steps. Most gains go into the running law, keeping its memory; the
        fractional order and the guidance mode need a new controller, which only a disarmed
        vehicle may get.
        """
        old = self.params.gains
        try:
            new = self.params.set(param_id, value)
        except ParamError as exc:
            return str(exc)
        c = self.controller
        if needs_rebuild(old, new):
            if self.armed:
                return f"{param_id}: disarm to change it"
            self.controller = make_controller(method=c.method, gains=new, model=c.model, dt=c.dt)
        else:
            c.set_gains(new)
        self.params.gains = new
        self.say(f"{param_id} = {self.params.value(param_id):g}")
        if new.guidance.u_max_m_s != old.guidance.u_max_m_s:
            self.autopilot.set_limits(self.limits)  # the fastest a mission may ask
        if self.cfg.save_gains is not None:
            write_gains_overlay(self.cfg.save_gains, new)
        return None

    def _message(self, msg_id: int) -> Any:
        """A telemetry message built now (None when it needs a state not yet received)."""
        ap, home = self.autopilot, self.cfg.home
        if msg_id == HEARTBEAT_ID:
            return self._heartbeat()
        if msg_id == AUTOPILOT_VERSION_ID:
            return autopilot_version()
        if msg_id == HOME_POSITION_ID:
            return home_position(home.lat_deg, home.lon_deg, home.alt_m)
        if msg_id == MISSION_CURRENT_ID:
            # total: UINT16_MAX says "no mission" (0 would mean "not supported").
            return mission_current(ap.current, ap.n_items or 65535, ap.mission_state)
        if msg_id == SYS_STATUS_ID:
            return sys_status(healthy=self.watchdog.last_heard is not None
                              and not self.watchdog.lost)  # fmt: skip
        s = self._latest
        if s is None:
            return None
        if msg_id == NAV_CONTROLLER_OUTPUT_ID:
            if self._eta_d is None:
                return None
            target = self.autopilot.next_point()
            d = (target - s.eta[:3]) if target is not None else np.zeros(3)
            return nav_controller_output(s.eta, self._eta_d, float(np.hypot(d[0], d[1])),
                                         float(np.arctan2(d[1], d[0])))  # fmt: skip
        if msg_id == GLOBAL_POSITION_INT_ID:
            lat, lon = home.global_of(float(s.eta[0]), float(s.eta[1]))
            return global_position_int(s, lat, lon, home.alt_m)
        att, pos = encode_state(s)
        return att if msg_id == ATTITUDE_ID else pos

    def _telemetry(self, now: float) -> None:
        if not self.ground.peers:
            return
        for msg_id, hz in self.rates.items():
            if hz <= 0.0 or now - self._last_sent.get(msg_id, -math.inf) < 1.0 / hz:
                continue
            out = self._message(msg_id)
            if out is not None:
                self._last_sent[msg_id] = now
                self.ground.send(out)

    def _events(self) -> None:
        """STATUSTEXT for what the mission server and the autopilot did; keep the store."""
        changed = False
        while self.missions.events:
            event = self.missions.events.pop(0)
            if event.startswith(("mission of", "mission cleared")):
                changed = True
            self.say(event, 4 if event.startswith("upload refused") else 6)
        if changed:
            self.autopilot.set_mission(self.missions.mission)
            if self.cfg.mission_store is not None:
                store = self.cfg.mission_store
                store.parent.mkdir(parents=True, exist_ok=True)
                write_wpl(store, list(self.missions.mission))  # atomic: written aside, renamed
        ap = self.autopilot
        while ap.events:
            severity, text = ap.events.pop(0)
            self.say(text, severity)
        while ap.reached:
            self.ground.send(mission_item_reached(ap.reached.pop(0)))
        self.missions.current = ap.current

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

    # -- vehicle link ---------------------------------------------------------------------------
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
        following = False
        if not finite:
            self.invalid_states += 1
            if self.invalid_states == 1 or self.invalid_states % 100 == 0:
                self.say(f"invalid state at t = {t_ms / 1000:.2f} s: safe output "
                         f"({self.invalid_states} so far)", severity=3)  # fmt: skip
        else:
            self._latest = state
            ref = self.autopilot.step(t_ms / 1000.0, state.eta)
            self._eta_d = None if ref is None else ref.eta_d
            if ref is not None:
                following = True
                if self.autopilot.fresh:
                    self.autopilot.fresh = False
                    self.controller.reset()  # the law's memory belongs to the old reference
                    if self.tap.enabled:
                        t = t_ms / 1000.0
                        self.tap.path(self.controller.method, self.autopilot.path_ahead(t))
                eta_d = ref.eta_d
                try:
                    self.controller.step_into(ref, state.eta, state.nu, row)
                except (ValueError, ArithmeticError) as exc:  # e.g. a singular attitude
                    row[:] = 0.0
                    finite = False
                    self.say(f"control law failed at t = {t_ms / 1000:.2f} s: {exc}; safe "
                             "output", severity=2)  # fmt: skip
        a, b = OUT_SLICES["command"]
        answer = encode_command(
            CommandSample(us_of_ms(t_ms), row[a:b].copy(), self.armed and finite, self.cfg.lockstep)
        )
        due = self._pace_due(t_ms, following)
        if due is None:
            self.vehicle.send(answer)
            self._last_answer = (t_ms, answer)
        else:
            self._deferred = (due, t_ms, answer)
        if self.cfg.flight_log is not None or self.tap.enabled:
            full = np.concatenate([[t_ms / 1000.0], state.eta, eta_d, state.nu, row])
            if self.cfg.flight_log is not None:
                self._rows.append(full)
            if self.tap.enabled:
                self._tap_rows.append(full)
                if self._tap_clock.due(t_ms / 1000.0):
                    self._send_block()

    def _send_block(self) -> None:
        """The rows since the last block, to the telemetry tap in one go."""
        if not self._tap_rows:
            return
        cols = _columns(np.array(self._tap_rows))
        self._tap_rows.clear()
        out = np.column_stack([cols[k] for k in OUT_SLICES])
        self.tap.rows(self.controller.method, cols["t"], cols["eta"], cols["eta_d"], cols["nu"],
                      out)  # fmt: skip

    def _pace_due(self, t_ms: int, following: bool) -> float | None:
        """Wall time at which to answer state ``t_ms``, or None to answer now (see docstring)."""
        if following or not self.cfg.lockstep:
            self._pace = None
            return None
        now = time.monotonic()
        if self._pace is None or t_ms < self._pace[1]:
            self._pace = (now, t_ms)
        due = self._pace[0] + (t_ms - self._pace[1]) / 1000.0
        return due if due > now else None

    def _finish(self) -> None:
        if self.tap.enabled:
            self._send_block()
            self.tap.close()
        if self.cfg.flight_log is not None:
            write_flight_log(self.cfg.flight_log, np.array(self._rows).reshape(-1, _WIDTH))
            print(f"auv-controller: wrote {len(self._rows)} rows to {self.cfg.flight_log}",
                  file=self.log, flush=True)  # fmt: skip
        self.close()

    def close(self) -> None:
        self.vehicle.close()
        self.ground.close()


_WIDTH = sum(FLIGHT_LOG.values())


def write_flight_log(path: Path, rows: FloatArray) -> None:
    """Named arrays (NPZ) or one CSV with a header, written atomically."""
    if path.suffix.lower() == ".csv":
        header = []
        for name, width in FLIGHT_LOG.items():
            header += [name] if width == 1 else [f"{name}_{i}" for i in range(width)]
        write_atomic(path, csv_text(rows, header))
    else:
        write_atomic(path, npz_bytes(_columns(rows)))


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
