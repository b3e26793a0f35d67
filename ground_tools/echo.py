"""The bare floor of a lockstep exchange: state out, actuator reply back, nothing else.

``python -m ground_tools.echo --listen HOST:PORT --cycles N`` answers N states and exits;
:func:`drive` plays the simulator's side (publish ATTITUDE + LOCAL_POSITION_NED, wait for the
HIL_ACTUATOR_CONTROLS echoing it) with the project's own endpoint and codecs, so
``mavlink_echo_cycle_us`` measures exactly the wire cost that the full stack pays too.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from auv_core.link.codec import (
    CommandSample,
    StateSample,
    decode_command,
    decode_state,
    encode_command,
    encode_state,
    heartbeat,
    us_of_ms,
)
from auv_core.link.endpoint import Endpoint, parse_address


def serve(address: str, cycles: int) -> None:
    """The controller's side: connect, say hello, answer ``cycles`` states."""
    ep = Endpoint.connect(parse_address(address), sysid=1, compid=1)
    pending: dict[int, object] = {}
    answered = 0
    last_hello = 0.0
    while answered < cycles:
        now = time.monotonic()
        if now - last_hello > 0.2 and answered == 0:
            ep.send(heartbeat(armed=True, state=4))
            last_hello = now
        for msg, _ in ep.poll(0.05):
            kind = msg.get_type()
            if kind == "ATTITUDE":
                pending[msg.time_boot_ms] = msg
            elif kind == "LOCAL_POSITION_NED" and msg.time_boot_ms in pending:
                s = decode_state(pending.pop(msg.time_boot_ms), msg)
                cmd = CommandSample(us_of_ms(s.t_ms), np.zeros(4), True, True)
                ep.send(encode_command(cmd))
                answered += 1
    ep.close()


def drive(ep: Endpoint, cycles: int, timeout_s: float = 10.0) -> list[float]:
    """The simulator's side on a listening endpoint: ``cycles`` exchanges; their durations (s)."""
    deadline = time.monotonic() + timeout_s
    while not ep.peers:
        ep.poll(0.05)
        if time.monotonic() > deadline:
            raise TimeoutError("no echo peer said hello")
    eta, nu = np.array([1.0, 2.0, 3.0, 0.1, 0.05, 0.3]), np.array([1.2, 0, 0, 0, 0, 0.01])
    times = []
    for k in range(cycles):
        t_ms = 10 * (k + 1)
        t0 = time.perf_counter()
        ep.send_many(list(encode_state(StateSample(t_ms, eta, nu))))
        got = False
        while not got:
            for msg, _ in ep.poll(1.0):
                if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
                    got = decode_command(msg).t_us == us_of_ms(t_ms)
            if time.monotonic() > deadline + cycles * 0.01:
                raise TimeoutError("the echo peer stopped answering")
        times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--connect", required=True, metavar="HOST:PORT")
    p.add_argument("--cycles", type=int, required=True)
    args = p.parse_args()
    serve(args.connect, args.cycles)


if __name__ == "__main__":
    main()
