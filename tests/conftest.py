"""Fixtures of the whole test tree (STYLE.md item 13): deadlines that scale with the machine, and
the controller + lockstep simulator pairs that tests fly through the real processes.

``AUV_TEST_TIMEOUT_FACTOR`` (default 1) multiplies every wall-clock deadline these fixtures
give: raise it on a slow or busy machine rather than editing a timeout. In lockstep the waits
that matter are on simulated time; a wall deadline only stops a run that has stalled.
"""

from __future__ import annotations

import math
import os
import subprocess
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from ground_tools.run import exe, free_udp_port, same_core, stop_process, wait_ready
from ground_tools.session import Session

TIMEOUT_FACTOR_ENV = "AUV_TEST_TIMEOUT_FACTOR"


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


@pytest.fixture(scope="session")
def scaled() -> Callable[[float], float]:
    """``scaled(seconds)``: a wall-clock allowance scaled by ``AUV_TEST_TIMEOUT_FACTOR``."""
    factor = timeout_factor()
    return lambda seconds: seconds * factor


class RecordingSession(Session):
    """A ground station's session that also keeps every message it receives, in order."""

    def __init__(self, connect: str) -> None:
        super().__init__(connect)
        self.got: list[Any] = []

    def poll(self, timeout: float) -> list[Any]:
        got = super().poll(timeout)
        self.got.extend(got)
        return got


@dataclass(frozen=True)
class PairSpec:
    """One controller + lockstep simulator pair: the extra arguments of each, and its directory.

    Both get their ports; the simulator gets ``--lockstep`` and ``--truth-log truth.npz`` in
    ``workdir``, the controller ``--mission-store none``. ``prepare(pair)`` runs once the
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
    ctl: subprocess.Popen[bytes]
    session: RecordingSession
    sim: subprocess.Popen[bytes] | None = None
    logs: dict[str, Path] = field(default_factory=dict)

    @property
    def truth(self) -> Path:
        return self.spec.workdir / "truth.npz"

    def stop(self) -> None:
        """Stop the simulator first (it writes its truth log on SIGTERM), then the controller."""
        for proc in (self.sim, self.ctl):
            if proc is not None:
                stop_process(proc)
        self.session.close()

    def check_alive(self) -> None:
        for proc, name in ((self.sim, "auv-sim"), (self.ctl, "auv-controller")):
            if proc is not None and proc.poll() is not None:
                log = self.logs[name].read_text()[-2000:]
                raise AssertionError(f"{name} exited with {proc.returncode}:\n{log}")


StartPairs = Callable[[Sequence[PairSpec]], list[Pair]]


@pytest.fixture(scope="module")
def lockstep_pairs(scaled: Callable[[float], float]) -> Iterator[StartPairs]:
    """``start(specs)``: start one pair per spec, all at once, each on a core of its own in turn
    (:func:`ground_tools.run.same_core`), and return them once each one's vehicle link runs.
    Every pair started is stopped when the module ends, whatever happened.
    """
    started: list[Pair] = []

    def start(specs: Sequence[PairSpec]) -> list[Pair]:
        pairs: list[Pair] = []
        ports = []
        # The controllers first, all together: each loads its law while the others do.
        for k, spec in enumerate(specs):
            spec.workdir.mkdir(parents=True, exist_ok=True)
            sim_port, ground_port = free_udp_port(), free_udp_port()
            logs = {"auv-controller": spec.workdir / "controller.log",
                    "auv-sim": spec.workdir / "sim.log"}  # fmt: skip
            with logs["auv-controller"].open("w") as out:
                ctl = subprocess.Popen([exe("auv-controller"), "--vehicle",
                                        f"127.0.0.1:{sim_port}", "--ground",
                                        f"127.0.0.1:{ground_port}", "--mission-store", "none",
                                        *spec.ctl_args],
                                       stdout=out, stderr=subprocess.STDOUT,
                                       preexec_fn=same_core(k))  # fmt: skip
            pair = Pair(spec, ctl, RecordingSession(f"127.0.0.1:{ground_port}"), logs=logs)
            started.append(pair)
            pairs.append(pair)
            ports.append(sim_port)
        for k, (pair, sim_port) in enumerate(zip(pairs, ports, strict=True)):
            wait_ready(pair.ctl, pair.session.ep, pair.logs["auv-controller"])
            if pair.spec.prepare is not None:
                pair.spec.prepare(pair)
            with pair.logs["auv-sim"].open("w") as out:
                pair.sim = subprocess.Popen([exe("auv-sim"), "--listen", f"127.0.0.1:{sim_port}",
                                             "--lockstep", "--truth-log", str(pair.truth),
                                             *pair.spec.sim_args],
                                            stdout=out, stderr=subprocess.STDOUT,
                                            preexec_fn=same_core(k))  # fmt: skip
        for pair in pairs:
            pair.session.wait_for({"LOCAL_POSITION_NED"}, scaled(60.0))
        return pairs

    try:
        yield start
    finally:
        for pair in started:
            pair.stop()
