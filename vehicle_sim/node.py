"""The simulator process: the plant behind a MAVLink vehicle link (DESIGN.md §4).

Lockstep: publish the state at t_k, wait for the HIL_ACTUATOR_CONTROLS that echoes t_k, step,
repeat, as fast as the two processes can exchange messages. The state is resent every
``resend_s`` while no reply comes; until a controller has answered once the simulator waits
(simulated time stands still, so a controller that is slow to start changes nothing); once one
has answered, a silence longer than ``stale_s`` of wall time puts the plant on the safe output
(zero thrust, rudder and moving masses centred) and the simulator carries on at wall-clock pace,
one period per period, until the controller answers again. Real time: the same exchange paced
by the wall clock; the last command is held, and goes to the safe output when it is older than
``stale_s``. SIGINT and SIGTERM end the run cleanly and close the truth log; it is streamed
in batches as the run goes (vehicle_sim/truthlog.py), so even a SIGKILL leaves all but its
last half second.

One controller session (auv_core/link/binding.py): the simulator serves the sender of the first
valid hello (a controller's HEARTBEAT), or only the one configured (``controller``,
``controller_sysid``); it sends states, heartbeats and STATUSTEXT to that peer alone and
applies only its commands. Every other sender is ignored and counted (``--stats-json``, and a
line on stderr every few seconds while it goes on). A bound controller silent for
``rebind_s`` is released, so that a restarted one can take the vehicle back.

Late replies (real time): the command applied over a period is the newest reply received by
the end of it that answers a tick not older than the last one applied; a reply that misses its
own period is applied over the next one (counted, ``late_replies``) rather than thrown away.
The truth log's ``cmd_state_t`` says which state each applied command answered (NaN: the safe
output), so its age is ``t - cmd_state_t``. Each run announces itself with a session number
in its HEARTBEAT (``custom_mode``), so that a controller can tell a restarted simulator.

Instruments: with the state at the start of a period the simulator sends, to the same peer,
the depth sensor's SCALED_PRESSURE every 1 / ``[depth_sensor] rate_hz`` of simulated time
(vehicle_sim/depth_sensor.py, its noise drawn from a generator seeded with ``seed``) and the
battery's BATTERY_STATUS every ``battery.REPORT_PERIOD_S`` (vehicle_sim/battery.py: the energy
the propeller, the actuators and the hotel load drew up to that state). They change nothing the
plant does: lockstep runs stay repeatable bit for bit.

The per-cycle frames go through the precompiled codec (auv_core/link/fastcodec.py, issue 16):
the state is packed with ``Endpoint.send_compiled`` and the replies read with
``poll(compiled=True)``, on the endpoint's one sequence counter; heartbeats, STATUSTEXT and the
instruments stay pymavlink's. ``--stats-json`` gives the lockstep cycle's wall time as a mean
(``cycle_us``) and as percentiles (``cycle_us_p50/p90/p99``) of the periods after the first
``WARMUP_S`` of simulated time (at most half the run).
"""

from __future__ import annotations

import json
import math
import secrets
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from auv_core.files import write_atomic
from auv_core.kinematics import FloatArray, SingularAttitudeError
from auv_core.link.binding import PeerBinding
from auv_core.link.codec import (
    command_of_fields,
    encode_battery,
    encode_pressure,
    heartbeat,
    ms_of,
    state_fields,
    statustext,
    us_of_ms,
)
from auv_core.link.endpoint import Address, Endpoint
from auv_core.link.fastcodec import (
    HIL_ACTUATOR_CONTROLS_ID,
    Frame,
    pack_attitude,
    pack_local_position_ned,
)
from auv_core.percentiles import Percentiles
from auv_core.vehicle import VehicleParams
from vehicle_sim import battery, depth_sensor, plant
from vehicle_sim.disturbances import Disturbance
from vehicle_sim.truthlog import TRUTH, open_truth_log

SAFE_COMMAND = np.zeros(4)
SYSID, COMPID = 1, 200  # the simulated vehicle's hardware, not the autopilot (1/1)
MAV_STATE_ACTIVE = 4
WARMUP_S = 10.0  # simulated seconds left out of the cycle percentiles (at most half the run)


@dataclass(frozen=True)
class SimConfig:
    listen: Address
    params: VehicleParams
    disturbance: Disturbance
    initial_eta: tuple[float, ...]
    lockstep: bool
    dt: float  # integration step (s)
    control_rate_hz: float
    duration_s: float
    truth_log: Path | None
    stats_json: Path | None = None
    resend_s: float = 0.05
    stale_s: float = 0.5
    controller: Address | None = None  # the one controller address to serve, if configured
    controller_sysid: int | None = None  # the one controller system id to serve, if configured
    rebind_s: float = 3.0  # a bound controller silent this long may be replaced
    seed: int = 0  # of the depth sensor's noise


class SimNode:
    """Owns the socket, the clock and the loop; the physics is vehicle_sim.plant."""

    def __init__(self, cfg: SimConfig, log: Any = sys.stderr) -> None:
        self.cfg = cfg
        self.log = log
        self.period = 1.0 / cfg.control_rate_hz
        self.n = round(cfg.duration_s / self.period)
        self.binding = PeerBinding(address=cfg.controller, sysid=cfg.controller_sysid,
                                   release_s=cfg.rebind_s)  # fmt: skip
        self.ep = Endpoint.listen(cfg.listen, sysid=SYSID, compid=COMPID)
        self.session = secrets.randbelow(2**31 - 1) + 1  # told in every HEARTBEAT
        self.stop = False
        self.truth = open_truth_log(cfg.truth_log, cfg.disturbance)  # counts rows without a file
        self.latency = Percentiles()
        self.period_err = Percentiles()
        self.cycle = Percentiles()  # lockstep: wall time per period, after WARMUP_S
        self.safe_events = 0
        self.late_replies = 0  # applied one period or more after the state they answer
        self.superseded_replies = 0  # a newer reply came before they could be applied
        self._answered = math.nan  # the state time the command being applied answered
        self._last_hb = -math.inf
        self._ignored_said = (0, -math.inf)  # (count, wall time) of the last stderr line
        self._first_reply: float | None = None  # lockstep timing starts at the first answer
        self._sensor_every = max(1, round(cfg.control_rate_hz / cfg.params.depth_sensor.rate_hz))
        self._battery_every = max(1, round(battery.REPORT_PERIOD_S * cfg.control_rate_hz))
        self._sensor_rng = np.random.default_rng([cfg.seed, 0xDE97])  # not the disturbance's
        self.battery = battery.BatteryState()
        self._power_W = cfg.params.battery.hotel_load_W  # over the last period
        self._row = np.empty(TRUTH.size)  # the truth-log row, filled in place

    def say(self, text: str) -> None:
        print(f"auv-sim: {text}", file=self.log, flush=True)
        self._send([statustext(text[:50])])

    def _send(self, msgs: list[Any]) -> None:
        """To the bound controller only: a stranger is sent nothing."""
        if self.binding.bound is not None:
            self.ep.send_many(msgs, to=self.binding.bound)

    def _poll(self, timeout: float) -> list[Any]:
        """The bound controller's messages among those arriving within ``timeout``."""
        mine = []
        for msg, addr in self.ep.poll(timeout, compiled=True):
            if self.binding.admit(msg, addr, time.monotonic()):
                mine.append(msg)
                if self.binding.changed:
                    self._last_hb = -math.inf  # greet it at once, before any state
                    print(f"auv-sim: controller session {self.binding.describe()}",
                          file=self.log, flush=True)  # fmt: skip
        if self.binding.ignored:
            self._report_ignored(time.monotonic())
        return mine

    def _signal(self, signum: int, frame: FrameType | None) -> None:
        del frame
        self.stop = True
        print(f"auv-sim: {signal.Signals(signum).name}, stopping", file=self.log, flush=True)

    def _heartbeat(self, now: float) -> None:
        if now - self._last_hb >= 1.0:
            self._last_hb = now
            # Parsers of senders silent for 10 s are dropped (nothing is sent to them anyway).
            self.ep.forget_silent(now, 10.0)
            self._send([heartbeat(armed=False, state=MAV_STATE_ACTIVE, custom_mode=self.session)])

    def _report_ignored(self, now: float, every_s: float = 5.0) -> None:
        """A line on stderr, at most every ``every_s``, while other senders are being ignored."""
        count, said = self._ignored_said
        if self.binding.ignored != count and now - said >= every_s:
            self._ignored_said = (self.binding.ignored, now)
            print(f"auv-sim: ignored {self.binding.ignored} messages from "
                  f"{len(self.binding.strangers)} senders other than the controller session "
                  f"{self.binding.describe()}", file=self.log, flush=True)  # fmt: skip

    def _publish(self, t_ms: int, state: plant.PlantState) -> None:
        """The state, ATTITUDE + LOCAL_POSITION_NED in one datagram (precompiled codec)."""
        if self.binding.bound is not None:
            att, pos = state_fields(state.eta, state.nu)
            self.ep.send_compiled(((pack_attitude, (t_ms, *att)),
                                   (pack_local_position_ned, (t_ms, *pos))),
                                  to=self.binding.bound)  # fmt: skip

    def _instruments(self, k: int, t_ms: int, state: plant.PlantState) -> None:
        """The depth sensor and the battery monitor, when due at period ``k`` (module
        docstring); once per period, not with a resent state."""
        p, out = self.cfg.params, []
        if k % self._sensor_every == 0:
            out.append(encode_pressure(depth_sensor.reading(t_ms, float(state.eta[2]), p,
                                                            self._sensor_rng)))  # fmt: skip
        if k % self._battery_every == 0:
            out.append(encode_battery(battery.sample(self.battery, self._power_W, p)))
        if out:
            self._send(out)

    def _replies(self, timeout: float) -> list[tuple[int, FloatArray]]:
        """Poll once for up to ``timeout``: the bound controller's commands (tick echoed in
        microseconds, command), in arrival order."""
        return [
            (cmd.t_us, cmd.command)
            for cmd in (command_of_fields(*m.fields) for m in self._poll(timeout)
                        if type(m) is Frame and m.msgid == HIL_ACTUATOR_CONTROLS_ID)
        ]  # fmt: skip

    def _reply_for(self, t_us: int, timeout: float) -> FloatArray | None:
        """Poll once for up to ``timeout``; the command echoing ``t_us``, if it came."""
        return next((c for t, c in self._replies(timeout) if t == t_us), None)

    def run(self) -> int:
        signal.signal(signal.SIGINT, self._signal)
        signal.signal(signal.SIGTERM, self._signal)
        mode = "lockstep" if self.cfg.lockstep else "real time"
        print(
            f"auv-sim: listening on {self.ep.local_address[0]}:{self.ep.local_address[1]}, "
            f"{mode}, {self.cfg.duration_s:g} s at {self.cfg.control_rate_hz:g} Hz",
            file=self.log,
            flush=True,
        )
        state = plant.initial_state(eta=self.cfg.initial_eta)
        # Load the compiled step now, not on the first exchange (it takes up to a second).
        plant.step(state, SAFE_COMMAND, 0.0, self.period, self.cfg.params, self.cfg.disturbance,
                   max_substep=self.cfg.dt)  # fmt: skip
        status = 0
        wall0 = time.monotonic()
        try:
            state = self._lockstep(state) if self.cfg.lockstep else self._realtime(state)
        except SingularAttitudeError as exc:
            print(f"auv-sim: stopped: {exc}", file=self.log, flush=True)
            status = 1
        end = time.monotonic()
        self._finish(state, end - wall0, end - (self._first_reply or wall0))
        return status

    def _record(self, t: float, state: plant.PlantState, command: FloatArray) -> None:
        row = self._row  # the log copies it into its block
        row[TRUTH["t"]], row[TRUTH["command"]] = t, command
        row[TRUTH["cmd_state_t"]] = self._answered
        row[TRUTH["eta"]], row[TRUTH["nu"]] = state.eta, state.nu
        row[TRUTH["actuators"]] = state.actuators
        self.truth.append(row)

    def _step(
        self, k: int, state: plant.PlantState, command: FloatArray, answered: float
    ) -> plant.PlantState:
        """Step period ``k`` under ``command``, which answered the state at ``answered`` (s;
        NaN for the safe output)."""
        t = k * self.period
        self._answered = answered
        p = self.cfg.params
        nxt = plant.step(state, command, t, self.period, p, self.cfg.disturbance,
                         max_substep=self.cfg.dt)  # fmt: skip
        self._record(t, state, nxt.command)
        energy = battery.period_energy_J(state, nxt, self.period, p)
        self.battery = battery.drain(self.battery, energy, self.period, p)
        self._power_W = energy / self.period
        return nxt

    def _lockstep(self, state: plant.PlantState) -> plant.PlantState:
        heard = False
        safe = False
        waiting_said = time.monotonic()
        warm = round(min(WARMUP_S, self.cfg.duration_s / 2) / self.period)  # periods left out
        cycle_start = 0.0
        k = 0
        while k < self.n and not self.stop:
            t_ms = ms_of(k * self.period)
            t_us = us_of_ms(t_ms)
            self._publish(t_ms, state)
            self._instruments(k, t_ms, state)
            sent = last_send = time.monotonic()
            if k > warm:
                self.cycle.append(sent - cycle_start)
            cycle_start = sent
            command = None
            while command is None and not self.stop:
                # In safe mode wait out the whole period (one period per period of wall time),
                # whatever else arrives meanwhile.
                wait = (
                    max(0.0, sent + self.period - time.monotonic()) if safe else self.cfg.resend_s
                )
                command = self._reply_for(t_us, wait)
                now = time.monotonic()
                self._heartbeat(now)
                if command is not None:
                    self.latency.append(now - sent)
                    if self._first_reply is None:
                        self._first_reply = now
                    if safe:
                        safe = False
                        self.say(f"controller back at t = {k * self.period:.2f} s")
                    heard = True
                    break
                if safe:
                    if now - sent < self.period:
                        continue
                    command = SAFE_COMMAND
                    break
                if heard and now - sent > self.cfg.stale_s:
                    safe = True
                    self.safe_events += 1
                    self.say(f"no controller for {self.cfg.stale_s:g} s: safe output")
                    command = SAFE_COMMAND
                    break
                if now - last_send >= self.cfg.resend_s:
                    if not heard and now - waiting_said > 5.0:
                        waiting_said = now
                        self.say("waiting for a controller")
                    self._publish(t_ms, state)
                    last_send = now
            if command is None:
                break
            state = self._step(k, state, command, math.nan if safe else k * self.period)
            k += 1
        return state

    def _realtime(self, state: plant.PlantState) -> plant.PlantState:
        command, answered = SAFE_COMMAND, math.nan  # held, and the state time it answered
        applied_us = -1  # the newest tick whose reply has been applied: older ones are spent
        last_cmd = -math.inf
        stale = True
        # The clock starts when a controller has said hello (its heartbeat tells where to send).
        waiting_said = time.monotonic()
        while self.binding.bound is None and not self.stop:
            self._poll(0.05)
            if time.monotonic() - waiting_said > 5.0:
                waiting_said = time.monotonic()
                print("auv-sim: waiting for a controller", file=self.log, flush=True)
        self._heartbeat(time.monotonic())  # its session number before its first state
        start = time.monotonic()
        published: dict[int, float] = {}  # tick (us) -> wall time, for the latency
        k = 0
        while k < self.n and not self.stop:
            tick = start + k * self.period
            now = time.monotonic()
            if now < tick:
                time.sleep(tick - now)
            if k > 0:
                self.period_err.append(abs(time.monotonic() - tick))
            t_ms = ms_of(k * self.period)
            t_us = us_of_ms(t_ms)
            self._publish(t_ms, state)
            self._instruments(k, t_ms, state)
            published[t_us] = time.monotonic()
            if len(published) > 256:
                del published[next(iter(published))]
            # The newest reply by the end of this period that answers a tick after the last
            # one applied: this period's own, or a late one for an earlier tick.
            newest: tuple[int, FloatArray, float] | None = None
            end = start + (k + 1) * self.period
            while not self.stop and (newest is None or newest[0] < t_us):
                remaining = end - time.monotonic()
                if remaining <= 0:
                    break
                for t_r, reply in self._replies(remaining):
                    if not applied_us < t_r <= t_us or (newest is not None and t_r <= newest[0]):
                        continue  # spent, a duplicate, or not a tick published yet
                    arrived = time.monotonic()
                    if newest is not None:
                        self.superseded_replies += 1
                    newest = (t_r, reply, arrived)
                    self.latency.append(arrived - published.get(t_r, arrived))
            if newest is not None and newest[0] == t_us:
                # Keep the link serviced (heartbeats, stray messages) until the tick.
                self._poll(max(0.0, end - time.monotonic()))
            now = time.monotonic()
            self._heartbeat(now)
            if newest is not None:
                applied_us, command, last_cmd = newest
                answered = applied_us / 1e6
                if applied_us < t_us:
                    self.late_replies += 1
                if stale and k > 0:
                    self.say(f"commands resumed at t = {k * self.period:.2f} s")
                stale = False
            if not stale and now - last_cmd > self.cfg.stale_s:
                stale = True
                self.safe_events += 1
                self.say(f"commands stale for {self.cfg.stale_s:g} s: safe output")
            state = self._step(k, state, SAFE_COMMAND if stale else command,
                               math.nan if stale else answered)  # fmt: skip
            k += 1
        return state

    def _finish(self, state: plant.PlantState, wall: float, active: float) -> None:
        t_final = self.truth.rows * self.period
        if self.truth.rows:
            self._record(t_final, state, state.command)
        cycles = self.truth.rows - 1 if self.truth.rows else 0
        self.truth.close()
        cycle = {f"cycle_us_p{q}": self.cycle.ms(q) for q in (50, 90, 99)}
        cycle = {k: None if v is None else v * 1e3 for k, v in cycle.items()}
        stats = {
            "cycles": cycles,
            "simulated_s": cycles * self.period,
            "wall_s": wall,
            "cycle_us": active / cycles * 1e6 if cycles else None,
            **cycle,
            "realtime_factor": cycles * self.period / active if active > 0 else None,
            "latency_ms_p50": self.latency.ms(50),
            "latency_ms_p99": self.latency.ms(99),
            "period_jitter_ms_p99": self.period_err.ms(99),
            "safe_events": self.safe_events,
            "clipped_commands": state.clipped_commands,
            "rejected_commands": state.rejected_commands,
            "late_replies": self.late_replies,
            "superseded_replies": self.superseded_replies,
            "controller": self.binding.describe(),
            "ignored_messages": self.binding.ignored,
            "ignored_senders": len(self.binding.strangers),
            "battery_energy_J": self.battery.energy_J,
            "battery_remaining": battery.sample(
                self.battery, self._power_W, self.cfg.params
            ).remaining,
        }
        if self.cfg.stats_json is not None:
            write_atomic(self.cfg.stats_json, json.dumps(stats, indent=2) + "\n")
        print(
            f"auv-sim: done: {cycles} cycles, {cycles * self.period:.2f} s simulated in "
            f"{wall:.2f} s wall; commands clipped {state.clipped_commands}, rejected "
            f"{state.rejected_commands}; safe-output events {self.safe_events}; late replies "
            f"applied {self.late_replies}; ignored {self.binding.ignored} messages from "
            f"{len(self.binding.strangers)} other senders",
            file=self.log,
            flush=True,
        )
        self.ep.close()
