"""The floor under the floor: a bare UDP ping-pong with the lockstep's datagram sizes.

No MAVLink, no codec, no select: the driver sends the two state datagrams (ATTITUDE and
LOCAL_POSITION_NED, at their framed sizes) and blocks in ``recv`` for one reply of
HIL_ACTUATOR_CONTROLS's size; the peer (``python -m ground_tools.pingpong``, another process)
blocks in ``recv`` for both and answers. What is left is the kernel's UDP path and two context
switches a cycle: what any exchange between two processes pays (``udp_pingpong_us``).
"""

from __future__ import annotations

import argparse
import socket
import time

HOST = "127.0.0.1"
HELLO = b"hello"


def lockstep_sizes() -> tuple[int, int, int]:
    """Framed MAVLink 2 sizes (bytes) of ATTITUDE, LOCAL_POSITION_NED, HIL_ACTUATOR_CONTROLS
    as the vehicle link sends them."""
    from auv_core.link.codec_timing import cycle_sizes

    return cycle_sizes()


def serve(port: int, reply_size: int, cycles: int) -> None:
    """The peer: say hello until the first state arrives, then for each of ``cycles`` cycles
    take two datagrams and answer one."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect((HOST, port))
    sock.settimeout(0.2)
    first = None
    while first is None:  # a hello sent before the driver listens is lost: say it again
        try:
            sock.send(HELLO)
            first = sock.recv(2048)
        except (TimeoutError, ConnectionRefusedError):
            continue
    sock.settimeout(None)
    reply = bytes(reply_size)
    for k in range(cycles):
        if k > 0:
            sock.recv(2048)
        sock.recv(2048)
        sock.send(reply)
    sock.close()


def drive(sock: socket.socket, sizes: tuple[int, int, int], cycles: int) -> list[float]:
    """The simulator's side on a bound socket, with a timeout: the cycles' times (s)."""
    _, peer = sock.recvfrom(64)
    sock.connect(peer)
    att, pos = bytes(sizes[0]), bytes(sizes[1])
    times = []
    for _ in range(cycles):
        t0 = time.perf_counter()
        sock.send(att)
        sock.send(pos)
        while len(sock.recv(2048)) != sizes[2]:  # a late hello is not the reply
            pass
        times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--port", type=int, required=True, help="the driver's UDP port on 127.0.0.1")
    p.add_argument("--reply-size", type=int, required=True, help="bytes of each reply")
    p.add_argument("--cycles", type=int, required=True, help="cycles to answer, then exit")
    args = p.parse_args()
    serve(args.port, args.reply_size, args.cycles)


if __name__ == "__main__":
    main()
