"""A fuzz test derived from the message definitions (issue 14, deliverable 1): generated
MAVLink 2 messages flood each socket of a lockstep run, and the run's ground truth is
bit-identical to a clean run's (same seed, over the same simulated time); both processes
stay up and the controller's HEARTBEAT goes on.

The generator (:func:`generate`) walks pymavlink's classes of the dialect the project speaks
(``pymavlink.dialects.v20.common``): for each message it reads ``fieldnames``, ``fieldtypes``
and the array lengths, and fills every field with an edge value of its type (NaN, +-inf, 0, -1,
+-1e30, float32's max, the integer type's limits, wrong and right target ids) or a random one,
from a seeded generator: the same seed gives the same datagrams. Seven messages in ten are of
a kind the socket's process handles (:data:`HANDLED`, from the codec and the dispatch of
vehicle_sim/node.py and controller_service/node.py), the rest any message of the dialect;
half the COMMAND_LONG and COMMAND_INT carry a command the controller carries out whose param1
it checks (controller_service/commands.py PARAM1_CHECKED; the others, such as a return to
launch, take any param1 and would be obeyed).

What it avoids, and why (each is a legitimate command, or a legitimate peer, until issue 14's
other parts land; what remains is hostile values, which must change nothing):

* To the controller's ground port, a write that would be obeyed from anyone today (finding 3:
  no target or signing checks yet): a COMMAND_LONG / COMMAND_INT of a command the controller
  carries out gets a param1 that no such command accepts (NaN, +-inf, +-1e30, 70000, -1,
  0.5); PARAM_SET (half of them to a real id) always carries NaN, +-inf or +-1e30;
  MISSION_SET_CURRENT names an item past the 1000-item capacity. Uploads and clears are
  sent as generated: the run follows ``--scenario 2``, which a mission does not replace.
* To the controller's vehicle port, a state a controller would follow (the peer binding of
  issue14b): every ATTITUDE and LOCAL_POSITION_NED carries a NaN attitude or position and a
  time_boot_ms past 2**31 ms, far after the run, so that it can never be taken for one of the
  simulator's states.
* To the simulator's port nothing is avoided. A stranger's well-formed HEARTBEAT or
  HIL_ACTUATOR_CONTROLS there is finding 2 (peer binding, issue14b); the generated ones do not
  take the run over (a HIL_ACTUATOR_CONTROLS must echo the tick the simulator waits for, and
  the generated time_usec almost never does), so the variant passes without that fix. If it
  ever fails only for that reason, mark it xfail(strict=True, reason="finding 2: peer
  binding (issue14b)").
"""

from __future__ import annotations

import math
import os
import random
import re
import socket
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import HOST, Pair, PairSpec, StartPairs, scale, wait_sim_time
from pymavlink.dialects.v20 import common as mavlink

from auv_core import link as _link  # noqa: F401  (MAVLink 2 before pymavlink loads)
from controller_service.commands import PARAM1_CHECKED
from controller_service.parameters import IDS as PARAM_IDS
from vehicle_sim.truthlog import COLUMNS, TRUTH, read_table

SEED = 14
FLOATS = (math.nan, math.inf, -math.inf, 0.0, -1.0, 1e30, -1e30, 3.4028235e38, 1.0)
INT_RANGE = {
    "uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1), "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1), "int64_t": (-(2**63), 2**63 - 1),
    "uint8_t_mavlink_version": (0, 2**8 - 1),
}  # fmt: skip
#: What each socket's process reads (the rest it ignores).
HANDLED = {
    "sim": ("HEARTBEAT", "HIL_ACTUATOR_CONTROLS"),
    "vehicle": ("HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED"),
    "ground": ("HEARTBEAT", "COMMAND_LONG", "COMMAND_INT", "PARAM_REQUEST_LIST",
               "PARAM_REQUEST_READ", "PARAM_SET", "MISSION_COUNT", "MISSION_ITEM_INT",
               "MISSION_ITEM", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST",
               "MISSION_ACK", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT"),
}  # fmt: skip
BAD_PARAM1 = (math.nan, math.inf, -math.inf, 1e30, -1e30, 70000.0, -1.0, 0.5)
CLASSES = {cls.msgname: cls for cls in mavlink.mavlink_map.values()}


def _value(rng: random.Random, name: str, kind: str, length: int) -> Any:
    """An edge or random value for one field (a list for an array, bytes for a char array)."""
    if kind == "char":
        n = max(length, 1)
        return bytes(rng.randrange(256) for _ in range(rng.randrange(n + 1)))
    if length:
        return [_value(rng, name, kind, 0) for _ in range(length)]
    if kind in ("float", "double"):
        return rng.choice(FLOATS) if rng.random() < 0.7 else rng.uniform(-1e6, 1e6)
    lo, hi = INT_RANGE[kind]
    if name == "target_system":
        return rng.choice((0, 1, 99, 255))
    return rng.choice((lo, hi, 0, 1, max(lo, -1))) if rng.random() < 0.7 else rng.randint(lo, hi)


def _harmless(kind: str, fields: dict[str, Any], rng: random.Random, socket_name: str) -> None:
    """Make a message that would be obeyed from anyone today hostile only (module docstring)."""
    if kind in ("COMMAND_LONG", "COMMAND_INT") and rng.random() < 0.5:
        fields["command"] = rng.choice(sorted(PARAM1_CHECKED))  # one the controller carries out
    if socket_name == "ground":
        if kind in ("COMMAND_LONG", "COMMAND_INT") and fields["command"] in PARAM1_CHECKED:
            fields["param1"] = rng.choice(BAD_PARAM1)
        elif kind == "PARAM_SET":
            if rng.random() < 0.5:  # a real one (the rest: generated bytes, no such id)
                fields["param_id"] = rng.choice(PARAM_IDS).encode()
            fields["param_value"] = rng.choice(FLOATS[1:3] + FLOATS[:1] + FLOATS[5:7])
        elif kind == "MISSION_SET_CURRENT":
            fields["seq"] = rng.randint(1001, 2**16 - 1)
    elif socket_name == "vehicle" and kind in ("ATTITUDE", "LOCAL_POSITION_NED"):
        fields["time_boot_ms"] = rng.randint(2**31, 2**32 - 1)
        fields["roll" if kind == "ATTITUDE" else "x"] = math.nan


def generate(socket_name: str, n: int, seed: int = SEED) -> Iterator[bytes]:
    """``n`` packed MAVLink 2 datagrams for a socket (module docstring), seeded."""
    rng = random.Random(f"{seed}-{socket_name}")
    handled = [CLASSES[k] for k in HANDLED[socket_name]]
    every = sorted(CLASSES.values(), key=lambda c: c.msgname)
    mav = mavlink.MAVLink(None, srcSystem=66, srcComponent=1)
    made = 0
    while made < n:
        cls = rng.choice(handled) if rng.random() < 0.7 else rng.choice(every)
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        fields = {name: _value(rng, name, kind, lengths[name])
                  for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True)}  # fmt: skip
        _harmless(cls.msgname, fields, rng, socket_name)
        try:
            data = cls(*(fields[name] for name in cls.fieldnames)).pack(mav)
        except (struct.error, TypeError, ValueError, OverflowError):
            continue  # not packable (e.g. a value beyond a field): not a datagram
        made += 1
        yield data


def test_the_generator_covers_every_handled_field_and_is_seeded() -> None:
    seen: dict[str, set[str]] = {}
    parser = mavlink.MAVLink(None)
    for name in HANDLED:
        data = list(generate(name, 3000))
        assert data == list(generate(name, 3000))  # same seed, same datagrams
        for d in data:
            msg = parser.decode(bytearray(d))
            seen.setdefault(msg.get_type(), set()).update(
                f for f in msg.fieldnames if _is_edge(getattr(msg, f))
            )
    for kinds in HANDLED.values():
        for kind in kinds:
            assert kind in seen, kind
    assert len(seen) > 100  # and many that no process handles
    assert "param1" in seen["COMMAND_LONG"] and "z" in seen["MISSION_ITEM_INT"]


def _is_edge(v: Any) -> bool:
    return isinstance(v, float) and (math.isnan(v) or math.isinf(v) or abs(v) >= 1e30)


# -- the run ----------------------------------------------------------------------------------
def _udp_ports(pid: int) -> set[int]:
    """The local UDP ports of the sockets process ``pid`` holds (from /proc)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        m = re.fullmatch(r"socket:\[(\d+)\]", os.readlink(fd))
        if m:
            inodes.add(m.group(1))
    ports = set()
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        f = line.split()
        if f[9] in inodes:
            ports.add(int(f[1].rsplit(":", 1)[1], 16))
    return ports


def _target(pair: Pair, socket_name: str) -> int:
    if socket_name == "sim":
        return pair.ctl.vehicle_port
    if socket_name == "ground":
        return pair.ctl.ground_port
    (port,) = _udp_ports(pair.ctl.pid) - {pair.ctl.ground_port}
    return port


def _run(lockstep_pairs: StartPairs, tmp: Path, socket_name: str, n: int) -> None:
    """A clean and a fuzzed pair, alike, side by side; ``n`` datagrams to one socket of the
    fuzzed one while both run; then both stopped and their truth compared over what both ran.

    The runs are long (--duration far beyond the test) and stopped once simulated time is
    well past the flood, so the flood is always inside the run however busy the machine is.
    """
    datagrams = list(generate(socket_name, n))  # before the runs: they share the cores
    # (lockstep_pairs gives both a long --safe-after: a stall of this busy machine must not put
    # either plant on the safe output, or the runs would differ for a reason not the flood's.)
    args = dict(sim_args=("--scenario", "2", "--duration", "100000"),
                ctl_args=("--scenario", "2", "--autostart"))  # fmt: skip
    clean, fuzzed = lockstep_pairs(
        [PairSpec(tmp / "clean", **args), PairSpec(tmp / "fuzzed", **args)]  # type: ignore[arg-type]
    )
    target = (HOST, _target(fuzzed, socket_name))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        tx.bind((HOST, 0))
        for data in datagrams:
            tx.sendto(data, target)
    # Simulated time once the flood has been sent, then 5 s of it more for what it left queued.
    t_flood = wait_sim_time(fuzzed.ctl.address, 0.0)
    for pair in (fuzzed, clean):
        wait_sim_time(pair.ctl.address, t_flood + 5.0)
        pair.check_alive()
        pair.session.latest.pop("HEARTBEAT", None)
        pair.session.wait_for({"HEARTBEAT"}, scale(30.0))  # heartbeats continue
    for pair in (fuzzed, clean):
        assert pair.sim is not None
        pair.sim.stop()  # SIGTERM: it writes its truth log
        pair.ctl.check_alive()
    got, want = read_table(fuzzed.truth), read_table(clean.truth)
    t = COLUMNS[TRUTH["t"]][0]
    # The last row of a stopped log holds the command of a tick cut short: not compared.
    rows = min(len(got[t]), len(want[t])) - 1
    assert got[t][rows - 1] > t_flood  # both ran through the flood
    for key in want:
        np.testing.assert_array_equal(got[key][:rows], want[key][:rows], err_msg=key)


SOCKETS = ["sim", "vehicle", "ground"]


@pytest.mark.parametrize("socket_name", SOCKETS)
def test_fuzz_5000_per_socket_leaves_the_run_bit_identical(
    lockstep_pairs: StartPairs, tmp_path: Path, socket_name: str
) -> None:
    _run(lockstep_pairs, tmp_path, socket_name, 5000)


@pytest.mark.slow
@pytest.mark.parametrize("socket_name", SOCKETS)
def test_fuzz_100000_per_socket_leaves_the_run_bit_identical(
    lockstep_pairs: StartPairs, tmp_path: Path, socket_name: str
) -> None:
    _run(lockstep_pairs, tmp_path, socket_name, 100_000)
