"""Mission files in three formats, behind one entry point: TOML, QGC WPL 110 and QGC ``.plan``.

:func:`read_mission` and :func:`write_mission` pick the format from the suffix: ``.toml`` (this
project's readable format, below), ``.waypoints`` or ``.txt`` (QGC WPL 110, :mod:`wpl`) and
``.plan`` (QGroundControl's JSON plan). Every error is a :class:`MissionFileError` naming the file
and the key or line at fault. Writes are atomic (a ``.partial`` file, then a rename).

The TOML mission format
-----------------------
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
waypoint has ``north_m``, ``east_m``, ``down_m`` (MAV_FRAME_LOCAL_NED, x and y in metres x 1e4 on
the wire); with ``frame = "global"`` it has ``lat_deg``, ``lon_deg`` and ``depth_m`` >= 0
(MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x and y in degE7, z = -depth). Each waypoint may add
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
Unknown keys, NaN and infinities are errors. :func:`write_mission` writes an explicit waypoint
list that reads back to the very same items, and refuses (pointing to ``.waypoints``) a mission
the format cannot express: another command, frame or parameter value.

The ``.plan`` format
--------------------
https://docs.qgroundcontrol.com/master/en/qgc-dev-guide/file_formats/plan.html. Reading takes
``mission.items`` of type SimpleItem (``command``, ``frame``, ``params`` [7], ``autoContinue``;
``doJumpId`` and QGC's display keys are ignored) and refuses a ComplexItem (survey, corridor or
structure scan) by name. params[4], params[5] are latitude, longitude in degrees, except in
MAV_FRAME_LOCAL_NED where they are north, east in metres (the rule of :mod:`wpl`); a null param
is NaN (a null position only where the command has none: it reads as 0). ``current`` is not
stored: item 0 reads as current. Writing gives fileType "Plan", version 1, mission version 2,
firmwareType 0 (generic), vehicleType 12 (submarine), the first speed as cruiseSpeed and
hoverSpeed, plannedHomePosition [lat, lon, alt] (given, or the first global waypoint at the
surface, or [0, 0, 0]) and an empty geoFence and rallyPoints.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from auv_core.link.wpl import MissionFileError, describe, read_wpl, write_wpl
from auv_core.mission.items import MissionItem
from auv_core.mission.path import DEFAULT_ACCEPTANCE_M as PATH_ACCEPTANCE_M
from auv_core.mission.path import MissionPath, MissionPathError
from auv_core.trajectories import SCENARIO1_REFERENCE, SCENARIO2_REFERENCE, Helix

__all__ = [
    "MissionFileError",
    "describe_mission",
    "generate_helix",
    "path_inputs",
    "read_mission",
    "read_plan",
    "read_toml",
    "write_mission",
    "write_plan",
    "write_toml",
]

WAYPOINT = int(mavlink.MAV_CMD_NAV_WAYPOINT)
LOITER_TIME = int(mavlink.MAV_CMD_NAV_LOITER_TIME)
CHANGE_SPEED = int(mavlink.MAV_CMD_DO_CHANGE_SPEED)
LOCAL_NED = int(mavlink.MAV_FRAME_LOCAL_NED)
GLOBAL_REL = int(mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_NAV = (WAYPOINT, LOITER_TIME)
_LOCAL_SCALE, _GLOBAL_SCALE = 1e4, 1e7
MAX_SPEED_M_S = 5.0  # as auv_core.link.mission.validate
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


def _scale(frame: int) -> float:
    return _LOCAL_SCALE if frame == LOCAL_NED else _GLOBAL_SCALE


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
            x, y, z = round(n * _LOCAL_SCALE), round(e * _LOCAL_SCALE), d
        else:
            lat = _number(at + "lat_deg", wp["lat_deg"], lo=-90.0, lo_open=False, hi=90.0)
            lon = _number(at + "lon_deg", wp["lon_deg"], lo=-180.0, lo_open=False, hi=180.0)
            depth = _number(at + "depth_m", wp["depth_m"], lo=0.0, lo_open=False)
            x, y, z = round(lat * _GLOBAL_SCALE), round(lon * _GLOBAL_SCALE), -depth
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
                           round(float(p[0]) * _LOCAL_SCALE), round(float(p[1]) * _LOCAL_SCALE),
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
            fields = [f"north_m = {_toml_float(it.x / _LOCAL_SCALE)}",
                      f"east_m = {_toml_float(it.y / _LOCAL_SCALE)}",
                      f"down_m = {_toml_float(it.z)}"]  # fmt: skip
        else:
            fields = [f"lat_deg = {_toml_float(it.x / _GLOBAL_SCALE)}",
                      f"lon_deg = {_toml_float(it.y / _GLOBAL_SCALE)}",
                      f"depth_m = {_toml_float(-it.z)}"]  # fmt: skip
        if it.param2 != default_r:
            fields.append(f"acceptance_m = {_toml_float(it.param2)}")
        rows.append(fields)
    frame_name = next(k for k, v in _FRAMES.items() if v == frame)
    lines = [
        f"# A mission of {len(items)} items (auv_core/link/mission_files.py documents the format).",
        f'frame = "{frame_name}"',
        f"speed_m_s = {_toml_float(items[0].param2)}",
        f"acceptance_m = {_toml_float(default_r)}",
        "waypoints = [",
        *(f"    {{ {', '.join(fields)} }}," for fields in rows),
        "]",
    ]
    return "\n".join(lines) + "\n"


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".partial")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot write: {exc}") from exc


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
    _write_atomic(path, text)


# --- QGC .plan ------------------------------------------------------------------------------


def _plan_number(where: str, value: Any, *, null_ok: bool = True) -> float:
    if value is None and null_ok:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MissionFileError(f"{where}: a number expected, got {value!r}")
    return float(value)


def _plan_int(where: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise MissionFileError(f"{where}: an integer expected, got {value!r}")
    return value


def _plan_item(seq: int, raw: Any, src: str) -> MissionItem:
    at = f"{src}: mission.items[{seq}]"
    if not isinstance(raw, dict):
        raise MissionFileError(f"{at}: an object expected")
    kind = raw.get("type")
    if kind == "ComplexItem":
        name = raw.get("complexItemType", "unnamed")
        raise MissionFileError(f"{at}: ComplexItem {name!r} is not supported (only SimpleItem "
                               "is); convert it to waypoints in QGroundControl first")  # fmt: skip
    if kind != "SimpleItem":
        raise MissionFileError(f'{at}.type: must be "SimpleItem", got {kind!r}')
    for key in ("command", "frame", "params"):
        if key not in raw:
            raise MissionFileError(f"{at}.{key}: missing")
    command = _plan_int(f"{at}.command", raw["command"])
    frame = _plan_int(f"{at}.frame", raw["frame"])
    params = raw["params"]
    if not isinstance(params, list) or len(params) != 7:
        raise MissionFileError(f"{at}.params: a list of 7 expected")
    p = [_plan_number(f"{at}.params[{k}]", v) for k, v in enumerate(params)]
    s = _scale(frame)
    xy = []
    for k in (4, 5):
        if math.isnan(p[k]) and command in _NAV:
            raise MissionFileError(f"{at}.params[{k}]: a waypoint needs a position, got null")
        if math.isinf(p[k]):
            raise MissionFileError(f"{at}.params[{k}]: must be finite")
        xy.append(0 if math.isnan(p[k]) else round(p[k] * s))
    auto = raw.get("autoContinue", True)
    if not isinstance(auto, bool | int):
        raise MissionFileError(f"{at}.autoContinue: true or false expected, got {auto!r}")
    return MissionItem(seq, frame, command, 1 if seq == 0 else 0, int(bool(auto)),
                       p[0], p[1], p[2], p[3], xy[0], xy[1], p[6])  # fmt: skip


def read_plan(path: Path) -> list[MissionItem]:
    """The SimpleItems of a QGroundControl ``.plan`` (module docstring)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}: not valid JSON: {exc}") from exc
    src = str(path)
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(f'{src}: fileType: must be "Plan"')
    if doc.get("version", 1) != 1:
        raise MissionFileError(f"{src}: version: plan file version 1 expected, got "
                               f"{doc.get('version')!r}")  # fmt: skip
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(f"{src}: mission: missing")
    if mission.get("version", 2) != 2:
        raise MissionFileError(f"{src}: mission.version: 2 expected, got "
                               f"{mission.get('version')!r}")  # fmt: skip
    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise MissionFileError(f"{src}: mission.items: missing")
    return [_plan_item(seq, raw, src) for seq, raw in enumerate(raw_items)]


def _json_param(v: float) -> float | None:
    return None if math.isnan(v) else v


def write_plan(path: Path, items: list[MissionItem],
               home: tuple[float, float, float] | None = None) -> None:  # fmt: skip
    """A QGroundControl ``.plan`` of ``items``; ``home`` is (lat deg, lon deg, alt m)."""
    if home is None:
        first = next((it for it in items if it.command in _NAV and it.frame != LOCAL_NED), None)
        home = (0.0, 0.0, 0.0) if first is None else (
            first.x / _GLOBAL_SCALE, first.y / _GLOBAL_SCALE, 0.0)  # fmt: skip
    speed = next((it.param2 for it in items if it.command == CHANGE_SPEED), 1.0)
    out = []
    for it in items:
        s = _scale(it.frame)
        params = [it.param1, it.param2, it.param3, it.param4, it.x / s, it.y / s, it.z]
        if any(math.isinf(v) for v in params):
            raise MissionFileError(f"{path}: item {it.seq}: infinite parameter")
        out.append({"autoContinue": bool(it.autocontinue), "command": it.command,
                    "doJumpId": it.seq + 1, "frame": it.frame,
                    "params": [_json_param(v) for v in params], "type": "SimpleItem"})  # fmt: skip
    doc = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "auv-stack",
        "mission": {
            "cruiseSpeed": speed,
            "firmwareType": int(mavlink.MAV_AUTOPILOT_GENERIC),
            "hoverSpeed": speed,
            "items": out,
            "plannedHomePosition": [float(v) for v in home],
            "vehicleType": int(mavlink.MAV_TYPE_SUBMARINE),
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    _write_atomic(path, json.dumps(doc, indent=4, allow_nan=False) + "\n")


# --- one entry point ------------------------------------------------------------------------


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".toml":
        return "toml"
    if suffix in (".waypoints", ".txt"):
        return "wpl"
    if suffix == ".plan":
        return "plan"
    raise MissionFileError(f"{path}: unknown mission file type {suffix or '(no suffix)'!r}: "
                           "use .toml, .waypoints (or .txt) or .plan")  # fmt: skip


def read_mission(path: str | os.PathLike[str]) -> list[MissionItem]:
    """The items of a mission file, whichever its format (by suffix)."""
    p = Path(path)
    kind = _kind(p)
    if kind == "toml":
        return read_toml(p)
    if kind == "plan":
        return read_plan(p)
    return read_wpl(p)


def write_mission(path: str | os.PathLike[str], items: list[MissionItem], *,
                  home: tuple[float, float, float] | None = None) -> None:  # fmt: skip
    """Write ``items`` in the format of the suffix, atomically; ``home`` is for ``.plan`` only."""
    p = Path(path)
    kind = _kind(p)
    if home is not None and kind != "plan":
        raise MissionFileError(f"{p}: a planned home position is written to .plan files only")
    if kind == "toml":
        write_toml(p, items)
    elif kind == "plan":
        write_plan(p, items, home)
    else:
        write_wpl(p, items)


# --- describing -----------------------------------------------------------------------------


def path_inputs(
    items: Sequence[MissionItem],
) -> tuple[list[tuple[float, float, float]], list[float], dict[int, float]]:
    """(points (n, 3) NED m, speeds (n - 1,) m/s, loiters {LOITER_TIME seq: s}) of a local mission.

    A leg takes the speed in force when its end waypoint is read (module docstring), as
    auv_core/mission/planner.py has it. A LOITER_TIME within 1 cm of the waypoint before it
    adds no point. MissionFileError when an item is not local, or a leg has no speed.
    """
    points: list[tuple[float, float, float]] = []
    speeds: list[float] = []
    loiters: dict[int, float] = {}
    speed: float | None = None
    for it in items:
        if it.command == CHANGE_SPEED:
            speed = it.param2
            continue
        if it.command not in _NAV:
            continue
        if it.frame != LOCAL_NED:
            raise MissionFileError(f"item {it.seq}: frame {it.frame} is not local NED")
        p = (it.x / _LOCAL_SCALE, it.y / _LOCAL_SCALE, it.z)
        if it.command == LOITER_TIME:
            loiters[it.seq] = it.param1
            if points and math.dist(points[-1], p) < 0.01:
                continue
        if points:
            if speed is None:
                raise MissionFileError(f"item {it.seq}: no DO_CHANGE_SPEED before the leg to it")
            speeds.append(speed)
        points.append(p)
    return points, speeds, loiters


def _dwell_and_acceptance(items: Sequence[MissionItem]) -> tuple[list[float], list[float]]:
    """Per point of :func:`path_inputs`: its dwell (s) and acceptance radius (m), as the
    controller takes them (a waypoint's param2, or the default when 0 or unset)."""
    dwell: list[float] = []
    accept: list[float] = []
    last: tuple[float, float, float] | None = None
    for it in items:
        if it.command not in _NAV or it.frame != LOCAL_NED:
            continue
        p = (it.x / _LOCAL_SCALE, it.y / _LOCAL_SCALE, it.z)
        if it.command == LOITER_TIME and last is not None and math.dist(last, p) < 0.01:
            dwell[-1] += max(it.param1, 0.0)
            continue
        r = it.param2 if it.command == WAYPOINT else 0.0
        dwell.append(max(it.param1, 0.0) if it.command == LOITER_TIME else 0.0)
        accept.append(r if math.isfinite(r) and r > 0.0 else PATH_ACCEPTANCE_M)
        last = p
    return dwell, accept


def describe_mission(items: list[MissionItem], *, min_turn_radius_m: float = 0.0) -> str:
    """:func:`wpl.describe`, with the length and duration of a local mission's path.

    ``min_turn_radius_m``: the vehicle's (auv_core/data/auv2000.toml [operating]), which sets
    the size of the corner blends and so the path's length."""
    out = [describe(items)]
    nav = [it for it in items if it.command in _NAV]
    if nav and all(it.frame == LOCAL_NED for it in nav):
        p = [(it.x / _LOCAL_SCALE, it.y / _LOCAL_SCALE, it.z) for it in nav]
        length = sum(math.dist(a, b) for a, b in itertools.pairwise(p))
        out.append(f"path: {length:.1f} m of straight legs through {len(nav)} local points")
        try:
            points, speeds, loiters = path_inputs(items)
            dwell, accept = _dwell_and_acceptance(items)
            path = MissionPath(points, speeds, dwell, acceptance_m=accept,
                               min_turn_radius_m=min_turn_radius_m)  # fmt: skip
        except (MissionFileError, MissionPathError) as exc:
            out.append(f"duration: not known ({exc})")
        else:
            wait = sum(loiters.values())
            extra = f", {wait:g} s of it loitering" if wait else ""
            out.append(f"duration: {path.duration_s:.1f} s along the path ({path.length_m:.1f} "
                       f"m with its turns) at the leg speeds{extra}")  # fmt: skip
    elif nav:
        out.append("path: global-frame waypoints (length and duration not computed)")
    return "\n".join(out)
