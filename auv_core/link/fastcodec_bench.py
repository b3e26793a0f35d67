"""``codec_us_per_message``: pymavlink against the precompiled codec (auv_core/link/fastcodec.py),
measured side by side in one run, for ``make bench`` (ground_tools/bench.py calls
:func:`benchmark`).

One round times four blocks, each ``batch`` cycles of the vehicle link's three per-cycle
messages (ATTITUDE, LOCAL_POSITION_NED, HIL_ACTUATOR_CONTROLS), and rotates their order from
round to round so that neither codec always runs on a warmer cache:

* pymavlink pack: ``MAVLink_*_message(...)`` and ``msg.pack(mav)``, as the nodes build and
  send a message today;
* compiled pack: ``fastcodec.pack_*`` into a preallocated buffer (what a node sends is a view
  of it);
* pymavlink parse: ``parser.parse_buffer(frame)`` of each frame, giving message objects;
* compiled parse: ``fastcodec.decode(frame, parser)``, giving :class:`~fastcodec.Frame` tuples.

Each block's time over its message count is one sample of us per message; the figures are the
median (the key itself), p90, p99 and mean over rounds. ``codec_us_per_message_*`` is pack plus
parse in the same round: what the cycle's codec costs per message, both ways.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from auv_core.link import fastcodec

_T_MS = 123_450
_ATT = (_T_MS, 0.0123, -0.0456, 1.2345, 0.0012, -0.0034, 0.0567)
_POS = (_T_MS, 12.345, -67.89, 2.0012, 1.4521, 0.0123, -0.0045)
_CONTROLS = (0.61, -0.12, 0.031, -0.004)
_MODE, _FLAGS = mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 1
_SYSID, _COMPID = 1, 1


def _stats(key: str, samples: list[float]) -> dict[str, float]:
    """``key`` (the median), ``key_p90``, ``key_p99`` and ``key_mean`` of ``samples`` (us)."""
    q = statistics.quantiles(samples, n=100, method="inclusive")
    return {key: statistics.median(samples), f"{key}_p90": q[89], f"{key}_p99": q[98],
            f"{key}_mean": statistics.fmean(samples)}  # fmt: skip


def benchmark(*, rounds: int = 300, batch: int = 20) -> dict[str, float]:
    """The figures of the module docstring, in us per message; ``codec_speedup`` is the ratio
    of the pack-plus-parse medians, ``codec_fastcrc`` 1 when pymavlink's CRC is compiled."""
    if rounds < 2 or batch < 1:
        raise ValueError(f"need rounds >= 2 and batch >= 1, got {rounds} and {batch}")
    mav = mavlink.MAVLink(None, srcSystem=_SYSID, srcComponent=_COMPID)
    t_us = _T_MS * 1000
    controls16 = [*_CONTROLS, *(0.0,) * (fastcodec.HIL_CONTROLS_LEN - len(_CONTROLS))]

    def messages() -> list[mavlink.MAVLink_message]:
        return [
            mavlink.MAVLink_attitude_message(*_ATT),
            mavlink.MAVLink_local_position_ned_message(*_POS),
            mavlink.MAVLink_hil_actuator_controls_message(t_us, controls16, _MODE, _FLAGS),
        ]

    frames = [m.pack(mav) for m in messages()]
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    buf = bytearray(fastcodec.MAX_FRAME)
    per_block = batch * len(frames)

    def pymavlink_pack() -> None:
        for _ in range(batch):
            for msg in messages():
                msg.pack(mav)
                mav.seq = (mav.seq + 1) & 255

    def compiled_pack() -> None:
        seq = 0
        for _ in range(batch):
            fastcodec.pack_attitude(buf, 0, seq, _SYSID, _COMPID, *_ATT)
            seq = (seq + 1) & 255
            fastcodec.pack_local_position_ned(buf, 0, seq, _SYSID, _COMPID, *_POS)
            seq = (seq + 1) & 255
            fastcodec.pack_hil_actuator_controls(
                buf, 0, seq, _SYSID, _COMPID, t_us, _CONTROLS, _MODE, _FLAGS
            )
            seq = (seq + 1) & 255

    def pymavlink_parse() -> None:
        for _ in range(batch):
            for frame in frames:
                parser.parse_buffer(frame)

    def compiled_parse() -> None:
        for _ in range(batch):
            for frame in frames:
                fastcodec.decode(frame, parser)

    blocks: dict[str, Callable[[], None]] = {
        "pack_us_per_message_pymavlink": pymavlink_pack,
        "pack_us_per_message_compiled": compiled_pack,
        "parse_us_per_message_pymavlink": pymavlink_parse,
        "parse_us_per_message_compiled": compiled_parse,
    }
    names = list(blocks)
    samples: dict[str, list[float]] = {name: [] for name in names}
    for k in range(rounds):
        for name in names[k % 4 :] + names[: k % 4]:
            t0 = time.perf_counter_ns()
            blocks[name]()
            samples[name].append((time.perf_counter_ns() - t0) / 1000.0 / per_block)
    for impl in ("pymavlink", "compiled"):
        pack, parse = (
            samples[f"pack_us_per_message_{impl}"],
            samples[f"parse_us_per_message_{impl}"],
        )
        samples[f"us_per_message_{impl}"] = [a + b for a, b in zip(pack, parse, strict=True)]
    out: dict[str, float] = {}
    for name, values in samples.items():
        out.update(_stats(f"codec_{name}", values))
    out["codec_speedup"] = (
        out["codec_us_per_message_pymavlink"] / out["codec_us_per_message_compiled"]
    )
    out["codec_fastcrc"] = float(mavlink.mcrf4xx is not None)
    return out
