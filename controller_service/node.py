"""The controller process: the control law between the vehicle link and the ground link.

Vehicle link (its per-cycle messages on the precompiled codec, auv_core/link/fastcodec.py; the
answer cache keeps each answer's fields, packed again with the link's next sequence number on a
resend; the ground link's housekeeping runs at most every ``HOUSEKEEPING_S``, not at every
exchange): it sends HEARTBEAT to the simulator (so the simulator learns where to answer), and
for every state (ATTITUDE + LOCAL_POSITION_NED with the same time_boot_ms) it sends exactly one
HIL_ACTUATOR_CONTROLS echoing that time. The link is a connected socket: the kernel drops what
does not come from the simulator's address, and states from another system/component id than
the first heard are ignored and counted. A state it has already answered (a resend, or a
duplicate or late copy from a lossy link) gets its cached answer again without stepping the law
(the last ``ANSWER_CACHE`` answers are kept); an older state it never answered is dropped, so
the law only ever steps forward in time and lockstep runs are repeatable bit for bit.

Simulator sessions: a state at a time already answered but with another content, a state more
than ``SESSION_BACKSTEP_MS`` older than the newest answered, or a simulator HEARTBEAT with a new
session number (its ``custom_mode``) is a new simulator session: the law's memory is reset
(integrals, filters, fractional history, adaptive estimates), the autopilot holds instead of
jumping a mission's reference back (autopilot.py ``new_session``), and a STATUSTEXT says so.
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
with the real mode and state; the mission protocol (auv_core/link/mission_server.py), whose typed
changes (a new or cleared mission, a new current item) go to the autopilot, the one owner of
the current item, which answers MISSION_SET_CURRENT with its MISSION_CURRENT; commands with
COMMAND_ACK (controller_service/autopilot.py holds the modes); telemetry streams at wall-clock
rates, each settable with SET_MESSAGE_INTERVAL or sent once with REQUEST_MESSAGE; STATUSTEXT
for every event; PING and TIMESYNC requests answered to their sender (codec.link_answer).

Access on the ground link (auv_core/link/access.py): a message addressed to another system or
component is ignored (and counted). With ``signing_key`` every frame the controller sends is
signed, and a write (a command other than a request for a message, a mission upload, clear or
set-current, a PARAM_SET) that is not signed with the key is refused: unsigned, wrongly
signed, replayed and MAVLink 1 frames alike (auv_core/link/signing.py). The sender is answered
(COMMAND_ACK DENIED, MISSION_ACK DENIED, or PARAM_ERROR PERMISSION_DENIED with the unchanged
PARAM_VALUE) and told why, except
for a replay, which is dropped unanswered (it may be the link's own late copy of a frame that
was answered); reads stay open to every station. What a sender triggers beyond its one
reply is rate-limited per sender: the STATUSTEXT its requests cause (``TEXT_PER_S``) and full
parameter lists; the mission server limits the uploads it starts. The counts are printed at
exit.

The node keeps the loop, its sockets and pacing, the vehicle exchange and the routing; what it
routes to lives beside it: commands in controller_service/commands.py, PARAM_SET in
param_apply.py, the messages and their streams in streams.py, the stored mission in
mission_store.py, the flight log in flight_log.py.

The simulator's instruments (SCALED_PRESSURE, BATTERY_STATUS from its ids) are decoded once and
kept as the latest reading (streams.Instruments), which the ground streams relay with the
controller's ids. Each battery report goes through the low-battery failsafe
(controller_service/failsafe.py): below BAT_LOW_THR the autopilot returns to launch, below
BAT_CRIT_THR it surfaces, each said once (STATUSTEXT, critical severity).
"""

from __future__ import annotations

import math
import signal
import sys
import time
from collections import Counter, OrderedDict
from dataclasses import dataclass, replace
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.link.access import RateLimit, addressed_to, is_write
from auv_core.link.codec import (
    CommandSample,
    StateSample,
    command_fields,
    decode_battery,
    decode_pressure,
    link_answer,
    mission_item_reached,
    state_of_fields,
    statustext_chunks,
    us_of_ms,
)
from auv_core.link.commands import ACCEPTED, DENIED, command_ack, parse_command
from auv_core.link.endpoint import Address, Endpoint, Watchdog, auth_of, source_of
from auv_core.link.fastcodec import (
    ATTITUDE_ID,
    LOCAL_POSITION_NED_ID,
    Frame,
    pack_hil_actuator_controls,
)
from auv_core.link.mission_server import (
    CurrentSet,
    MissionChange,
    MissionReplaced,
    MissionServer,
)
from auv_core.link.param_protocol import PERMISSION_DENIED, ParamServer, param_id_of
from auv_core.link.signing import Auth, LinkSigning, SigningKey
from auv_core.mission.items import MissionItem, Refusal
from auv_core.mission.path import MissionPath
from auv_core.mission.planner import DEFAULT_HOME, Home, MissionLimits
from auv_core.trajectories import Reference
from controller_service.autopilot import Autopilot
from controller_service.commands import command_replies, command_result
from controller_service.controller import N_OUT, OUTPUT
from controller_service.failsafe import BatteryFailsafe, FailsafeAction, ReturnToLaunch
from controller_service.flight_log import FLIGHT_LOG, open_flight_log, send_block
from controller_service.mission_store import MissionStore, progress_of, upload_refusal
from controller_service.param_apply import LiveGains, limits_of
from controller_service.streams import (
    MISSION_CURRENT_ID,
    Instruments,
    Streams,
    build_message,
    heartbeat_of,
)
from controller_service.telemetry import BlockClock, actuator_limits, make_tap

SYSID, COMPID = 1, 1
GROUND_PEER_TIMEOUT_S = 10.0
TEXT_PER_S, TEXT_BURST = 2.0, 10.0  # STATUSTEXT a ground peer's requests may cause
LISTS_PER_S, LISTS_BURST = 1.0, 5.0  # full parameter lists a ground peer may ask for
ANSWER_CACHE = 2000  # answers kept for resends and late duplicates (20 s at 100 Hz)
SESSION_BACKSTEP_MS = 1000  # a state this much older than the newest: the simulator restarted
HOUSEKEEPING_S = 0.002  # the ground link's poll, mission ticks, telemetry: at most this often
_LOG_T, _LOG_ETA, _LOG_ETA_D, _LOG_NU = (FLIGHT_LOG[f] for f in ("t", "eta", "eta_d", "nu"))
_LOG_OUT = slice(FLIGHT_LOG.size - N_OUT, FLIGHT_LOG.size)  # the law's output row, last
_NO_REFERENCE = np.full(6, np.nan)  # the flight log's eta_d while nothing is followed
_NO_REFERENCE.flags.writeable = False
#: An answer as sent: HIL_ACTUATOR_CONTROLS' (time_usec, controls, mode, flags).
Answer = tuple[int, list[float], int, int]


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
    signing_key: SigningKey | None = None  # sign the ground link; refuse unsigned writes


class ControllerNode:
    def __init__(self, cfg: NodeConfig, controller: Any, log: Any = sys.stderr) -> None:
        self.cfg, self.log = cfg, log
        self.vehicle = Endpoint.connect(cfg.vehicle, sysid=cfg.sysid, compid=COMPID)
        signing = LinkSigning(cfg.signing_key) if cfg.signing_key is not None else None
        self.ground = Endpoint.listen(cfg.ground, sysid=cfg.sysid, compid=COMPID,
                                      signing=signing)  # fmt: skip
        self.refused: Counter[str] = Counter()  # ground messages refused or ignored, by reason
        self._texts = RateLimit[Address](per_s=TEXT_PER_S, burst=TEXT_BURST)
        self._lists = RateLimit[Address](per_s=LISTS_PER_S, burst=LISTS_BURST)
        self._trigger: Address | None = None  # the ground peer whose message is being handled
        self.watchdog = Watchdog(cfg.link_timeout_s)
        self.stop = False
        self._pending: dict[int, dict[int, tuple[Any, ...]]] = {}  # t_ms -> halves by id
        self._log = open_flight_log(cfg.flight_log)  # streamed; nothing kept without a path
        # t_ms -> (the state's content, the answer sent), oldest first (module docstring).
        self._answers: OrderedDict[int, tuple[bytes, Answer]] = OrderedDict()
        self._newest: int | None = None  # the newest state answered in this session
        self._sim_ids: tuple[int, int] | None = None  # the simulator's system/component id
        self._sim_session: int | None = None  # the session number of its HEARTBEAT
        self.duplicate_states = 0  # answered again from the cache
        self.late_states = 0  # older than the newest answered, never answered: dropped
        self.foreign_states = 0  # from another system/component id than the simulator's
        self.sessions = 0  # simulator sessions after the first
        self._row = np.zeros(N_OUT)
        self._full = np.empty(FLIGHT_LOG.size)  # the flight-log row, filled in place
        self._last_hb = -math.inf
        self.invalid_states = 0
        self._text_id = 0
        self.store = MissionStore(cfg.mission_store)
        stored = self.store.load(log)
        self.missions = MissionServer(mission=stored, check=self._check_upload)
        self.autopilot = Autopilot(home=cfg.home, mission=stored, scenario=cfg.scenario,
                                   autostart=cfg.autostart,
                                   limits=limits_of(controller))  # fmt: skip
        self._stored_current = progress_of(stored)
        self.autopilot.restore_progress(self._stored_current)
        self._restored: str | None = None  # said to the ground until armed
        if stored and not self.autopilot.armed:
            self._restored = (
                f"restarted: mission of {len(stored)} items restored at item "
                f"{self.autopilot.current}; disarmed, arm and start it to resume"
            )
            print(f"auv-controller: {self._restored}", file=log, flush=True)
        self._restored_due = -math.inf
        self._restored_items = self.autopilot.items
        self.tap = make_tap(cfg.rerun, runs=[controller.method], recording_id=cfg.recording_id,
                            limits=actuator_limits(controller.model), log=log,
                            hz=cfg.rerun_hz)  # fmt: skip
        self._tap_rows: list[FloatArray] = []
        self._tap_clock = BlockClock()
        self.live_gains = LiveGains(controller, autopilot=self.autopilot,
                                    save_gains=cfg.save_gains, say=self.say)  # fmt: skip
        self.param_server = ParamServer(self.live_gains.params, self.live_gains.apply,
                                        sysid=cfg.sysid, compid=COMPID)  # fmt: skip
        self.streams = Streams()
        self.instruments = Instruments()  # the simulator's latest readings
        self.failsafe = BatteryFailsafe()
        self._latest: StateSample | None = None
        self._eta_d: FloatArray | None = None  # the reference of the latest state, if followed
        self._deferred: tuple[float, int, Answer] | None = None  # (due wall time, t_ms, answer)
        self._housekeeping_due = -math.inf
        self._pace: tuple[float, int] | None = None  # (wall, t_ms) where pacing began

    @property
    def armed(self) -> bool:
        return self.autopilot.armed

    @property
    def controller(self) -> Any:
        """The running controller; a PARAM_SET may replace it (param_apply.LiveGains)."""
        return self.live_gains.controller

    @property
    def limits(self) -> MissionLimits:
        """What a mission may ask: the vehicle file's [operating] table and GDN_UMAX now."""
        return limits_of(self.controller)

    def _check_upload(self, items: tuple[MissionItem, ...]) -> Refusal | None:
        """The mission server's check of an upload, against the limits of now."""
        return upload_refusal(items, home=self.cfg.home, limits=self.limits, store=self.store)

    def say(self, text: str, severity: int = 6, *, to: Address | None = None) -> None:
        """Report an event: the log, the tap, and STATUSTEXT to every ground peer (or ``to``).

        What a ground peer's message causes is rate-limited per that peer (TEXT_PER_S)."""
        cause = to or self._trigger
        if cause is not None:
            if not self._texts.allow(cause, time.monotonic()):
                return
            suppressed = self._texts.take_refused(cause)
            if suppressed:
                print(f"auv-controller: {suppressed} reports caused by {cause[0]}:{cause[1]} "
                      "were not sent (rate limit)", file=self.log, flush=True)  # fmt: skip
        print(f"auv-controller: {text}", file=self.log, flush=True)
        if self.tap.enabled:
            t = self._latest.t_ms / 1000.0 if self._latest is not None else 0.0
            level = "ERROR" if severity <= 3 else "WARN" if severity == 4 else "INFO"
            self.tap.event(self.controller.method, t, text, level)
        self._text_id = self._text_id % 65535 + 1
        self.ground.send_many(statustext_chunks(text, severity, self._text_id), to=to)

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
        signed = " (signed: writes need the key)" if self.ground.signing is not None else ""
        print(
            f"auv-controller: vehicle link to {self.cfg.vehicle[0]}:{self.cfg.vehicle[1]}, "
            f"ground link on {g[0]}:{g[1]}{signed}, {'armed' if self.armed else 'disarmed'}",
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
                hb = heartbeat_of(self.autopilot)
                self.vehicle.send(hb)
                self.ground.send(hb)
            wait = 0.005
            if self._deferred is not None:
                wait = min(wait, max(0.0, self._deferred[0] - time.monotonic()))
            for msg, _addr in self.vehicle.poll(wait, compiled=True):
                self._vehicle_message(msg)
            if self._deferred is not None and time.monotonic() >= self._deferred[0]:
                answer = self._deferred[2]
                self._deferred = None
                self._send_answer(answer)
            now = time.monotonic()
            if now >= self._housekeeping_due:
                self._housekeeping_due = now + HOUSEKEEPING_S
                self._housekeeping()

    def _housekeeping(self) -> None:
        """The ground link and what runs on the wall clock, on its own schedule (at most every
        HOUSEKEEPING_S, not every lockstep exchange)."""
        for msg, addr in self.ground.poll(0.0):
            self._ground_message(msg, addr)
        now = time.monotonic()
        for out, peer in self.missions.tick(now):
            self.ground.send(out, to=peer)
        self._keep_progress(now)  # stored before "reached item" is said: a kill after the
        self._events()  # line finds the progress on disk
        self._telemetry(now)
        # Ground stations send HEARTBEAT at 1 Hz; one silent for this long has gone.
        for gone in self.ground.forget_silent(now, GROUND_PEER_TIMEOUT_S):
            for limit in (self._texts, self._lists, self.missions.starts):
                limit.forget(gone)  # what a sender was allowed is not kept for ever
        if self.watchdog.check(time.monotonic()):
            self.say("vehicle link lost: no state for "
                     f"{self.cfg.link_timeout_s:g} s", severity=2)  # fmt: skip
            self._log.flush()  # no row is coming: the ones held go to disk now

    # -- ground link ----------------------------------------------------------------------------
    def _ground_message(self, msg: Any, addr: Address) -> None:
        """Route one ground message, once it is for us and, if it writes, allowed to."""
        if not addressed_to(msg, self.cfg.sysid, COMPID):
            self.refused["addressed to another system or component"] += 1
            return
        auth = auth_of(msg)
        if is_write(msg) and auth is not None and auth is not Auth.SIGNED:
            if auth is Auth.REPLAYED:
                # An attack or the link's own duplicate or late copy: the station that signed
                # it has its answer already, so this one gets none.
                self.refused["replayed writes (not answered)"] += 1
                return
            self._refuse_write(msg, addr, auth.value)
            return
        if msg.get_type() == "PARAM_REQUEST_LIST" and not self._lists.allow(addr, time.monotonic()):
            self.refused["parameter lists over the rate limit"] += 1
            return
        self._events()  # what happened before this message is not its sender's doing
        self._trigger = addr
        try:
            self._dispatch(msg, addr)
        finally:
            self._trigger = None

    def _refuse_write(self, msg: Any, addr: Address, why: str) -> None:
        """Answer a write that signing refuses, to its sender only, and count it."""
        kind = msg.get_type()
        self.refused[f"{why} writes"] += 1
        req = parse_command(msg)
        if req is not None:
            self.ground.send(command_ack(req, DENIED), to=addr)
        elif kind == "PARAM_SET":
            for out, peer in self.param_server.refuse(msg, addr, PERMISSION_DENIED):
                self.ground.send(out, to=peer)
        else:
            for out, peer in self.missions.refuse(msg, addr):
                self.ground.send(out, to=peer)
        what = f"{kind} {param_id_of(msg)}" if kind == "PARAM_SET" else kind
        self.say(f"{what} refused: {why}; this vehicle takes only writes signed with its key",
                 4, to=addr)  # fmt: skip

    def _dispatch(self, msg: Any, addr: Address) -> None:
        req = parse_command(msg)
        if req is not None:
            result = command_result(req, autopilot=self.autopilot, streams=self.streams,
                                    message=self._message, say=self.say)  # fmt: skip
            self.ground.send(command_ack(req, result), to=addr)
            if result == ACCEPTED:
                for out in command_replies(req, self._message):
                    self.ground.send(out, to=addr)
            self._events()
            return
        basic = link_answer(msg, time.monotonic_ns())  # PING, TIMESYNC
        if basic is not None:
            self.ground.send(basic, to=addr)
            return
        if msg.get_type().startswith("PARAM_"):
            for out, peer in self.param_server.handle(msg, addr):
                self.ground.send(out, to=peer)  # peer None: every ground peer
            while self.param_server.events:
                self.say(self.param_server.events.pop(0), 4)
            return
        handled = self.missions.handle(msg, addr, time.monotonic())
        for out, peer in handled.out:
            self.ground.send(out, to=peer)
        for change in handled.changes:
            self._mission_change(change, addr)
        self._events()

    def _mission_change(self, change: MissionChange, addr: Address) -> None:
        """Hand what the mission protocol changed to the autopilot (and the store)."""
        if isinstance(change, CurrentSet):
            self.autopilot.set_current(change.seq)
            # The spec's answer, from the owner: the item, the mission's length and state.
            self.ground.send(self._message(MISSION_CURRENT_ID), to=addr)
            return
        items = change.items if isinstance(change, MissionReplaced) else ()  # or MissionCleared
        self.autopilot.set_mission(items)
        self.store.save(items)

    def _keep_progress(self, now: float) -> None:
        """Store the current item when it moves; until armed after a restart, tell the ground
        every 10 s that the mission was restored and needs arming."""
        ap = self.autopilot
        if ap.current != self._stored_current and ap.items:
            self._stored_current = ap.current
            try:
                self.store.save_progress(ap.items, ap.current)
            except (OSError, ValueError) as exc:  # MissionFileError: unwritable; fly on
                self.say(f"mission progress not stored: {exc}", severity=4)
        if self._restored is not None:
            if ap.armed or ap.items is not self._restored_items:  # armed, or a new mission
                self._restored = None
            elif self.ground.peers and now >= self._restored_due:
                self._restored_due = now + 10.0
                self.say(self._restored, severity=4)

    def _message(self, msg_id: int) -> Any:
        """A telemetry message built now (None when it needs a state not yet received)."""
        return build_message(msg_id, autopilot=self.autopilot, home=self.cfg.home,
                             watchdog=self.watchdog, latest=self._latest,
                             eta_d=self._eta_d, instruments=self.instruments)  # fmt: skip

    def _telemetry(self, now: float) -> None:
        if not self.ground.peers:
            return
        for out in self.streams.due(now, self._message):
            self.ground.send(out)

    def _events(self) -> None:
        """STATUSTEXT for what the mission server and the autopilot did; MISSION_ITEM_REACHED."""
        while self.missions.events:
            severity, text = self.missions.events.pop(0)
            self.say(text, severity)
        while self.store.events and self.ground.peers:  # a boot problem waits for a listener
            severity, text = self.store.events.pop(0)
            self.say(text, severity)
        ap = self.autopilot
        while ap.events:
            severity, text = ap.events.pop(0)
            self.say(text, severity)
        while ap.reached:
            self.ground.send(mission_item_reached(ap.reached.pop(0)))

    # -- vehicle link ---------------------------------------------------------------------------
    def _vehicle_message(self, msg: Any) -> None:
        """One message from the simulator: a state's half (a fastcodec Frame), its HEARTBEAT or
        an instrument's reading (pymavlink's)."""
        if type(msg) is Frame:
            if msg.msgid in (ATTITUDE_ID, LOCAL_POSITION_NED_ID) and self._from_simulator(msg):
                self._state_half(msg.msgid, msg.fields)
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self._simulator_hello(int(msg.custom_mode))
            return
        if kind not in ("SCALED_PRESSURE", "BATTERY_STATUS") or not self._from_simulator(msg):
            return
        if kind == "SCALED_PRESSURE":
            self.instruments.pressure = decode_pressure(msg)
            return
        self._battery(msg)

    def _from_simulator(self, msg: Any) -> bool:
        """Whether ``msg`` comes from the simulator's ids (the first heard); else counted."""
        ids = source_of(msg)
        if self._sim_ids is None:
            self._sim_ids = ids
        elif ids != self._sim_ids:
            self.foreign_states += 1
            return False
        return True

    def _state_half(self, msgid: int, fields: tuple[Any, ...]) -> None:
        """ATTITUDE or LOCAL_POSITION_NED (fields in declared order); a state once both
        halves of one time_boot_ms have come."""
        if self.watchdog.heard(time.monotonic()):
            self.say("vehicle link back")
        t_ms = int(fields[0])
        slot = self._pending.setdefault(t_ms, {})
        slot[msgid] = fields
        if len(slot) < 2:
            return
        del self._pending[t_ms]
        for old in [k for k in self._pending if k < t_ms]:
            del self._pending[old]  # halves of states that will never complete
        self._state(t_ms, state_of_fields(slot[ATTITUDE_ID], slot[LOCAL_POSITION_NED_ID]))

    def _battery(self, msg: Any) -> None:
        """A battery report: kept with its charge state, and judged by the failsafe."""
        reading = decode_battery(msg)
        levels = self.controller.gains.battery
        state, due = self.failsafe.judge(reading.remaining, low=levels.low_fraction,
                                         critical=levels.critical_fraction)  # fmt: skip
        self.instruments.battery = replace(reading, charge_state=state)
        for action in due:
            self._failsafe(action)

    def _failsafe(self, action: FailsafeAction) -> None:
        """Carry out a failsafe action through the autopilot, and say so (once: the failsafe
        latches)."""
        rtl = isinstance(action, ReturnToLaunch)
        result = (self.autopilot.return_to_launch if rtl else self.autopilot.surface)(action.why)
        what = "returning to launch" if rtl else "surfacing"
        done = "" if result == ACCEPTED else f" refused (MAV_RESULT {result})"
        self.say(f"{action.why}: {what}{done}", severity=2)
        self._events()

    def _simulator_hello(self, session: int) -> None:
        """The simulator's HEARTBEAT: a new session number is a new simulator session."""
        if self._sim_session is not None and session != self._sim_session:
            self._new_session("a new hello")
        self._sim_session = session

    def _state(self, t_ms: int, state: StateSample) -> None:
        """A complete state: answered from the cache, dropped, or answered by a law step."""
        key = state.eta.tobytes() + state.nu.tobytes()
        cached = self._answers.get(t_ms)
        if cached is not None and cached[0] == key:
            self.duplicate_states += 1
            if self._deferred is None or self._deferred[1] != t_ms:  # else it goes when due
                self._send_answer(cached[1])  # a resend: the same answer again
            return
        if cached is not None:
            self._new_session(f"another state at t = {t_ms / 1000:.2f} s")
        elif self._newest is not None and t_ms <= self._newest:
            if t_ms >= self._newest - SESSION_BACKSTEP_MS:
                self.late_states += 1  # overtaken on the link: its moment has passed
                return
            self._new_session(f"time went back from {self._newest / 1000:.2f} s to "
                              f"{t_ms / 1000:.2f} s")  # fmt: skip
        self._newest = t_ms
        self._answer(t_ms, state, key)

    def _new_session(self, why: str) -> None:
        """Forget the old simulator session: its answers, its pacing, the law's memory."""
        self.sessions += 1
        self._answers.clear()
        self._pending.clear()
        self._newest, self._deferred, self._pace = None, None, None
        self._sim_session = None  # the new one's HEARTBEAT tells its number (no second reset)
        self.controller.reset()
        self.autopilot.new_session()
        self.failsafe.reset()
        self.instruments = Instruments()
        self.say(f"new simulator session ({why}): control law reset", severity=4)
        self._events()

    def _answer(self, t_ms: int, state: StateSample, key: bytes) -> None:
        # Finite values of float32 origin sum to a finite float; a NaN or infinity does not.
        finite = math.isfinite(sum(state.eta.tolist()) + sum(state.nu.tolist()))
        row = self._row
        row[:] = 0.0
        eta_d = _NO_REFERENCE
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
        command = row[OUTPUT["command"]].copy()
        self.instruments.throttle = float(command[0])
        answer = command_fields(
            CommandSample(us_of_ms(t_ms), command, self.armed and finite, self.cfg.lockstep)
        )
        due = self._pace_due(t_ms, following)
        if due is None:
            self._send_answer(answer)
        else:
            self._deferred = (due, t_ms, answer)
        self._answers[t_ms] = (key, answer)
        if len(self._answers) > ANSWER_CACHE:
            self._answers.popitem(last=False)
        if self.cfg.flight_log is not None or self.tap.enabled:
            full = self._full  # the log copies it into its block; the tap keeps a copy
            full[_LOG_T], full[_LOG_ETA], full[_LOG_ETA_D] = t_ms / 1000.0, state.eta, eta_d
            full[_LOG_NU], full[_LOG_OUT] = state.nu, row
            if self.cfg.flight_log is not None:
                self._log.append(full)
            if self.tap.enabled:
                self._tap_rows.append(full.copy())
                if self._tap_clock.due(t_ms / 1000.0):
                    self._send_block()

    def _send_answer(self, answer: Answer) -> None:
        """HIL_ACTUATOR_CONTROLS to the simulator (precompiled codec; a resend of a cached
        answer gets the link's next sequence number, as every frame does)."""
        self.vehicle.send_compiled(((pack_hil_actuator_controls, answer),))

    def _send_block(self) -> None:
        """The rows since the last block, to the telemetry tap in one go."""
        if not self._tap_rows:
            return
        send_block(self.tap, self.controller.method, self._tap_rows)
        self._tap_rows.clear()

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
        refused = dict(self.refused)
        if self._texts.total_refused:
            refused["reports not sent (rate limit)"] = self._texts.total_refused
        if refused:
            what = ", ".join(f"{n} {why}" for why, n in sorted(refused.items()))
            print(f"auv-controller: ground link refused or ignored: {what}", file=self.log,
                  flush=True)  # fmt: skip
        print(f"auv-controller: vehicle link: {self.duplicate_states} duplicate states answered "
              f"again, {self.late_states} late ones dropped, {self.foreign_states} messages "
              f"from other system ids ignored; {self.sessions} simulator restarts",
              file=self.log, flush=True)  # fmt: skip
        if self.tap.enabled:
            self._send_block()
            self.tap.close()
        self._log.close()
        if self.cfg.flight_log is not None:
            print(f"auv-controller: wrote {self._log.rows} rows to {self.cfg.flight_log}",
                  file=self.log, flush=True)  # fmt: skip
        self.close()

    def close(self) -> None:
        self.vehicle.close()
        self.ground.close()
