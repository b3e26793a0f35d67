"""The vehicle link's frames for the benchmarks (ground_tools/bench.py), inside the wire seam.

One cycle of the lockstep exchange as bytes: ATTITUDE and LOCAL_POSITION_NED out, one
HIL_ACTUATOR_CONTROLS back, built by the project's codec (codec.py) and framed by pymavlink,
and the parse of those bytes; what ``codec_us_per_message`` times and what sizes the bare UDP
ping-pong floor uses. A compiled codec (fastcodec.py) offers the same pair beside it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from auv_core.link.codec import CommandSample, StateSample, encode_command, encode_state

_ETA = np.array([1.0, 2.0, 3.0, 0.1, 0.05, 0.3])
_NU = np.array([1.2, 0.1, 0.0, 0.0, 0.0, 0.01])
_COMMAND = np.array([0.5, 0.1, -0.2, 0.3])


def pymavlink_cycle() -> tuple[Callable[[], list[bytes]], Callable[[bytes], int]]:
    """(encode: the cycle's three frames, decode: how many messages the bytes parse to)."""
    out_mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    in_mav = mavlink.MAVLink(None)

    def encode() -> list[bytes]:
        att, pos = encode_state(StateSample(10, _ETA, _NU))
        cmd = encode_command(CommandSample(10_000, _COMMAND, True, True))
        return [bytes(m.pack(out_mav)) for m in (att, pos, cmd)]

    def decode(frames: bytes) -> int:
        return len(in_mav.parse_buffer(frames) or [])

    return encode, decode


def cycle_sizes() -> tuple[int, int, int]:
    """Framed sizes (bytes) of ATTITUDE, LOCAL_POSITION_NED, HIL_ACTUATOR_CONTROLS."""
    att, pos, cmd = pymavlink_cycle()[0]()
    return len(att), len(pos), len(cmd)
