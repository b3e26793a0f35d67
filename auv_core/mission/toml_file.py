"""This project's TOML mission format: an explicit waypoint list, or the paper's helix sampled.

:func:`read_toml` and :func:`write_toml`; auv_core/mission/files.py picks this module for a
``.toml`` suffix. Every error is a MissionFileError naming the file and the key at fault.
Writes are atomic (auv_core/files.py).

One mission per file, in one of two forms.

An explicit waypoint list::

    name = "Box survey"          # optional, free text
    frame = "local_ned"          # or "global"
    speed_m_s = 1.0              # speed of the legs from the first waypoint on, (0, 5] m/s
    acceptance_m = 1.0           # optional: default acceptance radius, > 0 (default 1 m)
    waypoints = [
        { north_m = 0.0, east_m = 0.0, down_m = 5.0 },
        { north_m = 40.0, east_m = 0.0, down_m = 5.0, loiter_s = 30.0 },
        { north_m = 40.0, east_m = 40.0, down_m = 5.0, speed_m_s = 0.5 },
        { north_m = 0.0, east_m = 40.0, down_m = 5.0, acceptance_m = 2.0 },
    ]

``[[waypoints]]`` tables are the same thing written long-hand. With ``frame = "local_ned"`` a
waypoint has ``north_m``, ``east_m``, ``down_m`` (MAV_FRAME_LOCAL_NED); with ``frame = "global"``
it has ``lat_deg``, ``lon_deg`` and ``depth_m`` >= 0 (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
z = -depth); the items hold x and y as auv_core/mission/items.py scales them. Each waypoint may add
``speed_m_s``, ``loiter_s`` (> 0) and ``acceptance_m``. At least two waypoints; two in a row may
not coincide (a stop is ``loiter_s``).

Speeds: ``speed_m_s`` at the top is the speed from the first waypoint on; ``speed_m_s`` on
waypoint k (not the first, whose speed is the top-level one, nor the last, which has no leg
leaving it) sets the legs leaving waypoint k and all after it, until another waypoint sets one.
In the mission a speed is a DO_CHANGE_SPEED item, read before the NAV item that ends the first
leg it sets: the top-level speed is item 0, before the first waypoint, and waypoint k's comes
right after waypoint k (and after its loiter). That is how an autopilot runs a mission (a DO
item between two NAV items acts on the leg to the second) and how the controller does
(auv_core/mission/planner.py): a leg takes the speed in force when its end waypoint is read.

A generator: the paper's helix (Scenario 2) and spiral (Scenario 1, the same curve family)
sampled in time, x = R sin(w t), y = R cos(w t) - c, z = v_z t (:class:`Helix`)::

    [generator]
    kind = "helix"
    radius_m = 100.0             # R > 0
    omega_rad_s = 0.01           # w != 0
    y_offset_m = 95.0            # c
    descent_m_s = 0.1            # v_z
    duration_s = 1000.0          # > 0
    period_s = 10.0              # > 0: a waypoint every period_s, and one at duration_s

or ``preset = "scenario1"`` / ``"scenario2"``, which takes R, w, c, v_z from
``SCENARIO1_REFERENCE`` / ``SCENARIO2_REFERENCE``, a 1000 s duration (``auv-ground reproduce``'s
default) and a 10 s period; any of the six keys then overrides the preset's value (``kind`` is
optional with a preset). A top-level ``acceptance_m`` applies to the generated waypoints; the
speed is the helix's own, sqrt((R w)^2 + v_z^2), so a generator takes no ``speed_m_s``. The
mission is that one DO_CHANGE_SPEED, then MAV_FRAME_LOCAL_NED waypoints at t = 0, period_s,
2 period_s, ..., and duration_s.

The items made: NAV_WAYPOINT (16) with param1 = 0 (no hold), param2 = acceptance radius,
param3 = 0, param4 = NaN (yaw free); NAV_LOITER_TIME (19) right after its waypoint, at the same
position, param1 = seconds, param2 = param3 = 0, param4 = NaN; DO_CHANGE_SPEED (178) with
param1 = 1 (ground speed), param2 = speed, param3 = -1 (throttle unchanged), param4 = 0 and
x = y = 0, z = 0. Every item is in the mission's frame, autocontinue 1, current 1 on item 0 only.
Unknown keys, NaN and infinities are errors. :func:`write_toml` writes an explicit waypoint
list that reads back to the very same items, and refuses (pointing to ``.waypoints``) a mission
the format cannot express: another command, frame or parameter value.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from auv_core.files import write_atomic
from auv_core.mission.errors import MissionFileError
from auv_core.mission.items import MAX_SPEED_M_S, Command, Frame, MissionItem, xy_of_int, xy_to_int
from auv_core.trajectories import SCENARIO1_REFERENCE, SCENARIO2_REFERENCE, Helix

# Plain ints, as an item read from the wire holds them (an IntEnum member would show in repr).
WAYPOINT = int(Command.NAV_WAYPOINT)
LOITER_TIME = int(Command.NAV_LOITER_TIME)
CHANGE_SPEED = int(Command.DO_CHANGE_SPEED)
LOCAL_NED = int(Frame.LOCAL_NED)
GLOBAL_REL = int(Frame.GLOBAL_RELATIVE_ALT_INT)
_MAX_ITEMS = 65535  # MISSION_ITEM_INT seq is a uint16

_FRAMES = {"local_ned": LOCAL_NED, "global": GLOBAL_REL}
_POSITION_KEYS = {
    LOCAL_NED: ("north_m", "east_m", "down_m"),
    GLOBAL_REL: ("lat_deg", "lon_deg", "depth_m"),
}
_WAYPOINT_OPTIONAL = ("speed_m_s", "loiter_s", "acceptance_m")
_TOP_KEYS = ("name", "frame", "speed_m_s", "acceptance_m", "waypoints", "generator")
_HELIX_KEYS = ("radius_m", "omega_rad_s", "y_offset_m", "descent_m_s", "duration_s", "period_s")
_PRESETS: dict[str, dict[str, float]] = {
    name: {"radius_m": ref.radius_m, "omega_rad_s": ref.omega_rad_s,
           "y_offset_m": ref.y_offset_m, "descent_m_s": ref.descent_m_s,
           "duration_s": 1000.0, "period_s": 10.0}
    for name, ref in (("scenario1", SCENARIO1_REFERENCE), ("scenario2", SCENARIO2_REFERENCE))
}  # fmt: skip
DEFAULT_ACCEPTANCE_M = 1.0


# --- items ----------------------------------------------------------------------------------


def _item(seq: int, frame: int, command: int, params: Sequence[float],
          x: int = 0, y: int = 0, z: float = 0.0) -> MissionItem:  # fmt: skip
    p1, p2, p3, p4 = (float(v) for v in params)
    return MissionItem(seq, frame, command, 1 if seq == 0 else 0, 1, p1, p2, p3, p4, x, y, z)


def _speed_item(seq: int, frame: int, speed: float) -> MissionItem:
    return _item(seq, frame, CHANGE_SPEED, (1.0, speed, -1.0, 0.0))


def _same(a: MissionItem, b: MissionItem) -> str | None:
    """The first field where two items differ (NaN equals NaN), or None."""
    for name in MissionItem.__dataclass_fields__:
        u, v = getattr(a, name), getattr(b, name)
        if u != v and not (isinstance(u, float) and isinstance(v, float) and u != u and v != v):
            return name
    return None


# --- TOML: reading --------------------------------------------------------------------------


def _number(where: str, value: Any, *, lo: float | None = None, lo_open: bool = True,
            hi: float | None = None, nonzero: bool = False) -> float:  # fmt: skip
    """A finite float from a TOML value, within (lo, hi] (or [lo, hi] with ``lo_open=False``)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MissionFileError(f"{where}: a number expected, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise MissionFileError(f"{where}: must be finite, got {v}")
    if nonzero and v == 0.0:
        raise MissionFileError(f"{where}: must not be zero")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise MissionFileError(f"{where}: must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
    if hi is not None and v > hi:
        raise MissionFileError(f"{where}: must be <= {hi:g}, got {v:g}")
    return v


def _speed(where: str, value: Any) -> float:
    return _number(where, value, lo=0.0, hi=MAX_SPEED_M_S)


def _check_keys(where: str, table: dict[str, Any], allowed: Sequence[str], note: str = "") -> None:
    for key in table:
        if key not in allowed:
            raise MissionFileError(f"{where}{key}: unknown key{note} (allowed: "
                                   f"{', '.join(allowed)})")  # fmt: skip


def _waypoint_list(doc: dict[str, Any], src: str) -> list[MissionItem]:
    if "frame" not in doc:
        raise MissionFileError(f'{src}: frame: missing ("local_ned" or "global")')
    frame_name = doc["frame"]
    if frame_name not in _FRAMES:
        raise MissionFileError(f"{src}: frame: must be \"local_ned\" or \"global\", "
                               f"got {frame_name!r}")  # fmt: skip
    frame = _FRAMES[frame_name]
    if "speed_m_s" not in doc:
        raise MissionFileError(f"{src}: speed_m_s: missing (the speed from the first waypoint)")
    speed = _speed(f"{src}: speed_m_s", doc["speed_m_s"])
    default_r = _number(f"{src}: acceptance_m", doc.get("acceptance_m", DEFAULT_ACCEPTANCE_M),
                        lo=0.0)  # fmt: skip
    wps = doc["waypoints"]
    if not isinstance(wps, list) or not all(isinstance(w, dict) for w in wps):
        raise MissionFileError(f"{src}: waypoints: must be an array of tables")
    if len(wps) < 2:
        raise MissionFileError(f"{src}: waypoints: at least 2 waypoints needed, got {len(wps)}")
    pos_keys = _POSITION_KEYS[frame]
    items = [_speed_item(0, frame, speed)]
    last: tuple[int, int, float] | None = None
    for i, wp in enumerate(wps):
        at = f"{src}: waypoints[{i}]."
        _check_keys(at, wp, pos_keys + _WAYPOINT_OPTIONAL, f" for frame {frame_name!r}")
        for key in pos_keys:
            if key not in wp:
                raise MissionFileError(f"{at}{key}: missing")
        if frame == LOCAL_NED:
            n, e, d = (_number(at + k, wp[k]) for k in pos_keys)
            x, y, z = xy_to_int(n, frame), xy_to_int(e, frame), d
        else:
            lat = _number(at + "lat_deg", wp["lat_deg"], lo=-90.0, lo_open=False, hi=90.0)
            lon = _number(at + "lon_deg", wp["lon_deg"], lo=-180.0, lo_open=False, hi=180.0)
            depth = _number(at + "depth_m", wp["depth_m"], lo=0.0, lo_open=False)
            x, y, z = xy_to_int(lat, frame), xy_to_int(lon, frame), -depth
        if last == (x, y, z):
            raise MissionFileError(f"{at}{pos_keys[0]}: same position as waypoints[{i - 1}] "
                                   "(a stop is loiter_s)")  # fmt: skip
        last = (x, y, z)
        r = _number(at + "acceptance_m", wp.get("acceptance_m", default_r), lo=0.0)
        items.append(_item(len(items), frame, WAYPOINT, (0.0, r, 0.0, math.nan), x, y, z))
        if "loiter_s" in wp:
            t = _number(at + "loiter_s", wp["loiter_s"], lo=0.0)
            items.append(_item(len(items), frame, LOITER_TIME, (t, 0.0, 0.0, math.nan), x, y, z))
        if "speed_m_s" in wp:
            if i == 0:
                raise MissionFileError(f"{at}speed_m_s: the first waypoint's speed is the "
                                       "top-level speed_m_s")  # fmt: skip
            if i == len(wps) - 1:
                raise MissionFileError(f"{at}speed_m_s: the last waypoint has no leg to set")
            items.append(_speed_item(len(items), frame, _speed(at + "speed_m_s", wp["speed_m_s"])))
    return items


def generate_helix(helix: Helix, *, duration_s: float, period_s: float,
                   acceptance_m: float = DEFAULT_ACCEPTANCE_M) -> list[MissionItem]:  # fmt: skip
    """One DO_CHANGE_SPEED at the helix's speed, then local NAV_WAYPOINTs at t = k period_s.

    The helix's speed is constant, |p'(t)| = sqrt((R w)^2 + v_z^2); the samples are at
    t = 0, period_s, 2 period_s, ... and at duration_s (added unless it falls on the grid).
    """
    r, w, vz = helix.radius_m, helix.omega_rad_s, helix.descent_m_s
    speed = math.hypot(r * w, vz)
    n = math.floor(duration_s / period_s + 1e-9)
    times = [k * period_s for k in range(n + 1)]
    if duration_s - times[-1] > 1e-6 * period_s:
        times.append(duration_s)
    else:
        times[-1] = duration_s
    items = [_speed_item(0, LOCAL_NED, speed)]
    for t in times:
        p = helix.sample(t).eta_d
        items.append(_item(len(items), LOCAL_NED, WAYPOINT, (0.0, acceptance_m, 0.0, math.nan),
                           xy_to_int(float(p[0]), LOCAL_NED), xy_to_int(float(p[1]), LOCAL_NED),
                           float(p[2])))  # fmt: skip
    return items


def _generated(doc: dict[str, Any], src: str) -> list[MissionItem]:
    if "waypoints" in doc:
        raise MissionFileError(f"{src}: waypoints: a mission has either waypoints or a generator")
    if "speed_m_s" in doc:
        raise MissionFileError(f"{src}: speed_m_s: a generator sets its own speed")
    if doc.get("frame", "local_ned") != "local_ned":
        raise MissionFileError(f'{src}: frame: a generator makes "local_ned" waypoints')
    gen = doc["generator"]
    at = f"{src}: generator."
    if not isinstance(gen, dict):
        raise MissionFileError(f"{src}: generator: must be a table")
    _check_keys(at, gen, ("kind", "preset", *_HELIX_KEYS))
    values: dict[str, Any] = {}
    if "preset" in gen:
        if gen["preset"] not in _PRESETS:
            raise MissionFileError(f"{at}preset: must be one of {', '.join(_PRESETS)}, "
                                   f"got {gen['preset']!r}")  # fmt: skip
        values.update(_PRESETS[gen["preset"]])
    elif "kind" not in gen:
        raise MissionFileError(f'{at}kind: missing ("helix"), or give a preset')
    if gen.get("kind", "helix") != "helix":
        raise MissionFileError(f'{at}kind: must be "helix", got {gen["kind"]!r}')
    values.update({k: v for k, v in gen.items() if k in _HELIX_KEYS})
    for key in _HELIX_KEYS:
        if key not in values:
            raise MissionFileError(f"{at}{key}: missing")
    r = _number(at + "radius_m", values["radius_m"], lo=0.0)
    w = _number(at + "omega_rad_s", values["omega_rad_s"], nonzero=True)
    c = _number(at + "y_offset_m", values["y_offset_m"])
    vz = _number(at + "descent_m_s", values["descent_m_s"])
    duration = _number(at + "duration_s", values["duration_s"], lo=0.0)
    period = _number(at + "period_s", values["period_s"], lo=0.0)
    speed = math.hypot(r * w, vz)
    if not 0.0 < speed <= MAX_SPEED_M_S:
        raise MissionFileError(f"{at}radius_m, omega_rad_s, descent_m_s: the helix's speed "
                               f"sqrt((R w)^2 + v_z^2) = {speed:g} m/s is outside "
                               f"(0, {MAX_SPEED_M_S:g}] m/s")  # fmt: skip
    if duration / period + 2 > _MAX_ITEMS:
        raise MissionFileError(f"{at}period_s: {duration / period:.0f} waypoints, more than a "
                               f"mission can hold ({_MAX_ITEMS} items)")  # fmt: skip
    acceptance = _number(f"{src}: acceptance_m", doc.get("acceptance_m", DEFAULT_ACCEPTANCE_M),
                         lo=0.0)  # fmt: skip
    helix = Helix(radius_m=r, omega_rad_s=w, y_offset_m=c, descent_m_s=vz)
    return generate_helix(helix, duration_s=duration, period_s=period, acceptance_m=acceptance)


def _toml_items(doc: dict[str, Any], src: str) -> list[MissionItem]:
    _check_keys(f"{src}: ", doc, _TOP_KEYS)
    if "name" in doc and not isinstance(doc["name"], str):
        raise MissionFileError(f"{src}: name: must be a string")
    if "generator" in doc:
        return _generated(doc, src)
    if "waypoints" not in doc:
        raise MissionFileError(f"{src}: waypoints: missing (or give a [generator])")
    return _waypoint_list(doc, src)


def read_toml(path: Path) -> list[MissionItem]:
    """The items of a TOML mission file (module docstring)."""
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise MissionFileError(f"{path}: not valid TOML: {exc}") from exc
    return _toml_items(doc, str(path))


# --- TOML: writing --------------------------------------------------------------------------


def _toml_float(v: float) -> str:
    return repr(float(v))  # the shortest text that reads back to the same float


def _toml_text(items: list[MissionItem], src: str) -> str:
    """An explicit waypoint list for ``items``; whether it reads back the same is checked after."""
    for it in items:
        if it.command not in (WAYPOINT, LOITER_TIME, CHANGE_SPEED):
            raise MissionFileError(f"{src}: item {it.seq}: command {it.command} has no TOML "
                                   "form; write .waypoints (or .plan) instead")  # fmt: skip
        if it.frame not in _FRAMES.values():
            raise MissionFileError(f"{src}: item {it.seq}: frame {it.frame} has no TOML form "
                                   "(local_ned or global_relative_alt_int only); write "
                                   ".waypoints instead")  # fmt: skip
    if not items or items[0].command != CHANGE_SPEED:
        raise MissionFileError(f"{src}: item 0: a TOML mission starts with its DO_CHANGE_SPEED; "
                               "write .waypoints instead")  # fmt: skip
    frame = items[0].frame
    wps = [it for it in items if it.command == WAYPOINT]
    default_r = wps[0].param2 if wps else DEFAULT_ACCEPTANCE_M
    rows: list[list[str]] = []
    for it in items[1:]:
        if it.command in (CHANGE_SPEED, LOITER_TIME):
            if not rows:
                raise MissionFileError(f"{src}: item {it.seq}: command {it.command} before the "
                                       "first waypoint has no TOML form (only the speed at item "
                                       "0); write .waypoints instead")  # fmt: skip
            key, value = ("speed_m_s", it.param2) if it.command == CHANGE_SPEED else (
                "loiter_s", it.param1)  # fmt: skip
            rows[-1].append(f"{key} = {_toml_float(value)}")
            continue
        if frame == LOCAL_NED:
            fields = [f"north_m = {_toml_float(xy_of_int(it.x, frame))}",
                      f"east_m = {_toml_float(xy_of_int(it.y, frame))}",
                      f"down_m = {_toml_float(it.z)}"]  # fmt: skip
        else:
            fields = [f"lat_deg = {_toml_float(xy_of_int(it.x, frame))}",
                      f"lon_deg = {_toml_float(xy_of_int(it.y, frame))}",
                      f"depth_m = {_toml_float(-it.z)}"]  # fmt: skip
        if it.param2 != default_r:
            fields.append(f"acceptance_m = {_toml_float(it.param2)}")
        rows.append(fields)
    frame_name = next(k for k, v in _FRAMES.items() if v == frame)
    lines = [
        f"# A mission of {len(items)} items (auv_core/mission/toml_file.py documents the format).",
        f'frame = "{frame_name}"',
        f"speed_m_s = {_toml_float(items[0].param2)}",
        f"acceptance_m = {_toml_float(default_r)}",
        "waypoints = [",
        *(f"    {{ {', '.join(fields)} }}," for fields in rows),
        "]",
    ]
    return "\n".join(lines) + "\n"


def write_toml(path: Path, items: list[MissionItem]) -> None:
    """An explicit waypoint list that reads back to exactly ``items``, or MissionFileError."""
    src = str(path)
    text = _toml_text(items, src)
    try:
        back = _toml_items(tomllib.loads(text), src)
    except MissionFileError as exc:
        raise MissionFileError(f"{src}: this mission has no TOML form ({exc}); write .waypoints "
                               "instead") from exc  # fmt: skip
    if len(back) != len(items):
        raise MissionFileError(f"{src}: this mission has no TOML form (it would read back as "
                               f"{len(back)} items, not {len(items)}); write .waypoints "
                               "instead")  # fmt: skip
    for a, b in zip(items, back, strict=True):
        field = _same(a, b)
        if field is not None:
            raise MissionFileError(f"{src}: item {a.seq}: its {field} ({getattr(a, field)!r}) "
                                   "has no TOML form; write .waypoints instead")  # fmt: skip
    try:
        write_atomic(path, text)
    except OSError as exc:
        raise MissionFileError(f"{src}: cannot write: {exc}") from exc
