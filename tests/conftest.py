"""Fixtures and helpers of the whole test tree (STYLE.md item 13), written once: deadlines that
scale with the machine, free ports, the processes a test starts (a controller, a simulator,
anything else) and stops whatever happens, the ``auv-ground`` runner, waits on simulated time,
and the controller + lockstep simulator pairs that tests fly through the real processes.

``AUV_TEST_TIMEOUT_FACTOR`` (default 1) multiplies every wall-clock deadline given here: raise
it on a slow or busy machine rather than editing a timeout. A deadline is the allowance for a
stall, not the expected pace, so its base value is generous; in lockstep the waits that matter
are on simulated time (``time_boot_ms`` in the telemetry), and a wall deadline only stops a run
that has stalled. Tests import the helpers (``from conftest import ...``); the fixtures are
``scaled``, ``processes`` (per test), ``module_processes`` (per module) and
``lockstep_pairs``.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from ground_tools.run import free_udp_port, same_core
from ground_tools.session import Session

TIMEOUT_FACTOR_ENV = "AUV_TEST_TIMEOUT_FACTOR"
BIN = Path(sys.executable).parent
HOST = "127.0.0.1"
#: How often a wait looks again (a log file, a child's exit): the poll, not the allowance.
POLL_S = 0.05


# -- deadlines --------------------------------------------------------------------------------
def timeout_factor() -> float:
    """The factor from ``AUV_TEST_TIMEOUT_FACTOR``: a finite number > 0, 1 when unset."""
    raw = os.environ.get(TIMEOUT_FACTOR_ENV, "1")
    try:
        factor = float(raw)
    except ValueError:
        factor = math.nan
    if not (math.isfinite(factor) and factor > 0.0):
        raise ValueError(f"{TIMEOUT_FACTOR_ENV} must be a finite number > 0, got {raw!r}")
    return factor


def scale(seconds: float) -> float:
    """A wall-clock allowance of ``seconds`` on this machine (times AUV_TEST_TIMEOUT_FACTOR)."""
    return seconds * timeout_factor()


@pytest.fixture(scope="session")
def scaled() -> Callable[[float], float]:
    """``scaled(seconds)``: :func:`scale` as a fixture (the factor is checked once)."""
    timeout_factor()
    return scale


# -- ports ------------------------------------------------------------------------------------
def free_port() -> int:
    """A UDP port on the loopback that nothing was bound to a moment ago."""
    return free_udp_port()


def free_address() -> str:
    """``127.0.0.1:PORT`` with a :func:`free_port`: where nothing listens."""
    return f"{HOST}:{free_port()}"


# -- waits ------------------------------------------------------------------------------------
def wait_for_text(
    path: Path,
    *texts: str,
    timeout: float,
    what: str = "",
    proc: subprocess.Popen[bytes] | None = None,
) -> str:
    """The first of ``texts`` to appear in the file at ``path``; AssertionError with the file
    after ``scale(timeout)``, or as soon as ``proc`` has exited without writing any of them."""
    deadline = time.monotonic() + scale(timeout)
    while True:
        content = path.read_text(errors="replace") if path.exists() else ""
        for text in texts:
            if text in content:
                return text
        code = None if proc is None else proc.poll()
        if code is not None or time.monotonic() > deadline:
            why = f"within {scale(timeout):g} s" if code is None else f"it exited with {code}"
            raise AssertionError(f"{what or path.name}: none of {texts} in {path} ({why}):\n"
                                 f"{content[-3000:]}")  # fmt: skip
        time.sleep(POLL_S)


def wait_sim_time(address: str, t_s: float, *, timeout: float = 120.0) -> float:
    """Simulated time, s, of the first LOCAL_POSITION_NED from ``address`` (a controller's
    ground port, or a simulator's port) stamped after ``t_s``; AssertionError when none has
    come within ``scale(timeout)`` of wall time."""
    with Session(address) as session:
        deadline = time.monotonic() + scale(timeout)
        last = -math.inf
        while time.monotonic() < deadline:
            for msg in session.poll(0.1):
                if msg.get_type() == "LOCAL_POSITION_NED":
                    last = max(last, msg.time_boot_ms / 1000.0)
                    if last > t_s:
                        return last
    raise AssertionError(f"simulated time never passed {t_s:g} s at {address} within "
                         f"{scale(timeout):g} s of wall time (last seen {last:g} s)")  # fmt: skip


# -- processes --------------------------------------------------------------------------------
class Proc:
    """A child process of a test, its output (stdout and stderr) in ``log``."""

    def __init__(self, name: str, popen: subprocess.Popen[bytes], log: Path, group: bool) -> None:
        self.name, self.popen, self.log, self.group = name, popen, log, group

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def check_alive(self) -> None:
        if self.popen.poll() is not None:
            raise AssertionError(f"{self.name} exited with {self.popen.returncode}:\n"
                                 f"{self.text()[-2000:]}")  # fmt: skip

    def wait_log(self, *texts: str, timeout: float = 60.0) -> str:
        """The first of ``texts`` to appear in the log (:func:`wait_for_text`), or fail."""
        return wait_for_text(self.log, *texts, timeout=timeout, what=self.name)

    def wait(self, timeout: float = 120.0) -> int:
        """Its exit code, once it has exited of itself within ``scale(timeout)``."""
        try:
            return self.popen.wait(timeout=scale(timeout))
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{self.name} still running after {scale(timeout):g} s:\n"
                                 f"{self.text()[-2000:]}") from None  # fmt: skip

    def signal(self, sig: int) -> None:
        if self.popen.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            if self.group:
                os.killpg(self.pid, sig)
            else:
                self.popen.send_signal(sig)

    def kill(self) -> None:
        """SIGKILL, and reap it."""
        self.signal(signal.SIGKILL)
        self.popen.wait()

    def stop(self, grace: float = 20.0) -> int:
        """SIGTERM, SIGKILL if it lingers past ``scale(grace)``; its exit code. A process
        started in a session of its own is stopped with its children."""
        if self.popen.poll() is None:
            self.signal(signal.SIGTERM)
            try:
                self.popen.wait(timeout=scale(grace))
            except subprocess.TimeoutExpired:
                self.signal(signal.SIGKILL)
                self.popen.wait()
        if self.group:  # whatever it left in its group
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.pid, signal.SIGKILL)
        return self.popen.returncode


class Controller(Proc):
    """An ``auv-controller``: its ground link at ``address``, its vehicle link to
    ``vehicle_port`` (where a simulator listens, or nothing does)."""

    def __init__(self, proc: Proc, address: str, vehicle_port: int) -> None:
        super().__init__(proc.name, proc.popen, proc.log, proc.group)
        self.address, self.vehicle_port = address, vehicle_port

    @property
    def ground_port(self) -> int:
        return int(self.address.rsplit(":", 1)[1])


class Processes:
    """The children of a test (or of a module): started through here, and all stopped at the
    end, the last started first (a simulator before its controller)."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        self.started: list[Proc] = []

    def start(
        self, cmd: Sequence[str], *, log: str | Path, new_session: bool = False, **popen: Any
    ) -> Proc:
        """Start ``cmd`` with its output in ``log`` (a name in the work directory, or a path).
        ``new_session``: in a process group of its own, so that its children stop with it."""
        path = Path(log) if Path(log).is_absolute() else self.workdir / log
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("wb") as out:
            child = subprocess.Popen(list(cmd), stdout=out, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=new_session,
                                     **popen)  # fmt: skip
        proc = Proc(Path(cmd[0]).name, child, path, new_session)
        self.started.append(proc)
        return proc

    def controller(
        self,
        *args: str,
        vehicle_port: int | None = None,
        log: str | Path = "controller.log",
        **popen: Any,
    ) -> Controller:
        """``auv-controller ARGS`` on free loopback ports, once it serves its ground link (it
        prints so after loading its law)."""
        vehicle_port = free_port() if vehicle_port is None else vehicle_port
        address = free_address()
        proc = self.start([program("auv-controller"), "--vehicle", f"{HOST}:{vehicle_port}",
                           "--ground", address, *args], log=log, **popen)  # fmt: skip
        wait_for_text(proc.log, "ground link on", timeout=120.0, what="auv-controller start",
                      proc=proc.popen)  # fmt: skip
        ctl = Controller(proc, address, vehicle_port)
        self.started[-1] = ctl
        return ctl

    def simulator(self, *args: str, port: int, log: str | Path = "sim.log", **popen: Any) -> Proc:
        """``auv-sim --listen 127.0.0.1:PORT ARGS`` (a controller's ``vehicle_port``)."""
        return self.start([program("auv-sim"), "--listen", f"{HOST}:{port}", *args], log=log,
                          **popen)  # fmt: skip

    def stop_all(self) -> None:
        for proc in reversed(self.started):
            proc.stop()


@pytest.fixture
def processes(tmp_path: Path) -> Iterator[Processes]:
    """Children of one test, their logs in its ``tmp_path``; stopped when it ends."""
    procs = Processes(tmp_path)
    try:
        yield procs
    finally:
        procs.stop_all()


@pytest.fixture(scope="module")
def module_processes(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Processes]:
    """Children shared by the tests of a module (starting them costs seconds); stopped when
    the module ends."""
    procs = Processes(tmp_path_factory.mktemp(request.module.__name__.rsplit(".", 1)[-1]))
    try:
        yield procs
    finally:
        procs.stop_all()


# -- console scripts --------------------------------------------------------------------------
def program(name: str) -> str:
    """The console script ``name`` beside this interpreter (else on the PATH)."""
    local = BIN / name
    found = str(local) if local.exists() else shutil.which(name)
    assert found is not None, f"{name} is not installed"
    return found


def run_program(
    name: str,
    *args: str,
    timeout: float = 120.0,
    cwd: Path | None = None,
    while_running: Callable[[], object] | None = None,
) -> subprocess.CompletedProcess[str]:
    """``NAME ARGS`` to its end: its exit code, stdout and stderr.

    ``timeout`` (scaled) is a guard against a hung child, not a timing assertion: past it the
    child is killed and the test fails. ``while_running`` is called over and over until the
    child exits, e.g. a ground station of the test's own that must keep receiving.
    """
    cmd = [program(name), *args]
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL, cwd=cwd)
        deadline = time.monotonic() + scale(timeout)
        try:
            while proc.poll() is None and time.monotonic() < deadline:
                if while_running is not None:
                    while_running()
                else:
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
                hung = True
            else:
                hung = False
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read().decode(errors="replace"), err.read().decode(errors="replace")
    if hung:
        raise AssertionError(f"{' '.join(cmd[:1] + list(args))} still running after "
                             f"{scale(timeout):g} s; stderr:\n{stderr[-2000:]}")  # fmt: skip
    return subprocess.CompletedProcess(cmd, proc.returncode, stdout, stderr)


def auv_ground(
    *args: str,
    timeout: float = 120.0,
    cwd: Path | None = None,
    while_running: Callable[[], object] | None = None,
) -> subprocess.CompletedProcess[str]:
    """``auv-ground ARGS`` to its end (:func:`run_program`)."""
    return run_program("auv-ground", *args, timeout=timeout, cwd=cwd,
                       while_running=while_running)  # fmt: skip


# -- missions as the wire carries them ---------------------------------------------------------
def as_sent(items: Sequence[Any]) -> list[Any]:
    """Mission items as a vehicle stores them: packed into MISSION_ITEM_INT and parsed back
    (params and z become float32), to compare with a download (by repr: NaN is not NaN)."""
    from pymavlink.dialects.v20 import common as mavlink

    from auv_core.link.codec import decode_mission_item, encode_mission_item

    mav = mavlink.MAVLink(None)
    out = []
    for item in items:
        (msg,) = mavlink.MAVLink(None).parse_buffer(encode_mission_item(item, (1, 1)).pack(mav))
        out.append(decode_mission_item(msg))
    return out


def upload_by_hand(ep: Any, items: Sequence[Any]) -> tuple[int, list[str]]:
    """Upload ``items`` through the endpoint ``ep`` by hand, message by message: the
    MISSION_ACK type, and the whole STATUSTEXTs up to one that says the upload was refused (or
    an ACCEPTED ACK, or 10 s, scaled, after another ACK)."""
    from pymavlink.dialects.v20 import common as mavlink

    from auv_core.link.codec import TextAssembler, encode_mission_item

    ep.send(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0))
    joiner, texts, result = TextAssembler(), [], None
    deadline = time.monotonic() + scale(30.0)
    while time.monotonic() < deadline:
        for msg, _ in ep.poll(0.1):
            kind = msg.get_type()
            if kind == "MISSION_REQUEST_INT" and result is None:
                ep.send(encode_mission_item(items[msg.seq], (1, 1)))
            elif kind == "MISSION_ACK" and result is None:
                result, deadline = int(msg.type), time.monotonic() + scale(10.0)
            elif kind == "STATUSTEXT" and (text := joiner.add(msg)) is not None:
                texts.append(text)
        if result == mavlink.MAV_MISSION_ACCEPTED or any("upload refused" in t for t in texts):
            break
    assert result is not None, "no MISSION_ACK"
    return result, texts


# -- a ground station that keeps everything ----------------------------------------------------
class RecordingSession(Session):
    """A ground station's session that also keeps every message it receives, in order."""

    def __init__(self, connect: str) -> None:
        super().__init__(connect)
        self.got: list[Any] = []

    def poll(self, timeout: float) -> list[Any]:
        got = super().poll(timeout)
        self.got.extend(got)
        return got


# -- controller + lockstep simulator pairs -----------------------------------------------------
@dataclass(frozen=True)
class PairSpec:
    """One controller + lockstep simulator pair: the extra arguments of each, and its directory.

    Both get their ports; the simulator gets ``--lockstep``, a ``--safe-after`` as long as a
    stall's allowance and ``--truth-log truth.arrows`` in ``workdir``, the controller
    ``--mission-store none``. ``prepare(pair)`` runs once the
    controller answers on its ground port and before the simulator starts: what it sets up (a
    mission uploaded, armed and started) then begins at the simulation's first state, the same
    simulated instant in every run, not after however much wall time the ground link took.
    """

    workdir: Path
    sim_args: tuple[str, ...] = ()
    ctl_args: tuple[str, ...] = ()
    prepare: Callable[[Pair], None] | None = None


@dataclass
class Pair:
    """A running pair, and a ground station's session on the controller's ground port."""

    spec: PairSpec
    ctl: Controller
    session: RecordingSession
    sim: Proc | None = None
    _stopped: bool = field(default=False, repr=False)

    @property
    def truth(self) -> Path:
        return self.spec.workdir / "truth.arrows"

    def stop(self) -> None:
        """Stop the simulator first (it closes its truth log on SIGTERM), then the controller."""
        if self._stopped:
            return
        for proc in (self.sim, self.ctl):
            if proc is not None:
                proc.stop()
        self.session.close()
        self._stopped = True

    def check_alive(self) -> None:
        for proc in (self.sim, self.ctl):
            if proc is not None:
                proc.check_alive()


StartPairs = Callable[[Sequence[PairSpec]], list[Pair]]


@pytest.fixture(scope="module")
def lockstep_pairs(module_processes: Processes) -> Iterator[StartPairs]:
    """``start(specs)``: start one pair per spec, all at once, each on a core of its own in turn
    (:func:`ground_tools.run.same_core`), and return them once each one's vehicle link runs.
    Every pair started is stopped when the module ends, whatever happened.
    """
    started: list[Pair] = []

    def start(specs: Sequence[PairSpec]) -> list[Pair]:
        # The controllers first, all together: each loads its law while the others do.
        launched = []
        for k, spec in enumerate(specs):
            spec.workdir.mkdir(parents=True, exist_ok=True)
            sim_port, ground = free_port(), free_address()
            proc = module_processes.start(
                [program("auv-controller"), "--vehicle", f"{HOST}:{sim_port}", "--ground",
                 ground, "--mission-store", "none", *spec.ctl_args],
                log=spec.workdir / "controller.log", preexec_fn=same_core(k),
            )  # fmt: skip
            launched.append((k, spec, Controller(proc, ground, sim_port)))
        pairs: list[Pair] = []
        for k, spec, ctl in launched:
            wait_for_text(ctl.log, "ground link on", timeout=120.0, what="auv-controller start",
                          proc=ctl.popen)  # fmt: skip
            pair = Pair(spec, ctl, RecordingSession(ctl.address))
            started.append(pair)
            pairs.append(pair)
            pair.session.wait_for({"HEARTBEAT"}, scale(60.0))
            if spec.prepare is not None:
                spec.prepare(pair)
            pair.sim = module_processes.simulator(
                # A stalled machine must not put a lockstep pair on the safe output: the
                # tests judge the flight, not a 0.5 s wall-clock silence.
                "--lockstep", "--safe-after", f"{scale(60.0):g}", "--truth-log", str(pair.truth),
                *spec.sim_args,
                port=ctl.vehicle_port, log=spec.workdir / "sim.log", preexec_fn=same_core(k),
            )  # fmt: skip
        for pair in pairs:
            pair.session.wait_for({"LOCAL_POSITION_NED"}, scale(60.0))
        return pairs

    try:
        yield start
    finally:
        for pair in started:
            pair.stop()
